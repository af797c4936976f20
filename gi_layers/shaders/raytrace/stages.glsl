// Ray state between the passes of the staged traversal (rt_stage_*.frag,
// gi_layers/core/raytrace/staged.py): one texel per ray in three textures, written as
// multiple render targets and ping-ponged between two framebuffers (a pass never reads
// the texture it writes). Needs raytrace/grid.glsl (GridRay, RAY_* states) first.
//   attachment 0  RGBA32F   t_next.xyz, t_end   (the traverser's DDA state)
//   attachment 1  RGBA32F   best t, barycentric u, v, the instance walked to the ray's end (-1: none)
//   attachment 2  RGBA32UI  cell (x | y << 10 | z << 20), state, best triangle, its instance
// The cell packs in 30 bits because grid.py caps each axis at 1024 cells.
//
// The rays themselves (ray generation: camera or surface points, made by the caller)
// are two constant textures: u_ray_origin (xyz, w tmin) and u_ray_direction (xyz, w tmax).

uniform sampler2D u_ray_origin;
uniform sampler2D u_ray_direction;
uniform sampler2D u_state_dda;
uniform sampler2D u_state_hit;
uniform usampler2D u_state_info;

layout(location = 0) out vec4 out_dda;
layout(location = 1) out vec4 out_hit;
layout(location = 2) out uvec4 out_info;

struct StagedRay {
    GridRay g;
    uint state;
    float best_t;
    vec2 best_uv;
    uint best_tri;
    uint best_instance;  // grid_hit_instance between passes
    uint walked_instance;  // grid_walked_instance between passes
};

uint pack_cell(ivec3 c) {
    return uint(c.x) | (uint(c.y) << 10) | (uint(c.z) << 20);
}

ivec3 unpack_cell(uint p) {
    return unpack_10_10_10(p);
}

StagedRay load_ray(ivec2 texel) {
    vec4 dda = texelFetch(u_state_dda, texel, 0);
    vec4 hit = texelFetch(u_state_hit, texel, 0);
    uvec4 info = texelFetch(u_state_info, texel, 0);
    StagedRay r;
    r.g.cell = unpack_cell(info.x);
    r.g.t_next = dda.xyz;
    r.g.t_end = dda.w;
    r.state = info.y;
    r.best_t = hit.x;
    r.best_uv = hit.yz;
    r.best_tri = info.z;
    r.best_instance = info.w;
    r.walked_instance = hit.w < 0.0 ? NO_INSTANCE : uint(hit.w);
    return r;
}

void store_ray(StagedRay r) {
    out_dda = vec4(r.g.t_next, r.g.t_end);
    out_hit = vec4(r.best_t, r.best_uv, r.walked_instance == NO_INSTANCE ? -1.0 : float(r.walked_instance));
    out_info = uvec4(pack_cell(r.g.cell), r.state, r.best_tri, r.best_instance);
}
