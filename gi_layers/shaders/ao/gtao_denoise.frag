#version 410 core
// GTAO's denoiser: a separable depth-aware box over exactly one period of its noise
// tile, one direction per draw.
//
// The main pass gives each pixel of a GTAO_NOISE_PERIOD^2 tile its own slice rotation
// and step offset (interleaved sampling, Keller & Heidrich 2001), so the raw estimate's
// error is, on a smooth surface, a function of the pixel's place in the tile: periodic,
// with all its energy at the frequencies k / P (k = 1 .. P-1, P = GTAO_NOISE_PERIOD), the
// regular dither a small Gaussian leaves visible. The kernel here is the box of P taps
// convolved with [1/2, 1/2], i.e. P + 1 taps, the two outer ones at half weight:
//     K(f) = sin(pi P f) / (P sin(pi f)) * cos(pi f),
// zero at every f = k / P, and centred. In 2D every residue class of the tile gets the
// same weight 1 / P^2, so on a locally linear AO field the result is exactly the mean
// of the P^2 differently rotated estimates: P^2 times the slices, without a pattern.
//
// A tap counts only if its surface point lies near the centre's tangent plane (as in
// ao/blur.frag): no AO crosses a depth step, and at such an edge the kernel covers part
// of the tile only.
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_ao;
uniform sampler2D u_normal;
uniform sampler2D u_depth;
uniform vec2 u_direction;         // (1, 0) or (0, 1)
uniform float u_plane_tolerance;  // relative to depth
layout(location = 0) out float out_ao;

const int HALF_PERIOD = GTAO_NOISE_PERIOD / 2;

void main() {
    ivec2 centre = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_depth, centre, 0).r;
    float ao = texelFetch(u_ao, centre, 0).r;
    if (depth <= 0.0) {
        out_ao = ao;
        return;
    }
    vec3 p = view_position(gl_FragCoord.xy, depth);
    vec3 n = texelFetch(u_normal, centre, 0).xyz;
    float tolerance = u_plane_tolerance * depth;
    float sum = ao, weight_sum = 1.0;
    vec2 inverse_size = 1.0 / u_size;
    for (int i = -HALF_PERIOD; i <= HALF_PERIOD; ++i) {
        if (i == 0) continue;
        vec2 q = gl_FragCoord.xy + u_direction * float(i);
        if (any(lessThan(q, vec2(0.0))) || any(greaterThan(q, u_size))) continue;
        vec2 uv = q * inverse_size;  // a texel centre: nearest filtering reads that texel
        float d = textureLod(u_depth, uv, 0.0).r;
        if (d <= 0.0) continue;
        if (abs(dot(view_position(q, d) - p, n)) > tolerance) continue;
        float w = abs(i) == HALF_PERIOD ? 0.5 : 1.0;
        sum += w * textureLod(u_ao, uv, 0.0).r;
        weight_sum += w;
    }
    out_ao = sum / weight_sum;
}
