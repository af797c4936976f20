"""The two-level-grid ray tracer on stiff cases, each against an answer computed here.

Expected answers come from a float64 brute-force intersector written in this file
(Möller & Trumbore 1997: a different algorithm from the shader's watertight test, so a
shared bug cannot hide) or from geometry worked out by hand. Where float32 (GPU) and
float64 (here) may honestly disagree, a ray whose answer sits within a hair of a
triangle edge or of a second hit is left out of the exact comparison, and each test
asserts that most rays remain, so it cannot pass by excluding everything.

Every tracing test runs both traversal modes: the single-pass shader and the staged
passes must agree with the brute force and, ray for ray, with each other.
"""

import numpy as np
import pytest

from gi_layers.core import gl
from gi_layers.core.camera import Camera
from gi_layers.core.raytrace import grid as grid_module
from gi_layers.core.gpu_layout import NO_TRIANGLE
from gi_layers.core.raytrace.gpu import GridTextures, trace_rays
from gi_layers.core.raytrace.grid import GridMemoryError, build, radix_argsort
from gi_layers.core.raytrace.triangles import Triangles, flatten
from gi_layers.core.scene import SceneArrays
from synthetic import aligned_box, geodesic_sphere, translation

MODES = ("single", "staged")
EDGE_MARGIN = 1e-4  # barycentric distance from an edge below which float32 may decide either way
#                    (plus a distance-over-size term, see brute_force)
T_TOLERANCE = 2e-5  # relative error of a float32 hit distance


def release(textures: GridTextures) -> None:
    with gl.current():
        textures.release()


def soup(vertices) -> Triangles:
    v = np.asarray(vertices, np.float32).reshape(-1, 3, 3)
    return Triangles(v, np.zeros_like(v), np.zeros(v.shape[0], np.float32))


