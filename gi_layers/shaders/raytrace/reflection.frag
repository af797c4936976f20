#version 410 core
// One batch of reflection_rt: the colour a perfect mirror would show at each pixel
// (gi_layers/core/passes/reflections.py defines it). Per sample: the camera ray's hit
// (as the surface samples recorded it, raytrace/camera_ray.glsl); a
// glass-like hit (its shading's w = its IOR) reflects or refracts by Fresnel, any other
// first hit reflects as a perfect mirror about the shading normal; the path follows
// glass interfaces up to u_max_depth and ends where it escapes (the world's colour) or
// at the first opaque surface after the first hit, shaded with its emission plus its
// diffuse albedo lit by the scene's lights (one sample of each, shadowed) and by the
// world (one cosine-distributed visibility ray):
//   L = emission + albedo / pi * sum_l E_l V_l + albedo * world * V_world.
//
// Glass: the unpolarised Fresnel reflectance of a dielectric (Fresnel's equations;
// Born & Wolf, Principles of Optics, 1.5.2), reflect with probability F, else refract
// by Snell's law (n1 sin t1 = n2 sin t2); total internal reflection when no refracted
// direction exists. Choosing by F is an unbiased estimate of the F-weighted sum of the
// two branches (Russian-roulette splitting, as Cycles' Glass BSDF samples). Entering or
// leaving a glass object is told by the face hit: meshes are closed with outward
// normals. Bounce rays start off the surface by the self-intersection offset only
// (Cycles applies the terminator lift to shadow rays alone).

#include "common/sampling.glsl"
#include "common/terminator.glsl"
#include "common/view.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"
#include "raytrace/hit.glsl"
#include "raytrace/camera_ray.glsl"
#include "raytrace/lights.glsl"
#include "raytrace/shading.glsl"
#include "raytrace/world.glsl"

uniform sampler2D u_previous;
uniform int u_first_sample;
uniform int u_samples;
uniform int u_max_depth;

out vec4 out_sum;

float fresnel_dielectric(float cos_i, float eta, out float cos_t) {
    float sin2_t = eta * eta * max(0.0, 1.0 - cos_i * cos_i);
    if (sin2_t >= 1.0) { cos_t = 0.0; return 1.0; }
    cos_t = sqrt(1.0 - sin2_t);
    float rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    float rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return 0.5 * (rs * rs + rp * rp);
}

// Radiance leaving opaque surface s towards the path (see the header).
vec3 shade(Surface s, uint owner, uint tri, vec2 b, ivec2 texel, int sample_index) {
    vec4 a = surface_albedo(owner, tri, b);
    vec3 radiance = shading_texel(owner, 1).rgb;
    if (max3(a.rgb) <= 0.0) return radiance;
    vec3 direct = vec3(0.0);
    for (int l = 0; l < u_light_count; l++) {
        Light light = light_at(l);
        vec3 wi; float dist; vec3 e;
        if (!sample_light(light, s.p, s.n, random3(texel, sample_index, 16 + l).xy, wi, dist, e)) continue;
        if (light.cast_shadow) {
            float tmax = dist >= 1.0e38 ? GRID_INFINITY : dist * (1.0 - 1.0e-5);
            float t; uint hit; vec2 uv;
            grid_ray_mask = RAY_VISIBLE_SHADOW;
            if (grid_trace(ray_origin(s, wi), wi, 0.0, tmax, true, t, hit, uv)) continue;
        }
        direct += e;
    }
    radiance += a.rgb * direct / LIGHT_PI;
    if (u_world_map || max3(u_world) > 0.0) {
        vec3 wi = cosine_direction(s.n, random3(texel, sample_index, 15).xy);
        float t; uint hit; vec2 uv;
        grid_ray_mask = RAY_VISIBLE_SHADOW;
        if (!grid_trace(ray_origin(s, wi), wi, 0.0, GRID_INFINITY, true, t, hit, uv)) radiance += a.rgb * world_radiance(wi);
    }
    return radiance;
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 sum = texelFetch(u_previous, texel, 0);
    vec3 o0, d0;
    camera_ray(o0, d0);
    uint tri0, instance0; vec2 uv0;
    if (!recorded_camera_hit(tri0, instance0, uv0)) { out_sum = sum; return; }
    vec3 dir0 = normalize(d0);
    bool front0;
    uint owner0 = scene_instance(tri0, instance0);
    Surface first = hit_surface(tri0, instance0, uv0, dir0, front0);
    for (int i = 0; i < u_samples; i++) {
        int k = u_first_sample + i;
        Surface s = first;
        uint owner = owner0;
        uint tri = tri0;
        vec2 b = uv0;  // the hit's barycentrics, for its surface's image
        bool front = front0;
        vec3 d = dir0;
        vec3 colour = vec3(0.0);
        for (int depth = 0; depth <= u_max_depth; depth++) {
            float ior = shading_texel(owner, 0).w;
            if (depth > 0 && ior <= 0.0) { colour = shade(s, owner, tri, b, texel, k); break; }
            if (depth == u_max_depth) break;  // out of interfaces: black, as a renderer's bounce limit
            float cos_i = -dot(d, s.n);
            if (ior > 0.0) {
                float eta = front ? 1.0 / ior : ior;
                float cos_t;
                float f = cos_i > 0.0 ? fresnel_dielectric(cos_i, eta, cos_t) : 1.0;
                bool reflected = random3(texel, k, depth).x < f;
                if (reflected) d = reflect(d, s.n);
                else d = normalize(eta * d + (eta * cos_i - cos_t) * s.n);
                grid_ray_mask = reflected ? RAY_VISIBLE_GLOSSY : RAY_VISIBLE_TRANSMISSION;
            } else {
                d = reflect(d, s.n);  // the first hit as a perfect mirror
                grid_ray_mask = RAY_VISIBLE_GLOSSY;
            }
            float t; uint hit; vec2 uv;
            if (!grid_trace(bounce_origin(s, d), d, 0.0, GRID_INFINITY, false, t, hit, uv)) { colour = world_radiance(d); break; }
            owner = scene_instance(hit, grid_hit_instance);
            tri = hit; b = uv;
            s = hit_surface(hit, grid_hit_instance, uv, d, front);
        }
        sum.rgb += colour;
    }
    sum.w += float(u_samples);
    out_sum = sum;
}
