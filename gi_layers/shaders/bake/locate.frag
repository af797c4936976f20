#version 410 core
// Which surface point each bake texel stands for: a triangle, and for margin texels
// barycentric weights (the "locator"). Drawn once per tile; bake/subtexel.frag then
// gives the texels inside the faces their sample point for each sub-texel pass.
//
// Texels whose square meets a triangle belong to it, as Blender 5.3's bake rasterizer
// fills them (measured against Cycles: every texel is baked whose square meets a face;
// Blender 4.5-5.2 bake the texels whose centre a face covers, u_conservative = 0); where
// several do, the one owning the centre wins (uv_triangle.glsl's ownership rule), then
// the nearest. Where several own the centre (islands that touch or overlap within a
// texel, stacked layouts), the highest-numbered face does, as in Blender's bake, whose
// rasterizer writes faces in order and overwrites (measured on Cycles' bake, Blender
// 4.5 and 5.3: two stacked quads give the texels to the second): tiles with such
// texels are drawn a second time, owners only (u_owners_only), in ascending triangle
// order with equal depths passing, so the last owner stays. Other ties keep the
// first triangle drawn (the occluders' adjacent-faces margin differs from Cycles' by
// 0.039 on average so, by 0.056 with the last).
//
// Texels outside every triangle whose square, grown by the margin, meets one (a
// dilation by `margin` texels, 8-connected as Blender's margin filter grows) get the
// nearest triangle (the depth test keeps the least distance): "extend" samples its nearest
// point, as Blender's extend margin repeats border texels outwards; "adjacent faces"
// unfolds the texel across the nearest edge into the face on the other side of that
// edge in 3D (a similarity map taking the edge's UVs in one face to its UVs in the
// other, the outside of one face to the inside of the other) and samples there,
// which is what Blender's adjacent-faces margin copies from the neighbour's island.
// Across a mesh border there is no neighbour: the texel is extended (Blender leaves
// it unbaked, a hole in the margin that mip-maps would bleed).
// Only triangles on an island's border can be nearest to a texel outside the islands,
// so only they are drawn margin-wide (gi_layers/core/bake/topology.py, uv_border).

#include "bake/uv_triangle.glsl"

uniform vec2 u_tile_origin;
uniform float u_margin;    // texels
uniform int u_adjacent;    // 1: adjacent-faces margin, 0: extend
uniform int u_conservative; // 1: every texel whose square meets a face (Blender 5.3), 0: texel centres (4.5-5.2)
uniform int u_owners_only;  // 1: only texel centres the triangle owns (the second draw for shared texels)

flat in uint v_triangle;
out vec4 out_locator;      // x triangle (uint bits), y, z weights of corners 1 and 2 (margin texels), w 1 inside / 2 margin

// A texel's square, moved by a thousandth of a texel up and right: Blender's bake
// rasterizer takes a texel whose square only touches a face at the square's upper or
// right side and not one touching at its lower or left side (measured: an island edge
// on a texel boundary takes the column left of it, not the one right of it).
const vec2 SQUARE_HALF = vec2(0.5);
const vec2 SQUARE_SHIFT = vec2(0.001);

float cross2(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

void main() {
    vec2 p = u_tile_origin + gl_FragCoord.xy;  // the texel centre, whole-image texel units
    vec2 v[3];
    uv_corners(v_triangle, v);
    float area = edge_function(v[0], v[1], v[2]);
    if (area == 0.0) discard;  // a zero-area UV triangle covers nothing
    bool owned = covers(v, area, p);
    if (u_owners_only == 1 && !owned) discard;
    vec3 w;
    int edge;
    float d = owned ? 0.0 : sqrt(nearest_on_triangle(v, p, w, edge));
    if (owned || (u_conservative == 1 && square_overlaps(v, area, p - SQUARE_HALF + SQUARE_SHIFT, p + SQUARE_HALF + SQUARE_SHIFT))) {
        out_locator = vec4(uintBitsToFloat(v_triangle), 0.0, 0.0, 1.0);
        gl_FragDepth = owned ? 0.0 : 0.1 + 0.1 * d;  // the owner first, then the nearest
        return;
    }
    // Blender's adjacent-faces margin reaches one texel farther than its extend margin (measured).
    // Blender before 5.3 grows its margin from texel centres: half a texel less.
    float grow = u_margin + float(u_adjacent) - (u_conservative == 1 ? 0.0 : 0.5);
    if (!square_overlaps(v, area, p - SQUARE_HALF - grow + SQUARE_SHIFT, p + SQUARE_HALF + grow + SQUARE_SHIFT)) discard;
    uint tri = v_triangle;
    if (u_adjacent == 1) {
        uvec4 adj = texelFetch(u_bake_adjacent, bake_texel(v_triangle, 1, 0), 0);
        uint other = adj[edge];
        if (other != NO_TRIANGLE) {
            uint pair = (adj.w >> (4u * uint(edge))) & 15u;
            int ca = int(pair & 3u), cb = int(pair >> 2u);
            vec2 u[3];
            uv_corners(other, u);
            vec2 a = v[edge], e = v[(edge + 1) % 3] - a;
            vec2 a2 = u[ca], e2 = u[cb] - a2, c2 = u[3 - ca - cb];
            float other_area = edge_function(u[0], u[1], u[2]);
            float len2 = dot(e, e);
            if (len2 > 0.0 && dot(e2, e2) > 0.0 && other_area != 0.0) {
                float s = dot(p - a, e) / len2;              // along the edge
                float t = abs(cross2(e, p - a)) / len2;      // away from it, in edge lengths
                float side = cross2(e2, c2 - a2) > 0.0 ? 1.0 : -1.0;  // the neighbour's inside
                vec2 q = a2 + s * e2 + side * t * vec2(-e2.y, e2.x);
                vec3 w2 = barycentric(u, other_area, q);
                if (min(min(w2.x, w2.y), w2.z) < 0.0) {
                    int unused;
                    nearest_on_triangle(u, q, w2, unused);
                }
                w = w2;
                tri = other;
            }
        }
    }
    out_locator = vec4(uintBitsToFloat(tri), w.y, w.z, 2.0);
    gl_FragDepth = 0.3 + 0.6 * d / (d + u_margin + 1.0);  // the nearest triangle
}