def upload(tris: Triangles, density: float = 2.0) -> GridTextures:
    return GridTextures.upload(build(tris, density))


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def brute_force(vertices, origins, directions, tmin=0.0, tmax=np.inf):
    """Every ray against every triangle in float64 (Möller & Trumbore 1997).

    Returns the nearest hit's (t, triangle, robust, tolerance): ``tolerance`` is what
    float32 allows its t: relative 2e-5, plus a few float32 steps of the coordinates
    divided by the cosine between ray and triangle (a grazing hit slides along the
    ray). ``robust`` is False where another
    triangle comes within ``EDGE_MARGIN`` (barycentric) of being hit in front of the
    answer, or the answer itself lies that close to its triangle's edge, or a second
    hit lies within float32 resolution of the first: rays float32 may decide otherwise.
    """
    v = np.asarray(vertices, np.float64)
    o = np.asarray(origins, np.float64)
    d = np.asarray(directions, np.float64)
    n = o.shape[0]
    tmin = np.broadcast_to(np.asarray(tmin, np.float64), (n,))
    tmax = np.broadcast_to(np.asarray(tmax, np.float64), (n,))
    best_t = np.full(n, np.inf)
    best_tri = np.full(n, NO_TRIANGLE, np.uint32)
    near_t = np.full(n, np.inf)  # nearest "almost hit": within the margin of an edge, inside or out
    second_t = np.full(n, np.inf)
    cosine = np.ones(n)
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    # The shader's edge functions are computed from float32 corners relative to the
    # origin: their error, in barycentric units, grows with distance over triangle size.
    size = np.sqrt(np.linalg.norm(np.cross(e1, e2), axis=-1))
    eps32 = float(np.finfo(np.float32).eps)
    chunk = max(1, 2_000_000 // max(1, v.shape[0]))
    for s in range(0, n, chunk):
        oo, dd = o[s:s + chunk, None, :], d[s:s + chunk, None, :]
        p = np.cross(dd, e2[None])
        det = (e1[None] * p).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = oo - v[None, :, 0]
            u = (tv * p).sum(-1) * inv
            q = np.cross(tv, e1[None])
            w = (dd * q).sum(-1) * inv
            t = (e2[None] * q).sum(-1) * inv
            margin = np.minimum(np.minimum(u, w), 1.0 - u - w)  # NaN for rays in a triangle's plane
        in_range = (t > tmin[s:s + chunk, None]) & (t <= tmax[s:s + chunk, None]) & np.isfinite(t)
        hit = in_range & (margin >= 0)
        distance = np.abs(t) * np.linalg.norm(dd, axis=-1) + np.linalg.norm(v[None, :, 0] - oo, axis=-1)
        close = in_range & (np.abs(margin) < EDGE_MARGIN + 16 * eps32 * distance / size[None])
        th = np.where(hit, t, np.inf)
        order = np.argsort(th, axis=1)
        rows = np.arange(th.shape[0])
        first = th[rows, order[:, 0]]
        best_t[s:s + chunk] = first
        best_tri[s:s + chunk] = np.where(np.isfinite(first), order[:, 0], NO_TRIANGLE)
        normal = np.cross(e1, e2)[order[:, 0]]
        cosine[s:s + chunk] = np.abs((normal * dd[:, 0]).sum(-1)) / (
            np.linalg.norm(normal, axis=-1) * np.linalg.norm(dd[:, 0], axis=-1))
        if th.shape[1] > 1:
            second_t[s:s + chunk] = th[rows, order[:, 1]]
        near_t[s:s + chunk] = np.where(close, t, np.inf).min(axis=1)
    near_first = np.isfinite(near_t) & (near_t <= best_t * (1 + T_TOLERANCE) + 1e-30)
    with np.errstate(invalid="ignore"):
        close_second = np.isfinite(second_t) & (second_t - best_t <= T_TOLERANCE * np.abs(best_t))
    ambiguous = near_first | close_second
    magnitude = np.abs(o).max(1) + np.where(np.isfinite(best_t), best_t, 0) * np.linalg.norm(d, axis=1)
    tolerance = T_TOLERANCE * np.abs(best_t) + 16 * eps32 * magnitude / (np.maximum(cosine, 1e-3) * np.linalg.norm(d, axis=1))
    return best_t, best_tri, ~ambiguous, tolerance


def assert_matches(hits, expected, min_robust=0.9, label=""):
    t, tri, robust, tolerance = expected
    share = robust.mean()
    assert share >= min_robust, f"{label}: only {share:.1%} of rays are unambiguous: the test checks too little"
    r = robust
    wrong = np.flatnonzero(r & (hits.triangle != tri))
    assert wrong.size == 0, f"{label}: {wrong.size} rays hit another triangle, e.g. ray {wrong[:5]}: " \
        f"got {hits.triangle[wrong[:5]]}, expected {tri[wrong[:5]]}"
    found = r & (tri != NO_TRIANGLE)
    error = np.abs(hits.t.astype(np.float64) - t)
    bad = np.flatnonzero(found & ~(error <= tolerance))
    assert bad.size == 0, f"{label}: {bad.size} hit distances off, e.g. rays {bad[:5]}: got {hits.t[bad[:5]]}, " \
        f"expected {t[bad[:5]]} within {tolerance[bad[:5]]}"


def trace_both(textures, o, d, tmin=0.0, tmax=np.inf, any_hit=False):
    """Both modes; they must agree ray for ray, bit for bit."""
    single = trace_rays(textures, o, d, tmin, tmax, any_hit, mode="single")
    staged = trace_rays(textures, o, d, tmin, tmax, any_hit, mode="staged")
    np.testing.assert_array_equal(single.triangle, staged.triangle)
    np.testing.assert_array_equal(single.t, staged.t)
    np.testing.assert_array_equal(single.uv, staged.uv)
    return single


def random_soup(rng, count, spread=1.0, size=0.15):
    centres = rng.uniform(-spread, spread, (count, 1, 3))
    return soup(centres + rng.normal(0, size, (count, 3, 3)))


def random_rays(rng, count, box=1.5):
    return rng.uniform(-box, box, (count, 3)).astype(np.float32), unit(rng.normal(size=(count, 3))).astype(np.float32)


# -- random soups ----------------------------------------------------------------------

@pytest.mark.parametrize("density", [0.3, 2.0, 8.0])
def test_random_soups_match_the_brute_force(density):
    rng = np.random.default_rng(int(density * 10))
    tris = random_soup(rng, 400)
    tex = upload(tris, density)
    o, d = random_rays(rng, 6000)
    hits = trace_both(tex, o, d)
    expected = brute_force(tris.vertices, o, d)
    assert 0.2 < (expected[1] != NO_TRIANGLE).mean() < 0.95  # both hits and misses are exercised
    assert_matches(hits, expected, label=f"density {density}")
    # uv are the barycentric weights of v1 and v2: the hit point is on the ray.
    h = np.flatnonzero(hits.hit)
    v = tris.vertices[hits.triangle[h]].astype(np.float64)
    w = hits.uv[h].astype(np.float64)
    point = v[:, 0] * (1 - w.sum(1))[:, None] + v[:, 1] * w[:, :1] + v[:, 2] * w[:, 1:]
    on_ray = o[h] + d[h] * hits.t[h, None]
    assert np.abs(point - on_ray).max() < 1e-4
    # Laid out otherwise (37 rays to a row, as an image's rows would be), each ray
    # keeps its own answer: the layout changes which rays share a block, nothing else.
    for mode in MODES:
        rows = trace_rays(tex, o, d, mode=mode, width=37)
        for field in ("triangle", "t", "uv"):
            np.testing.assert_array_equal(getattr(rows, field), getattr(hits, field), err_msg=f"{mode} {field}")
    release(tex)


def test_ranges_and_any_hit_match_the_brute_force():
    rng = np.random.default_rng(7)
    tris = random_soup(rng, 300)
    tex = upload(tris)
    o, d = random_rays(rng, 6000)
    tmin = rng.uniform(0, 0.5, o.shape[0]).astype(np.float32)
    tmax = rng.uniform(0.5, 2.5, o.shape[0]).astype(np.float32)
    expected = brute_force(tris.vertices, o, d, tmin, tmax)
    nearest = trace_both(tex, o, d, tmin, tmax)
    assert_matches(nearest, expected, label="ranges")
    assert np.all(nearest.t[~nearest.hit] == tmax[~nearest.hit])
    any_hit = trace_both(tex, o, d, tmin, tmax, any_hit=True)
    robust = expected[2]
    np.testing.assert_array_equal(any_hit.hit[robust], expected[1][robust] != NO_TRIANGLE)
    # Any hit may be any triangle the ray really meets in its range.
    h = np.flatnonzero(any_hit.hit & robust)
    for i in h[:400]:
        t, tri, sure, tol = brute_force(tris.vertices[any_hit.triangle[i]][None], o[i:i + 1], d[i:i + 1], tmin[i], tmax[i])
        if sure[0]:  # (a hit within a hair of that triangle's edge may go either way)
            assert tri[0] == 0 and abs(t[0] - any_hit.t[i]) <= tol[0]
    release(tex)


# -- axes, boundaries, faces -----------------------------------------------------------

def test_axis_parallel_rays_have_exact_answers_and_no_nans():
    # A lattice of axis-aligned unit boxes; rays along +-x, +-y, +-z through cell
    # boundaries and box faces alike.
    meshes = [aligned_box("b", (x, y, z), (x + 0.5, y + 0.5, z + 0.5))
              for x in range(-2, 2) for y in range(-2, 2) for z in range(-2, 2)]
    tris = soup(np.concatenate([m.vertex_positions[m.corner_vertices][m.triangles] for m in meshes]))
    tex = upload(tris)
    rng = np.random.default_rng(3)
    origins, directions = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            o = rng.uniform(-2.2, 2.2, (1500, 3))
            o[:, axis] = -3.0 * sign
            # half of them on the lattice planes (x, y or z = k/2): on cell and face boundaries
            o[:750, (axis + 1) % 3] = np.round(o[:750, (axis + 1) % 3] * 2) / 2
            d = np.zeros((1500, 3))
            d[:, axis] = sign
            origins.append(o)
            directions.append(d)
    o = np.concatenate(origins).astype(np.float32)
    d = np.concatenate(directions).astype(np.float32)
    hits = trace_both(tex, o, d)
    assert np.isfinite(hits.t).all() and np.isfinite(hits.uv).all()
    # Analytic: the ray's first box face along its axis, if the other two coordinates
    # lie inside some box's [k, k + 0.5] (closed: an edge ray grazes a face and hits it).
    axis_of = np.argmax(np.abs(d), axis=1)
    p = o.astype(np.float64)
    inside = np.ones(o.shape[0], bool)
    for c in range(3):
        across = axis_of != c
        lattice = (p[:, c] >= -2) & (p[:, c] <= 1.5) & (p[:, c] - np.floor(p[:, c]) <= 0.5)
        inside &= ~across | lattice
    # The first face met: x = -2 from -3 going up (t = 1), x = 1.5 from 3 going down (t = 1.5).
    first_face = np.where(d[np.arange(len(d)), axis_of] > 0, 1.0, 1.5)
    np.testing.assert_array_equal(hits.hit, inside)
    np.testing.assert_allclose(hits.t[inside], first_face[inside], rtol=1e-6)


@pytest.mark.parametrize("mode", MODES)
def test_rays_starting_on_cell_boundaries_and_grid_faces(mode):
    rng = np.random.default_rng(11)
    tris = random_soup(rng, 500, size=0.1)
    g = build(tris, 2.0)
    tex = GridTextures.upload(g)
    lo, cell, dims = g.lo, g.cell_size, np.array(g.dims)
    n = 6000
    k = rng.integers(0, dims + 1, (n, 3))
    o = lo + k * cell  # corners, edges and faces of cells, and of the grid itself
    free = rng.integers(0, 3, n)
    o[np.arange(n), free] = rng.uniform(lo[free], (lo + cell * dims)[free])  # lines on boundary planes
    d = unit(rng.normal(size=(n, 3)))
    # A third of the rays run inside a boundary plane (one component zero), and some of
    # those along the grid's outer faces.
    flat = rng.integers(0, 3, n)
    d[: n // 3][np.arange(n // 3), flat[: n // 3]] = 0.0
    d = unit(d)
    o, d = o.astype(np.float32), d.astype(np.float32)
    hits = trace_rays(tex, o, d, mode=mode)
    assert_matches(hits, brute_force(tris.vertices, o, d), label="boundaries")
    # Rays leaving the grid through its faces, starting on them, and rays that start
    # outside pointing away: all miss.
    out = trace_rays(tex, np.float32(lo + cell * dims)[None] + np.zeros((100, 3), np.float32),
                     unit(rng.uniform(0.1, 1, (100, 3))).astype(np.float32), mode=mode)
    assert not out.hit.any()
    release(tex)


# -- scale: large triangles, teapot in a stadium ---------------------------------------

def test_triangles_much_larger_than_a_cell():
    rng = np.random.default_rng(5)
    small = random_soup(rng, 1000, spread=1.0, size=0.02).vertices
    big = np.array([[[-40, -1.5, -40], [40, -1.5, -40], [0, -1.5, 60]],    # floor under everything
                    [[-20, -20, 1.2], [20, -20, 1.2], [0, 20, 1.3]],       # a slanted ceiling
                    [[1.1, -30, -30], [1.1, 30, -30], [1.1, 0, 30]]], np.float32)
    tris = soup(np.concatenate([small, big]))
    g = build(tris, 2.0)
    assert g.occupied.sum() > 0
    # the big ones are listed whole by many top cells, and only where they pass
    listed = np.concatenate([g.references[f:f + c] for f, c in zip(g.large_first.ravel(), g.large_count.ravel(), strict=True)])
    refs = np.bincount(listed, minlength=tris.count)
    assert refs[-3:].min() >= 5 and refs[-3:].max() < np.prod(g.dims) and refs[:-3].max() == 0
    tex = GridTextures.upload(g)
    o, d = random_rays(rng, 4000, box=1.0)
    hits = trace_both(tex, o, d)
    assert_matches(hits, brute_force(tris.vertices, o, d), label="large")
    release(tex)


def test_teapot_in_a_stadium():
    # A dense cluster of tiny triangles in one spot and a huge ground: the top grid's
    # resolution is set by the stadium, so the teapot lands in one top cell, and that
    # cell's leaf grid, fitted to the teapot, gives it cells of its own size (a single
    # uniform grid over the stadium put 500 or more of its triangles in one cell).
    rng = np.random.default_rng(9)
    teapot = (rng.uniform(-0.01, 0.01, (1500, 1, 3)) + rng.normal(0, 0.003, (1500, 3, 3)) + [0, 0.02, 0])
    ground = np.array([[[-100, 0, -100], [100, 0, -100], [100, 0, 100]],
                       [[-100, 0, -100], [100, 0, 100], [-100, 0, 100]]])
    tris = soup(np.concatenate([teapot, ground]))
    g = build(tris, 2.0)
    _, _, owner = g.leaf_boxes()
    leaf_of_ref = np.repeat(np.arange(g.ref_count.size), g.ref_count)
    in_leaves = g.references[:leaf_of_ref.size]
    assert np.unique(owner[leaf_of_ref[in_leaves < 1500]]).size <= 8  # one crowded top cell, or a few
    # Its leaf grid fits the teapot, not the top cell the ground stretches across: no
    # leaf holds half of it (a leaf grid over the whole top cell put it all in one).
    assert g.statistics()["largest_leaf"] < 750
    tex = GridTextures.upload(g)
    # Rays at the teapot from all around, and rays at the ground far away.
    n = 2000
    target = rng.uniform(-0.012, 0.012, (n, 3)) + [0, 0.02, 0]
    o = target + unit(rng.normal(size=(n, 3)) * [1, 0.2, 1] + [0, 0.3, 0]) * rng.uniform(0.05, 50, (n, 1))
    o2 = rng.uniform(-50, 50, (n, 3)) * [1, 0, 1] + [0, 10, 0]
    d = np.concatenate([unit(target - o), unit(rng.normal(size=(n, 3)) * [1, 0, 1] - [0, 1, 0])])
    o = np.concatenate([o, o2]).astype(np.float32)
    d = d.astype(np.float32)
    hits = trace_both(tex, o, d)
    expected = brute_force(tris.vertices, o, d)
    assert_matches(hits, expected, min_robust=0.8, label="stadium")
    assert hits.hit[n:].all()  # the ground is everywhere under the far rays
    release(tex)


def sphere_on_a_floor(half_width=100.0):
    """A 2,048-triangle sphere of radius 0.1 standing on a floor ``2 half_width`` wide."""
    model = geodesic_sphere(0.1, 4, [0, 0.1, 0])
    w = half_width
    floor = np.array([[[-w, 0, -w], [w, 0, w], [w, 0, -w]], [[-w, 0, -w], [-w, 0, w], [w, 0, w]]])
    return model, soup(np.concatenate([model, floor]))


@pytest.mark.parametrize("distance", [(0.15, 5.0), (50.0, 150.0)])
def test_a_small_dense_surface_on_a_huge_floor_gets_cells_of_its_own_size(distance):
    # One grid over the floor's box gives the sphere a cell or two; the leaf grid fitted
    # to the sphere gives each leaf a few dozen triangles at most. Rays come from near
    # and from far (where float32 rounds the walk by more than a small leaf's slack
    # would allow if it were sized by the sphere's own coordinates).
    model, tris = sphere_on_a_floor()
    g = build(tris)
    assert g.statistics()["largest_leaf"] <= 24
    tex = GridTextures.upload(g)
    rng = np.random.default_rng(41)
    target = unit(rng.normal(size=(3000, 3))) * 0.097 + [0, 0.1, 0]  # inside the faceted sphere: all hit it
    away = rng.normal(size=(3000, 3))
    away[:, 1] = np.abs(away[:, 1]) + 0.3  # from above the floor
    o = target + unit(away) * rng.uniform(*distance, (3000, 1))
    o, d = o.astype(np.float32), unit(target - o).astype(np.float32)
    hits = trace_both(tex, o, d)
    assert_matches(hits, brute_force(tris.vertices, o, d), min_robust=0.5, label="sphere on a floor")
    assert (hits.triangle < model.shape[0]).all()
    release(tex)


@pytest.mark.parametrize("mode", MODES)
def test_rays_starting_on_leaf_boundaries(mode):
    # Origins on the corners, edges and faces of leaf cells, in every direction (a
    # floor of the sphere's size: a wide one's own float32 rounding would blur t).
    _, tris = sphere_on_a_floor(0.5)
    g = build(tris)
    tex = GridTextures.upload(g)
    leaf_lo, leaf_size, _ = g.leaf_boxes()
    rng = np.random.default_rng(43)
    n = 6000
    pick = rng.integers(0, leaf_lo.shape[0], n)
    o = leaf_lo[pick] + leaf_size[pick] * rng.integers(0, 2, (n, 3))
    free = rng.integers(0, 3, n)
    o[np.arange(n), free] += rng.uniform(0, 1, n) * leaf_size[pick, free]
    d = unit(rng.normal(size=(n, 3)))
    d[: n // 4][np.arange(n // 4), free[: n // 4]] = 0.0  # some run inside a leaf face
    d = unit(d)
    o, d = o.astype(np.float32), d.astype(np.float32)
    hits = trace_rays(tex, o, d, 0.0, 1.0, mode=mode)
    assert_matches(hits, brute_force(tris.vertices, o, d, tmax=1.0), min_robust=0.5, label="leaf boundaries")
    release(tex)


def test_a_leaf_grid_reaching_past_its_top_cell_does_not_hide_the_next_cell():
    # A triangle T of one top cell pokes just below the boundary with the cell above; a
    # thin leaf grid over it is padded upwards past the boundary. A tiny triangle T'
    # just above the boundary (listed only by the cell above) lies in front of T along
    # an upward ray: a hit on T inside that overhang must not end the walk.
    def scene(boundary):
        rng = np.random.default_rng(0)
        anchors = [[[0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0]], [[10, 10, 10], [10 - 1e-3, 10, 10], [10, 10 - 1e-3, 10]]]
        filler = rng.uniform(0.5, 3, (124, 1, 3)) + rng.uniform(0, 0.05, (124, 3, 3))
        t = [[6, boundary - 1e-4, 6], [8, boundary + 1, 6], [7, boundary + 1, 8]]
        t_front = [[6.001, boundary + 8e-4, 6.0], [6.003, boundary + 8e-4, 6.0], [6.002, boundary + 8e-4, 6.002]]
        return soup(np.concatenate([np.asarray(anchors), filler, [t, t_front]]))

    first = build(scene(5.0))
    boundary = float(first.lo[1] + first.cell_size[1])
    tris = scene(boundary)
    g = build(tris)
    assert np.allclose(g.lo, first.lo) and g.dims == first.dims
    tex = GridTextures.upload(g)
    o = np.array([[6.002, 1.0, 6.0008]], np.float32)
    d = np.array([[0.0, 1.0, 0.0]], np.float32)
    for mode in MODES:
        hits = trace_rays(tex, o, d, mode=mode)
        assert hits.triangle[0] == tris.count - 1, f"{mode}: hit {hits.triangle[0]} at {hits.t[0]}, not the front one"
    release(tex)


# -- camera-relative precision through SceneArrays + flatten ---------------------------

def camera_rays(camera: Camera):
    """Through pixel centres, view space, direction (x, y, -1): planar depth = t."""
    w, h = camera.resolution
    left, right, bottom, top = camera.window_viewplane()
    x = left + (right - left) * (np.arange(w) + 0.5) / w
    y = bottom + (top - bottom) * (np.arange(h) + 0.5) / h
    xx, yy = np.meshgrid(x, y)
    d = np.stack([xx, yy, -np.ones_like(xx)], axis=-1).reshape(-1, 3)
    return np.zeros_like(d).astype(np.float32), d.astype(np.float32)


@pytest.mark.parametrize("offset,size", [(0.0, 1.0), (1e5, 1.0), (0.0, 1e-3), (1e5, 1e-3)])
def test_far_from_the_origin_and_tiny_scenes_are_traced_exactly(offset, size):
    # Two boxes of edge `size`, one behind the other, seen from 5 sizes away, placed at
    # `offset` in world space; the camera sits there too. View space is what
    # extraction makes: inverse(camera) @ object, in float64.
    camera_world = translation(offset, offset, offset + 5 * size)
    near = aligned_box("near", (-0.5 * size, -0.5 * size, -0.5 * size), (0.5 * size, 0.5 * size, 0.5 * size))
    far_box = aligned_box("far", (-4 * size, -4 * size, -0.5 * size), (4 * size, 4 * size, 0.5 * size))
    worlds = [translation(offset, offset, offset), translation(offset, offset, offset - 3 * size)]
    to_camera = np.array([np.linalg.inv(camera_world) @ m for m in worlds])
    camera = Camera(resolution=(48, 48), lens_mm=50.0, sensor_width=36.0, clip_start=size * 1e-2,
                    clip_end=size * 100, camera_to_world=camera_world)
    scene = SceneArrays(camera, [near, far_box], np.array([0, 1]), to_camera)
    tris = flatten(scene)
    assert tris.count == 24
    tex = upload(tris)
    o, d = camera_rays(camera)
    hits = trace_both(tex, o, d, camera.clip_start, camera.clip_end)
    # Analytic planar depth: the near box's front face at 4.5 sizes where |x|, |y| <=
    # 0.5 size at that depth, else the far box's front face at 7.5 sizes (it covers the
    # frame: 4 sizes across at 7.5 sizes away with a 50 mm lens on 36 mm is wider).
    x, y = d[:, 0] * 4.5 * size, d[:, 1] * 4.5 * size
    on_near = (np.abs(x) < 0.5 * size) & (np.abs(y) < 0.5 * size)
    edge = np.abs(np.maximum(np.abs(x), np.abs(y)) - 0.5 * size) < 1e-3 * size
    expected = np.where(on_near, 4.5 * size, 7.5 * size)
    assert hits.hit.all()
    assert on_near.sum() > 50
    np.testing.assert_allclose(hits.t[~edge], expected[~edge], rtol=1e-6)


# -- grazing rays, thin plates, watertightness -----------------------------------------

def tessellated_plate(n, z=0.0, half=1.0):
    """A square of n x n quads at height z, two triangles each, sharing every edge."""
    s = np.linspace(-half, half, n + 1)
    xx, yy = np.meshgrid(s, s)
    p = np.stack([xx, yy, np.full_like(xx, z)], axis=-1)
    a, b, c, e = p[:-1, :-1], p[:-1, 1:], p[1:, 1:], p[1:, :-1]
    return np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3), np.stack([a, c, e], -2).reshape(-1, 3, 3)])


