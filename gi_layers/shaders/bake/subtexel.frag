#version 410 core
// The sample point of each texel inside a face for one sub-texel pass: the texel
// centre moved by the pass' offset, as barycentric weights of the texel's triangle
// (bake/locate.frag's locator). Margin texels keep the locator's point.
//
// Cycles' bake does the same per sample (init_from_bake: the barycentrics moved by the
// texel's differentials times the filter offset, a one-texel box filter) and folds
// points that leave the triangle back in by mirror repeat; so does this pass.

#include "bake/uv_triangle.glsl"

uniform sampler2D u_locator;  // bake/locate.frag's output for this tile
uniform vec2 u_tile_origin;   // texel coordinates of the tile's lower-left corner
uniform vec2 u_jitter;        // this pass' sub-texel offset, in [-0.5, 0.5)^2

out vec4 out_locator;         // as u_locator, with the weights of this pass

// Cycles' bake_clamp_mirror_repeat: fold u back into [0, m] like GL's mirrored repeat.
float mirror_repeat(float u, float m) {
    if (m <= 0.0) return 0.0;
    float x = u / m;
    float f = floor(x);
    x -= f;
    return ((int(f) & 1) != 0 ? 1.0 - x : x) * m;
}

void main() {
    vec4 loc = texelFetch(u_locator, ivec2(gl_FragCoord.xy), 0);
    if (loc.w != 1.0) { out_locator = loc; return; }
    vec2 v[3];
    uv_corners(floatBitsToUint(loc.x), v);
    vec3 b = barycentric(v, edge_function(v[0], v[1], v[2]), u_tile_origin + gl_FragCoord.xy + u_jitter);
    // Folded as bake_clamp_mirror_repeat folds (u, v): the first weight into [0, 1],
    // the second into [0, 1 - first]. Which corners Cycles' u and v weigh was chosen by
    // measurement (tests/test_bake.py: small islands, where most texels are border
    // texels, agree best with corner 0 folded first).
    float w0 = mirror_repeat(b.x, 1.0);
    float w1 = mirror_repeat(b.y, 1.0 - w0);
    out_locator = vec4(loc.x, w1, max(0.0, 1.0 - w0 - w1), 1.0);
}
