#version 410 core
// Trace one caller-given ray per texel (origins and ranges from textures): the tracer
// on its own, for tests against exact answers and for the benchmark against Embree.

#include "raytrace/grid.glsl"

uniform sampler2D u_ray_origin;     // xyz origin, w tmin
uniform sampler2D u_ray_direction;  // xyz direction, w tmax
uniform bool u_any_hit;
uniform uint u_ray_mask;  // the VISIBLE_* bits the rays see (all: every object)

layout(location = 0) out vec4 out_hit;  // t (tmax on a miss), barycentrics of v1 and v2, 1 on a hit
layout(location = 1) out uvec2 out_triangle;  // triangle (NO_TRIANGLE on a miss), instance (NO_INSTANCE: none)

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    grid_ray_mask = u_ray_mask;
    vec4 o = texelFetch(u_ray_origin, texel, 0);
    vec4 d = texelFetch(u_ray_direction, texel, 0);
    float t; uint tri; vec2 uv;
    bool hit = grid_trace(o.xyz, d.xyz, o.w, d.w, u_any_hit, t, tri, uv);
    out_hit = vec4(hit ? t : d.w, uv, hit ? 1.0 : 0.0);
    out_triangle = hit ? uvec2(tri, grid_hit_instance) : uvec2(NO_TRIANGLE, NO_INSTANCE);
}
