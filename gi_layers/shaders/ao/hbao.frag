#version 410 core
// Horizon-based ambient occlusion (Bavoil, Sainz & Dimitrov 2008, "Image-Space
// Horizon-Based Ambient Occlusion"; attenuation and angle bias as in that paper and
// NVIDIA's HBAO+ notes).
//
// The paper's Eq. 1 writes AO at P as
//     A = 1 - 1/(2 pi) * Integral over the hemisphere of V(w) W(w) dw
// and evaluates it in a spherical frame whose zenith is V, the unit vector from P to
// the viewer: azimuth theta turns in the image plane, elevation alpha is measured from
// the plane perpendicular to V. A screen-space line from P in direction theta lies in
// one plane through the eye (the "slice"), so marching it in the depth buffer walks
// the visible surface in that slice. Splitting each slice at two angles,
//     t(theta): the tangent angle, the signed elevation of P's tangent plane, and
//     h(theta): the horizon angle, the highest elevation of the depth-buffer heightfield
//               within the radius R,
// everything between t and h is occluded; with W = 1 the integral over alpha of
// cos(alpha) gives the horizon form
//     A = 1 - 1/(2 pi) * Integral over theta of (sin h(theta) - sin t(theta)) dtheta,
// estimated here with Nd directions per pixel (a per-pixel random rotation of an even
// set of angles, so the mean over pixels is the mean over theta):
//     A ~= 1 - 1/Nd * Sum over directions of (sin h - sin t).
//
// Angle bias: t is raised by a constant angle, so that the facets of coarsely
//     tessellated curved surfaces (whose smooth shading normal disagrees with the flat
//     depth buffer) do not occlude themselves.
// Attenuation: W(r) = 1 - r^2 / R^2 for a sample at distance r from P, applied as the
//     paper does, incrementally: each step that raises the horizon from h_old to h_new
//     adds W(r) * (sin h_new - sin h_old). A distant occluder then darkens less than a
//     near one, and occlusion fades to nothing at R instead of popping.
//
// At reduced resolution the march runs on the downsampled G-buffer, whose depths are
// already stored for its own texel centres (see ao/downsample.frag), so a plane stays
// exactly planar there too.
//
// Samples are snapped to texel centres (a texel's depth belongs to its centre, never
// to a point between texels). A snapped sample lies up to half a texel off the ideal
// line, so each sample is measured in its own azimuth: its elevation and the tangent
// angle are both taken in the slice through the sample itself. On a plane every
// sample then lies exactly at the tangent angle, whatever the snapping did.
#include "common/view.glsl"
#include "common/sampling.glsl"

in vec2 v_uv;
uniform sampler2D u_normal;     // at the AO resolution
uniform sampler2D u_depth;      // planar depth at the AO resolution, 0 = background
uniform int u_directions;      // Nd
uniform int u_steps;           // Ns, per direction
uniform float u_radius;        // R, view units
uniform float u_angle_bias;    // radians, added to the tangent angle
uniform bool u_attenuation;    // W(r) = 1 - r^2/R^2; off: W = 1 inside R
layout(location = 0) out float out_ao;

const float PI = 3.14159265358979;
const float HALF_PI = 1.57079632679490;

// sin(t + bias), t the tangent angle in the slice spanned by the zenith v and the unit
// horizontal axis u (u perpendicular to v, pointing from P towards the samples). The
// tangent direction T = u cos t + v sin t satisfies dot(n, T) = 0, so
// tan t = -dot(n, u) / dot(n, v), with t in [-pi/2, pi/2]. A shading normal turned away
// from the viewer (smooth normals near a silhouette) is treated as grazing.
float sin_biased_tangent(vec3 n, vec3 u, vec3 v) {
    float nu = dot(n, u);
    float nv = max(dot(n, v), 1e-4);
    float t = atan(-nu, nv);
    return sin(min(t + u_angle_bias, HALF_PI));
}

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_depth, pixel, 0).r;
    if (depth <= 0.0) {
        out_ao = 1.0;
        return;
    }
    ivec2 last = textureSize(u_depth, 0) - 1;
    vec2 centre = gl_FragCoord.xy;
    vec3 p = view_position(centre, depth);
    vec3 n = normalize(texelFetch(u_normal, pixel, 0).xyz);
    vec3 v = towards_viewer(p);

    // R projected to the screen at P's depth, per axis (pixels need not be square).
    vec2 pixels_per_plane = u_size / (u_viewplane.yw - u_viewplane.xz);
    vec2 radius_pixels = u_radius * pixels_per_unit(depth) * vec2(1.0, pixels_per_plane.y / pixels_per_plane.x);
    float radius2 = u_radius * u_radius;

    float rotation = interleaved_gradient_noise(gl_FragCoord.xy);  // turns the direction set
    float jitter = hash3(uvec3(pixel, 0x4842414fu)).x;               // shifts the steps' start

    float occlusion = 0.0;  // Sum over directions of the (attenuated) sin h - sin t
    for (int d = 0; d < u_directions; ++d) {
        float theta = 2.0 * PI * (float(d) + rotation) / float(u_directions);
        vec2 line = vec2(cos(theta), sin(theta)) * radius_pixels;  // P to the radius, pixels
        // A radius wider than the frame would put every step off screen (no AO at all
        // for a huge AO distance): the walk is capped at the frame's diagonal, as GTAO's.
        float line_pixels = min(length(line), length(u_size));
        if (line_pixels <= 1.0) continue;  // R inside P's own texel: nothing to resolve
        vec2 unit = normalize(vec2(cos(theta), sin(theta)) * (radius_pixels / radius_pixels.x));  // free of R's magnitude
        // Ns steps spread evenly from one texel out to R, shifted by the per-pixel jitter.
        float step_pixels = (line_pixels - 1.0) / float(u_steps);

        // The highest sample so far, as sin(alpha) - sin(t + bias): 0 is the biased
        // tangent itself, where the horizon starts.
        float horizon = 0.0;
        for (int s = 0; s < u_steps; ++s) {
            vec2 at = centre + unit * (1.0 + (float(s) + jitter) * step_pixels);
            ivec2 texel = ivec2(floor(at));
            if (any(lessThan(texel, ivec2(0))) || any(greaterThan(texel, last))) break;  // off screen from here on
            float sample_depth = texelFetch(u_depth, texel, 0).r;
            if (sample_depth <= 0.0) continue;  // background: open sky
            vec3 offset = view_position(vec2(texel) + 0.5, sample_depth) - p;
            float r2 = dot(offset, offset);
            if (r2 >= radius2) continue;  // outside the sphere of influence
            float along_v = dot(offset, v);
            vec3 across = offset - v * along_v;  // the sample's azimuth axis, unnormalised
            float across2 = dot(across, across);
            if (across2 <= 1e-12 * r2) continue;  // straight along the view ray: no azimuth
            float sin_elevation = along_v * inversesqrt(r2);
            float above = sin_elevation - sin_biased_tangent(n, across * inversesqrt(across2), v);
            if (above > horizon) {
                float w = u_attenuation ? 1.0 - r2 / radius2 : 1.0;
                occlusion += w * (above - horizon);  // W(r) (sin h_new - sin h_old)
                horizon = above;
            }
        }
    }
    out_ao = clamp(1.0 - occlusion / float(u_directions), 0.0, 1.0);
}
