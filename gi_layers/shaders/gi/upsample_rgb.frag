#version 410 core
// Depth- and normal-aware upsampling of light gathered at low resolution (joint
// bilateral upsampling, Kopf et al. 2007, as ao/upsample.frag does for AO): the four
// nearest low-resolution texels, bilinear weights times two tests, that the texel's
// surface point lies within u_plane_tolerance x depth of this pixel's tangent plane
// and that its normal is within NORMAL_AGREEMENT of this pixel's. The second matters
// for light where it does not for AO: at a crease (a box on a floor) the face's texels
// lie on the floor's plane near the crease, but the two faces receive different light.
// If no texel passes, the one nearest the tangent plane is taken (with no tap on a
// surface, the texel the pixel was reduced into).
#include "common/view.glsl"

uniform sampler2D u_light;       // low resolution, rgb
uniform sampler2D u_low_depth;   // low resolution planar depth
uniform sampler2D u_low_normal;  // low resolution view-space normals
uniform sampler2D u_normal;      // full resolution
uniform sampler2D u_depth;       // full resolution
uniform float u_plane_tolerance;
layout(location = 0) out vec4 out_light;

const float NORMAL_AGREEMENT = 0.9;  // cos 25 degrees

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    out_light = vec4(0.0);
    float depth = texelFetch(u_depth, pixel, 0).r;
    if (depth <= 0.0) return;
    vec3 p = view_position(gl_FragCoord.xy, depth);
    vec3 n = normalize(texelFetch(u_normal, pixel, 0).xyz);
    vec2 low_size = vec2(textureSize(u_light, 0));
    vec2 scale = low_size / u_size;
    vec2 low = gl_FragCoord.xy * scale - 0.5;   // low-resolution texel space
    ivec2 base = ivec2(floor(low));
    vec2 f = low - vec2(base);
    vec3 sum = vec3(0.0), nearest = vec3(0.0);
    float weight_sum = 0.0, nearest_gap = 1e30;
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        ivec2 q = clamp(base + o, ivec2(0), ivec2(low_size) - 1);
        float d = texelFetch(u_low_depth, q, 0).r;
        if (d <= 0.0) continue;
        vec3 light = texelFetch(u_light, q, 0).rgb;
        vec3 pq = view_position((vec2(q) + 0.5) / scale, d);  // the low texel's centre at full resolution
        float gap = abs(dot(pq - p, n));
        if (gap < nearest_gap) { nearest_gap = gap; nearest = light; }
        bool agrees = dot(normalize(texelFetch(u_low_normal, q, 0).xyz), n) >= NORMAL_AGREEMENT;
        float bilinear = (o.x == 1 ? f.x : 1.0 - f.x) * (o.y == 1 ? f.y : 1.0 - f.y);
        float w = (bilinear + 1e-3) * (gap <= u_plane_tolerance * depth && agrees ? 1.0 : 0.0);
        sum += w * light;
        weight_sum += w;
    }
    if (nearest_gap == 1e30) {  // no tap on a surface: the texel this pixel was reduced into
        ivec2 own = clamp(ivec2(gl_FragCoord.xy * scale), ivec2(0), ivec2(low_size) - 1);
        if (texelFetch(u_low_depth, own, 0).r > 0.0) nearest = texelFetch(u_light, own, 0).rgb;
    }
    out_light = vec4(weight_sum > 0.0 ? sum / weight_sum : nearest, 1.0);
}
