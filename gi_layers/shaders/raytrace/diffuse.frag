#version 410 core
// One batch of the path-traced diffuse passes (gi_layers/core/passes/diffuse.py defines
// them), as Cycles' path integrator writes its Diffuse Direct and Diffuse Indirect
// passes: the light the first surface's diffuse BSDF reflects, divided by its colour.
//
// The rendering equation's Monte Carlo estimate along one path per sample (Kajiya 1986):
// from the camera ray's hit x0 (as the surface samples recorded it,
// raytrace/camera_ray.glsl) the path takes cosine-distributed bounces, so a
// Lambertian vertex of albedo a multiplies the throughput by f cos / pdf = a. At each
// vertex x_k (k = 0 .. u_bounces) every light gets one shadowed irradiance sample E
// (next-event estimation, raytrace/lights.glsl), and so do the emitting triangles
// (one sample of all of them, raytrace/emitters.glsl), adding throughput * a_k / pi * E;
// the ray leaving x_k adds throughput * a_k * (emission of what it hits, or the world's
// radiance where it escapes). Lights are reached only by their samples; a uniform world
// only by bounce rays (cosine sampling is its exact importance sampling); emitters and
// an Environment Texture world both ways, each weighted by the power heuristic, so a
// small bright emitter or a sun in the map is found by its light samples and nothing
// is counted twice (raytrace/world.glsl).
//
// As Cycles: a contribution made at x0 (its light samples, what its bounce ray finds)
// is direct, anything later indirect; each contribution is clamped on its own, to the
// sum of its components <= u_clamp_direct at x0 and <= u_clamp_indirect after
// (film_clamp_light; 0 means no clamp), computed on the full contribution (with x0's
// colour) and divided by x0's colour afterwards; Russian roulette from x_(u_roulette_from)
// on (x2 by default: Cycles spares a path's first min_light_bounces + 1 bounces)
// continues with probability min(1, sqrt(max throughput)) and divides by it. A path
// ends at a surface with no diffuse colour or at a glass-like one (reported as read
// approximately), and after the ray leaving x_(u_bounces), whose hit adds only its
// emission (Cycles' "terminate on next surface").

#include "common/sampling.glsl"
#include "common/terminator.glsl"
#include "common/view.glsl"
#include "raytrace/grid.glsl"
#include "raytrace/surfaces.glsl"
#include "raytrace/hit.glsl"
#include "raytrace/camera_ray.glsl"
#include "raytrace/lights.glsl"
#include "raytrace/shading.glsl"
#include "raytrace/emitters.glsl"
#include "raytrace/world.glsl"

uniform sampler2D u_previous;    // direct.rgb so far, samples counted
uniform sampler2D u_previous_1;  // indirect.rgb so far
uniform int u_first_sample;
uniform int u_samples;
uniform int u_bounces;           // diffuse vertices after the first hit
uniform int u_roulette_from;     // the first hit Russian roulette may end a path at
uniform float u_clamp_direct;
uniform float u_clamp_indirect;

layout(location = 0) out vec4 out_direct;
layout(location = 1) out vec4 out_indirect;
layout(location = 2) out vec4 out_colour;  // the first hit's diffuse colour (the same every batch)

#define DIMENSION_BOUNCE 1
#define DIMENSION_ROULETTE 2
#define DIMENSION_EMITTER 3
#define DIMENSION_WORLD 4
#define DIMENSIONS_PER_VERTEX 4096  // a vertex's lights take dimensions 16 .. 4095

// Cycles' film_clamp_light: non-finite parts to 0, then the sum of the components at
// most limit (a limit of 0 clamps nothing).
vec3 clamp_light(vec3 l, float limit) {
    l = mix(vec3(0.0), l, lessThan(abs(l), vec3(3.0e38)));
    float sum = abs(l.r) + abs(l.g) + abs(l.b);
    return limit > 0.0 && sum > limit ? l * (limit / sum) : l;
}

