#version 410 core
// Every u_stride-th G-buffer pixel in each direction (the one nearest the centre of its
// u_stride x u_stride block), normal and depth in one texel: the points the measure of
// what screen space cannot see reads back (passes/offscreen.py).
in vec2 v_uv;
uniform sampler2D u_normal;  // xyz view-space normal, w coverage
uniform sampler2D u_depth;   // planar depth, 0 = background
uniform int u_stride;
layout(location = 0) out vec4 out_point;  // xyz normal, w depth

void main() {
    ivec2 pixel = min(ivec2(gl_FragCoord.xy) * u_stride + u_stride / 2, textureSize(u_depth, 0) - 1);
    out_point = vec4(texelFetch(u_normal, pixel, 0).xyz, texelFetch(u_depth, pixel, 0).r);
}
