"""Baking ray-traced AO into a UV layout (an image) or onto vertices (a colour attribute).

No bpy here: ``gi_layers/blender/bake.py`` reads the scene and the baked objects' UVs and
hands this module a ``SceneArrays`` in a *bake frame* and one ``BakeMesh`` per object.

The bake frame. The grid and the surface samples must share one space; the G-buffer's
is the camera's, but a bake needs no camera. The frame is the world translated so the
baked objects' bounding-box centre is at the origin (no rotation): every matrix is
composed in float64 before the float32 rounding, so a texel keeps the precision of an
object at the origin however far from it the object sits (a 1e5-unit offset bakes as at
the origin; Cycles, in float32 world space, loses it).

UV bake, per tile of the image (memory stays bounded at any size):
1. coverage (``bake/coverage.frag``): how many UV triangles own each texel centre; two
   or more make a shared texel. Islands that touch within a texel share a few (Smart UV
   Project packs islands edge to edge: a Suzanne subdivided three times shares 0.14 % of
   its texels at 512²); those are baked, each from one face, with a warning. More than
   ``SHARED_TEXELS_LIMIT`` of the baked texels means a stacked or mirrored layout,
   refused (unless allowed) before any ray is traced;
2. the locator (``bake/locate.vert/.frag``): the triangle of each texel, and for margin
   texels the nearest triangle's point, extended or unfolded into the adjacent face;
   each UV triangle is drawn as its bounding box grown by a texel, and only those on an
   island's border (``uv_border``) grown by the margin, so a dense mesh costs a few
   fragments per texel, not a margin-wide box per triangle. A shared texel goes to the
   highest-numbered of its faces (``SHARED_TEXEL_RULE``), as in Blender's bake;
3. for each sub-texel pass: the texels' sample points (``bake/subtexel.frag``), the
   surface samples (``bake/points.frag``) and ``raytrace.ao.trace_ao`` against the whole
   scene's grid, which holds every object within the AO distance of the baked ones
   (other objects occlude too).
With ``denoise="fast"`` the tiles also keep each texel's face and its centre's surface
sample (the guides), margin texels are located but not traced, and ``bake_denoise``
filters the whole image afterwards, then fills the margin from the denoised texels.

Why sub-texel passes: Cycles' bake moves each sample's barycentrics by a random offset
within the texel (a one-texel box filter; Blender 4.5-5.1 half a texel, measured), so its
texel value is the texel's mean AO, not the AO at its centre. Where AO varies inside a
texel (contact shadows) the two differ by more than the noise; ``subpixel`` passes on a
2D low-discrepancy pattern integrate the same box, splitting the rays between them.

Vertex bake: each vertex's value is the mean AO over its one-ring weighted by its
piecewise-linear hat function (the lumped-mass L2 projection of the AO field onto
vertex colours): points are drawn in the incident triangles with probability
proportional to area, and inside a triangle from Dirichlet(2, 1, 1) (density
proportional to the vertex's barycentric weight). A value at the vertex alone would
alias on coarse meshes: one point stands for a whole ring of faces.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, Iterator

import numpy as np

from . import gl
from .denoise import mean_shift
from .errors import GILayersError
from .raytrace import grid as grid_build
from .raytrace.ao import SURFACE_TEXTURES, surface_targets, trace_ao
from .raytrace.gpu import GridTextures
from .raytrace.triangles import Triangles, flatten
from .scene import MeshArrays, SceneArrays

ROW_BITS = 10  # BAKE_ROW_BITS in the bake shaders
NONE = 0xFFFFFFFF
MARGIN_TYPES = ("EXTEND", "ADJACENT_FACES")  # Blender's bake.margin_type values
DOMAINS = ("POINT", "CORNER")  # colour attribute domains
# Above this share of the baked texels, texel centres covered by two or more faces are
# not islands touching within a texel but a stacked or mirrored layout: refused unless
# overlaps are allowed.
SHARED_TEXELS_LIMIT = 0.01
SHARED_TEXEL_RULE = ("each is baked from the last face covering its centre (the highest face index, as in Blender's "
                     "bake; in an atlas, of the last object named)")
SHARED_TEXELS_LISTED = 100_000  # at most this many shared texels (the first, tile by tile) are listed in a report
ALLOW_OVERLAP_HINT = "--allow-overlap (Python: allow_overlap=True; bake panel: Allow Overlap)"


class BakeError(GILayersError):
    """A bake that cannot be done as asked (no UVs, overlapping UVs, ...)."""


class BakeCancelled(GILayersError):
    """The caller's progress callback asked to stop."""


@dataclass(frozen=True)
class BakeMesh:
    """One baked object in the bake frame.

    ``triangles`` are exactly what ``flatten`` gives the grid for this instance (same
    float64 products, same float32 rounding, the front winding), so a ray leaving a
    texel meets the grid's copy of its own triangle the way a camera ray's hit does.
    ``corners[t, k]``: the mesh's face corner behind corner k of triangle t (after the
    winding swap), for UVs, vertices and per-corner results.
    """

    name: str
    triangles: Triangles
    corners: np.ndarray  # (T, 3) int64
    corner_vertices: np.ndarray  # (C,) int32
    vertex_positions: np.ndarray  # (V, 3) float32, object space
    corner_normals: np.ndarray  # (C, 3) float32, object space
    uv: np.ndarray | None  # (C, 2) float64, or None: the mesh has no UV map
    vertex_count: int = 0
    triangle_faces: np.ndarray | None = None  # (T,) the mesh face of each triangle (None: reports name triangles)

    @property
    def triangle_count(self) -> int:
        return self.triangles.count


def translation(offset) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = offset
    return m


