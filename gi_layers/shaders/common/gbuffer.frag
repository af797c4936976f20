#version 410 core
// G-buffer, fragment stage: the shading normal as Cycles sees it, and planar depth.
//
// Cycles flips both the geometric and the interpolated shading normal of a back-facing
// hit towards the viewer (shader_setup_from_ray); a face is back-facing when it is seen
// from the side opposite its winding normal. gl_FrontFacing gives the screen-space
// winding, which a mirrored (negative-determinant) instance inverts, hence v_winding.
// A zero or non-finite interpolated normal (degenerate custom normals) falls back to
// the geometric normal, oriented towards the viewer.
//
// The depth test runs on a logarithm of planar depth written here, not on the
// projection's hyperbolic z: that z resolves depth z only to z^2 / near steps of the
// depth buffer, so with a small clip start (Blender allows 1e-6) surfaces centimetres
// apart z-fight at a few metres. log(z / near) / log(far / near) resolves every depth to
// the same relative step, log(far / near) * 2^-24 (1.6e-6 for far / near = 1e12).

in vec3 v_view_position;
in vec3 v_view_normal;
flat in float v_winding;
flat in int v_scene_instance;
flat in int v_triangle;

uniform bool u_orthographic;
uniform float u_near;           // clip start
uniform float u_inv_log_range;  // 1 / log(clip end / clip start)

layout(location = 0) out vec4 out_normal; // xyz: unit view-space shading normal; w: 1 = covered
layout(location = 1) out float out_depth; // planar view depth (distance along -Z), > 0
layout(location = 2) out uvec2 out_drawn; // the scene instance + 1, the triangle's index in its mesh

void main() {
    vec3 p = v_view_position;
    vec3 towards_viewer = u_orthographic ? vec3(0.0, 0.0, 1.0) : -p;
    bool front = gl_FrontFacing == (v_winding > 0.0);

    vec3 n = v_view_normal;
    float len2 = dot(n, n);
    if (len2 > 1e-30 && len2 < 1e30) {
        n *= inversesqrt(len2);
        if (!front) n = -n;
    } else {
        vec3 geometric = normalize(cross(dFdx(p), dFdy(p)));
        n = dot(geometric, towards_viewer) < 0.0 ? -geometric : geometric;
    }
    out_normal = vec4(n, 1.0);
    out_depth = -p.z;
    out_drawn = uvec2(uint(v_scene_instance) + 1u, uint(v_triangle));
    gl_FragDepth = log(max(-p.z, u_near) / u_near) * u_inv_log_range;
}
