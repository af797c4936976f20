#version 410 core
// One bounce of indirect diffuse light from the surfaces on screen, colour-free as
// Cycles' Diffuse Indirect pass (passes/diffuse_ss.py defines the layer):
//
//     E(p) = 1/pi * integral over the hemisphere round n of L(w) cos(n, w) dw,
//
// where L(w) is the light that the first surface along w reflects towards p, known on
// screen as the light it receives times its colour (u_radiance: its direct light for
// the first bounce, plus the last gather's result for each later one). Light from
// surfaces off screen or hidden behind others is not in the depth buffer: E is low
// there.
//
// The hemisphere is written in GTAO's slices (Jimenez et al. 2016, see ao/gtao.frag):
// planes through the view vector v at angle phi round it, a direction being its angle
// theta from v, positive towards the slice's tangent e, with solid angle
// |sin theta| dtheta dphi and cos(n, w) = |n_p| cos(theta - gamma) in the slice, so
//
//     E = mean over phi in [0, pi) of |n_p| * integral L(theta) cos(theta - gamma) |sin theta| dtheta,
//
// the inner integral over the slice's half of the hemisphere, theta in
// [gamma - pi/2, gamma + pi/2]; for L = 1 everywhere E = 1.
//
// Which surface each direction of a slice sees is found with a visibility bitmask
// (Therrien, Levesque, Gilet 2023, "Screen Space Indirect Lighting with Visibility
// Bitmask"): the slice's half hemisphere is cut into 32 equal sectors of theta; the
// search walks outwards on both sides, nearest first, and each depth sample stands for
// a slab from its surface point to u_thickness * R behind it, covering the sectors
// between the two ends' angles; where it and the sample before it lie on one surface,
// the sectors between their angles too (the search's steps grow with distance, and
// slabs alone would leave gaps between far samples of a floor). Sectors it covers that nothing nearer covered see it:
// they receive its light, weighted by their exact share of the cosine integral
// (sector_weight), if its lit side faces p. Sectors never covered see the sky or what
// the screen does not hold, and add nothing (light straight from the world is direct).

#include "common/sampling.glsl"
#include "common/view.glsl"
#include "ao/depth_pyramid.glsl"

uniform sampler2D u_low_depth;   // the receivers: planar depth (0 for background) at the resolution evaluated
uniform sampler2D u_low_normal;  // and their view-space shading normals
uniform sampler2D u_normal;      // the senders' normals, full resolution (u_size)
uniform sampler2D u_radiance;  // light each pixel's surface sends (what it receives x its colour)
uniform int u_slices;
uniform int u_steps;
uniform float u_thickness;     // depth of the slab behind each depth sample, as a fraction of R
uniform uint u_seed;

out vec4 out_indirect;

const float PI = 3.14159265358979;
const float HALF_PI = 1.57079632679490;
const int SECTORS = 32;

// An antiderivative of cos(theta - gamma) |sin theta| in theta, continuous through 0:
// sign(theta) (G(theta) - G(0)) with G(theta) = (2 theta sin(gamma) - cos(2 theta - gamma)) / 4,
// since G'(theta) = (sin(2 theta - gamma) + sin(gamma)) / 2 = sin(theta) cos(theta - gamma).
float cosine_integral(float theta, float gamma) {
    float g = 0.25 * (2.0 * theta * sin(gamma) - cos(2.0 * theta - gamma));
    return sign(theta) * (g + 0.25 * cos(gamma));
}

float sector_start(int k, float gamma) {
    return gamma - HALF_PI + PI * float(k) / float(SECTORS);
}

// The sectors whose centres lie between the angles lo <= hi.
uint sector_mask(float lo, float hi, float gamma) {
    int a = clamp(int(round((lo - (gamma - HALF_PI)) / PI * float(SECTORS))), 0, SECTORS);
    int b = clamp(int(round((hi - (gamma - HALF_PI)) / PI * float(SECTORS))), 0, SECTORS);
    if (b <= a) return 0u;
    uint run = b - a == SECTORS ? 0xFFFFFFFFu : (1u << uint(b - a)) - 1u;
    return run << uint(a);
}

// The sectors' share of the slice's cosine integral.
float sector_weight(uint sectors, float gamma) {
    float w = 0.0;
    while (sectors != 0u) {
        int k = findLSB(sectors);
        sectors &= sectors - 1u;
        w += cosine_integral(sector_start(k + 1, gamma), gamma) - cosine_integral(sector_start(k, gamma), gamma);
    }
    return w;
}

// The angle of the offset d from p in the slice (v, e).
float slice_angle(vec3 d, vec3 v, vec3 e) {
    return atan(dot(d, e), dot(d, v));
}

// One surface between two samples a (at pixel qa) and b (at qb): half way between
// them on screen the depth buffer lies within a slab of their chord, whose depth there
// is the harmonic mean of theirs (1 / depth is affine on screen along a projected line;
// depth itself, orthographic), so a plane always joins.
bool one_surface(vec3 a, vec2 qa, vec3 b, vec2 qb, float level, float slab) {
    vec3 middle;
    if (!surface_point(0.5 * (qa + qb), level, middle)) return false;
    float da = -a.z, db = -b.z;
    float chord = u_orthographic ? 0.5 * (da + db) : 2.0 * da * db / (da + db);
    return abs(-middle.z - chord) <= slab;
}

