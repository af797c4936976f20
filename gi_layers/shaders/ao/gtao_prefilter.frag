#version 410 core
// Level 0 of GTAO's depth pyramid (passes/gtao_depth.py; XeGTAO's PrefilterDepths):
// per texel the quantity affine in screen position over a plane, 1 / depth under
// perspective and depth orthographic, so that the 2x2 means of the coarser levels and
// bilinear reads at any level stay exact on planes. The texture is the image padded by
// u_pad texels on each side; a padding texel takes the odd reflection of the image about
// its nearest edge pixel e, 2 a(e) - a(2 e - p), the linear continuation of a plane.
// Beside a the texel holds a^2, so that a bilinear read also gives the spread of the
// texels it mixes (ao/gtao.frag, surface_point).
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_depth;         // planar depth, 0 = background; u_size is its size
uniform int u_pad;
uniform float u_background_depth;  // orthographic background (perspective: 1 / depth = 0)
layout(location = 0) out vec2 out_moments;  // a and a^2 (the spread of a bilinear read)

float affine_depth(ivec2 pixel) {
    float depth = texelFetch(u_depth, pixel, 0).r;
    if (u_orthographic) return depth > 0.0 ? depth : u_background_depth;
    return depth > 0.0 ? 1.0 / depth : 0.0;
}

void main() {
    ivec2 last = ivec2(u_size) - 1;
    ivec2 pixel = ivec2(gl_FragCoord.xy) - u_pad;
    ivec2 edge = clamp(pixel, ivec2(0), last);
    ivec2 mirrored = clamp(2 * edge - pixel, ivec2(0), last);
    float a = pixel == edge ? affine_depth(pixel) : 2.0 * affine_depth(edge) - affine_depth(mirrored);
    out_moments = vec2(a, a * a);
}
