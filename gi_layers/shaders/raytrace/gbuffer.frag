#version 410 core
// The G-buffer by ray tracing (passes/traced_gbuffer.py says when): camera rays through
// the pixel centres, each hit set up as Cycles sets one up (raytrace/hit.glsl), writing
// what common/gbuffer.frag writes: the shading normal as Cycles sees it (flipped
// towards the viewer on a back face) and planar depth, 0 where nothing is hit; and, as
// it has them, the four surface samples raytrace/surfaces.frag would trace again.

#include "common/view.glsl"
#include "common/terminator.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"
#include "raytrace/hit.glsl"
#include "raytrace/camera_ray.glsl"

layout(location = 0) out vec4 out_normal;  // xyz: unit view-space shading normal; w: 1 = covered
layout(location = 1) out float out_depth;  // planar view depth (distance along -Z), > 0
layout(location = 2) out vec4 out_position;
layout(location = 3) out vec4 out_surface_normal;
layout(location = 4) out vec4 out_geometric;
layout(location = 5) out vec4 out_lift;
layout(location = 6) out uvec4 out_hit;  // triangle, instance, uv bits (recorded_camera_hit)

void main() {
    vec3 o, d;
    camera_ray(o, d);
    out_normal = vec4(0.0); out_depth = 0.0;
    out_position = vec4(0.0); out_surface_normal = vec4(0.0); out_geometric = vec4(0.0); out_lift = vec4(0.0);
    out_hit = uvec4(NO_TRIANGLE, NO_INSTANCE, 0u, 0u);
    grid_ray_mask = RAY_VISIBLE_CAMERA;
    float t; uint tri; vec2 uv;
    if (!grid_trace(o, d, u_clip.x, u_clip.y, false, t, tri, uv)) return;
    bool front;
    Surface s = hit_surface(tri, grid_hit_instance, uv, d, front);
    out_normal = vec4(s.n, 1.0);
    out_depth = t;  // the direction's length makes t planar depth for both projections
    out_position = vec4(s.p, 1.0);
    out_surface_normal = vec4(s.n, s.offset_cutoff);
    out_geometric = vec4(s.ng, s.magnitude);
    out_lift = vec4(s.lift, 0.0);
    out_hit = uvec4(tri, grid_hit_instance, floatBitsToUint(uv));
}
