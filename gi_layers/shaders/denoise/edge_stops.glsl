// Edge-stopping weights shared by the denoiser's passes: how much a neighbour's sample
// may stand in for the centre's, judged from the surfaces both rays left from.
//
// Guides are surface samples (raytrace/surfaces.glsl): a position and a unit shading
// normal per texel, from camera rays (layers) or from a UV layout (bakes).
//
//   plane:   exp(-|dot(p_q - p_c, n_c)| / (sigma_plane * footprint * |offset|))
//            the neighbour's distance from the centre's tangent plane, measured in the
//            texels' world size along the tap: a depth step or another object in front
//            is many footprints off the plane, a slanted floor is on it (SVGF's depth
//            weight, Schied et al. 2017, eq. 3, with the plane in place of the depth
//            gradient).
//   normal:  max(0, dot(n_c, n_q))^128 (SVGF eq. 4, sigma_n = 128): creases and other faces.
//   stretch: 0 when |p_q - p_c| exceeds u_stretch_limit times the distance the tap's
//            offset spans on the surface: in a UV layout, texels side by side in the
//            image may lie on different islands far apart on the object. 0 disables it
//            (on screen, neighbours along a grazing floor are legitimately far apart).
//
// footprint(p) = world size of one texel at p: u_footprint.x + u_footprint.y * depth,
// (constant for orthographic cameras and bakes, proportional to depth in perspective).

uniform sampler2D u_surface_position;  // xyz position; w 1 where there is a surface
uniform sampler2D u_surface_normal;    // xyz unit shading normal
uniform vec2 u_footprint;              // (constant, per unit planar depth)
uniform float u_stretch_limit;         // 0: off

const float SIGMA_PLANE = 1.0;
const int SIGMA_NORMAL_LOG2 = 7;  // sigma_normal = 2^7 = 128, SVGF's

float footprint_at(vec3 p) {
    return u_footprint.x + u_footprint.y * abs(p.z);
}

// The two factors of the weight of the surface sample (pq, nq) for the centre (pc, nc):
// the plane stop's exponent, given 1 / (SIGMA_PLANE * footprint * |offset|) for the tap
// (the centre's footprint), and the normal stop. Kept apart so that a caller with a
// stop of its own takes one exp() of the summed exponents.
float plane_exponent(vec3 pc, vec3 nc, vec3 pq, float inverse_span) {
    return abs(dot(pq - pc, nc)) * inverse_span;
}

float facing_weight(vec3 nc, vec3 nq) {
    // facing^SIGMA_NORMAL by repeated squaring (128 = 2^7): pow() is exp2(log2()) and a
    // negative-base or zero argument is undefined there.
    float facing = max(dot(nc, nq), 0.0);
    for (int i = 0; i < SIGMA_NORMAL_LOG2; ++i) facing *= facing;
    return facing;
}

// A neighbour too far from the centre on the object for its offset in texels (a UV
// island beside another in the image); never on screen (u_stretch_limit 0).
bool stretched(vec3 pc, vec3 pq, float footprint, float offset) {
    return u_stretch_limit > 0.0 && length(pq - pc) > u_stretch_limit * footprint * offset + footprint;
}

// Weight of the surface sample (pq, nq) for the centre (pc, nc), the tap `offset`
// texels away; footprint is the centre's.
float geometry_weight(vec3 pc, vec3 nc, float footprint, vec3 pq, vec3 nq, float offset) {
    if (stretched(pc, pq, footprint, offset)) return 0.0;
    return exp(-plane_exponent(pc, nc, pq, 1.0 / (SIGMA_PLANE * footprint * offset))) * facing_weight(nc, nq);
}

float luminance(vec3 c) {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));  // Rec. 709
}
