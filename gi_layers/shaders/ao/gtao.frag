#version 410 core
// Ground-truth ambient occlusion (GTAO): Jimenez, Wu, Pesce, Jarabo 2016, "Practical
// Real-Time Strategies for Accurate Indirect Occlusion" (Activision ATVI-TR-16-01).
// Equation, section and algorithm numbers are the paper's.
//
// AO is the cosine-weighted visibility of the hemisphere round the shading normal n,
// a direction counting as blocked when geometry lies along it within the radius R
// (what Cycles' AO pass estimates). GTAO writes the hemisphere as slices: the planes
// through the view vector v, at angle phi round v. In a slice a direction is its angle
// theta from v (positive towards the slice's tangent e, negative away from it), and
// the solid angle is |sin theta| dtheta dphi, so
//
//     A = 1/pi * integral_0^pi  |n_p| * a(h1, h2, gamma)  dphi
//
// with n_p the normal projected onto the slice plane, gamma its angle from v, and
// h1 <= 0 <= h2 the horizons found on either side. Under the height-field assumption
// everything between a horizon and the tangent plane is blocked and everything between
// the two horizons is open; the inner, cosine-weighted integral a() then has the closed
// form of Eq. 10 (slice_visibility below).
//
// Per pixel: N slices at phi_i = pi (i + xi) / N round v, xi a per-pixel rotation
// (stratified and uniform round v itself, not on the screen, as the outer integral
// needs under perspective; xi from a tile the denoiser averages, tile_noise), each
// searched in both screen directions over S steps covering every point of the slice
// within R of the pixel's surface point, far steps reading coarser levels of a depth
// pyramid (XeGTAO's structure: PrefilterDepths, main pass, denoise).
//
// The estimate written is a control variate of the paper's per-slice average:
//     A = 1 - 1/N sum_i |n_p| (a_open - a),   a_open = a(gamma - pi/2, gamma + pi/2, gamma).
// The mean of |n_p| a_open over uniform phi is exactly 1 (the cosine-weighted open
// hemisphere), so this has the same expectation as 1/N sum |n_p| a, but its error is
// carried only by the occluded part: an open surface is exactly 1 at any N, where the
// plain average scatters between cos(alpha) and 1.4 per pixel on an oblique plane.
// The bent normal (Algorithm 2) uses the same control variate on its first moment.
#include "common/view.glsl"
#include "ao/depth_pyramid.glsl"

in vec2 v_uv;
uniform sampler2D u_low_normal;  // the resolution evaluated (the full one, or reduced)
uniform sampler2D u_low_depth;
uniform int u_slices;
uniform int u_steps;
uniform float u_falloff;    // width of the fade-out before R, as a fraction of R (0: hard cut)
uniform float u_thickness;  // thin-occluder relaxation over one search radius (0: height field)
layout(location = 0) out float out_ao;
// xyz: the view-space moment the horizons take from the open hemisphere's, plus 1 (see
// the end of main); w unused.
layout(location = 1) out vec4 out_bent;

const float PI = 3.14159265358979;
const float HALF_PI = 1.57079632679490;

// Eq. 10: the cosine-weighted open part of one slice between the horizons h1 <= 0 <= h2,
// for the projected normal at angle gamma from v (the |n_p| factor is the caller's):
//     a = 1/4 (-cos(2 h1 - gamma) + cos(gamma) + 2 h1 sin(gamma))
//       + 1/4 (-cos(2 h2 - gamma) + cos(gamma) + 2 h2 sin(gamma)).
// The open hemisphere (h = gamma -/+ pi/2) gives cos(gamma) + gamma sin(gamma).
float slice_visibility(float h1, float h2, float gamma) {
    float c = cos(gamma), s = sin(gamma);
    return 0.25 * (-cos(2.0 * h1 - gamma) + c + 2.0 * h1 * s)
         + 0.25 * (-cos(2.0 * h2 - gamma) + c + 2.0 * h2 * s);
}

