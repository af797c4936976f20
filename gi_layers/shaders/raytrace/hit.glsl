// A ray's hit as a surface sample (raytrace/surfaces.glsl's Surface), set up as Cycles
// sets up a hit (shader_setup_from_ray), the same way raytrace/surfaces.frag does for camera
// rays: point from the barycentric weights, geometric normal from the front winding,
// interpolated corner normals, both flipped towards the ray's origin on a back face,
// and the terminator lift. Also reports whether the ray arrived at the front face.
// A hit on an instance is first brought to view space: corners by the instance's
// object-to-view map, corner normals by the inverse transpose (the view-to-object rows,
// transposed) and normalised, and for a mirrored instance two corners swapped, so the
// front winding and everything after it are as for the flattened copy (triangles.py).
// Needs raytrace/grid.glsl, raytrace/surfaces.glsl and common/terminator.glsl.

// Corner normals, in u_tri_vertices' rows: 3 texels per triangle, or 4 where the scene
// has UVs: then each corner's u is its normal texel's w and the fourth texel holds the
// three v (gi_layers/core/raytrace/gpu.py, normal_texels). The width tells which.
uniform sampler2D u_tri_normals;

int hit_normal_texels() {
    return textureSize(u_tri_normals, 0).x >> GRID_TRI_ROW_BITS;
}

vec3 hit_corner_normal(uint tri, int corner) {
    return texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, hit_normal_texels(), corner), 0).xyz;
}

// The UV at a hit: the corners' UVs weighted by the tracer's barycentrics (1 - b.x - b.y,
// b.x, b.y) on the triangle as stored (an instance's mirroring swaps nothing here:
// corners and UVs are stored together). (0, 0) where the scene has no UVs, which no
// instance reading an image has (SceneArrays.require_images refuses it).
vec2 hit_texture_uv(uint tri, vec2 b) {
    int per = hit_normal_texels();
    if (per < 4) return vec2(0.0);
    vec3 u = vec3(texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, per, 0), 0).w,
                  texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, per, 1), 0).w,
                  texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, per, 2), 0).w);
    vec3 v = texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, per, 3), 0).xyz;
    vec3 w = vec3(1.0 - b.x - b.y, b.x, b.y);
    return vec2(dot(u, w), dot(v, w));
}

vec3 unit_or_zero(vec3 n) {
    float len2 = dot(n, n);
    return len2 > 0.0 ? n * inversesqrt(len2) : vec3(0.0);
}

vec3 normal_to_view(vec3 inverse_linear[3], vec3 n) {
    return unit_or_zero(inverse_linear[0] * n.x + inverse_linear[1] * n.y + inverse_linear[2] * n.z);
}

Surface hit_surface(uint tri, uint instance, vec2 uv, vec3 d, out bool front) {
    vec3 v0 = triangle_texel(tri, 0).xyz, v1 = triangle_texel(tri, 1).xyz, v2 = triangle_texel(tri, 2).xyz;
    vec3 n0 = hit_corner_normal(tri, 0), n1 = hit_corner_normal(tri, 1), n2 = hit_corner_normal(tri, 2);
    float offset_cutoff = triangle_texel(tri, 0).w;
    if (instance != NO_INSTANCE) {
        Instance inst = load_instance(instance);
        v0 = affine_point(inst.to_view, v0); v1 = affine_point(inst.to_view, v1); v2 = affine_point(inst.to_view, v2);
        n0 = normal_to_view(inst.inverse_linear, n0);
        n1 = normal_to_view(inst.inverse_linear, n1);
        n2 = normal_to_view(inst.inverse_linear, n2);
        offset_cutoff = inst.offset_cutoff;
        if ((inst.flags & INSTANCE_MIRRORED) != 0u) {
            vec3 v = v1; v1 = v2; v2 = v;
            vec3 n = n1; n1 = n2; n2 = n;
            uv = uv.yx;
        }
    }
    vec3 w = vec3(1.0 - uv.x - uv.y, uv);
    Surface s;
    s.valid = true;
    s.p = v0 * w.x + v1 * w.y + v2 * w.z;
    vec3 ng = normalize(cross(v1 - v0, v2 - v0));
    vec3 n = n0 * w.x + n1 * w.y + n2 * w.z;
    float len2 = dot(n, n);
    n = len2 > 1e-30 ? n * inversesqrt(len2) : ng;
    front = dot(ng, d) <= 0.0;
    if (!front) { ng = -ng; n = -n; }
    s.n = n; s.ng = ng;
    s.offset_cutoff = offset_cutoff;
    s.magnitude = coordinate_magnitude(v0, v1, v2);
    s.lift = terminator_lift(v0, v1, v2, n0, n1, n2, w, ng);
    return s;
}
