#version 410 core
// Normal-oriented hemisphere SSAO (Crytek 2007; Chapman 2013, "SSAO tutorial").
//
// N kernel points fill the hemisphere around the shading normal, denser near its centre
// (scale lerp(0.1, 1, (i/N)^2)). A per-pixel rotation from a tiled noise pattern turns
// the kernel about the normal (Gram-Schmidt TBN). Each point is projected into the depth
// buffer: if the visible surface there is in front of the point, the point is inside
// geometry and counts as occluding (if that surface also rises above the tangent
// plane, see below), weighted by a range check that ignores surfaces
// much farther than the radius (smoothstep(0, 1, r / |depth difference|)).
// AO = 1 - occluding / N: the share of the hemisphere's volume samples that are free.
#include "common/view.glsl"
#include "common/sampling.glsl"

in vec2 v_uv;
uniform sampler2D u_normal;
uniform sampler2D u_depth;
uniform vec3 u_kernel[64];   // tangent space, z >= 0, |k| <= 1
uniform int u_samples;
uniform float u_radius;      // view units
uniform float u_bias;        // depth bias, relative to the radius
uniform int u_noise_size;    // rotation pattern tile, pixels
layout(location = 0) out float out_ao;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_depth, pixel, 0).r;
    if (depth <= 0.0) {
        out_ao = 1.0;
        return;
    }
    vec3 p = view_position(gl_FragCoord.xy, depth);
    vec3 n = normalize(texelFetch(u_normal, pixel, 0).xyz);

    vec2 noise = hash3(uvec3(pixel % u_noise_size, 17u)).xy * 2.0 - 1.0;
    vec3 random_vector = vec3(noise, 0.0);
    vec3 tangent = random_vector - n * dot(random_vector, n);
    tangent = dot(tangent, tangent) > 1e-12 ? normalize(tangent) : normalize(cross(n, abs(n.x) < 0.9 ? vec3(1, 0, 0) : vec3(0, 1, 0)));
    mat3 tbn = mat3(tangent, cross(n, tangent), n);

    // A kernel wider than the frame puts every sample off screen or behind the camera
    // (no AO at all for a huge AO distance): it is capped at what the frame's diagonal
    // spans at this depth, as GTAO's search is.
    float radius = min(u_radius, length(u_size) / pixels_per_unit(depth));
    float occlusion = 0.0;
    for (int i = 0; i < u_samples; ++i) {
        vec3 s = p + tbn * u_kernel[i] * radius;
        if (!u_orthographic && s.z >= 0.0) continue;  // behind the camera: nothing to test
        vec2 q = project_to_pixel(s);
        if (any(lessThan(q, vec2(0.0))) || any(greaterThanEqual(q, u_size))) continue;
        vec2 texel = floor(q) + 0.5;
        float scene_depth = textureLod(u_depth, texel / u_size, 0.0).r;
        if (scene_depth <= 0.0) continue;  // background: open sky
        // The visible surface point there must be in front of the kernel point and above
        // this pixel's tangent plane: on a plane seen at a grazing angle, the depth of the
        // nearest texel centre alone would put half the kernel "inside" the plane itself.
        vec3 occluder = view_position(texel, scene_depth);
        bool in_front = scene_depth <= -s.z - u_bias * radius;
        bool above_plane = dot(occluder - p, n) > u_bias * radius;
        float range = smoothstep(0.0, 1.0, radius / abs(depth - scene_depth));
        occlusion += (in_front && above_plane) ? range : 0.0;
    }
    out_ao = 1.0 - occlusion / float(u_samples);
}
