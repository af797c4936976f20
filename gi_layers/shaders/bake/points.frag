#version 410 core
// Surface samples (raytrace/surfaces.glsl's four textures) from locators: a triangle
// of the baked meshes and barycentric weights per texel (bake/locate.frag for UV
// bakes; points scattered over vertex neighbourhoods for vertex bakes).
//
// Set up as Cycles sets up a bake sample (init_from_bake): the point and geometric
// normal of the triangle at those weights, the interpolated corner normals, seen by a
// ray arriving against the shading normal, so both normals are flipped only where
// the shading normal faces away from the geometric one (shader_setup_from_ray's back
// face rule); then the terminator lift of common/terminator.glsl.

#include "common/terminator.glsl"

uniform sampler2D u_locator;        // x triangle (uint bits), y, z weights of corners 1, 2, w > 0.5 valid
uniform sampler2D u_bake_vertices;  // 3 texels per triangle (BAKE_ROW_BITS per row), frame space; v0.w: terminator cutoff
uniform sampler2D u_bake_normals;   // corner normals, same layout

layout(location = 0) out vec4 out_position;
layout(location = 1) out vec4 out_normal;
layout(location = 2) out vec4 out_geometric;
layout(location = 3) out vec4 out_lift;

vec4 corner(sampler2D data, uint tri, int k) {
    return texelFetch(data, ivec2(int(tri & ((1u << BAKE_ROW_BITS) - 1u)) * 3 + k, int(tri >> BAKE_ROW_BITS)), 0);
}

void main() {
    vec4 loc = texelFetch(u_locator, ivec2(gl_FragCoord.xy), 0);
    out_position = vec4(0.0); out_normal = vec4(0.0); out_geometric = vec4(0.0); out_lift = vec4(0.0);
    if (loc.w < 0.5) return;
    uint tri = floatBitsToUint(loc.x);
    vec3 w = vec3(max(0.0, 1.0 - loc.y - loc.z), loc.y, loc.z);
    vec4 v0 = corner(u_bake_vertices, tri, 0);
    vec3 v1 = corner(u_bake_vertices, tri, 1).xyz, v2 = corner(u_bake_vertices, tri, 2).xyz;
    vec3 n0 = corner(u_bake_normals, tri, 0).xyz, n1 = corner(u_bake_normals, tri, 1).xyz, n2 = corner(u_bake_normals, tri, 2).xyz;
    vec3 p = v0.xyz * w.x + v1 * w.y + v2 * w.z;
    vec3 ng = normalize(cross(v1 - v0.xyz, v2 - v0.xyz));
    vec3 n = n0 * w.x + n1 * w.y + n2 * w.z;
    float len2 = dot(n, n);
    n = len2 > 1e-30 ? n * inversesqrt(len2) : ng;
    if (dot(ng, n) < 0.0) { ng = -ng; n = -n; }  // the bake ray arrives along -n
    out_position = vec4(p, 1.0);
    out_normal = vec4(n, v0.w);
    out_geometric = vec4(ng, coordinate_magnitude(v0.xyz, v1, v2));
    out_lift = vec4(terminator_lift(v0.xyz, v1, v2, n0, n1, n2, w, ng), 0.0);
}
