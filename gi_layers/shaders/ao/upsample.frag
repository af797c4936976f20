#version 410 core
// Depth-aware upsampling of low-resolution AO (joint bilateral upsampling, Kopf et al.
// 2007): the four nearest low-resolution texels, bilinear weights times closeness of
// each texel's surface point to this pixel's tangent plane. If none is on this
// surface (a thin feature lost at low resolution) the nearest in depth is taken.
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_ao;          // low resolution
uniform sampler2D u_low_depth;   // low resolution planar depth
uniform sampler2D u_normal;      // full resolution
uniform sampler2D u_depth;       // full resolution
uniform float u_plane_tolerance;
layout(location = 0) out float out_ao;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_depth, pixel, 0).r;
    if (depth <= 0.0) {
        out_ao = 0.0;
        return;
    }
    vec3 p = view_position(gl_FragCoord.xy, depth);
    vec3 n = texelFetch(u_normal, pixel, 0).xyz;
    vec2 low_size = vec2(textureSize(u_ao, 0));
    vec2 scale = low_size / u_size;
    vec2 low = gl_FragCoord.xy * scale - 0.5;   // low-resolution texel space
    ivec2 base = ivec2(floor(low));
    vec2 f = low - vec2(base);
    float sum = 0.0, weight_sum = 0.0;
    float nearest_gap = 1e30, nearest_ao = 1.0;
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        ivec2 q = clamp(base + o, ivec2(0), ivec2(low_size) - 1);
        float d = texelFetch(u_low_depth, q, 0).r;
        if (d <= 0.0) continue;
        float a = texelFetch(u_ao, q, 0).r;
        // The low texel's centre, seen at full resolution.
        vec3 pq = view_position((vec2(q) + 0.5) / scale, d);
        float gap = abs(dot(pq - p, n));
        if (gap < nearest_gap) { nearest_gap = gap; nearest_ao = a; }
        float bilinear = (o.x == 1 ? f.x : 1.0 - f.x) * (o.y == 1 ? f.y : 1.0 - f.y);
        float w = (bilinear + 1e-3) * (gap <= u_plane_tolerance * depth ? 1.0 : 0.0);
        sum += w * a;
        weight_sum += w;
    }
    out_ao = weight_sum > 0.0 ? sum / weight_sum : nearest_ao;
}
