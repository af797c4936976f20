#version 410 core
// G-buffer, vertex stage: face corner -> object space -> view space -> clip space.
//
// Each instance carries its own object-to-view matrix (computed in float64 on the CPU
// from camera-relative transforms, so it holds small numbers) and the inverse
// transpose of its 3x3 part for normals, which keeps non-uniform scale correct.
// in_winding is the sign of the matrix determinant: a mirrored instance flips the
// screen-space winding of its triangles, and the fragment stage must know that to
// tell front faces from back faces.

layout(location = 0) in int in_corner_vertex; // which vertex this face corner uses
layout(location = 1) in vec3 in_normal;       // Blender corner normal, object space
layout(location = 2) in vec4 in_model_view_0; // per instance: columns of object->view
layout(location = 3) in vec4 in_model_view_1;
layout(location = 4) in vec4 in_model_view_2;
layout(location = 5) in vec4 in_model_view_3;
layout(location = 6) in vec3 in_normal_matrix_0; // per instance: columns of inverse transpose
layout(location = 7) in vec3 in_normal_matrix_1;
layout(location = 8) in vec3 in_normal_matrix_2;
layout(location = 9) in float in_winding;     // +1, or -1 for a negative determinant

uniform mat4 u_projection;
// Object-space vertex positions, row-major in an RGB32F texture (one upload per
// mesh, shared by every corner using the vertex: no per-corner copy is ever made).
uniform sampler2D u_vertex_positions;

out vec3 v_view_position;
out vec3 v_view_normal;
flat out float v_winding;

void main() {
    mat4 model_view = mat4(in_model_view_0, in_model_view_1, in_model_view_2, in_model_view_3);
    mat3 normal_matrix = mat3(in_normal_matrix_0, in_normal_matrix_1, in_normal_matrix_2);
    int width = textureSize(u_vertex_positions, 0).x;
    ivec2 texel = ivec2(in_corner_vertex % width, in_corner_vertex / width);
    vec3 position = texelFetch(u_vertex_positions, texel, 0).xyz;
    vec4 view_position = model_view * vec4(position, 1.0);
    v_view_position = view_position.xyz;
    // Normalise per vertex before interpolation, as Cycles does when it transforms
    // vertex normals: under non-uniform scale the lengths differ and would skew the blend.
    vec3 n = normal_matrix * in_normal;
    float len2 = dot(n, n);
    v_view_normal = len2 > 0.0 ? n * inversesqrt(len2) : vec3(0.0);
    v_winding = in_winding;
    gl_Position = u_projection * view_position;
}
