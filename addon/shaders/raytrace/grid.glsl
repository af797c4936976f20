// Ray tracing through the uniform grid built by addon/core/raytrace/grid.py.
//
// Data (all textures, so it runs on GLSL 4.1 without storage buffers):
//   u_grid_cells     usampler3D RG32UI: per cell (first reference, reference count)
//   u_grid_refs      usampler2D R32UI:  triangle indices grouped by cell, row-major,
//                    GRID_REF_ROW_BITS bits of index per row
//   u_tri_vertices   sampler2D RGBA32F: 3 texels per triangle (v0, v1, v2; view space),
//                    GRID_TRI_ROW_BITS bits of triangle index per row; v0.w holds the
//                    triangle's terminator offset cutoff
//   u_grid_lo, u_grid_cell, u_grid_dims: the grid's box and cells
//
// Stages, as in the lecture this project grew from: voxel precalculation (grid_enter:
// clip the ray to the grid's box, find the entry cell, or report the ray dead), the
// traverser (grid_step: a 3D DDA, Amanatides & Woo 1987, "A Fast Voxel Traversal
// Algorithm for Ray Tracing") and the intersector (grid_intersect_cell: every triangle
// referenced by the current cell, watertight). rt_stage_*.frag run the stages as
// separate passes over textures of ray states; grid_trace loops them in one shader.

uniform usampler3D u_grid_cells;
uniform usampler2D u_grid_refs;
uniform sampler2D u_tri_vertices;
uniform vec3 u_grid_lo;
uniform vec3 u_grid_cell;
uniform ivec3 u_grid_dims;

#define GRID_REF_ROW_BITS 12
#define GRID_TRI_ROW_BITS 10
#define GRID_INFINITY 3.0e38

// Ray states (the seed's): still traversing, waiting at a cell with triangles to test,
// missed the grid, hit something, left the grid without a hit.
#define RAY_ACTIVE 0
#define RAY_WAIT 1
#define RAY_DEAD 2
#define RAY_INACTIVE 3
#define RAY_OVERFLOW 4

// Ray visibility (Blender's Object ray visibility; VISIBLE_* in addon/core/scene.py):
// each triangle carries its object's bits in v1.w, and a ray skips triangles without
// the bit of its kind. Set grid_ray_mask before tracing: camera rays need CAMERA, AO
// and shadow rays SHADOW (as in Cycles, where AO rays are shadow rays), mirror rays
// GLOSSY, refracted rays TRANSMISSION. The default sees everything.
#define RAY_VISIBLE_CAMERA 1u
#define RAY_VISIBLE_SHADOW 2u
#define RAY_VISIBLE_DIFFUSE 4u
#define RAY_VISIBLE_GLOSSY 8u
#define RAY_VISIBLE_TRANSMISSION 16u
uint grid_ray_mask = 0xFFFFFFFFu;

vec4 triangle_texel(uint tri, int corner) {
    ivec2 texel = ivec2(int(tri & ((1u << GRID_TRI_ROW_BITS) - 1u)) * 3 + corner, int(tri >> GRID_TRI_ROW_BITS));
    return texelFetch(u_tri_vertices, texel, 0);
}

uint reference(uint index) {
    ivec2 texel = ivec2(int(index & ((1u << GRID_REF_ROW_BITS) - 1u)), int(index >> GRID_REF_ROW_BITS));
    return texelFetch(u_grid_refs, texel, 0).r;
}

// Watertight ray/triangle intersection (Woop, Benthin & Wald 2013, JCGT 2(1)): the ray
// is sheared onto +Z, so the edge functions of neighbouring triangles are computed from
// identical numbers and no ray slips through a shared edge. Precomputed once per ray.
struct RayShear {
    int kx, ky, kz;
    vec3 s;  // (Sx, Sy, Sz) of the paper
};

RayShear ray_shear(vec3 d) {
    vec3 a = abs(d);
    int kz = a.x > a.y ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0.0) { int t = kx; kx = ky; ky = t; }  // keep the winding
    RayShear r;
    r.kx = kx; r.ky = ky; r.kz = kz;
    r.s = vec3(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
    return r;
}

