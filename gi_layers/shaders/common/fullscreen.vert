#version 410 core
// One triangle that covers the whole viewport; no vertex buffer (gl_VertexID only).
// v_uv runs 0..1 across the viewport, with pixel centres at (i + 0.5) / size.
out vec2 v_uv;

void main() {
    vec2 corner = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);  // (0,0) (2,0) (0,2)
    v_uv = corner;
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
