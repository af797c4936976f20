#version 410 core
// A window of a texture, texel for texel: the frame's texels out of a screen-space AO
// pass' guard-band-sized output (ao_common.evaluate).
in vec2 v_uv;
uniform sampler2D u_source;
uniform ivec2 u_offset;  // the window's first texel in the source
layout(location = 0) out vec4 out_value;

void main() {
    out_value = texelFetch(u_source, ivec2(gl_FragCoord.xy) + u_offset, 0);
}
