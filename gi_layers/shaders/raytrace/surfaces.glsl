// Surface samples: the points rays leave from, as four RGBA32F textures (made by
// raytrace/surfaces.frag from camera rays, or by a bake from an object's UV layout).
//   u_surface_position  xyz view-space point on its triangle; w 1 where there is one, else 0
//   u_surface_normal    xyz unit shading normal on the outgoing side; w the object's
//                       terminator offset cutoff (common/terminator.glsl)
//   u_surface_geometric xyz unit geometric normal on the outgoing side; w the largest
//                       |coordinate| of the triangle's corners (for offset_origin)
//   u_surface_lift      xyz Cycles' terminator lift vector for a full offset; w 0

uniform sampler2D u_surface_position;
uniform sampler2D u_surface_normal;
uniform sampler2D u_surface_geometric;
uniform sampler2D u_surface_lift;

struct Surface {
    bool valid;
    vec3 p, n, ng, lift;
    float offset_cutoff, magnitude;
};

Surface surface_at(ivec2 texel) {
    vec4 p = texelFetch(u_surface_position, texel, 0);
    vec4 n = texelFetch(u_surface_normal, texel, 0);
    vec4 ng = texelFetch(u_surface_geometric, texel, 0);
    Surface s;
    s.valid = p.w > 0.5;
    s.p = p.xyz; s.n = n.xyz; s.ng = ng.xyz;
    s.offset_cutoff = n.w; s.magnitude = ng.w;
    s.lift = texelFetch(u_surface_lift, texel, 0).xyz;
    return s;
}

// Where a ray towards l starts, as Cycles' shadow_ray_offset + self-intersection
// avoidance: lifted by the terminator offset, then stepped off the plane on the side
// the ray leaves to. A ray going below the geometric plane after a lift is meant to hit
// its own surface (Cycles does not skip self then), so it gets no step.
vec3 ray_origin(Surface s, vec3 l) {
    float amount = terminator_amount(s.n, s.ng, l, s.offset_cutoff);
    vec3 p = s.p + s.lift * amount;
    float side = dot(s.ng, l);
    if (amount > 0.0 && side < 0.0) return p;
    return offset_origin(p, side >= 0.0 ? s.ng : -s.ng, s.magnitude);
}
