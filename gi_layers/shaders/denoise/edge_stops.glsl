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

// Weight of the surface sample (pq, nq) for the centre (pc, nc), the tap `offset`
// texels away; footprint is the centre's.
float geometry_weight(vec3 pc, vec3 nc, float footprint, vec3 pq, vec3 nq, float offset) {
    vec3 d = pq - pc;
    float span = footprint * offset;
    if (u_stretch_limit > 0.0 && length(d) > u_stretch_limit * span + footprint) return 0.0;
    float plane = abs(dot(d, nc)) / (SIGMA_PLANE * span);
    // facing^SIGMA_NORMAL by repeated squaring (128 = 2^7): pow() is exp2(log2()) and a
    // negative-base or zero argument is undefined there.
    float facing = max(dot(nc, nq), 0.0);
    for (int i = 0; i < SIGMA_NORMAL_LOG2; ++i) facing *= facing;
    return exp(-plane) * facing;
}

float luminance(vec3 c) {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));  // Rec. 709
}
