// What the colour layers (reflection_rt, the diffuse passes) shade a hit with, and the
// pieces of path sampling they share. Needs common/sampling.glsl, raytrace/grid.glsl,
// raytrace/surfaces.glsl and raytrace/lights.glsl (light_disk, light_frame).

uniform uint u_seed;  // decorrelates renders (every ray pass's seed)
// 2 texels per scene instance: albedo.rgb, glass IOR (0: opaque); emission.rgb and, for the
// diffuse passes, the emitter density p_A (raytrace/emitters.glsl; 0 elsewhere).
uniform sampler2D u_instance_shading;

// The scene's instance a hit belongs to: an instance's record names it; a flattened
// triangle carries it in v2.w (exact as a float below 2^24 instances).
uint scene_instance(uint tri, uint instance) {
    return instance != NO_INSTANCE ? instance_meta(instance).w : uint(triangle_texel(tri, 2).w);
}

vec4 shading_texel(uint owner, int k) {
    return texelFetch(u_instance_shading, row_texel(owner, SHADING_ROW_BITS, 2, k), 0);
}

// Independent uniform numbers per pixel, sample and dimension (a path's bounce and use).
vec3 random3(ivec2 texel, int sample_index, int dimension) {
    return hash3(uvec3(uvec2(texel) ^ uvec2(uint(dimension) * 0x9E3779B9u, uint(sample_index) * 0x85EBCA6Bu),
                       u_seed ^ (uint(sample_index) * 0xC2B2AE35u + uint(dimension))));
}

// Where a bounce ray starts: stepped off the surface on the side it leaves to (the
// self-intersection offset only; Cycles applies the terminator lift to shadow rays alone).
vec3 bounce_origin(Surface s, vec3 d) {
    float side = dot(s.ng, d);
    return offset_origin(s.p, side >= 0.0 ? s.ng : -s.ng, s.magnitude);
}

// A cosine-distributed direction about n (Malley's method: a uniform disk lifted to
// the hemisphere), the importance sampling of a Lambertian BSDF: f cos / pdf = albedo.
vec3 cosine_direction(vec3 n, vec2 u) {
    vec2 disk = light_disk(u);
    vec3 t, b;
    light_frame(n, t, b);
    return normalize(t * disk.x + b * disk.y + n * sqrt(max(0.0, 1.0 - dot(disk, disk))));
}

float max3(vec3 v) {
    return max(max(v.x, v.y), v.z);
}