def bake_mesh(name: str, mesh: MeshArrays, object_to_frame: np.ndarray, uv: np.ndarray | None,
              terminator_offset: float | None = None, corner_faces: np.ndarray | None = None) -> BakeMesh:
    """A ``BakeMesh`` from extraction's arrays, placed by ``object_to_frame`` (float64).
    ``corner_faces``: the face each corner belongs to, so reports can name faces."""
    if uv is not None:
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if uv.shape[0] != mesh.corner_vertices.shape[0]:
            raise BakeError(f"object {name!r}: {uv.shape[0]} UVs for {mesh.corner_vertices.shape[0]} face corners")
        if not np.isfinite(uv).all():
            raise BakeError(f"object {name!r}: its UV map has NaN or infinite coordinates")
    offsets = None if terminator_offset is None else np.array([terminator_offset], np.float32)
    single = SceneArrays(camera=None, meshes=[mesh], instance_mesh=np.zeros(1, np.int32),
                         instance_to_camera=np.asarray(object_to_frame, np.float64)[None],
                         instance_terminator_offset=offsets)
    triangles = flatten(single)
    det = np.linalg.det(np.asarray(object_to_frame, np.float64)[:3, :3])
    if triangles.count == 0 or not np.isfinite(det) or det == 0:
        raise BakeError(f"object {name!r} has no faces to bake (no triangles, or zero scale)")
    corners = mesh.triangles.astype(np.int64)
    if det < 0:  # flatten swapped corners 1 and 2 to keep the front winding
        corners = corners[:, [0, 2, 1]]
    faces = None if corner_faces is None else np.asarray(corner_faces, np.int64)[corners[:, 0]]
    return BakeMesh(name, triangles, corners, mesh.corner_vertices, mesh.vertex_positions, mesh.corner_normals, uv,
                    int(mesh.vertex_positions.shape[0]), faces)