@pytest.mark.parametrize("mode", MODES)
def test_grazing_rays_over_thin_plates(mode):
    # Two plates 1e-3 apart; rays between them, nearly parallel, must touch neither;
    # rays just above the upper one slanting down must hit it where the line says.
    plates = np.concatenate([tessellated_plate(24, 0.0), tessellated_plate(24, 1e-3)])
    tris = soup(plates)
    tex = upload(tris)
    rng = np.random.default_rng(13)
    n = 4000
    angle = rng.uniform(0, 2 * np.pi, n)
    slope = rng.uniform(1e-5, 1e-4, n) * rng.choice([-1, 1], n)
    o = np.stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), np.full(n, 5e-4)], 1)
    d = unit(np.stack([np.cos(angle), np.sin(angle), slope], 1))
    between = trace_rays(tex, o.astype(np.float32), d.astype(np.float32), 0.0, 4.0, mode=mode)
    assert not between.hit.any(), f"{between.hit.sum()} grazing rays hit a plate they run parallel to"
    # Down onto the upper plate from 1e-5 above, at slopes of 1e-4 .. 1e-2.
    slope = -rng.uniform(1e-4, 1e-2, n)
    o[:, 2] = 1e-3 + 1e-5
    d = unit(np.stack([np.cos(angle), np.sin(angle), slope], 1))
    down = trace_rays(tex, o.astype(np.float32), d.astype(np.float32), mode=mode)
    t_expected = (o[:, 2] - 1e-3) / -d[:, 2]
    inside = np.abs(o[:, :2] + d[:, :2] * t_expected[:, None]).max(1) < 0.99
    assert inside.mean() > 0.9
    assert down.hit[inside].all(), "rays grazing down onto a plate leaked through it"
    hit_z = (o[:, 2] + d[:, 2] * down.t)[inside]
    assert np.abs(hit_z - 1e-3).max() < 2e-7  # the upper plate, not the lower one
    release(tex)


