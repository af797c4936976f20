// Emitting triangles as lights (gi_layers/core/raytrace/emitters.py chooses and packs
// them), and the multiple-importance weights that combine their samples with the
// bounce rays that hit them (Veach 1997, ch. 9: the power heuristic, beta = 2).
// Needs raytrace/grid.glsl (row_texel) and raytrace/shading.glsl.
//
// u_emitters: 3 RGBA32F texels per triangle, EMITTER_ROW_BITS triangles to a row:
// corner k in xyz; texel 0's w the cumulative choice probability, texel 1's w the
// scene instance that owns it. An owner's shading texel 1 holds in w its mean density
// per unit area p_A (emitters.py), which both sides of the weights use.

uniform sampler2D u_emitters;
uniform int u_emitter_count;

vec4 emitter_texel(int index, int k) {
    return texelFetch(u_emitters, row_texel(uint(index), EMITTER_ROW_BITS, 3, k), 0);
}

// The power heuristic's weight of a strategy of density a against one of density b,
// a^2 / (a^2 + b^2), written so that no square overflows.
float power_heuristic(float a, float b) {
    if (!(a > 0.0)) return 0.0;
    float r = b / a;
    return 1.0 / (1.0 + r * r);
}

// Solid-angle density of having sampled the point at distance dist, seen at cosine
// cos_y from its surface, as an emitter's light sample: p_A dist^2 / |cos_y|.
float emitter_solid_angle_density(float area_density, float dist, float cos_y) {
    return cos_y > 0.0 ? area_density * dist * dist / cos_y : 0.0;
}

// One light sample of the emitters at p (shading normal n): the chosen triangle by a
// binary search of its cumulative probability, a uniform point on it (the square-root
// parameterisation, Shirley 1992 / Turk 1990). Returns false when the point is behind
// n. Otherwise wi, dist where the shadow ray goes, and the irradiance estimate
// L cos_x / p_omega x the MIS weight against cosine-sampled bounces (pdf cos_x / pi),
// p_omega the density the point was drawn with (its triangle's stored probability over
// its area), the weight from the object's mean density.
bool sample_emitter(vec3 p, vec3 n, vec3 u, out vec3 wi, out float dist, out vec3 irradiance) {
    int lo = 0, hi = u_emitter_count - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (emitter_texel(mid, 0).w < u.x) lo = mid + 1; else hi = mid;
    }
    vec4 t0 = emitter_texel(lo, 0), t1 = emitter_texel(lo, 1), t2 = emitter_texel(lo, 2);
    float r = sqrt(u.y);
    vec3 y = t0.xyz * (1.0 - r) + t1.xyz * (r * (1.0 - u.z)) + t2.xyz * (r * u.z);
    vec3 to = y - p;
    float d2 = dot(to, to);
    dist = sqrt(d2);
    wi = to / dist;
    float cos_x = dot(n, wi);
    vec3 ng = cross(t1.xyz - t0.xyz, t2.xyz - t0.xyz);
    float cos_y = abs(dot(ng, wi)) * inversesqrt(dot(ng, ng));
    if (!(cos_x > 0.0) || !(cos_y > 0.0) || !(dist > 0.0)) return false;
    float chosen = t0.w - (lo > 0 ? emitter_texel(lo - 1, 0).w : 0.0);
    float p_omega = emitter_solid_angle_density(chosen / (0.5 * length(ng)), dist, cos_y);
    if (!(p_omega > 0.0)) return false;
    vec4 shading = shading_texel(uint(t1.w), 1);
    float weight = power_heuristic(emitter_solid_angle_density(shading.w, dist, cos_y), cos_x / LIGHT_PI);
    irradiance = shading.rgb * (cos_x / p_omega) * weight;
    return true;
}
