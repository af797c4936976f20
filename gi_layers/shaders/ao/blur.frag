#version 410 core
// Separable depth-aware (bilateral) Gaussian for AO, one direction per draw.
//
// A tap counts only if its surface point lies near the centre pixel's tangent plane:
// |dot(P_tap - P_centre, N_centre)| below u_plane_tolerance times the centre's depth.
// A depth step (another object in front or behind) is far from that plane and gets
// weight 0, so AO never bleeds across silhouettes, yet the blur runs on along slanted
// floors and walls whose depth changes quickly but smoothly. Background taps never count.
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_ao;
uniform sampler2D u_normal;
uniform sampler2D u_depth;
uniform vec2 u_direction;        // (1, 0) or (0, 1)
uniform int u_radius;            // taps each side; 7 gives the classic 15-tap kernel
uniform float u_plane_tolerance; // relative to depth
layout(location = 0) out float out_ao;

void main() {
    ivec2 centre = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_depth, centre, 0).r;
    float ao = texelFetch(u_ao, centre, 0).r;
    if (depth <= 0.0 || u_radius == 0) {
        out_ao = ao;
        return;
    }
    vec3 p = view_position(gl_FragCoord.xy, depth);
    vec3 n = texelFetch(u_normal, centre, 0).xyz;
    float sigma = max(float(u_radius) * 0.5, 0.5);
    float tolerance = u_plane_tolerance * depth;
    float sum = ao, weight_sum = 1.0;
    // Taps are read with textureLod at texel centres (nearest filtering): on llvmpipe it
    // is markedly faster than texelFetch; taps beyond the edge are skipped.
    vec2 inverse_size = 1.0 / u_size;
    for (int i = -u_radius; i <= u_radius; ++i) {
        if (i == 0) continue;
        vec2 q = gl_FragCoord.xy + u_direction * float(i);
        if (any(lessThan(q, vec2(0.0))) || any(greaterThan(q, u_size))) continue;
        vec2 uv = q * inverse_size;
        float d = textureLod(u_depth, uv, 0.0).r;
        if (d <= 0.0) continue;
        float off_plane = abs(dot(view_position(q, d) - p, n));
        if (off_plane > tolerance) continue;
        float w = exp(-0.5 * float(i * i) / (sigma * sigma));
        sum += w * textureLod(u_ao, uv, 0.0).r;
        weight_sum += w;
    }
    out_ao = sum / weight_sum;
}
