#version 410 core
// G-buffer, vertex stage: triangle corner -> face corner -> object space -> view space
// -> clip space.
//
// Each instance carries its own object-to-view matrix (computed in float64 on the CPU
// from camera-relative transforms, so it holds small numbers) and the inverse
// transpose of its 3x3 part for normals, which keeps non-uniform scale correct.
// in_winding is the sign of the matrix determinant: a mirrored instance flips the
// screen-space winding of its triangles, and the fragment stage must know that to
// tell front faces from back faces.
//
// Triangles are drawn without an index buffer: vertex 3k + i is corner i of triangle
// k, so every vertex of a triangle knows the triangle's index and hands it on flat
// (gl_PrimitiveID would say the same, but llvmpipe miscounts it after clipping
// triangles at the near plane). The face corner's vertex and normal are read from
// textures, as are the vertex positions (one upload per mesh, shared by every corner
// using the vertex: no per-corner copy is ever made).

layout(location = 0) in int in_corner;        // the face corner this triangle corner is
layout(location = 2) in vec4 in_model_view_0; // per instance: columns of object->view
layout(location = 3) in vec4 in_model_view_1;
layout(location = 4) in vec4 in_model_view_2;
layout(location = 5) in vec4 in_model_view_3;
layout(location = 6) in vec3 in_normal_matrix_0; // per instance: columns of inverse transpose
layout(location = 7) in vec3 in_normal_matrix_1;
layout(location = 8) in vec3 in_normal_matrix_2;
layout(location = 9) in float in_winding;     // +1, or -1 for a negative determinant
layout(location = 10) in int in_scene_instance; // per instance: its index in the scene

uniform mat4 u_projection;
// Row-major textures (passes/mesh_uploads.py): item i at (i % width, i / width).
uniform sampler2D u_vertex_positions;  // RGB32F object-space position per vertex
uniform isampler2D u_corner_vertices;  // R32I the vertex of each face corner
uniform sampler2D u_corner_normals;    // RGB32F Blender's normal per face corner, object space

out vec3 v_view_position;
out vec3 v_view_normal;
flat out float v_winding;
flat out int v_scene_instance;
flat out int v_triangle;

ivec2 row_major_texel(int index, ivec2 size) {
    return ivec2(index % size.x, index / size.x);
}

void main() {
    mat4 model_view = mat4(in_model_view_0, in_model_view_1, in_model_view_2, in_model_view_3);
    mat3 normal_matrix = mat3(in_normal_matrix_0, in_normal_matrix_1, in_normal_matrix_2);
    int vertex = texelFetch(u_corner_vertices, row_major_texel(in_corner, textureSize(u_corner_vertices, 0)), 0).r;
    vec3 position = texelFetch(u_vertex_positions, row_major_texel(vertex, textureSize(u_vertex_positions, 0)), 0).xyz;
    vec3 corner_normal = texelFetch(u_corner_normals, row_major_texel(in_corner, textureSize(u_corner_normals, 0)), 0).xyz;
    vec4 view_position = model_view * vec4(position, 1.0);
    v_view_position = view_position.xyz;
    // Normalise per vertex before interpolation, as Cycles does when it transforms
    // vertex normals: under non-uniform scale the lengths differ and would skew the blend.
    vec3 n = normal_matrix * corner_normal;
    float len2 = dot(n, n);
    v_view_normal = len2 > 0.0 ? n * inversesqrt(len2) : vec3(0.0);
    v_winding = in_winding;
    v_scene_instance = in_scene_instance;
    v_triangle = gl_VertexID / 3;
    gl_Position = u_projection * view_position;
}
