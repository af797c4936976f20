#version 410 core
// Camera rays through pixel centres: the surface each pixel sees, set up as Cycles sets
// up a hit (raytrace/hit.glsl), written out as the four surface-sample textures of
// raytrace/surfaces.glsl. The hit is found from what the G-buffer drew
// (raytrace/drawn.glsl), walking the grid only where that cannot tell.

#include "common/view.glsl"
#include "common/terminator.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"
#include "raytrace/hit.glsl"
#include "raytrace/camera_ray.glsl"
#include "raytrace/drawn.glsl"


layout(location = 0) out vec4 out_position;
layout(location = 1) out vec4 out_normal;
layout(location = 2) out vec4 out_geometric;
layout(location = 3) out vec4 out_lift;
layout(location = 4) out uvec4 out_hit;  // triangle, instance, uv bits (recorded_camera_hit)

void main() {
    vec3 o, d;
    camera_ray(o, d);
    float t; uint tri; vec2 uv;
    out_position = vec4(0.0); out_normal = vec4(0.0); out_geometric = vec4(0.0); out_lift = vec4(0.0);
    out_hit = uvec4(NO_TRIANGLE, NO_INSTANCE, 0u, 0u);
    grid_ray_mask = RAY_VISIBLE_CAMERA;
    float tmin = camera_ray_start();
    if (!camera_hit(o, d, tmin, u_clip.y, t, tri, uv)) return;
    bool front;
    Surface s = hit_surface(tri, grid_hit_instance, uv, d, front);
    out_position = vec4(s.p, 1.0);
    out_normal = vec4(s.n, s.offset_cutoff);
    out_geometric = vec4(s.ng, s.magnitude);
    out_lift = vec4(s.lift, 0.0);
    out_hit = uvec4(tri, grid_hit_instance, floatBitsToUint(uv));
}
