#version 410 core
// Staged traversal, the traverser: an active ray walks the grid with the 3D DDA
// (grid_step; Amanatides & Woo 1987) until it reaches a cell with triangles (it then
// waits for the intersector), leaves the grid (overflow; or inactive when it carries a
// hit found earlier), or reaches a cell whose exit lies beyond a hit it carries (that
// hit can no longer be beaten: inactive). grid_trace makes the same decisions in the
// same order, so both give the same hits. At most u_max_steps cells per pass, so no
// draw runs long; a ray still in empty space stays active for the next pass.

#include "raytrace/grid.glsl"
#include "raytrace/stages.glsl"

uniform int u_max_steps;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    StagedRay r = load_ray(texel);
    if (r.state == uint(RAY_ACTIVE)) {
        vec3 d = texelFetch(u_ray_direction, texel, 0).xyz;
        bool carries_hit = r.best_tri != NO_TRIANGLE;
        for (int i = 0; i < u_max_steps; i++) {
            if (!grid_step(d, r.g)) {
                r.state = carries_hit ? uint(RAY_INACTIVE) : uint(RAY_OVERFLOW);
                break;
            }
            if (top_cell_occupied(r.g.cell)) {
                r.state = uint(RAY_WAIT);
                break;
            }
            if (carries_hit && r.best_t <= cell_exit(r.g)) {
                r.state = uint(RAY_INACTIVE);
                break;
            }
        }
    }
    store_ray(r);
}