// Every light's one shadowed sample at surface s, weighted by throughput * albedo / pi
// and clamped one by one.
vec3 light_samples(Surface s, vec3 weight, float limit, ivec2 texel, int sample_index, int vertex) {
    vec3 sum = vec3(0.0);
    for (int l = 0; l < u_light_count; l++) {
        Light light = light_at(l);
        vec3 wi; float dist; vec3 e;
        vec2 u = random3(texel, sample_index, vertex * DIMENSIONS_PER_VERTEX + 16 + l).xy;
        if (!sample_light(light, s.p, s.n, u, wi, dist, e)) continue;
        if (light.cast_shadow) {
            float tmax = dist >= 1.0e38 ? GRID_INFINITY : dist * (1.0 - 1.0e-5);
            float t; uint hit; vec2 uv;
            grid_ray_mask = RAY_VISIBLE_SHADOW;
            if (grid_trace(ray_origin(s, wi), wi, 0.0, tmax, true, t, hit, uv)) continue;
        }
        sum += clamp_light(weight * e / LIGHT_PI, limit);
    }
    vec3 wi; float dist; vec3 e;
    vec3 u = random3(texel, sample_index, vertex * DIMENSIONS_PER_VERTEX + DIMENSION_EMITTER);
    if (u_emitter_count > 0 && sample_emitter(s.p, s.n, u, wi, dist, e)) {
        float t; uint hit; vec2 uv;
        grid_ray_mask = RAY_VISIBLE_SHADOW;
        if (!grid_trace(ray_origin(s, wi), wi, 0.0, dist * (1.0 - 1.0e-4), true, t, hit, uv))
            sum += clamp_light(weight * e / LIGHT_PI, limit);
    }
    vec3 v = random3(texel, sample_index, vertex * DIMENSIONS_PER_VERTEX + DIMENSION_WORLD);
    float density;
    if (sample_world(v, wi, density)) {
        float cos_x = dot(s.n, wi);
        float t; uint hit; vec2 uv;
        grid_ray_mask = RAY_VISIBLE_SHADOW;
        if (cos_x > 0.0 && !grid_trace(ray_origin(s, wi), wi, 0.0, GRID_INFINITY, true, t, hit, uv)) {
            vec3 e = world_radiance(wi) * (cos_x / density) * power_heuristic(density, cos_x / LIGHT_PI);
            sum += clamp_light(weight * e / LIGHT_PI, limit);
        }
    }
    return sum;
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 direct_sum = texelFetch(u_previous, texel, 0);
    vec4 indirect_sum = texelFetch(u_previous_1, texel, 0);
    out_direct = direct_sum; out_indirect = indirect_sum; out_colour = vec4(0.0);
    vec3 o0, d0;
    camera_ray(o0, d0);
    uint tri0, instance0; vec2 uv0;
    if (!recorded_camera_hit(tri0, instance0, uv0)) return;
    bool front;
    uint owner0 = scene_instance(tri0, instance0);
    Surface first = hit_surface(tri0, instance0, uv0, normalize(d0), front);
    vec4 shading0 = surface_albedo(owner0, tri0, uv0);  // the colour at the hit's UV where an image gives it
    vec3 colour0 = shading0.w > 0.0 ? vec3(0.0) : shading0.rgb;  // glass has no diffuse colour
    direct_sum.w += float(u_samples);
    out_colour = vec4(colour0, 1.0);
    if (max3(colour0) <= 0.0) { out_direct = direct_sum; return; }
    uvec3 scramble = pcg3d(uvec3(uvec2(texel), u_seed ^ 0x68E31DA4u));
    for (int i = 0; i < u_samples; i++) {
        int k = u_first_sample + i;
        Surface s = first;
        vec3 albedo = colour0;
        vec3 throughput = vec3(1.0);  // up to and excluding the current vertex's BSDF
        vec3 direct = vec3(0.0), indirect = vec3(0.0);
        for (int vertex = 0; vertex <= u_bounces; vertex++) {
            float limit = vertex == 0 ? u_clamp_direct : u_clamp_indirect;
            vec3 found = light_samples(s, throughput * albedo, limit, texel, k, vertex);
            vec2 u = vertex == 0 ? sobol_owen_2d(uint(k), scramble)
                                 : random3(texel, k, vertex * DIMENSIONS_PER_VERTEX + DIMENSION_BOUNCE).xy;
            vec3 d = cosine_direction(s.n, u);
            float bounce_density = max(dot(s.n, d), 0.0) / LIGHT_PI;
            throughput *= albedo;
            float t; uint hit; vec2 uv;
            grid_ray_mask = RAY_VISIBLE_DIFFUSE;
            bool ends = false;
            if (!grid_trace(bounce_origin(s, d), d, 0.0, GRID_INFINITY, false, t, hit, uv)) {
                float weight = u_world_map ? power_heuristic(bounce_density, world_density(d)) : 1.0;
                found += clamp_light(throughput * world_radiance(d) * weight, limit);
                ends = true;
            } else {
                uint owner = scene_instance(hit, grid_hit_instance);
                vec4 shading = surface_albedo(owner, hit, uv);
                vec4 emission = shading_texel(owner, 1);
                albedo = shading.rgb;
                ends = max3(albedo) <= 0.0 || shading.w > 0.0;
                bool emits = max3(emission.rgb) > 0.0;
                if (emits || !ends) s = hit_surface(hit, grid_hit_instance, uv, d, front);
                if (emits) {
                    float light_density = emitter_solid_angle_density(emission.w, t, abs(dot(s.ng, d)));
                    float weight = u_emitter_count > 0 ? power_heuristic(bounce_density, light_density) : 1.0;
                    found += clamp_light(throughput * emission.rgb * weight, limit);
                }
            }
            if (vertex == 0) direct += found; else indirect += found;
            if (ends) break;
            // Russian roulette before the next vertex's light samples and bounce.
            if (vertex + 1 < u_roulette_from) continue;
            float survive = min(1.0, sqrt(max3(throughput)));
            if (random3(texel, k, (vertex + 1) * DIMENSIONS_PER_VERTEX + DIMENSION_ROULETTE).x >= survive) break;
            throughput /= survive;
        }
        // The colour-free passes: each contribution divided by x0's colour (0 where it is 0).
        vec3 inverse = mix(vec3(0.0), 1.0 / max(colour0, vec3(1.0e-30)), greaterThan(colour0, vec3(0.0)));
        direct_sum.rgb += direct * inverse;
        indirect_sum.rgb += indirect * inverse;
    }
    out_direct = direct_sum;
    out_indirect = indirect_sum;
}
