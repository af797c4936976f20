// The baked meshes' triangles in UV space, for rasterizing a UV layout
// (bake/locate.vert/.frag, bake/coverage.frag). Layout (gi_layers/core/bake/upload.py, BakeTextures):
//   u_bake_uvs       RGBA32F, 2 texels per triangle: (uv0, uv1), (uv2, 0, 0), in texel
//                    units of the whole image (u * width, v * height)
//   u_bake_adjacent  RGBA32UI, 1 texel per triangle: x, y, z the triangle across edges
//                    0-1, 1-2, 2-0 in 3D (NO_TRIANGLE: a mesh border); w packs, 4 bits per
//                    edge, which corners of that triangle hold the edge's two vertices
// Triangle t lives in row t >> BAKE_ROW_BITS.

uniform sampler2D u_bake_uvs;
uniform usampler2D u_bake_adjacent;

ivec2 bake_texel(uint tri, int per_triangle, int k) {
    return ivec2(int(tri & ((1u << BAKE_ROW_BITS) - 1u)) * per_triangle + k, int(tri >> BAKE_ROW_BITS));
}

void uv_corners(uint tri, out vec2 v[3]) {
    vec4 a = texelFetch(u_bake_uvs, bake_texel(tri, 2, 0), 0);
    vec4 b = texelFetch(u_bake_uvs, bake_texel(tri, 2, 1), 0);
    v[0] = a.xy; v[1] = a.zw; v[2] = b.xy;
}

// Edge function (twice the signed area of a, b, p; Pineda 1988) computed from the edge's
// endpoints in lexicographic order and negated when they come reversed: the two
// triangles sharing an edge get bitwise opposite values, so the ownership rule below
// never gives a texel centre on a shared edge to both triangles or to neither.
float edge_function(vec2 a, vec2 b, vec2 p) {
    bool swap = a.x > b.x || (a.x == b.x && a.y > b.y);
    vec2 s = swap ? b : a, e = swap ? a : b;
    float f = (e.x - s.x) * (p.y - s.y) - (e.y - s.y) * (p.x - s.x);
    return swap ? -f : f;
}

// Whether texel centre p belongs to the triangle: strictly inside, or on an edge the
// triangle owns (a top-left rule, as GL rasterizers use: of the two directions an
// edge is walked in by its two counter-clockwise triangles exactly one owns it).
// Mirrored (clockwise) UV triangles are walked reversed, so they obey the same rule.
bool covers(vec2 v[3], float area, vec2 p) {
    float orient = area > 0.0 ? 1.0 : -1.0;
    for (int i = 0; i < 3; i++) {
        vec2 a = v[i], b = v[(i + 1) % 3];
        float e = orient * edge_function(a, b, p);
        if (e < 0.0) return false;
        if (e == 0.0) {
            vec2 d = orient * (b - a);
            if (!(d.y < 0.0 || (d.y == 0.0 && d.x < 0.0))) return false;
        }
    }
    return true;
}

// Whether the axis-aligned square [lo, hi] meets the triangle (separating axes: the
// square's two axes, then each edge's normal, where the square's corner farthest
// inside decides). Blender's bake rasterizer fills every texel whose square meets a
// triangle (measured: a texel-aligned edge takes the texels on its low side too).
bool square_overlaps(vec2 v[3], float area, vec2 lo, vec2 hi) {
    if (any(lessThan(hi, min(min(v[0], v[1]), v[2]))) || any(greaterThan(lo, max(max(v[0], v[1]), v[2])))) return false;
    float orient = area > 0.0 ? 1.0 : -1.0;
    for (int i = 0; i < 3; i++) {
        vec2 a = v[i], b = v[(i + 1) % 3];
        float best = max(max(edge_function(a, b, lo), edge_function(a, b, hi)),
                         max(edge_function(a, b, vec2(lo.x, hi.y)), edge_function(a, b, vec2(hi.x, lo.y))));
        float worst = min(min(edge_function(a, b, lo), edge_function(a, b, hi)),
                          min(edge_function(a, b, vec2(lo.x, hi.y)), edge_function(a, b, vec2(hi.x, lo.y))));
        if ((orient > 0.0 ? best : -worst) < 0.0) return false;
    }
    return true;
}

// Barycentric weights of p (of corners 0, 1, 2), any side of the triangle.
vec3 barycentric(vec2 v[3], float area, vec2 p) {
    return vec3(edge_function(v[1], v[2], p), edge_function(v[2], v[0], p), edge_function(v[0], v[1], p)) / area;
}

// The triangle's nearest point to p: its squared distance, its barycentric weights w
// and the edge (0: 0-1, 1: 1-2, 2: 2-0) it lies on. For points outside the triangle.
float nearest_on_triangle(vec2 v[3], vec2 p, out vec3 w, out int edge) {
    float best = 3.0e38;
    for (int i = 0; i < 3; i++) {
        int j = (i + 1) % 3;
        vec2 e = v[j] - v[i];
        float len2 = dot(e, e);
        float t = len2 > 0.0 ? clamp(dot(p - v[i], e) / len2, 0.0, 1.0) : 0.0;
        vec2 q = v[i] + t * e - p;
        float d2 = dot(q, q);
        if (d2 < best) {
            best = d2;
            edge = i;
            w = vec3(0.0);
            w[i] = 1.0 - t;
            w[j] = t;
        }
    }
    return best;
}
