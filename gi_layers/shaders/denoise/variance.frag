#version 410 core
// Denoiser, first pass: the local variance of the signal's luminance, estimated
// spatially over the 7x7 neighbours on the same surface (SVGF's estimate for pixels with
// no temporal history, Schied et al. 2017, sec. 4.2). It sets how strongly the a-trous
// passes may stop at differences in the signal: noise of this size is blurred over,
// real steps (a contact shadow's edge in a converged region) are kept.
//
// Out: rgb the signal unchanged, a the variance estimate. Texels with no surface are
// written as they are, with variance 0; the a-trous passes never read them.
#include "denoise/edge_stops.glsl"

uniform sampler2D u_signal;   // rgb signal (one-channel layers in r, replicated)
uniform int u_components;     // 1 or 3
layout(location = 0) out vec4 out_signal;

vec3 signal_at(ivec2 texel) {
    vec3 s = texelFetch(u_signal, texel, 0).rgb;
    return u_components == 1 ? s.rrr : s;
}

void main() {
    ivec2 centre = ivec2(gl_FragCoord.xy);
    vec3 value = signal_at(centre);
    vec4 pc = texelFetch(u_surface_position, centre, 0);
    if (pc.w < 0.5) {
        out_signal = vec4(value, 0.0);
        return;
    }
    vec3 nc = texelFetch(u_surface_normal, centre, 0).xyz;
    float footprint = footprint_at(pc.xyz);
    ivec2 size = textureSize(u_signal, 0);
    float l = luminance(value);
    float sum_w = 1.0, sum_l = l, sum_l2 = l * l;
    for (int y = -3; y <= 3; ++y) {
        for (int x = -3; x <= 3; ++x) {
            ivec2 q = centre + ivec2(x, y);
            if ((x == 0 && y == 0) || any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec4 pq = texelFetch(u_surface_position, q, 0);
            if (pq.w < 0.5) continue;
            float w = geometry_weight(pc.xyz, nc, footprint, pq.xyz, texelFetch(u_surface_normal, q, 0).xyz,
                                      length(vec2(x, y)));
            float lq = luminance(signal_at(q));
            sum_w += w; sum_l += w * lq; sum_l2 += w * lq * lq;
        }
    }
    float mean = sum_l / sum_w;
    out_signal = vec4(value, max(sum_l2 / sum_w - mean * mean, 0.0));
}
