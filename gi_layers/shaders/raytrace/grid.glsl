// Ray tracing through the two-level grid built by gi_layers/core/raytrace/grid.py.
//
// Data (all textures, so it runs on GLSL 4.1 without storage buffers):
//   u_grid_cells     usampler3D RGBA32UI: per top cell (first leaf, leaf cells per axis
//                    packed x | y << 10 | z << 20 or 0 without a leaf grid, first and
//                    count of its large triangles' references)
//   u_grid_leaf_boxes sampler3D RGBA32F: per top cell (x, y, z), the corner of its leaf
//                    grid at (2x, y, z) and its leaf cell size at (2x + 1, y, z)
//   u_grid_leaves    usampler2D RG32UI: per leaf (first reference, reference count),
//                    row-major, GRID_LEAF_ROW_BITS bits of leaf index per row
//   u_grid_refs      usampler2D R32UI:  triangle indices grouped by leaf, then each
//                    top cell's large list (its large triangles, then its instances as
//                    INSTANCE_REFERENCE | instance); row-major, GRID_REF_ROW_BITS bits of
//                    index per row
//   u_tri_vertices   sampler2D RGBA32F: 3 texels per triangle (v0, v1, v2; view space),
//                    GRID_TRI_ROW_BITS bits of triangle index per row; v0.w holds the
//                    triangle's terminator offset cutoff
//   u_grid_lo, u_grid_cell, u_grid_dims: the top grid's box and cells
//   u_instances      usampler2D RGBA32UI: INSTANCE_TEXELS per instance (see Instance)
//   u_meshes         usampler2D RGBA32UI: MESH_TEXELS per instanced mesh: its grid's
//                    corner (float bits) and first top cell; cell size and packed dims
//   u_mesh_cells     usampler2D RGBA32UI: MESH_CELL_TEXELS per mesh top cell: as in
//                    u_grid_cells, then its leaf grid's corner and cell size (float bits)
// An instanced mesh's leaves, references and triangles (object space) sit in the same
// textures as the world's, after them.
//
// Stages, as in the lecture this project grew from: voxel precalculation (grid_enter:
// clip the ray to the grid's box, find the entry cell, or report the ray dead), the
// traverser (grid_step: a 3D DDA, Amanatides & Woo 1987, "A Fast Voxel Traversal
// Algorithm for Ray Tracing", over the top cells) and the intersector
// (grid_intersect_cell: the same DDA through the top cell's leaf grid, testing every
// triangle of each leaf it crosses, watertight). rt_stage_*.frag run the stages as
// separate passes over textures of ray states; grid_trace loops them in one shader.
// An instance in a top cell's large list is traced by trace_instance: the ray is moved
// into the instance's object space and walks the mesh's own two-level grid there.

uniform usampler3D u_grid_cells;
uniform sampler3D u_grid_leaf_boxes;
uniform usampler2D u_grid_leaves;
uniform usampler2D u_grid_refs;
uniform sampler2D u_tri_vertices;
uniform vec3 u_grid_lo;
uniform vec3 u_grid_cell;
uniform ivec3 u_grid_dims;
uniform usampler2D u_instances;
uniform usampler2D u_meshes;
uniform usampler2D u_mesh_cells;

// GRID_*_ROW_BITS (rows of the data textures), NO_TRIANGLE, the ray states RAY_ACTIVE,
// RAY_WAIT, RAY_DEAD, RAY_INACTIVE, RAY_OVERFLOW and the RAY_VISIBLE_* bits are defined in
// gi_layers/core/gpu_layout.py and injected into every program.
#define GRID_INFINITY 3.0e38
#define GRID_EPSILON 1.1920929e-7  // float32's machine epsilon

// Ray visibility (Blender's Object ray visibility; VISIBLE_* in gi_layers/core/scene.py):
// each triangle carries its object's bits in v1.w, and a ray skips triangles without
// the bit of its kind. Set grid_ray_mask before tracing: camera rays need CAMERA, AO
// and shadow rays SHADOW (as in Cycles, where AO rays are shadow rays), mirror rays
// GLOSSY, refracted rays TRANSMISSION. The default sees everything.
uint grid_ray_mask = 0xFFFFFFFFu;
// The instance of the best hit so far (NO_INSTANCE: a world-space triangle), kept
// beside the hit's triangle by every function that updates the hit.
uint grid_hit_instance = NO_INSTANCE;
// The instance this ray has walked to its end (NO_INSTANCE: none), so later top cells
// listing it skip it (intersect_large_list). The staged traversal keeps it between
// passes as a float (stages.glsl), exact below GRID_WALKED_LIMIT; instances above
// that are walked cell by cell, in both modes alike.
uint grid_walked_instance = NO_INSTANCE;
#define GRID_WALKED_LIMIT 16777216u