def frame_of(world_boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """World -> bake frame: a translation to the centre of the boxes' union."""
    lo = np.min([b[0] for b in world_boxes], axis=0)
    hi = np.max([b[1] for b in world_boxes], axis=0)
    return translation(-(lo + hi) / 2.0)


def in_frame(scene: SceneArrays, world_to_frame: np.ndarray) -> SceneArrays:
    """``scene`` (whose instance matrices are object -> world) re-expressed in the frame."""
    return replace(scene, instance_to_camera=world_to_frame @ scene.instance_to_camera, notes=dict(scene.notes))


# -- GPU data of the baked meshes ------------------------------------------------------------


def _texture(data: np.ndarray, per_triangle: int, components: int, dtype: str):
    """Triangle data (T, per_triangle, components) in the layout of
    ``bake/uv_triangle.glsl`` and ``bake/points.frag``."""
    return gl.row_texture(data.reshape(-1, per_triangle, components), ROW_BITS, dtype)


def position_ids(positions: np.ndarray) -> np.ndarray:
    """One id per distinct position: vertices split at seams (as imported meshes often
    are) still find their neighbours across the seam."""
    _, inverse = np.unique(np.ascontiguousarray(positions), axis=0, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64)


def adjacency(vertex_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For triangles of vertex ids (T, 3): the triangle across each edge k (corners k,
    k+1), ``NONE`` on borders, and, packed 4 bits per edge, the corners of that
    neighbour holding the edge's two vertices. Vectorised: edges sorted by key, the
    first two of each run paired (a non-manifold edge pairs two of its faces)."""
    t = vertex_ids.shape[0]
    a = vertex_ids
    b = np.roll(vertex_ids, -1, axis=1)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    key = lo * (int(vertex_ids.max()) + 1) + hi
    valid = lo != hi
    order = np.argsort(np.where(valid, key, -1), kind="stable")
    order = order[valid[order]]
    ks = key[order]
    same = ks[1:] == ks[:-1]
    start = same & np.r_[True, ~same[:-1]]
    i = np.flatnonzero(start)
    e1, e2 = order[i], order[i + 1]
    neighbour = np.full(3 * t, NONE, np.uint32)
    neighbour[e1] = e2 // 3
    neighbour[e2] = e1 // 3
    pairs = np.zeros(3 * t, np.uint32)
    for mine, other in ((e1, e2), (e2, e1)):
        va, vb = a.ravel()[mine], b.ravel()[mine]
        ring = vertex_ids[other // 3]
        ca = (ring == va[:, None]).argmax(axis=1)
        cb = (ring == vb[:, None]).argmax(axis=1)
        pairs[mine] = (ca | (cb << 2)).astype(np.uint32)
    neighbour = neighbour.reshape(t, 3)
    packed = (pairs.reshape(t, 3) << (4 * np.arange(3, dtype=np.uint32))).sum(axis=1).astype(np.uint32)
    return neighbour, packed


def uv_border(uv_texels: np.ndarray) -> np.ndarray:
    """Which triangles (T, 3, 2 UVs) have an edge that no triangle on its other side
    shares in UV space (both endpoints bitwise equal): the island borders. A texel
    outside every island is nearest to one of these, so only they need margin-wide
    boxes. An edge counts as inside an island only where faces lie on both of its
    sides: stacked islands (overlaps allowed, mirrored halves sharing a layout) and
    folds keep their outlines. Erring towards "border" costs time only; the comparison
    is exact, so no true border is missed. Give it the triangles with UV area only."""
    t = uv_texels.shape[0]
    if t == 0:
        return np.zeros(0, bool)
    v = np.ascontiguousarray(uv_texels, np.float32) + np.float32(0.0)  # -0.0 -> 0.0
    bits = v.view(np.uint32)
    key = (bits[..., 0].astype(np.uint64) << np.uint64(32)) | bits[..., 1].astype(np.uint64)  # (T, 3)
    a, b = key.ravel(), np.roll(key, -1, axis=1).ravel()
    # Which side of the edge, walked from its lower to its higher key, the third corner lies on
    # (float32 products are exact in float64; only a degenerate triangle gives 0).
    p, q, r = (np.roll(v, -k, axis=1).reshape(-1, 2).astype(np.float64) for k in range(3))
    flip = a > b
    p, q = np.where(flip[:, None], q, p), np.where(flip[:, None], p, q)
    side = np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    lo, hi, side = lo[order], hi[order], side[order]
    group = np.cumsum(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])]) - 1
    both_sides = (np.bincount(group, weights=side > 0) > 0) & (np.bincount(group, weights=side < 0) > 0)
    shared = np.zeros(3 * t, bool)
    shared[order] = both_sides[group]
    return ~shared.reshape(t, 3).all(axis=1)


@dataclass
class BakeTextures:
    """The baked meshes' triangles on the GPU, concatenated (triangle ids are global)."""

    vertices: object
    normals: object
    uvs: object | None
    adjacent: object | None
    uv_texels: np.ndarray | None  # (T, 3, 2) float32 UVs in texel units
    count: int
    adjacency: np.ndarray | None = None  # (T, 4) uint32, UV bakes: ``adjacency``'s neighbours, then their packed corners

    @classmethod
    def upload(cls, meshes: list[BakeMesh], size: tuple[int, int] | None = None) -> "BakeTextures":
        verts = np.concatenate([m.triangles.vertices for m in meshes]).astype(np.float32)
        norms = np.concatenate([m.triangles.normals for m in meshes]).astype(np.float32)
        offsets = np.concatenate([m.triangles.terminator_offset for m in meshes]).astype(np.float32)
        count = verts.shape[0]
        v4 = np.zeros((count, 3, 4), np.float32)
        v4[:, :, :3] = verts
        v4[:, 0, 3] = offsets
        n4 = np.zeros((count, 3, 4), np.float32)
        n4[:, :, :3] = norms
        uvs = adjacent = uv_texels = None
        if size is not None:
            scale = np.array(size, np.float64)
            uv_texels = np.concatenate([m.uv[m.corners] * scale for m in meshes]).astype(np.float32)
            uv4 = np.zeros((count, 2, 4), np.float32)
            uv4[:, 0, :2], uv4[:, 0, 2:], uv4[:, 1, :2] = uv_texels[:, 0], uv_texels[:, 1], uv_texels[:, 2]
            neighbours, packs, first = [], [], 0
            for m in meshes:
                ids = position_ids(m.vertex_positions)[m.corner_vertices[m.corners]]
                nb, pk = adjacency(ids)
                neighbours.append(np.where(nb == NONE, NONE, nb + first).astype(np.uint32))
                packs.append(pk)
                first += m.triangle_count
            adj = np.zeros((count, 1, 4), np.uint32)
            adj[:, 0, :3] = np.concatenate(neighbours)
            adj[:, 0, 3] = np.concatenate(packs)
            uvs = _texture(uv4, 2, 4, "f4")
            adjacent = _texture(adj, 1, 4, "u4")
        return cls(_texture(v4, 3, 4, "f4"), _texture(n4, 3, 4, "f4"), uvs, adjacent, uv_texels, count,
                   None if adjacent is None else adj[:, 0])

    def release(self) -> None:
        for tex in (self.vertices, self.normals, self.uvs, self.adjacent):
            if tex is not None:
                tex.release()


def scene_grid(scene: SceneArrays, meshes: list[BakeMesh], distance: float, density: float, memory_mb: float):
    """The grid over everything within ``distance`` of the baked meshes (what their AO
    rays can reach); nothing farther is flattened or uploaded."""
    lo = np.min([m.triangles.bounds()[0] for m in meshes], axis=0) - distance
    hi = np.max([m.triangles.bounds()[1] for m in meshes], axis=0) + distance
    box = (lo, hi)
    triangles = flatten(scene, box)
    grid = grid_build.build(triangles, density, memory_mb, box)
    return GridTextures.upload(grid, with_normals=False), grid.statistics()


def _bind(prog, textures: dict, uniforms: dict) -> None:
    for unit, (name, tex) in enumerate(textures.items()):
        tex.use(location=unit)
        if name in prog:
            prog[name].value = unit
    for name, value in uniforms.items():
        if name in prog:
            prog[name].value = value


def _seed(seed: int, *parts: int) -> int:
    """Distinct trace_ao seeds per tile and pass (rt_ao hashes them with the texel)."""
    value = seed & 0xFFFFFFFF
    for p in parts:
        value = (value * 0x9E3779B1 + p * 0x85EBCA77 + 0x165667B1) & 0xFFFFFFFF
    return value


def _radical_inverse(k: np.ndarray, base: int) -> np.ndarray:
    result, scale = np.zeros(k.shape), 1.0 / base
    k = k.copy()
    while np.any(k > 0):
        result += (k % base) * scale
        k //= base
        scale /= base
    return result


def subpixel_offsets(count: int) -> np.ndarray:
    """Sub-texel offsets in [-0.5, 0.5)^2 on the Halton (2, 3) sequence; the first is the
    centre (as Cycles' first bake sample). The ray directions of pass k are the Sobol
    points of the same sample indices, but with their index scrambled per texel
    (``common/sampling.glsl``), so offsets and directions do not move in step (offsets
    correlated with the directions would undo their stratification)."""
    k = np.arange(count)
    return np.mod(0.5 + np.stack([_radical_inverse(k, 2), _radical_inverse(k, 3)], axis=1), 1.0) - 0.5


def split(total: int, parts: int) -> list[int]:
    return [total // parts + (1 if i < total % parts else 0) for i in range(parts)]


# -- UV bake --------------------------------------------------------------------------------


@dataclass
class UVBakeResult:
    ao: np.ndarray  # (H, W) float32, row 0 at the *bottom* (v = 0, Blender's pixel order); 0 where nothing baked
    kind: np.ndarray  # (H, W) uint8: 0 nothing, 1 inside a UV triangle, 2 margin
    report: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # for the user: shared texels baked from one face

    def rgba(self) -> np.ndarray:
        """(H, W, 4) float32, row 0 at the bottom: AO in RGB, alpha 1 where baked."""
        alpha = (self.kind > 0).astype(np.float32)
        return np.stack([self.ao, self.ao, self.ao, alpha], axis=-1)


def check_denoise(mode, iterations) -> None:
    """One-line refusals of a bake's denoise settings (``bake_denoise.MODES``,
    ``bake_denoise.MAX_ITERATIONS``)."""
    from .bake_denoise import MAX_ITERATIONS, MODES

    if mode == "quality":
        raise BakeError("denoise=quality (Open Image Denoise) is not available for bakes yet: use off or fast")
    if mode not in MODES:
        raise BakeError(f"denoise must be one of {', '.join(MODES)}, got {mode!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or \
            not 1 <= iterations <= MAX_ITERATIONS:
        raise BakeError(f"denoise iterations must be a whole number 1..{MAX_ITERATIONS}, got {iterations!r}")


def _tiles(size: tuple[int, int], tile: int):
    w, h = size
    for y0 in range(0, h, tile):
        for x0 in range(0, w, tile):
            yield x0, y0, min(tile, w - x0), min(tile, h - y0)


def _instance_buffer(ids: np.ndarray):
    ctx = gl.context()
    return ctx.buffer(np.ascontiguousarray(ids, np.int32).tobytes())


def _owner_of(meshes: list[BakeMesh], triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global triangle ids -> (object index, its face: ``triangle_faces``, else the triangle)."""
    first = np.cumsum([0] + [m.triangle_count for m in meshes])
    obj = np.searchsorted(first, triangles, side="right") - 1
    local = triangles - first[obj]
    face = local.copy()
    for i, m in enumerate(meshes):
        if m.triangle_faces is not None:
            mine = obj == i
            face[mine] = m.triangle_faces[local[mine]]
    return obj, face


def _iter_bake_uv(scene: SceneArrays, meshes: list[BakeMesh], size: tuple[int, int], samples: int, distance: float,
                 margin: int = 16, margin_type: str = "EXTEND", seed: int = 0, subpixel: int = 32, tile: int = 1024,
                 density: float = grid_build.DEFAULT_DENSITY, memory_mb: float = grid_build.DEFAULT_MEMORY_MB,
                 allow_overlap: bool = False, batch: int = 8, conservative: bool = True,
                 footprint: float = 1.0, denoise: str = "off", denoise_iterations: int = 4) -> Iterator[float]:
    """UV bake as a generator of progress fractions (for modal operators: one step per
    tile and pass); its return value (``StopIteration.value``) is the ``UVBakeResult``.
    ``scene`` and ``meshes`` are in the same bake frame. ``conservative``: bake every
    texel whose square meets a face, as Blender 5.3 does (False: texels whose centre a
    face covers, as Blender 4.5-5.2). ``footprint``: the width in texels of the square a
    texel's samples are spread over (1 as Blender 5.2+'s bake, 0.5 as 4.5-5.1's).
    ``denoise``: "fast" filters the island texels across seams and never across islands,
    then fills the margin from them (``bake_denoise``); "off" keeps the raw estimate."""
    from . import bake_denoise

    w, h = (int(size[0]), int(size[1]))
    if w < 1 or h < 1 or w > 16384 or h > 16384:
        raise BakeError(f"bake size must be 1..16384 texels per side, got {w}x{h}")
    if samples < 1:
        raise BakeError(f"samples must be at least 1, got {samples}")
    if margin < 0:
        raise BakeError(f"margin must be 0 or more texels, got {margin}")
    if not (0.0 <= footprint <= 1.0):
        raise BakeError(f"the sample footprint must be 0..1 texel wide, got {footprint}")
    if margin_type not in MARGIN_TYPES:
        raise BakeError(f"margin type must be one of {', '.join(MARGIN_TYPES)}, got {margin_type!r}")
    if not (np.isfinite(distance) and distance > 0):
        raise BakeError(f"AO distance must be positive, got {distance}")
    check_denoise(denoise, denoise_iterations)
    denoising = denoise != "off"
    for m in meshes:
        if m.uv is None:
            raise BakeError(f"object {m.name!r} has no UV map: add one (UV > Unwrap) or bake to vertices")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    ctx = gl.context()
    data = BakeTextures.upload(meshes, (w, h))
    grid = None
    try:
        uv = data.uv_texels.astype(np.float64)
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        zero_uv = int(np.count_nonzero(uv_area == 0))
        if zero_uv == data.count:
            raise BakeError(
                f"the UV map of {', '.join(repr(m.name) for m in meshes)} has no area (every face's UVs are "
                "collapsed to a point or a line): unwrap it first")
        # Box growth in texels: a texel whose square meets a triangle has its centre
        # within half a texel of it (plus rounding); island borders add the margin.
        inner_reach, border_reach = 1.5, margin + 3.0
        usable = np.flatnonzero(uv_area > 0)
        border = np.zeros(data.count, bool)
        border[usable] = uv_border(data.uv_texels[usable])  # a collapsed face shares no edge
        reach = np.where(border, border_reach, inner_reach)[:, None]
        box_lo, box_hi = uv.min(axis=1) - reach, uv.max(axis=1) + reach
        outside = int(np.count_nonzero((uv.max(axis=1) <= 0).any(axis=1) | (uv.min(axis=1) >= (w, h)).any(axis=1)))
        tiles = list(_tiles((w, h), max(16, int(tile))))
        tile_ids = []
        for x0, y0, tw, th in tiles:
            inside = (box_hi[usable, 0] >= x0) & (box_lo[usable, 0] <= x0 + tw) & \
                     (box_hi[usable, 1] >= y0) & (box_lo[usable, 1] <= y0 + th)
            tile_ids.append(usable[inside])
        locate = gl.program("bake/locate.vert", "bake/locate.frag")
        coverage_prog = gl.program("bake/locate.vert", "bake/coverage.frag")
        uv_textures = {"u_bake_uvs": data.uvs, "u_bake_adjacent": data.adjacent}

        def draw_boxes(prog, fbo, x0, y0, tw, th, groups, uniforms):
            """Each (triangle ids, reach) group as instanced boxes into one tile, in order
            (fragments of a draw arrive in triangle order)."""
            for ids, group_reach in groups:
                if ids.size == 0:
                    continue
                buf = _instance_buffer(ids)
                vao = ctx.vertex_array(prog, [(buf, "1i /i", "in_triangle")])
                try:
                    fbo.use()
                    ctx.viewport = (0, 0, tw, th)
                    _bind(prog, uv_textures, {"u_tile_origin": (float(x0), float(y0)),
                                              "u_tile_size": (float(tw), float(th)), "u_reach": group_reach, **uniforms})
                    vao.render(ctx.TRIANGLES, vertices=6, instances=int(ids.size))
                finally:
                    vao.release()
                    buf.release()

        # 1. coverage, all tiles, before any ray: stacked layouts are refused early.
        covered = overlapping = 0
        shared_bits = {}  # tile index -> its shared texels (centre covered twice or more), packed bits
        for tile_index, ((x0, y0, tw, th), ids) in enumerate(zip(tiles, tile_ids)):
            if ids.size == 0:
                continue
            count_tex = ctx.texture((tw, th), 1, dtype="f4")
            fbo = ctx.framebuffer(color_attachments=[count_tex])
            try:
                fbo.clear(0.0, 0.0, 0.0, 0.0)
                ctx.enable(ctx.BLEND)
                ctx.blend_func = ctx.ONE, ctx.ONE
                draw_boxes(coverage_prog, fbo, x0, y0, tw, th, [(ids, inner_reach)], {})
                ctx.disable(ctx.BLEND)
                counts = np.frombuffer(count_tex.read(), np.float32)
                covered += int(np.count_nonzero(counts >= 1))
                shared = counts >= 2
                if shared.any():
                    overlapping += int(np.count_nonzero(shared))
                    shared_bits[tile_index] = np.packbits(shared)
            finally:
                ctx.disable(ctx.BLEND)
                fbo.release()
                count_tex.release()
        if covered == 0:
            raise BakeError(
                f"the UV map of {', '.join(repr(m.name) for m in meshes)} covers no texel of the {w}x{h} image "
                "(its islands lie outside the 0..1 UV square or are smaller than a texel)")
        share = overlapping / covered
        names = ", ".join(repr(m.name) for m in meshes)
        if share > SHARED_TEXELS_LIMIT and not allow_overlap:
            raise BakeError(
                f"overlapping UVs: {overlapping:,} of {covered:,} baked texels ({share:.2%}) are covered by more than "
                f"one face of {names}, over the {SHARED_TEXELS_LIMIT:.0%} that islands touching within a texel share: "
                "the layout is stacked or mirrored. Unwrap without overlaps (UV > Pack Islands), or bake anyway with "
                f"{ALLOW_OVERLAP_HINT}, each such texel from the last face covering it")
        warnings = []
        if overlapping:
            why = ("UV islands touching within a texel" if share <= SHARED_TEXELS_LIMIT else
                   "a stacked or mirrored layout, baked as overlaps are allowed")
            warnings.append(f"{overlapping:,} of {covered:,} baked texels ({share:.2%}) are covered by more than one "
                            f"face of {names} ({why}): {SHARED_TEXEL_RULE}")
        timings["coverage_seconds"] = time.perf_counter() - t0

        t1 = time.perf_counter()
        grid, grid_stats = scene_grid(scene, meshes, distance, density, memory_mb)
        timings["grid_seconds"] = time.perf_counter() - t1

        passes = max(1, min(int(subpixel), samples))
        per_pass = split(samples, passes)
        jitters = subpixel_offsets(passes) * footprint
        ao = np.zeros((h, w), np.float32)
        kind = np.zeros((h, w), np.uint8)
        trace_work = sum(ids.size > 0 for ids in tile_ids) * passes
        # The denoiser's share of the progress bar, about its share of the time at few samples.
        total_work = trace_work * (1.0 + (4.0 / samples if denoising else 0.0))
        guides = None
        if denoising:
            guides = bake_denoise.UVGuides.empty((w, h))
        done = 0
        shared_x, shared_y, shared_tri = [], [], []
        locate_seconds = trace_seconds = 0.0
        for tile_index, ((x0, y0, tw, th), ids) in enumerate(zip(tiles, tile_ids)):
            if ids.size == 0:
                continue
            loc_tex, point_tex = (ctx.texture((tw, th), 4, dtype="f4") for _ in range(2))
            for tex in (loc_tex, point_tex):
                tex.filter = (ctx.NEAREST, ctx.NEAREST)
            depth = ctx.depth_texture((tw, th))
            loc_fbo = ctx.framebuffer(color_attachments=[loc_tex], depth_attachment=depth)
            point_fbo = ctx.framebuffer(color_attachments=[point_tex])
            surfaces, surf_fbo = surface_targets((tw, th))
            total = np.zeros((th, tw), np.float64)
            try:
                t2 = time.perf_counter()
                loc_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                ctx.enable(ctx.DEPTH_TEST)
                ctx.depth_func = "<"
                tile_border = border[ids]
                rules = {"u_margin": float(margin), "u_adjacent": int(margin_type == "ADJACENT_FACES"),
                         "u_conservative": int(bool(conservative))}
                draw_boxes(locate, loc_fbo, x0, y0, tw, th,
                           [(ids[~tile_border], inner_reach), (ids[tile_border], border_reach)],
                           {**rules, "u_owners_only": 0})
                if tile_index in shared_bits:
                    # Texel centres two or more faces own go to the last face: only owners
                    # drawn again, in triangle order, equal depths passing (bake/locate.frag).
                    ctx.depth_func = "<="
                    draw_boxes(locate, loc_fbo, x0, y0, tw, th, [(ids, inner_reach)], {**rules, "u_owners_only": 1})
                ctx.disable(ctx.DEPTH_TEST)
                loc = np.frombuffer(loc_tex.read(), np.float32).reshape(th, tw, 4)
                kind[y0:y0 + th, x0:x0 + tw] = np.rint(loc[..., 3]).astype(np.uint8)
                if denoising:
                    guides.add_locator(x0, y0, loc, kind[y0:y0 + th, x0:x0 + tw], data.uv_texels)
                    # Margin texels are filled from the denoised island texels: none is traced.
                    traced = loc.copy()
                    traced[..., 3] = np.where(traced[..., 3] == 1.0, 1.0, 0.0)
                    loc_tex.write(traced.tobytes())
                room = SHARED_TEXELS_LISTED - sum(a.size for a in shared_x)
                if tile_index in shared_bits and room > 0:  # the first ones, tile by tile, are listed
                    shared = np.unpackbits(shared_bits[tile_index], count=tw * th).astype(bool).reshape(th, tw)
                    ys, xs = (a[:room] for a in np.nonzero(shared))
                    shared_x.append(x0 + xs)
                    shared_y.append(y0 + ys)
                    shared_tri.append(loc.view(np.uint32)[ys, xs, 0].astype(np.int64))
                locate_seconds += time.perf_counter() - t2
                for j in range(passes):
                    gl.fullscreen("bake/subtexel.frag", point_fbo,
                                  {"u_locator": loc_tex, **uv_textures},
                                  {"u_tile_origin": (float(x0), float(y0)), "u_jitter": tuple(float(x) for x in jitters[j])})
                    gl.fullscreen("bake/points.frag", surf_fbo,
                                  {"u_locator": point_tex, "u_bake_vertices": data.vertices, "u_bake_normals": data.normals})
                    t3 = time.perf_counter()
                    # One seed per tile and the sequence continued across passes: the
                    # directions stay one stratified set while the passes move the points.
                    part = trace_ao(grid, {name: surfaces[name] for name in SURFACE_TEXTURES}, (tw, th), per_pass[j],
                                    distance, _seed(seed, tile_index), batch, first_sample=sum(per_pass[:j]))
                    trace_seconds += time.perf_counter() - t3
                    total += part.astype(np.float64) * per_pass[j]
                    if denoising and j == 0:  # pass 0 samples the texel centres: the guides
                        guides.add_surfaces(x0, y0, *(np.frombuffer(surfaces[name].read(), np.float32).reshape(th, tw, 4)
                                                      for name in ("u_surface_position", "u_surface_normal")))
                    done += 1
                    yield done / total_work
            finally:
                ctx.disable(ctx.DEPTH_TEST)
                for obj in (loc_fbo, point_fbo, depth, loc_tex, point_tex, surf_fbo, *surfaces.values()):
                    obj.release()
            ao[y0:y0 + th, x0:x0 + tw] = (total / samples).astype(np.float32)
        denoise_report = {"mode": denoise}
        if denoising:
            t4 = time.perf_counter()
            island, border_edges = bake_denoise.uv_islands(data.uv_texels, data.adjacency, uv_area > 0)
            denoiser = bake_denoise.UVDenoiser(ao, kind, guides, data, np.concatenate([m.triangles.vertices for m in meshes]),
                                               island, border_edges, denoise_iterations, max(16, int(tile)))
            steps = denoiser.run()
            while True:
                try:
                    fraction = next(steps)
                except StopIteration as finished:
                    denoised = finished.value
                    break
                yield (trace_work + fraction * (total_work - trace_work)) / total_work
            margin_counts = bake_denoise.fill_margin(denoised, kind, guides, denoiser.texel_island,
                                                     denoiser.triangle_island)
            denoise_report.update({
                "iterations": int(denoise_iterations),
                "mean_shift": round(mean_shift(ao, denoised, kind == 1), 6),
                **denoiser.report, **margin_counts, "seconds": time.perf_counter() - t4})
            ao = denoised
        ao[kind == 0] = 0.0
        timings["locate_seconds"] = locate_seconds
        timings["trace_seconds"] = trace_seconds
        timings["total_seconds"] = time.perf_counter() - t0
        xs, ys, tris = (np.concatenate(a) if a else np.zeros(0, np.int64) for a in (shared_x, shared_y, shared_tri))
        order = np.lexsort((xs, ys))
        objs, faces = _owner_of(meshes, tris[order])
        shared_report = {
            "count": overlapping, "covered_texels": covered, "share": share, "limit": SHARED_TEXELS_LIMIT,
            "rule": SHARED_TEXEL_RULE, "listed": int(order.size),
            # x, y: the texel (row 0 at the bottom); the face it was baked from: a mesh face index
            # where the caller gave the faces (the Blender side does), else a triangle index.
            "columns": ["x", "y", "object", "face" if all(m.triangle_faces is not None for m in meshes) else "triangle"],
            "texels": [[int(x), int(y), meshes[o].name, int(f)] for x, y, o, f in zip(xs[order], ys[order], objs, faces)],
        }
        report = {
            "target": "uv", "size": [w, h], "samples": samples, "subpixel_passes": passes, "distance": float(distance),
            "margin": margin, "margin_type": margin_type, "seed": seed, "tile": int(tile),
            "conservative": bool(conservative), "footprint": float(footprint),
            "objects": [m.name for m in meshes], "triangles": int(data.count),
            "zero_area_uv_triangles": zero_uv, "triangles_outside_uv_square": outside,
            "border_triangles": int(np.count_nonzero(border)),
            "texels_inside": int(np.count_nonzero(kind == 1)), "texels_margin": int(np.count_nonzero(kind == 2)),
            "overlapping_texels": overlapping, "shared_texels": shared_report, "warnings": warnings,
            "grid": grid_stats, "denoise": denoise_report, **timings,
        }
        return UVBakeResult(ao, kind, report, warnings)
    finally:
        data.release()
        if grid is not None:
            grid.release()


def _gl_steps(generator):
    """Run a bake generator's GL work with GI Layers' context current (``gl.current``),
    released at every yield: between steps (a modal operator's timer ticks) Blender's
    own context must be current again. Closing it releases the bake's textures under
    the context too."""
    try:
        while True:
            with gl.current():
                try:
                    value = next(generator)
                except StopIteration as stop:
                    return stop.value
            yield value
    finally:
        with gl.current():
            generator.close()


def iter_bake_uv(*args, **kwargs) -> Iterator[float]:
    """UV bake as a generator of progress fractions, one step per tile and sub-texel pass;
    returns a ``UVBakeResult`` (see ``_iter_bake_uv`` for the arguments)."""
    return _gl_steps(_iter_bake_uv(*args, **kwargs))


def iter_bake_vertices(*args, **kwargs) -> Iterator[float]:
    """Vertex/corner bake as a generator of progress fractions; returns a
    ``VertexBakeResult`` (see ``_iter_bake_vertices`` for the arguments)."""
    return _gl_steps(_iter_bake_vertices(*args, **kwargs))


def run(generator: Iterator[float], progress: Callable[[float], object] | None = None):
    """Exhaust a bake generator; ``progress(fraction)`` returning True cancels."""
    while True:
        try:
            fraction = next(generator)
        except StopIteration as stop:
            return stop.value
        if progress is not None and progress(fraction):
            generator.close()
            raise BakeCancelled("bake cancelled")


def bake_uv(scene: SceneArrays, meshes: list[BakeMesh], size, samples: int, distance: float,
            progress: Callable[[float], object] | None = None, **options) -> UVBakeResult:
    return run(iter_bake_uv(scene, meshes, size, samples, distance, **options), progress)


# -- vertex and corner bake -------------------------------------------------------------------


@dataclass
class VertexBakeResult:
    values: np.ndarray  # (V,) for POINT, (C,) for CORNER, float32
    domain: str
    report: dict = field(default_factory=dict)


def neighbourhood_points(mesh: BakeMesh, domain: str, points: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Points over each group's one-ring: returns (triangle, weights (N, 3), group of each
    point, group count) and the group of each output element is ``group_of``.

    POINT: one group per vertex, all faces around it. CORNER: one group per vertex and
    corner normal, the faces of one smooth fan (split at sharp edges), so a corner's
    value does not mix the far side of a crease."""
    tri = np.arange(mesh.triangle_count)
    corner = mesh.corners  # (T, 3)
    vertex = mesh.corner_vertices[corner]
    if domain == "POINT":
        group_of_corner_slot = vertex.astype(np.int64)
        groups = mesh.vertex_count
    else:
        quantised = np.rint(mesh.corner_normals.astype(np.float64) * 1e4).astype(np.int64)
        keys = np.concatenate([mesh.corner_vertices[:, None].astype(np.int64), quantised], axis=1)
        _, corner_group = np.unique(keys, axis=0, return_inverse=True)
        corner_group = corner_group.reshape(-1)
        group_of_corner_slot = corner_group[corner]
        groups = int(corner_group.max()) + 1 if corner_group.size else 0
    v = mesh.triangles.vertices.astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    inc_group = group_of_corner_slot.ravel()
    inc_tri = np.repeat(tri, 3)
    inc_slot = np.tile(np.arange(3), tri.size)
    inc_area = np.repeat(area, 3)
    order = np.argsort(inc_group, kind="stable")
    inc_group, inc_tri, inc_slot, inc_area = inc_group[order], inc_tri[order], inc_slot[order], inc_area[order]
    cumulative = np.cumsum(inc_area)
    totals = np.bincount(inc_group, weights=inc_area, minlength=groups)
    ends = np.cumsum(totals)
    starts = ends - totals
    has = totals > 0
    group_ids = np.repeat(np.flatnonzero(has), points)
    rng = np.random.default_rng(seed)
    # Stratified in the area dimension: point k of a group falls in stratum k.
    u = (np.tile(np.arange(points), int(has.sum())) + rng.random(group_ids.size)) / points
    target = starts[group_ids] + u * totals[group_ids]
    pick = np.clip(np.searchsorted(cumulative, target, side="right"), 0, cumulative.size - 1)
    # A pick can land on a neighbouring group's incidence by rounding: clamp into the group.
    first = np.searchsorted(inc_group, group_ids, side="left")
    last = np.searchsorted(inc_group, group_ids, side="right") - 1
    pick = np.clip(pick, first, last)
    gam = rng.standard_gamma((2.0, 1.0, 1.0), size=(group_ids.size, 3))
    weights = np.zeros((group_ids.size, 3))
    slot = inc_slot[pick]
    rows = np.arange(group_ids.size)
    total = gam.sum(axis=1)
    weights[rows, slot] = gam[:, 0] / total
    weights[rows, (slot + 1) % 3] = gam[:, 1] / total
    weights[rows, (slot + 2) % 3] = gam[:, 2] / total
    return inc_tri[pick], weights, group_ids, groups, (None if domain == "POINT" else corner_group)


POINT_TEXTURE_WIDTH = 1024
POINTS_PER_DRAW = 1 << 20


def _iter_bake_vertices(scene: SceneArrays, mesh: BakeMesh, samples: int, distance: float, domain: str = "POINT",
                       points: int = 16, seed: int = 0, density: float = grid_build.DEFAULT_DENSITY,
                       memory_mb: float = grid_build.DEFAULT_MEMORY_MB,
                       batch: int = 8, denoise: str = "off", denoise_iterations: int = 4) -> Iterator[float]:
    """Per-vertex (POINT) or per-corner (CORNER) AO as a generator of progress fractions;
    returns a ``VertexBakeResult``. ``samples`` rays per vertex in all, shared by its
    ``points`` neighbourhood points. ``denoise``: "fast" smooths the values along the
    mesh where its surface and the values agree (``bake_denoise.smooth_vertices``)."""
    if domain not in DOMAINS:
        raise BakeError(f"domain must be one of {', '.join(DOMAINS)}, got {domain!r}")
    if samples < 1 or points < 1:
        raise BakeError(f"samples and points per vertex must be at least 1, got {samples} and {points}")
    if not (np.isfinite(distance) and distance > 0):
        raise BakeError(f"AO distance must be positive, got {distance}")
    check_denoise(denoise, denoise_iterations)
    t0 = time.perf_counter()
    tri, weights, group, groups, corner_group = neighbourhood_points(mesh, domain, points, seed)
    rays = max(1, -(-samples // points))
    ctx = gl.context()
    data = BakeTextures.upload([mesh])
    grid = None
    try:
        t1 = time.perf_counter()
        grid, grid_stats = scene_grid(scene, [mesh], distance, density, memory_mb)
        grid_seconds = time.perf_counter() - t1
        ao = np.zeros(tri.size, np.float64)
        chunks = range(0, tri.size, POINTS_PER_DRAW)
        for index, start in enumerate(chunks):
            stop = min(tri.size, start + POINTS_PER_DRAW)
            n = stop - start
            width = min(POINT_TEXTURE_WIDTH, n)
            rows = -(-n // width)
            loc = np.zeros((rows * width, 4), np.float32)
            loc[:n, 0] = tri[start:stop].astype(np.uint32).view(np.float32)
            loc[:n, 1:3] = weights[start:stop, 1:3]
            loc[:n, 3] = 1.0
            loc_tex = ctx.texture((width, rows), 4, loc.tobytes(), dtype="f4")
            loc_tex.filter = (ctx.NEAREST, ctx.NEAREST)
            surfaces, fbo = surface_targets((width, rows))
            try:
                gl.fullscreen("bake/points.frag", fbo,
                              {"u_locator": loc_tex, "u_bake_vertices": data.vertices, "u_bake_normals": data.normals})
                part = trace_ao(grid, {name: surfaces[name] for name in SURFACE_TEXTURES}, (width, rows), rays,
                                distance, _seed(seed, index), batch)
            finally:
                for obj in (fbo, loc_tex, *surfaces.values()):
                    obj.release()
            ao[start:stop] = part.reshape(-1)[:n]
            yield stop / tri.size
        sums = np.bincount(group, weights=ao, minlength=groups)
        counts = np.bincount(group, minlength=groups)
        per_group = np.divide(sums, counts, out=np.ones(groups), where=counts > 0)
        denoise_report = {"mode": denoise}
        if denoise != "off":
            t2 = time.perf_counter()
            per_group, denoise_report = _denoise_vertices(mesh, domain, ao, group, groups, corner_group, per_group,
                                                          counts, denoise_iterations)
            denoise_report["seconds"] = time.perf_counter() - t2
        values = per_group if domain == "POINT" else per_group[corner_group]
        lonely = int(np.count_nonzero(counts == 0)) if domain == "POINT" else 0
        report = {
            "target": "vertex", "domain": domain, "object": mesh.name, "samples_per_vertex": rays * points,
            "points_per_vertex": points, "rays_per_point": rays, "distance": float(distance), "seed": seed,
            "values": int(values.size), "vertices_without_faces": lonely, "grid": grid_stats, "denoise": denoise_report,
            "grid_seconds": grid_seconds, "total_seconds": time.perf_counter() - t0,
        }
        return VertexBakeResult(values.astype(np.float32), domain, report)
    finally:
        data.release()
        if grid is not None:
            grid.release()


def _denoise_vertices(mesh: BakeMesh, domain: str, ao: np.ndarray, group: np.ndarray, groups: int,
                      corner_group: np.ndarray | None, per_group: np.ndarray, counts: np.ndarray, iterations: int):
    """The groups' values smoothed on the mesh graph, and the report's ``denoise``. Each
    value's noise is measured from the spread of its points (their sample variance over
    their count: the variance of the mean, whatever the sampler)."""
    from . import bake_denoise

    slot_group = (mesh.corner_vertices[mesh.corners] if domain == "POINT" else corner_group[mesh.corners]).astype(np.int64)
    group_vertex = np.zeros(groups, np.int64)
    group_vertex[slot_group.ravel()] = mesh.corner_vertices[mesh.corners].ravel()
    slots = np.bincount(slot_group.ravel(), minlength=groups)[:, None]
    positions = np.stack([np.bincount(slot_group.ravel(), weights=mesh.triangles.vertices[..., k].ravel(), minlength=groups)
                          for k in range(3)], axis=1) / np.maximum(slots, 1)
    normals = np.stack([np.bincount(slot_group.ravel(), weights=mesh.triangles.normals[..., k].ravel(), minlength=groups)
                        for k in range(3)], axis=1)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    squares = np.bincount(group, weights=ao * ao, minlength=groups)
    spread = np.maximum(np.divide(squares, counts, out=np.zeros(groups), where=counts > 0) - per_group ** 2, 0.0)
    variance = np.divide(spread, counts - 1, out=np.full(groups, 0.25), where=counts > 1)
    a, b = bake_denoise.mesh_graph(slot_group, group_vertex, mesh.vertex_positions)
    smoothed = bake_denoise.smooth_vertices(per_group, variance, positions, normals, a, b, iterations)
    smoothed = np.where(counts > 0, smoothed, per_group)
    baked = counts > 0
    return smoothed, {"mode": "fast", "iterations": int(iterations), "edges": int(a.size),
                      "mean_shift": round(mean_shift(per_group, smoothed, baked), 6)}


def bake_vertices(scene: SceneArrays, mesh: BakeMesh, samples: int, distance: float,
                  progress: Callable[[float], object] | None = None, **options) -> VertexBakeResult:
    return run(iter_bake_vertices(scene, mesh, samples, distance, **options), progress)


# -- image files ---------------------------------------------------------------------------------

IMAGE_BITS = {".exr": (16, 32), ".png": (8, 16)}


def check_image_path(path, bits: int | None):
    from .exr import check_output_path

    path = check_output_path(path, tuple(IMAGE_BITS))
    allowed = IMAGE_BITS[path.suffix.lower()]
    if bits is not None and bits not in allowed:
        raise BakeError(f"{path.suffix} images are written with {' or '.join(map(str, allowed))} bits, not {bits}")
    return path


def write_image(path, rgba_bottom_up: np.ndarray, bits: int | None = None) -> None:
    """Write an RGBA bake (row 0 at the bottom) to EXR (half or float) or PNG (8 or 16
    bit, linear values: AO is data, not colour). Not atomic: use ``exr.atomic_paths``."""
    from pathlib import Path

    from .exr import _openimageio

    oiio = _openimageio()
    path = Path(path)
    suffix = path.suffix.lower()
    bits = bits or (32 if suffix == ".exr" else 16)
    pixels = np.ascontiguousarray(np.clip(rgba_bottom_up[::-1], 0.0, None) if suffix == ".png" else rgba_bottom_up[::-1],
                                  dtype=np.float32)
    h, w, c = pixels.shape
    fmt = {".exr": {16: "half", 32: "float"}, ".png": {8: "uint8", 16: "uint16"}}[suffix][bits]
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.channelnames = ("R", "G", "B", "A")[:c]
    spec.alpha_channel = 3 if c == 4 else -1
    if suffix == ".exr":
        spec.attribute("compression", "zip")
    else:
        spec.attribute("oiio:ColorSpace", "Linear")
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise BakeError(f"cannot write {path}: {oiio.geterror()}")
    try:
        if not out.write_image(np.clip(pixels, 0.0, 1.0) if suffix == ".png" else pixels):
            raise BakeError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()