// What the depth sample s at pixel q sends to p through the sectors it hides that no
// nearer sample hid (`seen`): its slab's, and with `join` those back to the angle of
// the sample before it (one surface spans the two). Returns the angle of s.
//   The sender is the pixel under the sample, its normal and its light read from the
// same texel (a coarser level's blend would mix a foreground's light into the far
// surface that level keeps). Its lit side must face p (a zero normal, background
// beside a coarse level's texel, faces nothing).
float take(vec3 s, vec2 q, vec3 p, vec3 v, vec3 e, float gamma, float slab, bool join, float last_front,
           inout uint seen, inout vec3 light) {
    vec3 delta = s - p;
    vec3 behind = s + slab * (u_orthographic ? vec3(0.0, 0.0, -1.0) : normalize(s)) - p;
    float front = slice_angle(delta, v, e), back = slice_angle(behind, v, e);
    float lo = min(front, back), hi = max(front, back);
    if (join) { lo = min(lo, last_front); hi = max(hi, last_front); }
    uint fresh = sector_mask(lo, hi, gamma) & ~seen;
    if (fresh == 0u) return front;
    seen |= fresh;
    ivec2 sender = ivec2(q);
    if (dot(texelFetch(u_normal, sender, 0).xyz, -delta) > 0.0)
        light += texelFetch(u_radiance, sender, 0).rgb * sector_weight(fresh, gamma);
    return front;
}

bool within_radius(vec3 s, vec3 p) {
    float dist = length(s - p);
    return dist > 0.0 && dist <= u_radius;
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    out_indirect = vec4(0.0);
    float depth = texelFetch(u_low_depth, texel, 0).r;
    if (depth <= 0.0) return;
    // This texel's centre in full-resolution pixels, where a reduced G-buffer's depth
    // lies on its surface (ao/downsample.frag); the senders are read at full resolution.
    vec2 centre = (vec2(texel) + 0.5) * u_size / vec2(textureSize(u_low_depth, 0));
    vec3 p = view_position(centre, depth);
    vec3 n = normalize(texelFetch(u_low_normal, texel, 0).xyz);
    vec3 v = towards_viewer(p);
    vec2 pixels_per_plane = u_size / (u_viewplane.yw - u_viewplane.xz);
    vec3 t1 = normalize(cross(abs(v.y) < 0.99 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0), v));
    vec3 t2 = cross(v, t1);
    // The slice rotation and step offset, uniform per pixel: white noise, which the
    // edge-aware denoiser after this pass averages without leaving a pattern.
    vec3 u = hash3(uvec3(uvec2(texel), u_seed ^ 0x2C1B3C6Du));
    float slab = u_thickness * u_radius;

    vec3 sum = vec3(0.0);
    for (int i = 0; i < u_slices; ++i) {
        float phi = PI * (float(i) + u.x) / float(u_slices);
        vec3 e = cos(phi) * t1 + sin(phi) * t2;
        float nv = dot(n, v), ne = dot(n, e);
        // A shading normal facing slightly away from the viewer (at silhouettes) is
        // taken at the visible half's edge, in the weight as in gamma, so that light
        // of 1 from everywhere gives at most 1.
        float projected = length(vec2(max(nv, 0.0), ne));
        if (projected < 1e-6) continue;
        float gamma = atan(ne, max(nv, 0.0));
        vec2 dir_plane = u_orthographic ? e.xy : e.xy * depth + p.xy * e.z;
        vec2 dir_px = normalize(dir_plane * pixels_per_plane);

        uint seen = 0u;  // sectors of this slice that a nearer sample covers
        vec3 slice_light = vec3(0.0);
        for (int side = 0; side < 2; ++side) {
            vec3 s_dir = side == 0 ? e : -e;
            vec2 d_px = side == 0 ? dir_px : -dir_px;
            float extent = search_extent(centre, p, v, s_dir, d_px, pixels_per_plane);
            bool joined = false;  // the last sample, if the next may join it
            vec3 last_s = vec3(0.0);
            vec2 last_q = vec2(0.0);
            float last_front = 0.0;
            for (int k = 0; k < u_steps; ++k) {
                float t = (float(k) + u.y) / float(u_steps);
                float offset_px = mix(1.0, max(extent, 1.0), t * t);
                vec2 q = centre + d_px * offset_px;
                if (any(lessThan(q, vec2(0.0))) || any(greaterThanEqual(q, u_size))) break;
                float level = mip_level(offset_px);
                vec3 s;
                if (!surface_point(q, level, s) || !within_radius(s, p)) { joined = false; continue; }
                bool join = joined && one_surface(last_s, last_q, s, q, level, slab);
                if (joined && !join) {
                    // Not one surface (a crease between a floor and a wall, an object
                    // before a wall): the depth buffer half way may join either side.
                    vec2 qm = 0.5 * (last_q + q);
                    vec3 m;
                    if (surface_point(qm, level, m) && within_radius(m, p)) {
                        bool join_m = one_surface(last_s, last_q, m, qm, level, slab);
                        last_front = take(m, qm, p, v, e, gamma, slab, join_m, last_front, seen, slice_light);
                        join = one_surface(m, qm, s, q, level, slab);
                    }
                }
                last_front = take(s, q, p, v, e, gamma, slab, join, last_front, seen, slice_light);
                joined = true;
                last_s = s; last_q = q;
            }
        }
        sum += projected * slice_light;
    }
    out_indirect = vec4(sum / float(u_slices), 1.0);
}