def closed_cube(n, jitter_rng=None):
    """A closed cube surface of 6 n x n tessellated faces sharing their edges; with a
    generator, its vertices move off the grid (identically where faces meet)."""
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            plate = tessellated_plate(n, sign * 1.0)
            perm = [(axis + 1) % 3, (axis + 2) % 3, axis]  # plate (x, y, z) -> (u, v, axis)
            face = np.zeros_like(plate)
            for k in range(3):
                face[..., perm[k]] = plate[..., k]
            faces.append(face)
    v = np.concatenate(faces)
    if jitter_rng is not None:
        # Same displacement for the same position: shared edges stay shared.
        key = np.round(v * 1e6).astype(np.int64)
        h = (key * [73856093, 19349663, 83492791]).sum(-1)
        offset = ((h[..., None] * [1, 7, 13]) % 1000) / 1000.0 - 0.5
        v = v * (1 + 0.03 * offset[..., :1])
    return v


@pytest.mark.parametrize("mode", MODES)
def test_no_ray_leaks_through_shared_edges_and_vertices(mode):
    # Rays from inside a closed tessellated cube (jittered, so edges are not aligned
    # with anything) aimed exactly at its vertices, along its edges and at edge
    # midpoints: a watertight intersector hits something with every one of them.
    v = closed_cube(10, np.random.default_rng(17))
    tris = soup(v)
    tex = upload(tris, 4.0)
    targets = np.concatenate([v.reshape(-1, 3), (v + np.roll(v, 1, axis=1)).reshape(-1, 3) / 2])
    targets = np.unique(targets.astype(np.float32), axis=0).astype(np.float64)
    rng = np.random.default_rng(19)
    origins = [np.zeros((1, 3)), rng.uniform(-0.5, 0.5, (3, 3))]
    for origin in np.concatenate(origins):
        o = np.broadcast_to(origin, targets.shape).astype(np.float32)
        d = (targets - origin).astype(np.float32)
        hits = trace_rays(tex, o, d, mode=mode)
        assert hits.hit.all(), f"{(~hits.hit).sum()} of {len(d)} rays from {origin} leaked through edges or vertices"
        assert (hits.t <= 1.0 + 1e-5).all()  # at the target (t = 1), or on a fold in front of it
        if not origin.any():  # from the centre the surface is a radial graph: exactly there
            np.testing.assert_allclose(hits.t, 1.0, rtol=1e-5)
    # From outside too, at the same points: they hit before or at their target.
    o = (targets * 3.0).astype(np.float32)
    hits = trace_rays(tex, o, (targets - o).astype(np.float32), mode=mode)
    assert hits.hit.all() and (hits.t <= 1.0 + 1e-5).all()
    release(tex)


