// The camera ray's hit, found from what the G-buffer drew: one intersection test with
// the triangle drawn at this pixel instead of a walk through the grid
// (gi_layers/core/raytrace/drawn.py lays out the tables). The rasteriser covers a pixel
// exactly where its centre lies inside a triangle, which is where the ray hits it, so
// the two disagree only within rounding of an edge: the grid is walked where the test
// misses the drawn triangle, and at empty pixels beside a drawn one (past a silhouette);
// an empty pixel with nothing drawn around it has nothing to hit. Where the drawn
// triangle is hit, the hit stands: a nearer one within rounding (a pixel centre on a
// foreground edge, surfaces nearer each other than the depth test resolves) is the
// rasteriser's call, as in the G-buffer's own layers. Needs raytrace/grid.glsl.

uniform usampler2D u_drawn;            // G-buffer: (scene instance + 1, index in its mesh), 0 where none
uniform usampler2D u_drawn_instances;  // per scene instance: (grid instance or NO_INSTANCE, first entry)
uniform usampler2D u_drawn_triangles;  // per triangle of a flattened instance: its index in the grid

// The grid's triangle and instance (NO_INSTANCE: a flattened one) drawn at `pixel`;
// false where nothing was drawn or the grid does not hold it.
bool drawn_triangle(ivec2 pixel, out uint tri, out uint instance) {
    tri = NO_TRIANGLE; instance = NO_INSTANCE;
    uvec2 drawn = texelFetch(u_drawn, pixel, 0).rg;
    if (drawn.x == 0u) return false;
    uvec2 placed = texelFetch(u_drawn_instances, row_texel(drawn.x - 1u, DRAWN_ROW_BITS, 1, 0), 0).rg;
    if (placed.y == NO_TRIANGLE) return false;
    instance = placed.x;
    tri = instance != NO_INSTANCE ? placed.y + drawn.y
        : texelFetch(u_drawn_triangles, row_texel(placed.y + drawn.y, DRAWN_ROW_BITS, 1, 0), 0).r;
    return tri != NO_TRIANGLE;
}

// The hit in (tmin, tmax] on the drawn triangle, as grid_trace reports one (grid_hit_instance
// set). A flattened triangle is tested exactly as the walk tests it, from the same origin;
// an instance's in its object space from the ray's point at tmin, so that its coordinates
// stay of the mesh's size however far the instance lies (as trace_instance starts at the
// mesh's box).
bool hit_drawn(ivec2 pixel, vec3 o, vec3 d, float tmin, float tmax, out float t, out uint tri, out vec2 uv) {
    t = tmax; uv = vec2(0.0);
    uint instance;
    if (!drawn_triangle(pixel, tri, instance)) return false;
    grid_hit_instance = instance;
    // No visibility test: the G-buffer draws only what the camera sees.
    if (instance == NO_INSTANCE) return intersect_triangle(o, ray_shear(d), tri, tmin, tmax, t, uv);
    vec3 mo, md;
    to_object_space(instance, o, d, mo, md);
    float local_t;
    if (!intersect_triangle(mo + md * tmin, ray_shear(md), tri, 0.0, tmax - tmin, local_t, uv)) return false;
    t = tmin + local_t;
    return true;
}

bool drawn_at(ivec2 pixel) {
    return all(greaterThanEqual(pixel, ivec2(0))) && all(lessThan(pixel, textureSize(u_drawn, 0)))
        && texelFetch(u_drawn, pixel, 0).r != 0u;
}

// The camera ray's nearest hit in (tmin, tmax] through this fragment's pixel, as
// grid_trace(o, d, tmin, tmax, false, ...) reports it.
bool camera_hit(vec3 o, vec3 d, float tmin, float tmax, out float t, out uint tri, out vec2 uv) {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    if (hit_drawn(pixel, o, d, tmin, tmax, t, tri, uv)) return true;
    bool near_drawn = false;
    for (int y = -1; y <= 1; y++) {
        for (int x = -1; x <= 1; x++) near_drawn = near_drawn || drawn_at(pixel + ivec2(x, y));
    }
    return near_drawn && grid_trace(o, d, tmin, tmax, false, t, tri, uv);
}
