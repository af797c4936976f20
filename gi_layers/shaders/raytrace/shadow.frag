#version 410 core
// One batch of shadow_rt: per sample and per shadow-casting light, one point on the
// light's shape (raytrace/lights.glsl), its irradiance E at the surface, and one
// shadow ray from the surface (origin as Cycles' shadow_ray_offset, raytrace/
// surfaces.glsl) to that point; any hit in between shadows it. Adds
// (sum Y(E) V, sum Y(E)) to the running sums (Y: Rec. 709 luminance), whose ratio is
// the unshadowed fraction of the lights' direct irradiance. w counts samples of
// pixels with a surface.
//
// Samples: Owen-scrambled Sobol points (common/sampling.glsl), one scrambled set per
// pixel and light, as raytrace/ao.frag.

#include "common/sampling.glsl"
#include "common/terminator.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"
#include "raytrace/lights.glsl"

uniform sampler2D u_previous;
uniform int u_first_sample;
uniform int u_samples;
uniform uint u_seed;

out vec4 out_sum;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 sum = texelFetch(u_previous, texel, 0);
    Surface s = surface_at(texel);
    if (!s.valid) { out_sum = sum; return; }
    for (int l = 0; l < u_light_count; l++) {
        Light light = light_at(l);
        if (!light.cast_shadow) continue;
        uvec3 scramble = pcg3d(uvec3(uvec2(texel), u_seed ^ (uint(l) * 0x9E3779B9u)));
        for (int i = 0; i < u_samples; i++) {
            vec2 u = sobol_owen_2d(uint(u_first_sample + i), scramble);
            vec3 wi; float dist; vec3 e;
            if (!sample_light(light, s.p, s.n, u, wi, dist, e)) continue;
            float y = luminance(e);
            vec3 o = ray_origin(s, wi);
            // The light is no geometry: stop just short of the sampled point.
            float tmax = dist >= 1.0e38 ? GRID_INFINITY : dist * (1.0 - 1.0e-5);
            float t; uint tri; vec2 uv;
            grid_ray_mask = RAY_VISIBLE_SHADOW;
            bool blocked = grid_trace(o, wi, 0.0, tmax, true, t, tri, uv);
            sum.x += blocked ? 0.0 : y;
            sum.y += y;
        }
    }
    sum.w += float(u_samples);
    out_sum = sum;
}