def test_a_fan_around_one_vertex_is_watertight():
    # 64 thin triangles sharing one vertex: rays at that vertex, and at the shared
    # edges near it, from many directions.
    k = 64
    a = np.linspace(0, 2 * np.pi, k + 1)
    rim = np.stack([np.cos(a), np.sin(a), 0.1 * np.sin(3 * a)], 1)
    centre = np.array([0.013, -0.007, 0.0])
    tris = soup(np.stack([np.broadcast_to(centre, (k, 3)), rim[:-1], rim[1:]], 1))
    tex = upload(tris)
    rng = np.random.default_rng(23)
    n = 3000
    s = rng.uniform(0, 0.05, (n, 1))
    targets = centre + s * (rim[rng.integers(0, k, n)] - centre)  # on the spokes (shared edges)
    targets[:500] = centre
    o = targets + unit(rng.normal(size=(n, 3)) + [0, 0, 2.5]) * 2.0
    hits = trace_both(tex, o.astype(np.float32), (targets - o).astype(np.float32))
    assert hits.hit.all(), f"{(~hits.hit).sum()} rays slipped through the fan's shared edges"


# -- empty grid ------------------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
def test_an_empty_grid_misses_everything(mode):
    empty = soup(np.zeros((0, 3, 3)))
    g = build(empty)
    assert g.references.size == 0 and g.statistics()["references"] == 0
    tex = GridTextures.upload(g)
    o, d = random_rays(np.random.default_rng(0), 500)
    hits = trace_rays(tex, o, d, 0.0, 7.0, mode=mode)
    assert not hits.hit.any() and np.all(hits.t == 7.0)
    release(tex)


