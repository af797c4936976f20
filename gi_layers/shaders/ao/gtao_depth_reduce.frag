#version 410 core
// One coarser level of GTAO's depth pyramid (passes/gtao_depth.py): each texel from the
// 2x2 texels of the level below, in the quantity affine on screen over a plane (1 / depth
// under perspective, depth orthographic), as XeGTAO's depth MIP filter does it.
//
// Four texels of one surface are averaged: the mean of an affine function over the
// block is its value at the block's centre, so a plane stays exact on every level.
// Across a depth step a plain mean would make up a surface between the two, in front
// of the farther one: a wall behind an object would find occluders in mid-air at the
// coarse levels its far samples read, a grey halo round the object's silhouette. So
// texels more than u_step_depth in front of the farthest of the four are left out (the
// near surface stays in the finer levels), and a block with background in it is
// background: the farthest wins, as in XeGTAO's filter.
#include "common/view.glsl"

in vec2 v_uv;
uniform sampler2D u_finer;          // the level below, read texel by texel
uniform float u_step_depth;         // view units: a texel nearer than the farthest by more is a step
uniform float u_background_depth;   // orthographic background (perspective: 1 / depth = 0)
layout(location = 0) out vec2 out_moments;  // a and the mean of a^2 over the texels kept

void main() {
    ivec2 corner = 2 * ivec2(gl_FragCoord.xy);
    vec2 m00 = texelFetch(u_finer, corner, 0).rg, m10 = texelFetch(u_finer, corner + ivec2(1, 0), 0).rg;
    vec2 m01 = texelFetch(u_finer, corner + ivec2(0, 1), 0).rg, m11 = texelFetch(u_finer, corner + ivec2(1, 1), 0).rg;
    vec4 a = vec4(m00.x, m10.x, m01.x, m11.x), squares = vec4(m00.y, m10.y, m01.y, m11.y);
    float background = u_orthographic ? u_background_depth : 0.0;
    // Background, and the made-up values of the padding's reflection beyond it.
    if (any(lessThanEqual(a, vec4(0.0))) || (u_orthographic && any(greaterThanEqual(a, vec4(0.5 * background))))) {
        out_moments = vec2(background, background * background);
        return;
    }
    vec4 depth = u_orthographic ? a : 1.0 / a;
    float farthest = max(max(depth.x, depth.y), max(depth.z, depth.w));
    vec4 kept = vec4(lessThanEqual(farthest - depth, vec4(u_step_depth)));
    float count = dot(kept, vec4(1.0));
    out_moments = vec2(dot(kept, a), dot(kept, squares)) / count;
}