// Texel k of item `index` in a texture of rows holding 2^row_bits items of `per` texels
// each (gi_layers/core/raytrace/gpu.py lays the data textures out so).
ivec2 row_texel(uint index, int row_bits, int per, int k) {
    return ivec2(int(index & ((1u << row_bits) - 1u)) * per + k, int(index >> row_bits));
}

// Three ints below 1024 in one uint: x | y << 10 | z << 20.
ivec3 unpack_10_10_10(uint p) {
    return ivec3(int(p & 1023u), int((p >> 10) & 1023u), int(p >> 20));
}

vec4 triangle_texel(uint tri, int corner) {
    return texelFetch(u_tri_vertices, row_texel(tri, GRID_TRI_ROW_BITS, 3, corner), 0);
}

uint reference(uint index) {
    return texelFetch(u_grid_refs, row_texel(index, GRID_REF_ROW_BITS, 1, 0), 0).r;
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

// Traversal state of one ray in one grid (the top grid between stages, or a leaf grid
// inside the intersector).
struct GridRay {
    ivec3 cell;
    vec3 t_next;   // ray distance at which the next cell boundary on each axis is crossed
    float t_end;   // the ray's last distance inside the grid (and its tmax)
};

// The part (t0, t1) of [tmin, tmax] inside the box lo..hi (slabs; an axis-parallel ray
// is inside or outside a slab without dividing by zero), or false when there is none.
bool box_clip(vec3 o, vec3 d, float tmin, float tmax, vec3 lo, vec3 hi, out float t0, out float t1) {
    t0 = tmin; t1 = tmax;
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0) {
            if (o[i] < lo[i] || o[i] > hi[i]) return false;
        } else {
            float ta = (lo[i] - o[i]) / d[i], tb = (hi[i] - o[i]) / d[i];
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        }
    }
    return t0 <= t1;
}

