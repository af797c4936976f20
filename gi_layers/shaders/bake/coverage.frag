#version 410 core
// How many UV triangles cover each texel centre (drawn with additive blending): 2 or
// more is an overlap, where a bake cannot say which surface a texel stands for.

#include "bake/uv_triangle.glsl"

uniform vec2 u_tile_origin;
flat in uint v_triangle;
out float out_count;

void main() {
    vec2 v[3];
    uv_corners(v_triangle, v);
    float area = edge_function(v[0], v[1], v[2]);
    if (area == 0.0 || !covers(v, area, u_tile_origin + gl_FragCoord.xy)) discard;
    out_count = 1.0;
}
