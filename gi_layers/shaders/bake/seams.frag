#version 410 core
// Seam links for denoising a UV bake: for each texel around an island (within u_reach
// texels of its border), where on the image the surface continues across the island
// border nearest to it.
//
// A UV seam cuts one continuous surface into two islands, A and B, and a filter working
// in the image sees only A's side of the seam from A's texels. Across the seam edge the
// surface goes on in B, whose UVs are another chart: the similarity map that takes the
// edge's UVs in A's face to its UVs in B's face (the face across the edge in 3D) carries
// the outside of A's face to the inside of B's, as bake/locate.frag unfolds an
// adjacent-faces margin. The texel of the image under the mapped point is B's sample of
// the surface there: the denoiser reads it in place of the texel beside A, so texels on
// both sides of a seam average the same surface. Unlike the margin's unfolding, the point
// is not kept inside the first face across the edge: the map is one chart for B's whole
// island near the seam, so it reaches as far into B as the filter does.
//
// The nearest island border wins (the depth test keeps the least distance). A nearest
// border with no face across it (a mesh border) claims the texel as unlinked: past the
// mesh's edge there is no surface to read. Only the island's own rectangle of the canvas
// is written: the others belong to other islands.

#include "bake/uv_triangle.glsl"

uniform vec2 u_tile_origin;  // canvas texel coordinates of the tile's lower-left corner
uniform float u_reach;       // texels

flat in uint v_triangle;
flat in vec2 v_offset;
flat in vec4 v_rect;
flat in int v_border;
out vec4 out_link;           // xy the mapped point (image texel units), z the triangle across (uint bits), w 1 linked / 0 not

float cross2(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

void main() {
    vec2 c = u_tile_origin + gl_FragCoord.xy;  // the canvas texel's centre
    if (any(lessThan(c, v_rect.xy)) || any(greaterThan(c, v_rect.zw))) discard;
    vec2 p = c - v_offset;  // the texel centre in image texel units
    vec2 v[3];
    uv_corners(v_triangle, v);
    float best = 3.0e38;
    int edge = -1;
    for (int i = 0; i < 3; i++) {
        if (((v_border >> i) & 1) == 0) continue;
        vec2 a = v[i], e = v[(i + 1) % 3] - a;
        float len2 = dot(e, e);
        float t = len2 > 0.0 ? clamp(dot(p - a, e) / len2, 0.0, 1.0) : 0.0;
        vec2 d = a + t * e - p;
        if (dot(d, d) < best) {
            best = dot(d, d);
            edge = i;
        }
    }
    float distance = sqrt(best);
    if (edge < 0 || distance > u_reach) discard;
    gl_FragDepth = distance / (u_reach + 1.0);
    out_link = vec4(0.0);
    uvec4 adj = texelFetch(u_bake_adjacent, bake_texel(v_triangle, 1, 0), 0);
    uint other = adj[edge];
    if (other == NO_TRIANGLE) return;
    uint pair = (adj.w >> (4u * uint(edge))) & 15u;
    int ca = int(pair & 3u), cb = int(pair >> 2u);
    vec2 u[3];
    uv_corners(other, u);
    vec2 a = v[edge], e = v[(edge + 1) % 3] - a;
    vec2 a2 = u[ca], e2 = u[cb] - a2, c2 = u[3 - ca - cb];
    float len2 = dot(e, e);
    if (len2 == 0.0 || dot(e2, e2) == 0.0 || edge_function(u[0], u[1], u[2]) == 0.0) return;
    float s = dot(p - a, e) / len2;              // along the edge
    float t = abs(cross2(e, p - a)) / len2;      // away from it, in edge lengths
    float side = cross2(e2, c2 - a2) > 0.0 ? 1.0 : -1.0;  // the inside of the face across
    out_link = vec4(a2 + s * e2 + side * t * vec2(-e2.y, e2.x), uintBitsToFloat(other), 1.0);
}