// Hit distance t in (tmin, tmax] and the barycentric weights of v1 and v2, or false.
// Both faces count: AO and shadows are blocked by back faces too, as in Cycles.
bool intersect_triangle(vec3 o, RayShear r, uint tri, float tmin, float tmax, out float t, out vec2 uv) {
    vec3 a = triangle_texel(tri, 0).xyz - o;
    vec4 b_and_visibility = triangle_texel(tri, 1);
    if ((uint(b_and_visibility.w) & grid_ray_mask) == 0u) return false;
    vec3 b = b_and_visibility.xyz - o;
    vec3 c = triangle_texel(tri, 2).xyz - o;
    float ax = a[r.kx] - r.s.x * a[r.kz], ay = a[r.ky] - r.s.y * a[r.kz];
    float bx = b[r.kx] - r.s.x * b[r.kz], by = b[r.ky] - r.s.y * b[r.kz];
    float cx = c[r.kx] - r.s.x * c[r.kz], cy = c[r.ky] - r.s.y * c[r.kz];
    float u = cx * by - cy * bx;
    float v = ax * cy - ay * cx;
    float w = bx * ay - by * ax;
    if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) return false;
    float det = u + v + w;
    if (det == 0.0) return false;
    float T = r.s.z * (u * a[r.kz] + v * b[r.kz] + w * c[r.kz]);
    t = T / det;
    if (!(t > tmin && t <= tmax)) return false;
    uv = vec2(v, w) / det;
    return true;
}

// Traversal state of one ray between stages.
struct GridRay {
    ivec3 cell;
    vec3 t_next;   // ray distance at which the next cell boundary on each axis is crossed
    float t_end;   // the ray's last distance inside the grid (and its tmax)
};

// Voxel precalculation: clip [tmin, tmax] to the grid's box (slabs, with axis-parallel
// rays handled without dividing by zero) and find the cell the ray starts in.
bool grid_enter(vec3 o, vec3 d, float tmin, float tmax, out GridRay g) {
    vec3 hi = u_grid_lo + u_grid_cell * vec3(u_grid_dims);
    float t0 = tmin, t1 = tmax;
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0) {
            if (o[i] < u_grid_lo[i] || o[i] > hi[i]) return false;
        } else {
            float ta = (u_grid_lo[i] - o[i]) / d[i], tb = (hi[i] - o[i]) / d[i];
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        }
    }
    if (t0 > t1) return false;
    vec3 p = o + d * t0;
    g.cell = clamp(ivec3(floor((p - u_grid_lo) / u_grid_cell)), ivec3(0), u_grid_dims - 1);
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0) {
            g.t_next[i] = GRID_INFINITY;
        } else {
            float boundary = u_grid_lo[i] + u_grid_cell[i] * float(g.cell[i] + (d[i] > 0.0 ? 1 : 0));
            g.t_next[i] = (boundary - o[i]) / d[i];
        }
    }
    g.t_end = t1;
    return true;
}

float cell_exit(GridRay g) {
    return min(min(g.t_next.x, g.t_next.y), g.t_next.z);
}

// The traverser: move to the neighbouring cell through the nearest boundary; false when
// that leaves the grid or the ray's range.
bool grid_step(vec3 d, inout GridRay g) {
    float t = cell_exit(g);
    if (t > g.t_end) return false;
    int axis = g.t_next.x <= g.t_next.y ? (g.t_next.x <= g.t_next.z ? 0 : 2) : (g.t_next.y <= g.t_next.z ? 1 : 2);
    int step = d[axis] > 0.0 ? 1 : -1;
    g.cell[axis] += step;
    if (g.cell[axis] < 0 || g.cell[axis] >= u_grid_dims[axis]) return false;
    g.t_next[axis] += u_grid_cell[axis] / abs(d[axis]);
    return true;
}

// The intersector: test the current cell's triangles, keeping the nearest hit found so
// far in (best_t, best_tri, best_uv). With any_hit the first hit ends the search.
// Returns true when the search is over: a hit inside this cell (a hit beyond the cell's
// exit may be beaten by a triangle of a later cell, so it waits until the ray gets there).
bool grid_intersect_cell(vec3 o, RayShear r, float tmin, bool any_hit, GridRay g,
                         inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    uvec2 range = texelFetch(u_grid_cells, g.cell, 0).rg;
    for (uint k = range.x; k < range.x + range.y; k++) {
        uint tri = reference(k);
        float t; vec2 uv;
        if (intersect_triangle(o, r, tri, tmin, best_t, t, uv)) {
            best_t = t; best_tri = tri; best_uv = uv;
            if (any_hit) return true;
        }
    }
    return best_tri != 0xFFFFFFFFu && best_t <= cell_exit(g);
}

// The whole loop in one shader. Returns true on a hit with t in (tmin, tmax].
bool grid_trace(vec3 o, vec3 d, float tmin, float tmax, bool any_hit, out float t, out uint tri, out vec2 uv) {
    t = tmax; tri = 0xFFFFFFFFu; uv = vec2(0.0);
    GridRay g;
    if (!grid_enter(o, d, tmin, tmax, g)) return false;
    RayShear r = ray_shear(d);
    int cells = u_grid_dims.x + u_grid_dims.y + u_grid_dims.z + 3;  // a ray crosses at most this many
    for (int i = 0; i < cells; i++) {
        if (grid_intersect_cell(o, r, tmin, any_hit, g, t, tri, uv)) return true;
        if (!grid_step(d, g)) break;
    }
    return tri != 0xFFFFFFFFu;
}
