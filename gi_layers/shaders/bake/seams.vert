#version 410 core
// The denoiser's seam links (bake/seams.frag): one box per island-border triangle, its
// UV bounds grown by u_reach texels, drawn instanced into a tile of the denoising
// canvas, where each island sits moved by its own whole-texel offset
// (gi_layers/core/bake/uv_denoise.py) so that every island has room around it.

#include "bake/uv_triangle.glsl"

in int in_triangle;          // per instance
in vec2 in_offset;           // per instance: canvas texel = image texel + offset
in vec4 in_rect;             // per instance: the island's rectangle on the canvas (x0, y0, x1, y1)
in int in_border;            // per instance: bit k set where edge k (corners k, k+1) is an island border
uniform vec2 u_tile_origin;  // canvas texel coordinates of the tile's lower-left corner
uniform vec2 u_tile_size;    // texels
uniform float u_reach;       // texels

flat out uint v_triangle;
flat out vec2 v_offset;
flat out vec4 v_rect;
flat out int v_border;

const vec2 BOX[6] = vec2[6](vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));

void main() {
    uint tri = uint(in_triangle);
    vec2 v[3];
    uv_corners(tri, v);
    vec2 lo = min(min(v[0], v[1]), v[2]) - u_reach;
    vec2 hi = max(max(v[0], v[1]), v[2]) + u_reach;
    vec2 q = mix(lo, hi, BOX[gl_VertexID]) + in_offset;
    gl_Position = vec4((q - u_tile_origin) / u_tile_size * 2.0 - 1.0, 0.0, 1.0);
    v_triangle = tri;
    v_offset = in_offset;
    v_rect = in_rect;
    v_border = in_border;
}
