// The camera ray through this fragment's pixel centre, as Cycles shoots it: from the
// eye (or from the view plane of an orthographic camera) along the pixel's direction,
// scaled so that t is planar depth for both projections. Needs common/view.glsl.

uniform vec2 u_clip;  // clip start and end, planar distances
uniform sampler2D u_raster_depth;  // the G-buffer's planar depth, 0 where it drew nothing
uniform usampler2D u_camera_hits;  // the camera surface samples' hits (raytrace/ao.py SurfaceSamples)

#define RASTER_DEPTH_MARGIN 1.0e-3

void camera_ray(out vec3 o, out vec3 d) {
    vec3 plane = view_position(gl_FragCoord.xy, 1.0);
    o = u_orthographic ? vec3(plane.xy, 0.0) : vec3(0.0);
    d = u_orthographic ? vec3(0.0, 0.0, -1.0) : plane;
}

// Where the camera ray may start once the G-buffer is drawn: it has already rasterised
// the same geometry at the same pixel centres, so just before the depth it found
// (RASTER_DEPTH_MARGIN relative: far above float32 depth rounding, so coplanar surfaces
// there are both still tested), and the ray walks no empty space on the way. A pixel
// the G-buffer left empty traces the whole clip range.
float camera_ray_start() {
    float raster = texelFetch(u_raster_depth, ivec2(gl_FragCoord.xy), 0).r;
    return raster > 0.0 ? max(u_clip.x, raster * (1.0 - RASTER_DEPTH_MARGIN)) : u_clip.x;
}

// This pixel's camera hit as the surface samples recorded it: triangle, instance
// (NO_INSTANCE: a flattened one) and barycentrics, as grid_trace reports a hit; false
// where the camera ray hit nothing.
bool recorded_camera_hit(out uint tri, out uint instance, out vec2 uv) {
    uvec4 hit = texelFetch(u_camera_hits, ivec2(gl_FragCoord.xy), 0);
    tri = hit.x; instance = hit.y; uv = uintBitsToFloat(hit.zw);
    return tri != NO_TRIANGLE;
}