// The slice's share of the bent normal (Algorithm 2): the cosine-weighted first moment
// of the open arc,
//     m = integral_h1^h2 cos(theta - gamma) |sin theta| (cos(theta) v + sin(theta) e) dtheta,
// as (component along v, component along e). Expanding cos(theta - gamma), the
// integrand without the absolute value has the antiderivatives
//     F_v(theta) = (sin(gamma) sin^3(theta) - cos(gamma) cos^3(theta)) / 3
//     F_e(theta) = cos(gamma) sin^3(theta) / 3 + sin(gamma) (cos^3(theta) / 3 - cos(theta)),
// and |sin theta| = -sin theta below 0 flips the sign there: m = F(h2) + F(h1) - 2 F(0),
// the same split that gives Eq. 10.
vec2 moment_antiderivative(float theta, float gamma) {
    float c = cos(theta), s = sin(theta);
    float c3 = c * c * c, s3 = s * s * s;
    return vec2(sin(gamma) * s3 - cos(gamma) * c3,
                cos(gamma) * s3 + sin(gamma) * (c3 - 3.0 * c)) / 3.0;
}

vec2 slice_moment(float h1, float h2, float gamma) {
    return moment_antiderivative(h2, gamma) + moment_antiderivative(h1, gamma)
         - 2.0 * moment_antiderivative(0.0, gamma);
}

// Where the straight segment between two offsets from p, a within R and b beyond it,
// crosses the sphere of radius R.
vec3 radius_crossing(vec3 a, vec3 b) {
    vec3 d = b - a;
    float dd = dot(d, d), ad = dot(a, d), c = dot(a, a) - u_radius * u_radius;  // c <= 0
    float s = (-ad + sqrt(max(ad * ad - dd * c, 0.0))) / max(dd, 1e-30);
    return a + clamp(s, 0.0, 1.0) * d;
}

const int REFINEMENTS = 2;
const float ON_RADIUS = 1.0 + 1e-5;  // float32 rounding of a point placed on R exactly

// Extra samples where the surface crosses R between two consecutive steps, a within R
// and b beyond it (offsets from p). Regula falsi on the depth buffer: the straight
// segment between the two is cut at R, the pixel there is read (the pyramid's finest
// level), and the surface point found there replaces whichever end it matches,
// REFINEMENTS times. On a plane the first cut lands on R exactly; where the segment runs
// from a floor to a wall, the first lands on one of them and the next on R. Every
// candidate is read as a sample is (surface_point), so a segment across a depth
// discontinuity (an object in front of a wall) makes up no point in mid-air, and a
// point counts only if it is within R.
float refine_at_radius(vec3 p, vec3 v, vec3 a, vec3 b, float cos_h) {
    for (int i = 0; i < REFINEMENTS; ++i) {
        vec3 x = p + radius_crossing(a, b);
        if (!u_orthographic && x.z >= 0.0) break;
        vec2 q = project_to_pixel(x);
        if (any(lessThan(q, vec2(0.0))) || any(greaterThanEqual(q, u_size))) break;
        vec3 s;
        if (!surface_point(q, 0.0, s)) break;
        vec3 delta = s - p;
        float dist = length(delta);
        if (dist <= u_radius * ON_RADIUS) {
            if (dist > 0.0) cos_h = max(cos_h, dot(delta, v) / dist);
            a = delta;
        } else {
            b = delta;
        }
    }
    return cos_h;
}

