// Cycles' shadow-terminator geometry offset, so that our ray-traced AO and shadows on
// smooth-shaded low-poly meshes agree with Cycles'.
//
// A smooth-shaded triangle is flat, but its interpolated normal describes a curved
// surface; rays leaving the flat triangle towards directions the curved surface would
// see are blocked by the neighbouring faces (the "shadow terminator" problem). Cycles
// lifts the ray origin towards the curved surface (Hanika 2021, "Hacking the Shadow
// Terminator", Ray Tracing Gems II ch. 4; Cycles' shadow_ray_smooth_surface_offset).
// The lift along the interpolated normal n is the larger of:
//  - a quadratic patch through the corners whose slopes match the corner normals,
//    h(u, v) = a u (u - 1) + (a + b + c) u v + b v (v - 1), taken at half, with
//    a, b, c the mismatch of corner normals along each edge, and
//  - a linear envelope: the lowest of the three tangent planes of the corners,
//    each raised by how far the other corners lie above it,
// computed on the side of the triangle the rays leave from. Cycles applies a fraction
// of it that grows as the ray grazes the geometric plane (terminator_amount below):
// offset_cutoff is the object's "Shadow Terminator Geometry Offset" (default 0.1).

// One corner's linear envelope: how far above the triangle's point p the tangent plane
// of corner i lies, raised by how far the other corners rise above that plane, on the
// side s (+1: the side the corner normals face, -1: the other).
float corner_envelope(vec3 vi, vec3 vj, vec3 vk, vec3 ni, vec3 p, float s) {
    float rise = max(max(s * dot(vj - vi, ni), s * dot(vk - vi, ni)), 0.0);
    return max(s * dot(vi - p, ni) + rise, 0.0);
}

// Lift vector for barycentric weights w (of v0, v1, v2) on the side of ng (the
// geometric normal facing the outgoing side). V and N: corners and corner normals.
vec3 terminator_lift(vec3 V0, vec3 V1, vec3 V2, vec3 N0, vec3 N1, vec3 N2, vec3 w, vec3 ng) {
    vec3 p = V0 * w.x + V1 * w.y + V2 * w.z;
    vec3 n = N0 * w.x + N1 * w.y + N2 * w.z;  // unnormalised, as Cycles
    float a = dot(N2 - N0, V0 - V2);
    float b = dot(N2 - N1, V1 - V2);
    float c = dot(N1 - N0, V1 - V0);
    // Cycles names the weights (u, v, 1 - u - v) of (v0, v1, v2).
    float u = w.x, v = w.y;
    float h = a * u * (u - 1.0) + (a + b + c) * u * v + b * v * (v - 1.0);
    // On a back face (rays leave against the corner normals) everything is mirrored.
    float s = dot(n, ng) > 0.0 ? 1.0 : -1.0;
    float envelope = min(min(corner_envelope(V0, V1, V2, N0, p, s), corner_envelope(V1, V0, V2, N1, p, s)),
                         corner_envelope(V2, V0, V1, N2, p, s));
    return n * (s * max(envelope, s * h * 0.5));
}

// The fraction of the lift a ray in direction l gets (0: none), from the shading
// normal n and the geometric normal ng of the outgoing side (Cycles' shadow_ray_offset):
// full below the geometric plane, fading out as the ray rises above both planes.
float terminator_amount(vec3 n, vec3 ng, vec3 l, float offset_cutoff) {
    if (offset_cutoff <= 0.0) return 0.0;
    float nl = abs(dot(n, l));
    float ngl = dot(ng, l);
    return nl < offset_cutoff ? clamp(2.0 - (ngl + nl) / offset_cutoff, 0.0, 1.0)
                              : clamp(1.0 - ngl / offset_cutoff, 0.0, 1.0);
}

// Offset of a ray origin p off its surface, along the geometric normal ng towards the
// side the ray leaves to. The rounding error of a hit point interpolated from its
// triangle's corners grows with the corners' coordinates, so the step is relative to
// `magnitude`, the largest |coordinate| of the corners (Wächter & Binder 2019, "A Fast
// and Robust Method for Avoiding Self-Intersection", Ray Tracing Gems ch. 6, argue the
// same error bound; their integer-ULP step is replaced here by ~17 float32 ULPs of
// the magnitude). Scale free: a scene 1e-3 units in size gets 1e-3 times the offset.
vec3 offset_origin(vec3 p, vec3 ng, float magnitude) {
    return p + ng * (magnitude * 2.0e-6 + 1.0e-30);
}

float coordinate_magnitude(vec3 a, vec3 b, vec3 c) {
    vec3 m = max(max(abs(a), abs(b)), abs(c));
    return max(max(m.x, m.y), m.z);
}
