// What the colour layers (reflection_rt, the diffuse passes) shade a hit with, and the
// pieces of path sampling they share. Needs common/sampling.glsl, raytrace/grid.glsl,
// raytrace/surfaces.glsl and raytrace/lights.glsl (light_disk, light_frame).

uniform uint u_seed;  // decorrelates renders (every ray pass's seed)
// SHADING_TEXELS per scene instance (gi_layers/core/raytrace/shading.py): albedo.rgb,
// glass IOR (0: opaque); emission.rgb and, for the diffuse passes, the emitter density
// p_A (raytrace/emitters.glsl; 0 elsewhere); its base colour image's corner and size
// in this same texture (width 0: none); the image's interpolation, extension, whether
// it is sRGB-encoded, and the weight its colour takes. The images' texels follow the
// instances' rows.
uniform sampler2D u_instance_shading;

// The scene's instance a hit belongs to: an instance's record names it; a flattened
// triangle carries it in v2.w (exact as a float below 2^24 instances).
uint scene_instance(uint tri, uint instance) {
    return instance != NO_INSTANCE ? instance_meta(instance).w : uint(triangle_texel(tri, 2).w);
}

vec4 shading_texel(uint owner, int k) {
    return texelFetch(u_instance_shading, row_texel(owner, SHADING_ROW_BITS, SHADING_TEXELS, k), 0);
}

// IEC 61966-2-1's decoding (Cycles' color_srgb_to_linear).
vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), greaterThan(c, vec3(0.04045)));
}

// i modulo n in 0 .. n - 1 (GLSL leaves % of a negative number undefined).
int wrap_periodic(int i, int n) {
    int r = abs(i) % n;
    return i >= 0 ? r : (n - r) % n;
}

// i reflected back and forth over 0 .. n - 1, each edge texel repeated once at the fold
// (Cycles' wrap_mirror: texel -1 is texel 0, texel n is texel n - 1).
int wrap_mirror(int i, int n) {
    int m = abs(i + (i < 0 ? 1 : 0)) % (2 * n);
    return m >= n ? 2 * n - m - 1 : m;
}

// Texel (i, j) of an image placed at corner with size, by its extension: Repeat wraps
// around, Extend clamps to the border, Clip reads 0 outside, Mirror reflects.
vec3 image_texel(ivec2 corner, ivec2 size, int extension, int i, int j) {
    ivec2 ij = ivec2(i, j);
    if (extension == IMAGE_REPEAT) ij = ivec2(wrap_periodic(i, size.x), wrap_periodic(j, size.y));
    else if (extension == IMAGE_MIRROR) ij = ivec2(wrap_mirror(i, size.x), wrap_mirror(j, size.y));
    else if (extension == IMAGE_EXTEND) ij = clamp(ij, ivec2(0), size - 1);
    else if (extension == IMAGE_CLIP && (any(lessThan(ij, ivec2(0))) || any(greaterThanEqual(ij, size))))
        return vec3(0.0);
    return texelFetch(u_instance_shading, corner + ij, 0).rgb;
}

// An image's colour at texture coordinate uv as Cycles' image lookup gives it
// (kernel/device/cpu/image.h): Linear blends the four texels around
// (u w - 1/2, v h - 1/2) bilinearly; Closest takes texel floor(u w, v h). An sRGB-encoded
// image is filtered encoded and decoded after, as Cycles treats 8-bit sRGB images. Row 0
// is v = 0.
vec3 image_colour(vec4 place, vec4 mode, vec2 uv) {
    ivec2 corner = ivec2(place.xy), size = ivec2(place.zw);
    int extension = int(mode.y);
    vec3 c;
    if (int(mode.x) != IMAGE_LINEAR) {  // IMAGE_CLOSEST
        vec2 x = floor(uv * place.zw);
        c = image_texel(corner, size, extension, int(x.x), int(x.y));
    } else {
        vec2 x = uv * place.zw - 0.5;
        vec2 i = floor(x), f = x - i;
        int i0 = int(i.x), j0 = int(i.y);
        c = mix(mix(image_texel(corner, size, extension, i0, j0), image_texel(corner, size, extension, i0 + 1, j0), f.x),
                mix(image_texel(corner, size, extension, i0, j0 + 1),
                    image_texel(corner, size, extension, i0 + 1, j0 + 1), f.x), f.y);
    }
    return mode.z > 0.0 ? srgb_to_linear(c) : c;
}

// The diffuse colour of instance owner's surface at a hit on triangle tri at the
// tracer's barycentrics b: its image's colour at the hit's UV x the image's weight,
// or its constant albedo. With the IOR (texel 0's w).
vec4 surface_albedo(uint owner, uint tri, vec2 b) {
    vec4 a = shading_texel(owner, 0);
    vec4 place = shading_texel(owner, 2);
    if (place.z <= 0.0) return a;
    vec4 mode = shading_texel(owner, 3);
    return vec4(image_colour(place, mode, hit_texture_uv(tri, b)) * mode.w, a.w);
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
