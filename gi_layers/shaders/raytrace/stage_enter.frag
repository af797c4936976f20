#version 410 core
// Staged traversal, voxel precalculation: each caller-given ray is clipped to the
// grid's box and put in its entry cell (grid_enter). A ray that misses the box is
// dead; one whose entry cell holds triangles waits for the intersector; the rest are
// active, for the traverser.

#include "raytrace/grid.glsl"
#include "raytrace/stages.glsl"

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 o = texelFetch(u_ray_origin, texel, 0);
    vec4 d = texelFetch(u_ray_direction, texel, 0);
    StagedRay r;
    r.best_t = d.w;
    r.best_uv = vec2(0.0);
    r.best_tri = NO_TRIANGLE;
    r.best_instance = NO_INSTANCE;
    r.walked_instance = NO_INSTANCE;
    if (grid_enter(o.xyz, d.xyz, o.w, d.w, r.g)) {
        r.state = top_cell_occupied(r.g.cell) ? uint(RAY_WAIT) : uint(RAY_ACTIVE);
    } else {
        r.g.cell = ivec3(0); r.g.t_next = vec3(0.0); r.g.t_end = 0.0;
        r.state = uint(RAY_DEAD);
    }
    store_ray(r);
}
