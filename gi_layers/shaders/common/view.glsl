// Camera math shared by the screen-space passes: pixel + planar depth <-> view space.
//
// u_viewplane = (left, right, bottom, top) of the rendered window: on the plane at
// distance 1 for a perspective camera, in view units for an orthographic one (see
// Camera.window_viewplane). Pixel coordinates are GL window coordinates: (0, 0) is the
// bottom-left corner, pixel centres at half-integers.

uniform vec4 u_viewplane;
uniform bool u_orthographic;
uniform vec2 u_size;  // pixels of the texture being shaded

// View-space point seen through `pixel` at planar depth `depth`.
vec3 view_position(vec2 pixel, float depth) {
    vec2 t = pixel / u_size;
    vec2 plane = vec2(mix(u_viewplane.x, u_viewplane.y, t.x), mix(u_viewplane.z, u_viewplane.w, t.y));
    return u_orthographic ? vec3(plane, -depth) : vec3(plane * depth, -depth);
}

// Pixel (fractional) where view-space point p projects.
vec2 project_to_pixel(vec3 p) {
    vec2 plane = u_orthographic ? p.xy : p.xy / -p.z;
    return (plane - u_viewplane.xz) / (u_viewplane.yw - u_viewplane.xz) * u_size;
}

// Pixels spanned by a length `world` at planar depth `depth` (horizontal).
float pixels_per_unit(float depth) {
    float plane_per_pixel = (u_viewplane.y - u_viewplane.x) / u_size.x;
    return 1.0 / (plane_per_pixel * (u_orthographic ? 1.0 : depth));
}

// Unit vector from the surface point p towards the camera.
vec3 towards_viewer(vec3 p) {
    return u_orthographic ? vec3(0.0, 0.0, 1.0) : normalize(-p);
}
