#version 410 core
// One screen-aligned box per UV triangle (its UV bounds grown by u_reach texels),
// drawn instanced into a tile of the bake image; bake/locate.frag or
// bake/coverage.frag decides per texel. A box instead of the triangle itself: texels
// whose square only touches the triangle, and for island-border triangles the texels
// within the margin, must reach the fragment shader too (a conservative raster).

#include "bake/uv_triangle.glsl"

in int in_triangle;          // per instance
uniform vec2 u_tile_origin;  // texel coordinates of the tile's lower-left corner
uniform vec2 u_tile_size;    // texels
uniform float u_reach;       // texels

flat out uint v_triangle;

const vec2 BOX[6] = vec2[6](vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));

void main() {
    uint tri = uint(in_triangle);
    vec2 v[3];
    uv_corners(tri, v);
    vec2 lo = min(min(v[0], v[1]), v[2]) - u_reach;
    vec2 hi = max(max(v[0], v[1]), v[2]) + u_reach;
    vec2 q = mix(lo, hi, BOX[gl_VertexID]);
    gl_Position = vec4((q - u_tile_origin) / u_tile_size * 2.0 - 1.0, 0.0, 1.0);
    v_triangle = tri;
}