// Voxel precalculation for a grid of `dims` cells of size `cell` from corner `lo`:
// clip [tmin, tmax] to its box and find the cell the ray starts in.
bool dda_enter(vec3 o, vec3 d, float tmin, float tmax, vec3 lo, vec3 cell, ivec3 dims, out GridRay g) {
    float t0, t1;
    if (!box_clip(o, d, tmin, tmax, lo, lo + cell * vec3(dims), t0, t1)) return false;
    vec3 p = o + d * t0;
    g.cell = clamp(ivec3(floor((p - lo) / cell)), ivec3(0), dims - 1);
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0) {
            g.t_next[i] = GRID_INFINITY;
        } else {
            float boundary = lo[i] + cell[i] * float(g.cell[i] + (d[i] > 0.0 ? 1 : 0));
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
bool dda_step(vec3 d, vec3 cell, ivec3 dims, inout GridRay g) {
    float t = cell_exit(g);
    if (t > g.t_end) return false;
    int axis = g.t_next.x <= g.t_next.y ? (g.t_next.x <= g.t_next.z ? 0 : 2) : (g.t_next.y <= g.t_next.z ? 1 : 2);
    int step = d[axis] > 0.0 ? 1 : -1;
    g.cell[axis] += step;
    if (g.cell[axis] < 0 || g.cell[axis] >= dims[axis]) return false;
    g.t_next[axis] += cell[axis] / abs(d[axis]);
    return true;
}

bool grid_enter(vec3 o, vec3 d, float tmin, float tmax, out GridRay g) {
    return dda_enter(o, d, tmin, tmax, u_grid_lo, u_grid_cell, u_grid_dims, g);
}

bool grid_step(vec3 d, inout GridRay g) {
    return dda_step(d, u_grid_cell, u_grid_dims, g);
}

bool top_cell_occupied(ivec3 cell) {
    uvec4 top = texelFetch(u_grid_cells, cell, 0);
    return top.y != 0u || top.w != 0u;
}

// The triangles of references [first, first + count), keeping the nearest hit so far
// in (best_t, best_tri, best_uv). True when any_hit and something was hit.
bool intersect_references(vec3 o, RayShear r, float tmin, bool any_hit, uint first, uint count, uint instance,
                          inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    for (uint k = first; k < first + count; k++) {
        uint tri = reference(k);
        float t; vec2 uv;
        if (intersect_triangle(o, r, tri, tmin, best_t, t, uv)) {
            best_t = t; best_tri = tri; best_uv = uv; grid_hit_instance = instance;
            if (any_hit) return true;
        }
    }
    return false;
}

uvec2 leaf_references(uint leaf) {
    return texelFetch(u_grid_leaves, row_texel(leaf, GRID_LEAF_ROW_BITS, 1, 0), 0).rg;
}

// The walk through one top cell's leaf grid (the same DDA, over the part of the ray
// inside the top cell and before the best hit so far), testing each leaf's triangles.
// True when the search is over: a hit inside the leaf being tested (a hit beyond a
// leaf's exit may be beaten by a triangle of a later leaf, and one beyond the top
// cell's exit by a later top cell, so it waits until the ray gets there), or with
// any_hit, any hit. A thin leaf grid may reach a little beyond its top cell, into space
// another top cell answers for: no hit is final past the top cell's exit.
bool walk_leaves(vec3 o, vec3 d, RayShear r, float tmin, bool any_hit, uvec4 top, vec3 leaf_lo, vec3 leaf_cell,
                 float top_exit, float t_end, uint instance, inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    ivec3 leaf_dims = unpack_10_10_10(top.y);
    GridRay leaf;
    if (!dda_enter(o, d, tmin, min(min(top_exit, t_end), best_t), leaf_lo, leaf_cell, leaf_dims, leaf)) return false;
    int most = leaf_dims.x + leaf_dims.y + leaf_dims.z + 3;  // a ray crosses at most this many leaves
    for (int i = 0; i < most; i++) {
        uint index = top.x + uint(leaf.cell.x + leaf_dims.x * (leaf.cell.y + leaf_dims.y * leaf.cell.z));
        uvec2 range = leaf_references(index);
        if (intersect_references(o, r, tmin, any_hit, range.x, range.y, instance, best_t, best_tri, best_uv)) return true;
        if (best_tri != NO_TRIANGLE && best_t <= min(cell_exit(leaf), top_exit)) return true;
        if (!dda_step(d, leaf_cell, leaf_dims, leaf)) break;
    }
    return false;
}

// What shading a hit on an instance needs of it (gpu.py's instance_records writes the
// record, all from its float64 camera-relative matrix, rounded once): inverse_linear,
// the rows of the inverse of its linear part; to_view, the rows of the 3x4 object ->
// view map; flags, the VISIBLE_* bits, | INSTANCE_MIRRORED when the map reverses
// orientation. Texels 3 and 4 hold its translation in two float32s (to_object_space),
// texel 8's x and w its mesh and scene instance (trace_instance, instance_meta).
struct Instance {
    vec3 inverse_linear[3];
    vec4 to_view[3];
    uint flags;
    float offset_cutoff;
};

uvec4 instance_texel(uint k, int i) {
    return texelFetch(u_instances, row_texel(k, INSTANCE_ROW_BITS, INSTANCE_TEXELS, i), 0);
}

uvec4 instance_meta(uint k) {
    return instance_texel(k, 8);
}

// The object-space ray: R^-1 ((o - t_high) - t_low). Both o and t lie far from the camera
// when the instance does; their difference keeps its digits only when taken first.
void to_object_space(uint k, vec3 o, vec3 d, out vec3 mo, out vec3 md) {
    vec3 inverse_linear[3];
    for (int i = 0; i < 3; i++) inverse_linear[i] = uintBitsToFloat(instance_texel(k, i).xyz);
    vec3 local = (o - uintBitsToFloat(instance_texel(k, 3).xyz)) - uintBitsToFloat(instance_texel(k, 4).xyz);
    mo = vec3(dot(inverse_linear[0], local), dot(inverse_linear[1], local), dot(inverse_linear[2], local));
    md = vec3(dot(inverse_linear[0], d), dot(inverse_linear[1], d), dot(inverse_linear[2], d));
}

Instance load_instance(uint k) {
    Instance inst;
    for (int i = 0; i < 3; i++) {
        inst.inverse_linear[i] = uintBitsToFloat(instance_texel(k, i).xyz);
        inst.to_view[i] = uintBitsToFloat(instance_texel(k, 5 + i));
    }
    uvec4 meta = instance_meta(k);
    inst.flags = meta.y; inst.offset_cutoff = uintBitsToFloat(meta.z);
    return inst;
}

vec3 affine_point(vec4 rows[3], vec3 p) {
    return vec3(dot(rows[0].xyz, p) + rows[0].w, dot(rows[1].xyz, p) + rows[1].w, dot(rows[2].xyz, p) + rows[2].w);
}


// The instance's ray: traced through its mesh's grid in object space, over the part of
// (from, tmax] before the best hit so far (hits count down to tmin: a triangle crossing
// `from` is hit wherever it is hit). The walk starts where that part enters the mesh's
// box, so object-space coordinates stay of the mesh's size however far away the ray
// began (grid.py sizes the cells' float32 slack for that); distances are kept relative
// to that entry and turned back into the ray's t. True on a hit in this instance (the
// best hit is then updated and grid_hit_instance is k).
bool trace_instance(uint k, vec3 o, vec3 d, float tmin, float from, float tmax, bool any_hit,
                    inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    uvec4 meta = instance_meta(k);
    if ((meta.y & grid_ray_mask & ~INSTANCE_MIRRORED) == 0u) return false;
    vec3 mo, md;
    to_object_space(k, o, d, mo, md);
    uvec4 h0 = texelFetch(u_meshes, row_texel(meta.x, MESH_ROW_BITS, MESH_TEXELS, 0), 0);
    uvec4 h1 = texelFetch(u_meshes, row_texel(meta.x, MESH_ROW_BITS, MESH_TEXELS, 1), 0);
    vec3 lo = uintBitsToFloat(h0.xyz), cell = uintBitsToFloat(h1.xyz);
    ivec3 dims = unpack_10_10_10(h1.w) + 1;
    float t0, t1;
    if (!box_clip(mo, md, max(tmin, from), min(tmax, best_t), lo, lo + cell * vec3(dims), t0, t1)) return false;
    uint previous_instance = grid_hit_instance;
    vec3 so = mo + md * t0;
    float start = tmin - t0, entry_best = best_t - t0;
    float local_t = entry_best; uint local_tri = best_tri; vec2 local_uv = best_uv;
    GridRay g;
    if (!dda_enter(so, md, start, t1 - t0, lo, cell, dims, g)) return false;
    RayShear r = ray_shear(md);
    int most = dims.x + dims.y + dims.z + 3;
    for (int i = 0; i < most; i++) {
        uint index = h0.w + uint(g.cell.x + dims.x * (g.cell.y + dims.y * g.cell.z));
        uvec4 top = texelFetch(u_mesh_cells, row_texel(index, MESH_ROW_BITS, MESH_CELL_TEXELS, 0), 0);
        if (top.y != 0u || top.w != 0u) {
            float top_exit = cell_exit(g);
            if (intersect_references(so, r, start, any_hit, top.z, top.w, k, local_t, local_tri, local_uv)) break;
            if (top.y != 0u) {
                vec3 leaf_lo = uintBitsToFloat(texelFetch(u_mesh_cells, row_texel(index, MESH_ROW_BITS, MESH_CELL_TEXELS, 1), 0).xyz);
                vec3 leaf_cell = uintBitsToFloat(texelFetch(u_mesh_cells, row_texel(index, MESH_ROW_BITS, MESH_CELL_TEXELS, 2), 0).xyz);
                if (walk_leaves(so, md, r, start, any_hit, top, leaf_lo, leaf_cell, top_exit, g.t_end, k,
                                local_t, local_tri, local_uv)) break;
            }
            if (local_tri != NO_TRIANGLE && local_t <= top_exit) break;  // no later cell of this mesh can beat it
        }
        if (!dda_step(md, cell, dims, g)) break;
    }
    if (local_t == entry_best && local_tri == best_tri) {
        grid_hit_instance = previous_instance;  // nothing better here: the best hit keeps its instance
        return false;
    }
    best_t = local_t + t0; best_tri = local_tri; best_uv = local_uv;
    return true;
}

// The ray distance at which it entered its current cell: the last boundary it crossed,
// one cell's crossing before the next on each axis it moves along.
float cell_entry(GridRay g, vec3 d, vec3 cell) {
    float t = -GRID_INFINITY;
    for (int i = 0; i < 3; i++) {
        if (d[i] != 0.0) t = max(t, g.t_next[i] - cell[i] / abs(d[i]));
    }
    return t;
}

// Where an instance's walk starts in the current top cell: its entry, less a margin of
// float32 steps (the walk in the cell before ended where the DDA's sum said, which this
// difference recomputes only to rounding). The cells before it that list the instance
// too have walked it up to here.
float instance_walk_start(GridRay g, vec3 d) {
    float entry = cell_entry(g, d, u_grid_cell);
    return entry - 8.0 * GRID_EPSILON * max(abs(entry), abs(cell_exit(g)));
}

// A world top cell's large list: large triangles, and instances (INSTANCE_REFERENCE),
// each walked over the ray's part inside the cell, up to tmax. The only instance of a
// list is walked to the ray's end instead: a large mesh spans many top cells, and
// entering it again in each (its matrix, box and grids) would cost more than its
// triangles. The hits found beyond the cell are exact for that instance, and a later
// cell's geometry nearer than them still replaces them, so the nearest hit is the
// same; the later cells listing it then skip it (grid_walked_instance).
bool intersect_large_list(vec3 o, vec3 d, RayShear r, float tmin, bool any_hit, uint first, uint count, GridRay g,
                          float tmax, inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    float from = -GRID_INFINITY;  // set at the first instance walked: most lists hold triangles alone
    bool earlier = false;  // an instance came before in this list
    for (uint k = first; k < first + count; k++) {
        uint ref = reference(k);
        if ((ref & INSTANCE_REFERENCE) != 0u) {
            uint instance = ref & ~INSTANCE_REFERENCE;
            bool only = !earlier && k == first + count - 1;  // instances come last in a list
            earlier = true;
            if (instance == grid_walked_instance) continue;
            if (from == -GRID_INFINITY) from = instance_walk_start(g, d);
            bool to_end = only && instance < GRID_WALKED_LIMIT;
            if (to_end) grid_walked_instance = instance;
            if (trace_instance(instance, o, d, tmin, from, to_end ? g.t_end : tmax, any_hit,
                               best_t, best_tri, best_uv) && any_hit) return true;
            continue;
        }
        float t; vec2 uv;
        if (intersect_triangle(o, r, ref, tmin, best_t, t, uv)) {
            best_t = t; best_tri = ref; best_uv = uv; grid_hit_instance = NO_INSTANCE;
            if (any_hit) return true;
        }
    }
    return false;
}

// The intersector: test the current top cell's large list (large triangles and
// instances, each over the ray's part inside the cell), then walk its leaf grid, if it
// has one. With any_hit the first hit ends the search. Returns true when the search is
// over (walk_leaves says when a hit is final).
bool grid_intersect_cell(vec3 o, vec3 d, RayShear r, float tmin, bool any_hit, GridRay g,
                         inout float best_t, inout uint best_tri, inout vec2 best_uv) {
    uvec4 top = texelFetch(u_grid_cells, g.cell, 0);
    float top_exit = cell_exit(g);
    if (intersect_large_list(o, d, r, tmin, any_hit, top.z, top.w, g, min(top_exit, g.t_end),
                             best_t, best_tri, best_uv)) return true;
    if (top.y != 0u) {
        ivec3 box = ivec3(2 * g.cell.x, g.cell.yz);
        vec3 leaf_lo = texelFetch(u_grid_leaf_boxes, box, 0).xyz;
        vec3 leaf_cell = texelFetch(u_grid_leaf_boxes, box + ivec3(1, 0, 0), 0).xyz;
        if (walk_leaves(o, d, r, tmin, any_hit, top, leaf_lo, leaf_cell, top_exit, g.t_end, NO_INSTANCE,
                        best_t, best_tri, best_uv)) return true;
    }
    return best_tri != NO_TRIANGLE && best_t <= top_exit;
}

// The whole loop in one shader. Returns true on a hit with t in (tmin, tmax].
bool grid_trace(vec3 o, vec3 d, float tmin, float tmax, bool any_hit, out float t, out uint tri, out vec2 uv) {
    t = tmax; tri = NO_TRIANGLE; uv = vec2(0.0); grid_hit_instance = NO_INSTANCE; grid_walked_instance = NO_INSTANCE;
    GridRay g;
    if (!grid_enter(o, d, tmin, tmax, g)) return false;
    RayShear r = ray_shear(d);
    int cells = u_grid_dims.x + u_grid_dims.y + u_grid_dims.z + 3;  // a ray crosses at most this many
    for (int i = 0; i < cells; i++) {
        if (grid_intersect_cell(o, d, r, tmin, any_hit, g, t, tri, uv)) return true;
        if (!grid_step(d, g)) break;
    }
    return tri != NO_TRIANGLE;
}
