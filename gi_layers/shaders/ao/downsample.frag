#version 410 core
// Half-resolution G-buffer for AO at reduced resolution: each texel takes one of its
// 2x2 source texels whole (depth and normal together, never an average, which would
// invent surfaces between foreground and background). Which one alternates in a
// checkerboard between the nearest and the farthest, so both sides of every edge
// survive (Bavoil, "Multi-resolution rendering", after Nvidia's mixed-res HBAO).
//
// The chosen texel's depth belongs to its own pixel centre, not to the low-resolution
// texel's centre, which passes use to rebuild view positions. So the depth stored is
// where the ray through the low-resolution centre meets the chosen texel's tangent
// plane: exact for planes, and without it a slanted floor would occlude itself.
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_normal;  // xyz view-space normal, w coverage
uniform sampler2D u_depth;   // planar depth, 0 = background
uniform vec2 u_low_size;     // pixels of the target (u_size is the source's)
layout(location = 0) out vec4 out_normal;
layout(location = 1) out float out_depth;

// Planar depth at which the ray through source-pixel coordinate c meets the plane (p, n);
// `fallback` when the ray grazes the plane.
float depth_on_plane(vec2 c, vec3 p, vec3 n, float fallback) {
    vec3 on_ray = view_position(c, 1.0);  // perspective: the ray direction with z = -1
    if (u_orthographic) {
        if (abs(n.z) < 1e-4) return fallback;
        return dot(n.xy, on_ray.xy - p.xy) / n.z - p.z;
    }
    float facing = dot(n, on_ray);
    if (abs(facing) < 1e-4 * length(on_ray)) return fallback;
    return dot(n, p) / facing;
}

void main() {
    ivec2 dst = ivec2(gl_FragCoord.xy);
    ivec2 src = dst * 2;
    bool want_far = ((dst.x + dst.y) & 1) == 1;
    ivec2 best = src;
    float best_depth = -1.0;
    for (int k = 0; k < 4; ++k) {
        ivec2 p = src + ivec2(k & 1, k >> 1);
        p = min(p, textureSize(u_depth, 0) - 1);
        float d = texelFetch(u_depth, p, 0).r;
        if (d <= 0.0) continue;  // background never wins over a surface
        if (best_depth < 0.0 || (want_far ? d > best_depth : d < best_depth)) {
            best_depth = d;
            best = p;
        }
    }
    if (best_depth <= 0.0) {
        out_normal = vec4(0.0);
        out_depth = 0.0;
        return;
    }
    vec4 normal = texelFetch(u_normal, best, 0);
    vec3 p = view_position(vec2(best) + 0.5, best_depth);
    vec2 centre = (vec2(dst) + 0.5) * (u_size / u_low_size);  // in source pixels
    float depth = depth_on_plane(centre, p, normal.xyz, best_depth);
    out_normal = normal;
    out_depth = depth > 0.0 ? depth : best_depth;
}
