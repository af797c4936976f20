#version 410 core
// Camera rays through pixel centres, traced through the grid: the surface each pixel
// sees, shaded as Cycles sets up a hit (shader_setup_from_ray): the point from its
// barycentric weights, the geometric normal from the front winding, the interpolated
// corner normals, both flipped towards the viewer on a back face, and the terminator
// lift. Output: the four surface-sample textures of raytrace/surfaces.glsl.

#include "common/view.glsl"
#include "common/terminator.glsl"
#include "raytrace/grid.glsl"

uniform sampler2D u_tri_normals;  // corner normals, same layout as u_tri_vertices
uniform vec2 u_clip;              // clip start and end, planar distances

layout(location = 0) out vec4 out_position;
layout(location = 1) out vec4 out_normal;
layout(location = 2) out vec4 out_geometric;
layout(location = 3) out vec4 out_lift;

vec3 corner_normal(uint tri, int corner) {
    ivec2 texel = ivec2(int(tri & ((1u << GRID_TRI_ROW_BITS) - 1u)) * 3 + corner, int(tri >> GRID_TRI_ROW_BITS));
    return texelFetch(u_tri_normals, texel, 0).xyz;
}

void main() {
    // Planar depth = t for both projections: direction (x, y, -1) or (0, 0, -1).
    vec3 plane = view_position(gl_FragCoord.xy, 1.0);
    vec3 o = u_orthographic ? vec3(plane.xy, 0.0) : vec3(0.0);
    vec3 d = u_orthographic ? vec3(0.0, 0.0, -1.0) : plane;
    float t; uint tri; vec2 uv;
    out_position = vec4(0.0); out_normal = vec4(0.0); out_geometric = vec4(0.0); out_lift = vec4(0.0);
    if (!grid_trace(o, d, u_clip.x, u_clip.y, false, t, tri, uv)) return;

    vec4 v0 = triangle_texel(tri, 0);
    vec3 v1 = triangle_texel(tri, 1).xyz, v2 = triangle_texel(tri, 2).xyz;
    vec3 w = vec3(1.0 - uv.x - uv.y, uv);
    vec3 p = v0.xyz * w.x + v1 * w.y + v2 * w.z;
    vec3 ng = normalize(cross(v1 - v0.xyz, v2 - v0.xyz));
    vec3 n0 = corner_normal(tri, 0), n1 = corner_normal(tri, 1), n2 = corner_normal(tri, 2);
    vec3 n = n0 * w.x + n1 * w.y + n2 * w.z;
    float len2 = dot(n, n);
    n = len2 > 1e-30 ? n * inversesqrt(len2) : ng;
    if (dot(ng, d) > 0.0) { ng = -ng; n = -n; }  // back face: both towards the viewer
    out_position = vec4(p, 1.0);
    out_normal = vec4(n, v0.w);
    out_geometric = vec4(ng, coordinate_magnitude(v0.xyz, v1, v2));
    out_lift = vec4(terminator_lift(v0.xyz, v1, v2, n0, n1, n2, w, ng), 0.0);
}