// The horizon on one side of a slice, as the cosine of its angle from v: the
// highest point of the depth buffer along dir_px within R of p. It starts at the
// tangent plane (cos_low), below which nothing counts (the integration domain is the
// hemisphere round n).
//   The radius (Cycles: a hit beyond R does not occlude). The highest point within R
// often lies on R itself (a wall, a floor, anything larger than R), and the steps
// straddle it rather than land on it, so a hard cut alone would be short by up to a
// step (the error then falls only as 1/steps) and would jump as a step crosses R.
// Where two consecutive samples straddle R, refine_at_radius samples the surface
// where it crosses R: exact for planes (so continuous as a plane moves), and nothing
// beyond R counts. u_falloff > 0 instead fades a sample's cosine to cos_low over the
// last u_falloff * R, the classic soft edge, without the refinement: it counts less
// than Cycles (measured next to a wall at R from the floor point: 0.4 * falloff less
// AO with many steps, plus up to a step's shortfall).
//   Thickness (Sec. 4.3, "height-field assumption considerations"). Where a sample
// lies below the current horizon, the search has passed the top of an occluder; the
// height field takes it as infinitely thick (u_thickness = 0, the default: the
// conservative reading, never less occlusion than the depth buffer implies). Larger
// values let the horizon relax towards the lower samples behind it, by the fraction
// u_thickness over a whole search radius (compounded per step, so independent of the
// step count). Samples beyond R say nothing about thickness and relax nothing.
float horizon_cosine(vec2 centre, vec3 p, vec3 v, vec2 dir_px, float extent_px, float cos_low, float jitter) {
    float cos_h = cos_low;
    float previous_t = 0.0;
    vec3 last = vec3(0.0);
    bool has_last = false;
    for (int k = 0; k <= u_steps; ++k) {
        // Quadratic spacing: steps bunch up near p, where an occluder subtends most.
        // One more sample closes the search on its rim, which is never within R (the
        // rim pixel's ray only touches the disk), so a surface rising to R is straddled.
        float t = k < u_steps ? (float(k) + jitter) / float(u_steps) : 1.0;
        t *= t;
        // At least one pixel out: nearer, the sample would be this pixel's own texel.
        float offset_px = mix(1.0, max(extent_px, 1.0), t);
        vec2 q = centre + dir_px * offset_px;
        if (any(lessThan(q, vec2(0.0))) || any(greaterThanEqual(q, u_size))) break;
        vec3 s;
        if (!surface_point(q, mip_level(offset_px), s)) {  // open sky: no surface to join the next sample to
            has_last = false;
            continue;
        }
        vec3 delta = s - p;
        float dist = length(delta);
        if (!(dist > 0.0)) continue;
        bool last_inside = dot(last, last) <= u_radius * u_radius;
        // Refined only where the end beyond R lies above the horizon so far: on a plane
        // through both ends the crossing lies on their chord, whose directions from p lie
        // between theirs, so otherwise it cannot raise the horizon (an open floor running
        // on beyond R, the commonest straddle, costs no extra samples).
        vec3 beyond = last_inside ? delta : last;
        if (u_falloff == 0.0 && has_last && last_inside != (dist <= u_radius)
            && dot(beyond, v) > cos_h * length(beyond)) {
            cos_h = last_inside ? refine_at_radius(p, v, last, delta, cos_h)
                                : refine_at_radius(p, v, delta, last, cos_h);
        }
        float weight = u_falloff > 0.0 ? clamp((u_radius - dist) / (u_falloff * u_radius), 0.0, 1.0)
                                        : (dist <= u_radius ? 1.0 : 0.0);
        float c = max(mix(cos_low, dot(delta, v) / dist, weight), cos_low);
        if (c > cos_h) {
            cos_h = c;
        } else if (u_thickness > 0.0 && weight > 0.0) {  // beyond R: no word on thickness
            float relax = 1.0 - pow(max(1.0 - u_thickness, 0.0), max(t - previous_t, 1e-6));
            cos_h = mix(cos_h, c, relax);
        }
        previous_t = t;
        last = delta;
        has_last = true;
    }
    return cos_h;
}

