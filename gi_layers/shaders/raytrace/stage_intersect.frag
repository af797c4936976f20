#version 410 core
// Staged traversal, the intersector: a waiting ray walks its current top cell's leaf
// grid and tests every triangle of each leaf it crosses (grid_intersect_cell; Woop,
// Benthin & Wald 2013, watertight). A hit inside the cell ends the ray (inactive);
// otherwise it becomes active again, carrying any hit found beyond the cell's exit,
// and the traverser moves it on.

#include "raytrace/grid.glsl"
#include "raytrace/stages.glsl"

uniform bool u_any_hit;
uniform uint u_ray_mask;  // the VISIBLE_* bits the rays see (all: every object)

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    grid_ray_mask = u_ray_mask;
    StagedRay r = load_ray(texel);
    if (r.state == uint(RAY_WAIT)) {
        vec4 o = texelFetch(u_ray_origin, texel, 0);
        vec3 d = texelFetch(u_ray_direction, texel, 0).xyz;
        grid_hit_instance = r.best_instance;
        grid_walked_instance = r.walked_instance;
        bool done = grid_intersect_cell(o.xyz, d, ray_shear(d), o.w, u_any_hit, r.g, r.best_t, r.best_tri, r.best_uv);
        r.best_instance = grid_hit_instance;
        r.walked_instance = grid_walked_instance;
        r.state = done ? uint(RAY_INACTIVE) : uint(RAY_ACTIVE);
    }
    store_ray(r);
}
