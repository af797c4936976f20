// A ray's hit as a surface sample (raytrace/surfaces.glsl's Surface), set up as Cycles
// sets up a hit (shader_setup_from_ray), the same way raytrace/surfaces.frag does for camera
// rays: point from the barycentric weights, geometric normal from the front winding,
// interpolated corner normals, both flipped towards the ray's origin on a back face,
// and the terminator lift. Also reports whether the ray arrived at the front face.
// Needs raytrace/grid.glsl, raytrace/surfaces.glsl and common/terminator.glsl.

uniform sampler2D u_tri_normals;  // corner normals, same layout as u_tri_vertices

vec3 hit_corner_normal(uint tri, int corner) {
    return texelFetch(u_tri_normals, row_texel(tri, GRID_TRI_ROW_BITS, 3, corner), 0).xyz;
}

Surface hit_surface(uint tri, vec2 uv, vec3 d, out bool front) {
    vec4 v0 = triangle_texel(tri, 0);
    vec3 v1 = triangle_texel(tri, 1).xyz, v2 = triangle_texel(tri, 2).xyz;
    vec3 w = vec3(1.0 - uv.x - uv.y, uv);
    Surface s;
    s.valid = true;
    s.p = v0.xyz * w.x + v1 * w.y + v2 * w.z;
    vec3 ng = normalize(cross(v1 - v0.xyz, v2 - v0.xyz));
    vec3 n0 = hit_corner_normal(tri, 0), n1 = hit_corner_normal(tri, 1), n2 = hit_corner_normal(tri, 2);
    vec3 n = n0 * w.x + n1 * w.y + n2 * w.z;
    float len2 = dot(n, n);
    n = len2 > 1e-30 ? n * inversesqrt(len2) : ng;
    front = dot(ng, d) <= 0.0;
    if (!front) { ng = -ng; n = -n; }
    s.n = n; s.ng = ng;
    s.offset_cutoff = v0.w;
    s.magnitude = coordinate_magnitude(v0.xyz, v1, v2);
    s.lift = terminator_lift(v0.xyz, v1, v2, n0, n1, n2, w, ng);
    return s;
}
