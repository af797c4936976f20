// Per-pixel noise and low-discrepancy sequences shared by the AO passes.

// Interleaved gradient noise (Jimenez 2014, "Next Generation Post Processing in Call of
// Duty: Advanced Warfare"): a cheap per-pixel value in [0, 1) whose 3x3 neighbourhoods
// are well spread, so a small blur removes it.
float interleaved_gradient_noise(vec2 pixel) {
    return fract(52.9829189 * fract(dot(pixel, vec2(0.06711056, 0.00583715))));
}

// Integer hash (Jarzynski & Olano 2020, "Hash Functions for GPU Rendering", pcg3d),
// for decorrelated per-pixel values when several are needed.
uvec3 pcg3d(uvec3 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    v ^= v >> 16u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    return v;
}

vec3 hash3(uvec3 v) {
    return vec3(pcg3d(v)) * (1.0 / 4294967296.0);
}

// -- Owen-scrambled Sobol points (Burley 2020, "Practical Hash-based Owen Scrambling",
// JCGT 9(4)) --------------------------------------------------------------------------
// The first two Sobol dimensions form a (0, 2)-sequence: every power-of-two prefix puts
// one point in each elementary interval of the unit square, so a visibility integral
// over the hemisphere converges faster than with a rotated lattice (measured on random
// spherical-cap occluders at 16 points: 0.53x the variance of R2 with a Cranley-
// Patterson rotation). A nested uniform (Owen) scramble keeps that stratification while
// making each pixel's set an independent random one (so the estimate stays unbiased);
// scrambling the index as well shuffles the order, so consecutive batches of a pixel
// and the 2D sets of different uses (seeds) are decorrelated.

// Laine & Karras 2011 ("Stratified sampling for stochastic transparency") permutation:
// each bit is changed only as a function of the bits below it (adding and multiplying
// by even constants carry upwards only), which on bit-reversed values is a nested
// uniform scramble of the binary digits.
uint laine_karras_permutation(uint x, uint seed) {
    x += seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

uint nested_uniform_scramble(uint x, uint seed) {
    return bitfieldReverse(laine_karras_permutation(bitfieldReverse(x), seed));
}

// Sobol's second dimension: the generator matrix is Pascal's triangle mod 2, whose
// columns are v_0 = 2^31, v_j = v_(j-1) xor (v_(j-1) >> 1). The first is the van der
// Corput sequence, bitfieldReverse(i).
uint sobol_second_dimension(uint i) {
    uint v = 1u << 31;
    uint y = 0u;
    for (; i != 0u; i >>= 1) {
        if ((i & 1u) != 0u) y ^= v;
        v ^= v >> 1;
    }
    return y;
}

// Point `index` of the scrambled 2D set named by `scramble`, in [0, 1)^2. `scramble`
// holds three independent random words (a pcg3d hash of pixel and use, computed once
// per set, not per point): for the index, the first and the second coordinate.
vec2 sobol_owen_2d(uint index, uvec3 scramble) {
    uint i = nested_uniform_scramble(index, scramble.x);
    uint x = nested_uniform_scramble(bitfieldReverse(i), scramble.y);
    uint y = nested_uniform_scramble(sobol_second_dimension(i), scramble.z);
    // The top 24 bits: a float in [0, 1) with nothing rounded up to 1.
    return vec2(uvec2(x, y) >> 8u) * (1.0 / 16777216.0);
}