# -- the build -------------------------------------------------------------------------

def clip_polygon_to_box(poly, lo, hi):
    """Sutherland–Hodgman clipping of a convex polygon (k, 3) to [lo, hi], float64."""
    for axis in range(3):
        for bound, keep_below in ((hi[axis], True), (lo[axis], False)):
            if len(poly) == 0:
                return poly
            out = []
            for i in range(len(poly)):
                p, q = poly[i], poly[(i + 1) % len(poly)]
                p_in = p[axis] <= bound if keep_below else p[axis] >= bound
                q_in = q[axis] <= bound if keep_below else q[axis] >= bound
                if p_in:
                    out.append(p)
                if p_in != q_in:
                    s = (bound - p[axis]) / (q[axis] - p[axis])
                    out.append(p + s * (q - p))
            poly = out
    return poly


def test_grid_references_are_exactly_the_overlapping_cells():
    # Every cell a triangle truly crosses (polygon clipping, a different method from
    # the build's separating axes) must reference it: a missing one is a hole. Each
    # reference must be a cell the triangle at least touches within a hair: the exact
    # test really removed the bounding-box cells the triangle does not cross.
    rng = np.random.default_rng(29)
    # Small triangles (in leaf grids) and three spanning the whole soup (listed per top cell).
    big = np.array([[[-3, -0.2, -3], [3, 0.1, -3], [0, -0.1, 3]], [[-3, -3, 0.3], [3, -3, 0.2], [0, 3, 0.4]],
                    [[0.5, -3, -3], [0.6, 3, -3], [0.4, 0, 3]]])
    tris = soup(np.concatenate([random_soup(rng, 60, size=0.15).vertices, big]))
    g = build(tris, 6.0)
    leaf_lo, leaf_size, owner = g.leaf_boxes()
    nx, ny, _ = g.dims
    top_xyz = np.stack([owner % nx, (owner // nx) % ny, owner // (nx * ny)], axis=1)
    top_lo = g.lo + top_xyz * g.cell_size
    referenced = set()
    for leaf in np.flatnonzero(g.ref_count):
        for r in g.references[g.ref_first[leaf]:g.ref_first[leaf] + g.ref_count[leaf]]:
            referenced.add((int(r), int(leaf)))
    large = set()  # (triangle, top cell): listed for the whole top cell
    first, count = g.large_first.reshape(-1), g.large_count.reshape(-1)
    for top in np.flatnonzero(count):
        large.update((int(r), int(top)) for r in g.references[first[top]:first[top] + count[top]])
    assert large and referenced  # both kinds occur in this scene
    truth, near = set(), set()
    for leaf in range(g.ref_count.size):
        # The part of space the leaf answers for: its box within its top cell.
        lo = np.maximum(leaf_lo[leaf], top_lo[leaf])
        hi = np.minimum(leaf_lo[leaf] + leaf_size[leaf], top_lo[leaf] + g.cell_size)
        hair = 1e-3 * leaf_size[leaf]
        for t in range(tris.count):
            v = tris.vertices[t].astype(np.float64)
            if (v.max(0) < lo - leaf_size[leaf]).any() or (v.min(0) > hi + leaf_size[leaf]).any():
                continue
            if ((t, int(owner[leaf])) not in large and np.all(hi - lo > 2 * hair)
                    and len(clip_polygon_to_box(list(v), lo + hair, hi - hair))):
                truth.add((t, leaf))
            if len(clip_polygon_to_box(list(v), leaf_lo[leaf] - hair, leaf_lo[leaf] + leaf_size[leaf] + hair)):
                near.add((t, leaf))
    assert truth - referenced == set(), f"{len(truth - referenced)} crossed leaves miss their triangle"
    assert referenced - near == set(), f"{len(referenced - near)} references to leaves the triangle does not touch"
    # A triangle listed as large in one top cell is listed in every top cell it crosses,
    # and only in cells it touches.
    listed = {t for t, _ in large}
    hair = 1e-3 * g.cell_size
    for top in range(int(np.prod(g.dims))):
        xyz = np.array([top % nx, (top // nx) % ny, top // (nx * ny)])
        lo = g.lo + xyz * g.cell_size
        for t in listed:
            v = list(tris.vertices[t].astype(np.float64))
            if len(clip_polygon_to_box(v, lo + hair, lo + g.cell_size - hair)):
                assert (t, top) in large, f"large triangle {t} missing from top cell {top}"
            if (t, top) in large:
                assert len(clip_polygon_to_box(v, lo - hair, lo + g.cell_size + hair))
    leaf_grids = g.leaf_dims[..., 0] > 0
    assert set(owner.tolist()) == set(np.flatnonzero(leaf_grids.reshape(-1)).tolist())
    assert g.candidate_pairs > 1.3 * len(referenced)  # bounding boxes alone would keep many more
    assert min(g.dims) > 1 and g.leaf_dims.max() > 1


@pytest.mark.parametrize("limit", [1000, 70_000, 2**32 + 5])
def test_radix_argsort_is_numpys_stable_argsort(limit):
    rng = np.random.default_rng(limit % 1000)
    keys = rng.integers(0, limit, 50_000, dtype=np.int64)
    keys[::7] = keys[0]  # many equal keys: stability matters
    np.testing.assert_array_equal(radix_argsort(keys, limit), np.argsort(keys, kind="stable"))
    np.testing.assert_array_equal(radix_argsort(keys[:0], limit), np.zeros(0, np.int64))


def test_the_memory_cap_says_what_to_change():
    tris = random_soup(np.random.default_rng(1), 20_000, size=0.05)
    with pytest.raises(GridMemoryError) as caught:
        build(tris, density=8.0, memory_limit_mb=1.0)
    message = str(caught.value)
    assert "20,000 triangles" in message and "limit of 1 MB" in message
    assert "grid.density" in message and "grid.memory_mb" in message
    build(tris, density=8.0, memory_limit_mb=256.0)  # the same scene under a sane cap builds


def terrain(n, rng):
    """A displaced height field of 2 n^2 triangles over [-1, 1]^2 plus scattered clutter."""
    s = np.linspace(-1, 1, n + 1)
    xx, yy = np.meshgrid(s, s)
    zz = 0.1 * np.sin(5 * xx) * np.cos(4 * yy) + 0.01 * rng.normal(size=xx.shape)
    p = np.stack([xx, zz, yy], -1)
    a, b, c, e = p[:-1, :-1], p[:-1, 1:], p[1:, 1:], p[1:, :-1]
    return np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3), np.stack([a, c, e], -2).reshape(-1, 3, 3)])


def test_the_build_is_linear_in_references_per_triangle():
    # The grid's cost is its references: bounded per triangle at every scale, and the
    # leaf count at most about density * triangles (leaves are also kept no smaller than
    # the triangles, which on a terrain leaves fewer).
    rng = np.random.default_rng(31)
    ratios = []
    for n in (30, 100, 220):
        tris = soup(terrain(n, rng))
        for density in (1.0, 4.0):
            g = build(tris, density)
            stats = g.statistics()
            leaves = g.ref_count.size
            assert 0.05 * density * tris.count < leaves < 5 * density * tris.count
            ratios.append(stats["references_per_triangle"])
            assert stats["references_per_triangle"] < 12
    assert max(ratios) / min(ratios) < 4


def test_a_thin_scene_gets_one_layer_and_still_traces():
    # All triangles in one plane: a zero extent on one axis, one layer of cells.
    tris = soup(tessellated_plate(20, 0.0))
    g = build(tris)
    assert 1 in g.dims and max(g.dims) > 1
    tex = GridTextures.upload(g)
    rng = np.random.default_rng(37)
    o = np.concatenate([rng.uniform(-1.2, 1.2, (2000, 2)), np.full((2000, 1), 1.0)], 1).astype(np.float32)
    d = unit(rng.normal(size=(2000, 3)) * [0.3, 0.3, 1] - [0, 0, 1]).astype(np.float32)
    hits = trace_both(tex, o, d)
    assert_matches(hits, brute_force(tris.vertices, o, d), min_robust=0.8, label="flat")
    release(tex)


def test_unknown_trace_mode_is_refused():
    tex = upload(soup(tessellated_plate(1)))
    with pytest.raises(ValueError, match="unknown trace mode"):
        trace_rays(tex, np.zeros((1, 3)), [[0, 0, 1]], mode="fast")
    release(tex)


def test_grid_sizes_fit_the_shaders_10_bit_packing():
    assert grid_module.MAX_CELLS_PER_AXIS <= 1024  # stages.glsl packs a cell in 3 x 10 bits
    assert grid_module.MAX_LEAF_CELLS_PER_AXIS < 1024  # grid.glsl packs a leaf grid's size in 3 x 10 bits
