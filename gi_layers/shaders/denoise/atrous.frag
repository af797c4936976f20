#version 410 core
// Denoiser, one a-trous level: the 5x5 B3-spline kernel with holes of u_step texels
// (Dammertz et al. 2010, "Edge-Avoiding A-Trous Wavelet Transform"), each tap weighted
// by the surfaces' edge stops (edge_stops.glsl) and, on the levels that ask for it
// (u_sigma_luminance > 0), by the signal's own difference relative to its noise
// (SVGF, Schied et al. 2017, eq. 5):
//
//   w_lum = exp(-|l_c - l_q| / (u_sigma_luminance * sqrt(g3x3(var)_c) + eps))
//
// AO asks for it from the third level on (denoise.LUMINANCE_STOPS): at one or two rays
// a texel is 0 or 1, and a stop on raw values keeps each texel near its own value, so
// the majority value wins the mean (measured: +0.02 on AO at one ray). After two levels
// of geometric averaging the values are estimates, and the stop then keeps real steps
// (a contact shadow's edge).
//
// Levels run with steps 1, 2, 4, ...: the support doubles per level at the cost of 25
// taps. The variance is filtered alongside with the squared weights, so later levels
// see the smaller noise of an already filtered signal and stop at smaller differences.
//
// A first level without the luminance stop needs no variance yet: it estimates the
// texels' variance itself (u_estimate_variance), as the same weighted spatial moments
// SVGF's 7x7 estimate uses, from its own 25 taps, and hands on that variance times the
// kernel's sum w^2 / (sum w)^2, the variance of its weighted mean. That saves the 49-tap
// pass (variance.frag) levels with a stop from the start need.
//
// Taps are read with textureLod at texel centres (the textures filter NEAREST): on
// llvmpipe markedly faster than texelFetch (measured: a level 18 % faster at 1080p).
//
// The mean is accumulated as the centre plus weighted differences from it,
// c + sum w (s - c) / sum w: a constant signal has every difference exactly 0, so it
// stays exactly that constant (an unoccluded floor exactly 1) whatever the driver's
// division rounds to.
#include "denoise/edge_stops.glsl"

uniform sampler2D u_signal;       // rgb signal, a its variance (variance.frag or the previous level)
uniform int u_step;               // 1, 2, 4, ...
uniform float u_sigma_luminance;  // 0: no luminance stop at this level
uniform bool u_estimate_variance; // the first level of a schedule that starts without a stop
uniform int u_components;         // 1: the signal is in r (read as rrr)
layout(location = 0) out vec4 out_signal;

const float KERNEL[3] = float[3](3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0);

// The variance the luminance stop compares against, smoothed 3x3 (SVGF) so that one
// lucky sample does not decide it, over neighbours on the centre's surface only.
float smoothed_variance(ivec2 centre, vec4 c, vec3 pc, vec3 nc, float footprint, ivec2 size) {
    float variance = c.a * 0.25, variance_w = 0.25;
    for (int y = -1; y <= 1; ++y) {
        for (int x = -1; x <= 1; ++x) {
            ivec2 q = centre + ivec2(x, y);
            if ((x == 0 && y == 0) || any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec4 pq = texelFetch(u_surface_position, q, 0);
            if (pq.w < 0.5) continue;
            float k = (x == 0 ? 0.5 : 0.25) * (y == 0 ? 0.5 : 0.25)
                    * geometry_weight(pc, nc, footprint, pq.xyz, texelFetch(u_surface_normal, q, 0).xyz,
                                      length(vec2(x, y)));
            variance += k * texelFetch(u_signal, q, 0).a;
            variance_w += k;
        }
    }
    return variance / variance_w;
}

vec4 signal_at(vec2 uv) {
    vec4 s = textureLod(u_signal, uv, 0.0);
    return u_components == 1 ? vec4(s.rrr, s.a) : s;
}

void main() {
    ivec2 centre = ivec2(gl_FragCoord.xy);
    ivec2 size = textureSize(u_signal, 0);
    vec2 inverse_size = 1.0 / vec2(size);
    vec4 c = signal_at((vec2(centre) + 0.5) * inverse_size);
    vec4 pc = texelFetch(u_surface_position, centre, 0);
    if (pc.w < 0.5) {
        out_signal = c;
        return;
    }
    vec3 nc = texelFetch(u_surface_normal, centre, 0).xyz;
    float footprint = footprint_at(pc.xyz);
    bool stop_at_luminance = u_sigma_luminance > 0.0;
    float lum_scale = stop_at_luminance
        ? u_sigma_luminance * sqrt(smoothed_variance(centre, c, pc.xyz, nc, footprint, size)) + 1e-6 : 1.0;
    float lc = luminance(c.rgb);
    float inverse_lum_scale = 1.0 / lum_scale;
    float inverse_span = 1.0 / (SIGMA_PLANE * footprint * float(u_step));  // a tap's, times |(x, y)|

    vec3 difference = vec3(0.0);
    float sum_w = KERNEL[0] * KERNEL[0];
    float sum_w2 = sum_w * sum_w;
    float sum_var = c.a * sum_w2;
    float sum_l = lc * sum_w, sum_l2 = lc * lc * sum_w;  // u_estimate_variance: moments
    for (int y = -2; y <= 2; ++y) {
        for (int x = -2; x <= 2; ++x) {
            if (x == 0 && y == 0) continue;
            ivec2 q = centre + ivec2(x, y) * u_step;
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec2 uv = (vec2(q) + 0.5) * inverse_size;
            vec4 pq = textureLod(u_surface_position, uv, 0.0);
            if (pq.w < 0.5) continue;
            vec4 s = signal_at(uv);
            float offset_texels = float(u_step) * sqrt(float(x * x + y * y));
            if (stretched(pc.xyz, pq.xyz, footprint, offset_texels)) continue;
            float exponent = plane_exponent(pc.xyz, nc, pq.xyz, inverse_span * inversesqrt(float(x * x + y * y)))
                           + (stop_at_luminance ? abs(lc - luminance(s.rgb)) * inverse_lum_scale : 0.0);
            float w = KERNEL[abs(x)] * KERNEL[abs(y)] * exp(-exponent)
                    * facing_weight(nc, textureLod(u_surface_normal, uv, 0.0).xyz);
            difference += w * (s.rgb - c.rgb);
            sum_w += w;
            sum_w2 += w * w;
            sum_var += w * w * s.a;
            float lq = luminance(s.rgb);
            sum_l += w * lq;
            sum_l2 += w * lq * lq;
        }
    }
    float mean_l = sum_l / sum_w;
    float variance_of_mean = u_estimate_variance
        ? max(sum_l2 / sum_w - mean_l * mean_l, 0.0) * sum_w2 / (sum_w * sum_w)
        : sum_var / (sum_w * sum_w);
    out_signal = vec4(c.rgb + difference / sum_w, variance_of_mean);
}
