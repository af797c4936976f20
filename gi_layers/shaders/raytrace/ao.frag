#version 410 core
// One batch of ray-traced AO, as Cycles' AO pass computes it (integrate_surface_ao):
// directions cosine-distributed about the shading normal, origins offset as in
// raytrace/surfaces.glsl, a ray unoccluded when nothing lies within the AO distance
// (any hit ends it). Adds the batch's unoccluded count to the running sum; the last
// batch also divides by the total count (u_scale), leaving the unoccluded fraction.
//
// Samples are Owen-scrambled Sobol points (common/sampling.glsl), scrambled per pixel,
// so sample i of every batch continues one stratified set: the estimate converges
// progressively, and pixels decorrelate. Disk samples use Shirley &
// Chiu's concentric map (1997), lifted to the hemisphere (Malley's method), as Cycles'
// sample_cos_hemisphere does.

#include "common/sampling.glsl"
#include "common/terminator.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"

uniform sampler2D u_previous;  // running count of unoccluded rays
uniform int u_first_sample;
uniform int u_samples;         // rays in this batch
uniform float u_distance;      // AO distance
uniform uint u_seed;
uniform float u_scale;         // 1, or 1 / total samples on the last batch

out float out_unoccluded;

vec2 concentric_disk(vec2 u) {
    vec2 s = 2.0 * u - 1.0;
    if (s.x == 0.0 && s.y == 0.0) return vec2(0.0);
    float r, phi;
    if (abs(s.x) > abs(s.y)) { r = s.x; phi = 0.78539816 * (s.y / s.x); }
    else { r = s.y; phi = 1.57079633 - 0.78539816 * (s.x / s.y); }
    return r * vec2(cos(phi), sin(phi));
}

// Orthonormal basis about n without branches on its sign (Duff et al. 2017, JCGT 6(1)).
mat3 basis(vec3 n) {
    float sign_z = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sign_z + n.z);
    float b = n.x * n.y * a;
    return mat3(vec3(1.0 + sign_z * n.x * n.x * a, sign_z * b, -sign_z * n.x),
                vec3(b, sign_z + n.y * n.y * a, -n.y), n);
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float sum = texelFetch(u_previous, texel, 0).r;
    Surface s = surface_at(texel);
    if (!s.valid) { out_unoccluded = 0.0; return; }
    uvec3 scramble = pcg3d(uvec3(uvec2(texel), u_seed));
    mat3 frame = basis(s.n);
    for (int i = 0; i < u_samples; i++) {
        vec2 u = sobol_owen_2d(uint(u_first_sample + i), scramble);
        vec2 disk = concentric_disk(u);
        vec3 l = frame * vec3(disk, sqrt(max(0.0, 1.0 - dot(disk, disk))));
        vec3 o = ray_origin(s, l);
        float t; uint tri; vec2 uv;
        grid_ray_mask = RAY_VISIBLE_SHADOW;
        if (!grid_trace(o, l, 0.0, u_distance, true, t, tri, uv)) sum += 1.0;
    }
    out_unoccluded = sum * u_scale;
}