// Slice rotation and step offset of a pixel: interleaved sampling (Keller & Heidrich
// 2001) over a tile of P x P pixels, P = GTAO_NOISE_PERIOD, whose P^2 (rotation, offset)
// pairs the denoiser (ao/gtao_denoise.frag) averages with equal weights, cancelling the
// tile's pattern. Pixel (x, y) of the tile gets the digits
//     a = (x + y) mod P,   b = (2 x + y) mod P,
// a bijection of the tile onto the P^2 digit pairs (the map's determinant, -1, is a unit
// mod P) in which a takes each value once along every row and every column. The rotation
// is (a P + b + 1/2) / P^2 and the step offset (b P + a + 1/2) / P^2: jointly a (0, 2)-net
// in base P, so over the tile each is stratified into P^2 strata and the pair into P x P,
// and along any row or column of the raw estimate the rotation still covers all P
// strata of its range.
vec2 tile_noise(ivec2 texel) {
    ivec2 c = texel % GTAO_NOISE_PERIOD;
    int a = (c.x + c.y) % GTAO_NOISE_PERIOD, b = (2 * c.x + c.y) % GTAO_NOISE_PERIOD;
    return (vec2(a * GTAO_NOISE_PERIOD + b, b * GTAO_NOISE_PERIOD + a) + 0.5)
         / float(GTAO_NOISE_PERIOD * GTAO_NOISE_PERIOD);
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(u_low_depth, texel, 0).r;
    if (depth <= 0.0) {
        out_ao = 1.0;
        out_bent = vec4(1.0);  // nothing taken, encoded
        return;
    }
    // This texel's centre in full-resolution pixels. A reduced G-buffer's depth lies on
    // its surface at exactly this point (ao/downsample.frag); the search then reads the
    // full-resolution depth, which the reduction leaves as it is.
    vec2 centre = (vec2(texel) + 0.5) * u_size / vec2(textureSize(u_low_depth, 0));
    vec3 p = view_position(centre, depth);
    vec3 n = normalize(texelFetch(u_low_normal, texel, 0).xyz);
    vec3 v = towards_viewer(p);
    vec2 pixels_per_plane = u_size / (u_viewplane.yw - u_viewplane.xz);

    // An orthonormal frame round v for the slice angles.
    vec3 t1 = normalize(cross(abs(v.y) < 0.99 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0), v));
    vec3 t2 = cross(v, t1);
    vec2 noise = tile_noise(texel);
    float rotation = noise.x, jitter = noise.y;

    float occluded = 0.0;          // sum |n_p| (a_open - a)
    vec3 moment_lost = vec3(0.0);  // sum |n_p| (m_open - m), view space
    for (int i = 0; i < u_slices; ++i) {
        float phi = PI * (float(i) + rotation) / float(u_slices);
        vec3 e = cos(phi) * t1 + sin(phi) * t2;

        // The normal projected onto the slice plane (basis v, e): its length |n_p| weighs
        // the slice, its angle gamma from v centres the slice's half of the hemisphere;
        // clamped to the visible half (a shading normal may face slightly away from the
        // viewer at silhouettes).
        float nv = dot(n, v), ne = dot(n, e);
        float projected = length(vec2(nv, ne));
        if (projected < 1e-6) continue;  // n is normal to the slice: it weighs nothing
        float gamma = atan(ne, max(nv, 0.0));

        // Screen direction of e at p: the derivative of the projection of p + eps e.
        vec2 dir_plane = u_orthographic ? e.xy : e.xy * depth + p.xy * e.z;
        vec2 dir_px = normalize(dir_plane * pixels_per_plane);

        // Horizons on both sides, from the tangent plane up: theta = gamma + pi/2
        // on the e side, gamma - pi/2 on the other; their cosines are -/+ sin(gamma).
        float sin_gamma = sin(gamma);
        float extent_pos = search_extent(centre, p, v, e, dir_px, pixels_per_plane);
        float extent_neg = search_extent(centre, p, v, -e, -dir_px, pixels_per_plane);
        float cos_h2 = horizon_cosine(centre, p, v, dir_px, extent_pos, -sin_gamma, jitter);
        float cos_h1 = horizon_cosine(centre, p, v, -dir_px, extent_neg, sin_gamma, jitter);
        float h2 = acos(clamp(cos_h2, -1.0, 1.0));
        float h1 = -acos(clamp(cos_h1, -1.0, 1.0));

        // Eq. 10 for the horizons found, less Eq. 10 for the open hemisphere: the
        // occluded share of this slice, weighted by |n_p|.

        float open1 = gamma - HALF_PI, open2 = gamma + HALF_PI;
        occluded += projected * (slice_visibility(open1, open2, gamma) - slice_visibility(h1, h2, gamma));
        vec2 lost = slice_moment(open1, open2, gamma) - slice_moment(h1, h2, gamma);
        moment_lost += projected * (lost.x * v + lost.y * e);
    }
    out_ao = 1.0 - occluded / float(u_slices);
    // Bent normal: the open hemisphere's cosine-weighted moment is (2 pi / 3) n, i.e.
    // (2/3) n per unit of the outer 1/pi integral; the bent moment is that minus what the
    // horizons took away, which is what is stored: the read-back adds (2/3) n of the
    // output pixel's own normal (passes/gtao.py), so at reduced resolution only the
    // occlusion is upsampled and an open surface keeps its full-resolution normal.
    // Unnormalised, so the blur averages moments. Stored plus 1 so that the upsampler's
    // fallback for a pixel with no surface among its low-resolution texels (1.0) decodes
    // to nothing taken.
    out_bent = vec4(moment_lost / float(u_slices) + 1.0, 1.0);
}
