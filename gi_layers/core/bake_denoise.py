"""Denoising AO bakes (``denoise="fast"``): UV layouts in texture space without seams,
vertex bakes on the mesh graph.

UV bakes are filtered by ``denoise.atrous``, guided by the surface samples the rays
left from (the texel centres' sub-texel pass: position and shading normal), so the
filter averages a texel's neighbours only where they lie on the same surface. Two
things about a UV layout need more than that:

- Texels side by side in the image may belong to different islands far apart on the
  object (or near each other but facing apart). Each island is therefore filtered on
  its own: it is copied onto a *canvas* with room (the filter's reach) around it, where
  no other island's texels are, so texels of different islands never mix, whatever the
  guides say.
- A surface that continues across a UV seam continues in another island somewhere else
  in the image. A filter that sees only one side of the seam averages a one-sided
  neighbourhood there, whose mean is off by the AO's slope times the neighbourhood's
  half-width, in opposite directions on the two sides: a visible step at the seam
  where the raw bake had none (only noise). So the room around each island on the canvas
  is filled with *seam links* (``bake/seams.frag``): the texels of the image where the
  surface continues across the island's nearest border, unfolded into the neighbouring
  island's chart. Texels on both sides of a seam then average the same surface, each
  from its own island's texels and the other's linked in. Past a mesh border, where no
  face continues the surface, the room stays empty.

The margin is not traced when denoising: margin texels are filled afterwards from the
denoised island texels, as the user's margin type prescribes (``fill_margin``).

The canvas is denoised tile by tile, each tile uploaded with an apron of the filter's
reach and only its interior kept, so the result has no tile seams and GPU memory stays
bounded; every island keeps its texels' grid on the canvas (it is moved by whole texels).

Vertex bakes (``smooth_vertices``) are smoothed along the mesh graph, with the same
normal stop and a stop at value differences beyond their own noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from . import bake as core_bake
from . import denoise, gl

MODES = ("off", "fast")
# Every island is filtered with room of the filter's reach around it, 126 texels at 6
# levels (a quarter of a 512^2 image); 7 and 8 levels would make it 254 and 510.
MAX_ITERATIONS = 6
# The largest canvas, in image sizes, a bake is denoised on (each canvas texel costs 13 B
# of host memory and a texel of filtering): layouts of thousands of tiny islands (a
# Lightmap Pack of a dense mesh) are refused rather than filtered at many times the
# image's cost. A canvas up to CANVAS_FREE texels (55 MB) is always allowed: it is at
# least a tile wide, many times a small image.
CANVAS_LIMIT = 8
CANVAS_FREE = 1 << 22
# Neighbours farther apart on the object than this many times their distance in the
# image (in texel world sizes) are not the same surface: an island folded back on itself
# in UV space (two arms side by side). Islands never meet on the canvas, so this is a
# guard only: measured at 512^2, neighbouring texels of an island lie up to 1.65 texel
# sizes apart on the bench scenes (the UV sphere's equator), 3.3 at the 99.9th percentile
# of Smart UV Project's Suzanne, and the MAE does not move between 0 (off) and 6.
STRETCH_LIMIT = 3.0
# The luminance stop per a-trous level (``denoise.LUMINANCE_STOPS``' form). A bake's
# guides hold the baked object alone, so the AO edges other objects make (the ground
# cutting through the scan, a cube beside another) are in the signal only, as in
# ``denoise.IMAGE_LUMINANCE_STOPS``' images, but the first level's stop on a few-ray
# estimate mostly keeps noise. Measured at 512^2, 4 and 16 samples, MAE against 1024:
# from the second level 0.0062 / 0.0049 on the scan, 0.0060 / 0.0031 lowpoly, 0.0082 /
# 0.0042 occluders, 0.0139 / 0.0073 Smart UV Suzanne; from the third (the layers'
# default) 0.0088 / 0.0078, 0.0056 / 0.0028, 0.0076 / 0.0040, 0.0136 / 0.0077 (p99 on
# the scan 0.217 against 0.112); on every level 0.0075 / 0.0048, 0.0087 / 0.0037,
# 0.0116 / 0.0050, 0.0171 / 0.0080.
LUMINANCE_STOPS = (0.0, 4.0)


def reach(iterations: int) -> int:
    """The bake filter's reach in texels (``denoise.reach`` with the bakes' stops)."""
    return denoise.reach(iterations, LUMINANCE_STOPS)


def uv_islands(uv_texels: np.ndarray, adjacency: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The UV islands of the baked triangles: (island of each triangle (T,) int64, -1
    where ``usable`` is False (no UV area); which edges (T, 3) lie on an island's border).
    Two faces are one island where they share a mesh edge (``adjacency``: the
    neighbour across each edge and the corners holding its vertices) whose UVs agree at
    both ends, bit for bit, as Blender's islands are made: faces that only meet in UV
    space (islands packed edge to edge, other objects of an atlas) are not."""
    t = uv_texels.shape[0]
    neighbour = adjacency[:, :3].astype(np.int64)
    corners = (adjacency[:, 3, None] >> (4 * np.arange(3, dtype=np.uint32))) & 15
    across = np.where(neighbour == core_bake.NONE, 0, neighbour)
    bits = (np.ascontiguousarray(uv_texels, np.float32) + np.float32(0.0)).view(np.uint32)  # -0.0 -> 0.0
    ends = np.stack([np.arange(3), (np.arange(3) + 1) % 3])  # edge k runs from corner k to k + 1
    rows = np.arange(t)[:, None]
    same = np.ones((t, 3), bool)
    for end, their in ((ends[0], corners & 3), (ends[1], corners >> 2)):
        same &= (bits[rows, end] == bits[across, their.astype(np.int64)]).all(axis=-1)
    inner = (neighbour != core_bake.NONE) & same & usable[:, None] & usable[across]
    a, b = np.nonzero(inner)
    component = connected_components(t, a, neighbour[a, b])
    island = np.full(t, -1, np.int64)
    island[usable] = np.unique(component[usable], return_inverse=True)[1].reshape(-1)
    return island, ~inner & usable[:, None]


def connected_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component of each of ``count`` nodes joined by the edges (a, b), numbered from 0
    in order of their smallest node. Vectorised union-find: every edge hooks the larger
    root under the smaller, then paths are jumped until every node points at its root;
    a few rounds suffice even for long chains (a finely divided strip)."""
    parent = np.arange(count)
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    while True:
        ra, rb = parent[a], parent[b]
        differ = ra != rb
        if not differ.any():
            break
        np.minimum.at(parent, np.maximum(ra, rb)[differ], np.minimum(ra, rb)[differ])
        while True:
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up
    return np.unique(parent, return_inverse=True)[1].reshape(-1)


@dataclass
class UVGuides:
    """What the denoiser needs of a UV bake, kept per texel (row 0 at the bottom) while
    the tiles are traced: the face each island texel was baked from, its surface sample
    (position in the bake frame, shading normal) and, per margin texel, the point of
    the face the margin copies (the locator's: nearest or unfolded)."""

    owner: np.ndarray  # (H, W) uint32: triangle of each island texel, NONE elsewhere
    position: np.ndarray  # (H, W, 3) float32
    normal: np.ndarray  # (H, W, 3) float16 (the normal stop needs no more)
    margin_texels: list = field(default_factory=list)  # flat texel indices
    margin_points: list = field(default_factory=list)  # (N, 2) UV points in texel units
    margin_triangles: list = field(default_factory=list)  # (N,) the face each point lies on

    @classmethod
    def empty(cls, size: tuple[int, int]) -> "UVGuides":
        w, h = size
        return cls(np.full((h, w), core_bake.NONE, np.uint32), np.zeros((h, w, 3), np.float32),
                   np.zeros((h, w, 3), np.float16))

    def add_locator(self, x0: int, y0: int, locator: np.ndarray, kind: np.ndarray, uv_texels: np.ndarray) -> None:
        th, tw = kind.shape
        triangle = locator.view(np.uint32)[..., 0]
        self.owner[y0:y0 + th, x0:x0 + tw] = np.where(kind == 1, triangle, core_bake.NONE)
        ys, xs = np.nonzero(kind == 2)
        t = triangle[ys, xs].astype(np.int64)
        w1, w2 = locator[ys, xs, 1, None], locator[ys, xs, 2, None]
        uv = uv_texels[t].astype(np.float64)
        self.margin_points.append(((1.0 - w1 - w2) * uv[:, 0] + w1 * uv[:, 1] + w2 * uv[:, 2]).astype(np.float32))
        self.margin_texels.append((y0 + ys).astype(np.int64) * self.owner.shape[1] + x0 + xs)
        self.margin_triangles.append(t)

    def add_surfaces(self, x0: int, y0: int, position: np.ndarray, normal: np.ndarray) -> None:
        th, tw = position.shape[:2]
        self.position[y0:y0 + th, x0:x0 + tw] = position[..., :3]
        self.normal[y0:y0 + th, x0:x0 + tw] = normal[..., :3]


def pack(sizes: np.ndarray, width: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Shelf packing of rectangles (N, 2) (w, h), tallest first, into rows ``width``
    wide: (lower-left corner of each (N, 2), canvas size (w, h))."""
    origins = np.zeros_like(sizes)
    x = y = shelf = 0
    for i in np.argsort(-sizes[:, 1], kind="stable"):
        w, h = sizes[i]
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        origins[i] = (x, y)
        x += w
        shelf = max(shelf, h)
    return origins, (int(width), int(y + shelf))


@dataclass
class Canvas:
    """Where each island is filtered: canvas texel = image texel + ``offsets[island]``,
    inside the island's rectangle ``rects[island]``. ``source``: the image texel (flat
    index) each canvas texel reads, -1 none; ``own``: the island's own texels (written
    back), the others are seam links; ``island``: whose rectangle holds it, -1 none."""

    offsets: np.ndarray  # (I, 2) int64
    rects: np.ndarray  # (I, 4) int64: canvas x0, y0, x1, y1
    source: np.ndarray  # (h, w) int64
    own: np.ndarray  # (h, w) bool
    island: np.ndarray  # (h, w) int32

    @property
    def size(self) -> tuple[int, int]:
        return self.source.shape[1], self.source.shape[0]


_tiles = core_bake._tiles  # the canvas is tiled as the bake's image is


class UVDenoiser:
    """Seam-free denoising of one UV bake; ``run`` is a generator of progress fractions
    returning the denoised AO (island texels; the rest as given).

    ``island``, ``border_edges``: ``uv_islands``'s, per baked triangle. Edge stops are
    measured in texel world sizes, which differ between islands (an atlas of objects at
    different densities), so each island's guide positions are divided by its own
    (the square root of its faces' 3D area over their UV area in texels) and the filter
    runs with a footprint of 1."""

    def __init__(self, ao: np.ndarray, kind: np.ndarray, guides: UVGuides, data, vertices: np.ndarray,
                 island: np.ndarray, border_edges: np.ndarray, iterations: int, tile: int):
        self.ao, self.guides, self.data = ao, guides, data
        self.border_edges = border_edges
        self.iterations, self.tile = int(iterations), int(tile)
        self.reach = reach(iterations)
        h, w = ao.shape
        inside = np.flatnonzero(kind.ravel() == 1)
        texel_island = island[guides.owner.ravel()[inside]]
        # Islands are numbered by their texels from here on: those without any are dropped.
        self.islands, local = np.unique(texel_island[texel_island >= 0], return_inverse=True)
        self.inside = inside[texel_island >= 0]
        self.local = local.reshape(-1)
        renumber = np.full(int(island.max()) + 2, -1, np.int64)  # island -1 (no UV area) stays -1
        renumber[self.islands] = np.arange(self.islands.size)
        self.triangle_island = renumber[island]
        self.texel_island = np.full(h * w, -1, np.int64)
        self.texel_island[self.inside] = self.local
        has = self.triangle_island >= 0
        v = vertices[has].astype(np.float64)
        area3 = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        uv = data.uv_texels[has].astype(np.float64)
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        area_uv = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        count = self.islands.size
        sum3 = np.bincount(self.triangle_island[has], weights=area3, minlength=count)
        sum_uv = np.bincount(self.triangle_island[has], weights=area_uv, minlength=count)
        self.texel = np.sqrt(np.divide(sum3, sum_uv, out=np.ones(count), where=(sum_uv > 0) & (sum3 > 0)))
        self.report: dict = {}

    def canvas(self) -> Canvas:
        """Each island's rectangle (its texels' bounds and room for the filter's reach,
        the seam links' band), shelf-packed; its own texels placed."""
        w = self.ao.shape[1]
        ys, xs = np.divmod(self.inside, w)
        count = self.islands.size
        lo = np.full((count, 2), np.iinfo(np.int64).max)
        hi = np.full((count, 2), np.iinfo(np.int64).min)
        np.minimum.at(lo, self.local, np.stack([xs, ys], axis=1))
        np.maximum.at(hi, self.local, np.stack([xs, ys], axis=1))
        room = self.reach + 1
        lo, hi = lo - room, hi + 1 + room
        sizes = hi - lo
        origins, (cw, ch) = pack(sizes, max(self.tile, int(sizes[:, 0].max())))
        if cw * ch > max(CANVAS_LIMIT * self.ao.size, CANVAS_FREE):
            raise core_bake.BakeError(
                f"denoising this layout needs a canvas of {cw}x{ch} texels, {cw * ch / self.ao.size:.0f}x the "
                f"image ({count:,} UV islands, each with {room} texels of room around it), over the limit of "
                f"{CANVAS_LIMIT}x: bake with fewer islands (UV > Pack Islands after joining seams), fewer "
                "denoise iterations, or --denoise off")
        offsets = origins - lo
        rects = np.concatenate([origins, origins + sizes], axis=1)
        source = np.full((ch, cw), -1, np.int64)
        own = np.zeros((ch, cw), bool)
        island = np.full((ch, cw), -1, np.int32)
        for i, (x0, y0, x1, y1) in enumerate(rects):
            island[y0:y1, x0:x1] = i
        cx, cy = xs + offsets[self.local, 0], ys + offsets[self.local, 1]
        source[cy, cx] = self.inside
        own[cy, cx] = True
        return Canvas(offsets, rects, source, own, island)

    def link_seams(self, canvas: Canvas) -> Iterator[None]:
        """Fill the room around each island with seam links, one canvas tile at a time."""
        ctx = gl.context()
        h, w = self.ao.shape
        border = np.flatnonzero((self.triangle_island >= 0) & self.border_edges.any(axis=1))
        border_island = self.triangle_island[border]
        bits = (self.border_edges[border] * (1 << np.arange(3))).sum(axis=1).astype(np.int32)
        prog = gl.program("bake/seams.vert", "bake/seams.frag")
        links = 0
        for x0, y0, tw, th in _tiles(canvas.size, self.tile):
            rects = canvas.rects[border_island]
            mine = (rects[:, 2] > x0) & (rects[:, 0] < x0 + tw) & (rects[:, 3] > y0) & (rects[:, 1] < y0 + th)
            if not mine.any():
                continue
            out = ctx.texture((tw, th), 4, dtype="f4")
            depth = ctx.depth_texture((tw, th))
            fbo = ctx.framebuffer(color_attachments=[out], depth_attachment=depth)
            buffers = [ctx.buffer(np.ascontiguousarray(a).tobytes()) for a in
                       (border[mine].astype(np.int32), canvas.offsets[border_island[mine]].astype(np.float32),
                        rects[mine].astype(np.float32), bits[mine])]
            vao = ctx.vertex_array(prog, [(buffers[0], "1i /i", "in_triangle"), (buffers[1], "2f /i", "in_offset"),
                                          (buffers[2], "4f /i", "in_rect"), (buffers[3], "1i /i", "in_border")])
            try:
                fbo.use()
                fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                ctx.viewport = (0, 0, tw, th)
                ctx.enable(ctx.DEPTH_TEST)
                ctx.depth_func = "<"
                core_bake._bind(prog, {"u_bake_uvs": self.data.uvs, "u_bake_adjacent": self.data.adjacent},
                                {"u_tile_origin": (float(x0), float(y0)), "u_tile_size": (float(tw), float(th)),
                                 "u_reach": float(self.reach + 1)})
                vao.render(ctx.TRIANGLES, vertices=6, instances=int(mine.sum()))
                link = np.frombuffer(out.read(), np.float32).reshape(th, tw, 4)
            finally:
                ctx.disable(ctx.DEPTH_TEST)
                for obj in (vao, *buffers, fbo, depth, out):
                    obj.release()
            region = canvas.source[y0:y0 + th, x0:x0 + tw]
            ys, xs = np.nonzero((link[..., 3] > 0.5) & ~canvas.own[y0:y0 + th, x0:x0 + tw])
            q = np.floor(link[ys, xs, :2]).astype(np.int64)
            across = self.triangle_island[link[ys, xs, 2].view(np.uint32).astype(np.int64)]
            ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
            target = np.where(ok, q[:, 1] * w + q[:, 0], 0)
            ok &= (across >= 0) & (self.texel_island[target] == across)
            region[ys[ok], xs[ok]] = target[ok]
            links += int(ok.sum())
            yield
        self.report["seam_links"] = links

    def filter(self, canvas: Canvas, out: np.ndarray) -> Iterator[None]:
        """Denoise the canvas tile by tile (each with an apron of the reach) into ``out``."""
        cw, ch = canvas.size
        r = self.reach
        ao = self.ao.ravel()
        position = self.guides.position.reshape(-1, 3)
        normal = self.guides.normal.reshape(-1, 3)
        footprint = denoise.Footprint(1.0, 0.0, STRETCH_LIMIT)
        flat_out = out.reshape(-1)
        for x0, y0, tw, th in _tiles(canvas.size, self.tile):
            own = canvas.own[y0:y0 + th, x0:x0 + tw]
            if not own.any():
                continue
            ax0, ay0, ax1, ay1 = max(0, x0 - r), max(0, y0 - r), min(cw, x0 + tw + r), min(ch, y0 + th + r)
            source = canvas.source[ay0:ay1, ax0:ax1]
            valid = source >= 0
            at = np.where(valid, source, 0)
            scale = self.texel[np.maximum(canvas.island[ay0:ay1, ax0:ax1], 0)][..., None]
            signal = np.where(valid, ao[at], 0.0).astype(np.float32)[..., None]
            guides, release = denoise.upload_guides(np.concatenate([position[at] / scale, valid[..., None]], axis=-1),
                                                    normal[at])
            try:
                result = denoise.atrous(signal, guides, footprint, self.iterations, LUMINANCE_STOPS)
            finally:
                release()
            interior = result[y0 - ay0:y0 - ay0 + th, x0 - ax0:x0 - ax0 + tw, 0]
            flat_out[canvas.source[y0:y0 + th, x0:x0 + tw][own]] = interior[own]
            yield

    def run(self) -> Iterator[float]:
        out = self.ao.copy()
        if self.islands.size == 0:
            return out
        canvas = self.canvas()
        steps = 2 * sum(1 for _ in _tiles(canvas.size, self.tile))
        done = 0
        self.report["seam_links"] = 0
        for _ in self.link_seams(canvas):
            done += 1
            yield done / steps
        for _ in self.filter(canvas, out):
            done += 1
            yield min(done / steps, 1.0)
        cw, ch = canvas.size
        self.report.update({"islands": int(self.islands.size), "canvas": [cw, ch], "reach": self.reach,
                            "texel_size": [float(self.texel.min()), float(self.texel.max())],
                            "stretch_limit": STRETCH_LIMIT})
        return out


def fill_margin(out: np.ndarray, kind: np.ndarray, guides: UVGuides, texel_island: np.ndarray,
                island: np.ndarray) -> dict:
    """Margin texels from denoised island texels, in place: each takes the island texel
    (of the island its locator point lies on) nearest to that point: for an extend
    margin the island's nearest border texel, as Blender extends it; for an
    adjacent-faces margin the texel of the neighbouring island where the margin's
    unfolded point lies, a denoised estimate of the surface across the edge. Those with
    no such texel within two texels are grown from their filled neighbours; any still
    left (a margin reaching in from an island outside the image, with no baked texel
    beside it) are marked unbaked in ``kind``, never left black as if baked. Returns
    the counts grown and unfilled."""
    counts = {"margin_grown": 0, "margin_unfilled": 0}
    if not guides.margin_texels:
        return counts
    h, w = out.shape
    flat = out.reshape(-1)
    texels = np.concatenate(guides.margin_texels)
    if texels.size == 0:
        return counts
    points = np.concatenate(guides.margin_points).astype(np.float64)
    want = island[np.concatenate(guides.margin_triangles)]
    base = np.floor(points).astype(np.int64)
    best = np.full(texels.size, -1, np.int64)
    best_d = np.full(texels.size, np.inf)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            x, y = base[:, 0] + dx, base[:, 1] + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            at = np.where(ok, y * w + x, 0)
            ok &= (texel_island[at] == want) & (want >= 0)
            d = (x + 0.5 - points[:, 0]) ** 2 + (y + 0.5 - points[:, 1]) ** 2
            better = ok & (d < best_d)
            best[better], best_d[better] = at[better], d[better]
    found = best >= 0
    flat[texels[found]] = flat[best[found]]
    missing = texels[~found]
    filled = (kind.reshape(-1) == 1).copy()
    filled[texels[found]] = True
    grown = missing.size
    ring = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    while missing.size:
        total = np.zeros(missing.size)
        count = np.zeros(missing.size)
        my, mx = np.divmod(missing, w)
        for dy, dx in ring:
            x, y = mx + dx, my + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            at = np.where(ok, y * w + x, 0)
            ok &= filled[at]
            total += np.where(ok, flat[at], 0.0)
            count += ok
        now = count > 0
        if not now.any():
            break
        flat[missing[now]] = (total[now] / count[now]).astype(flat.dtype)
        filled[missing[now]] = True
        missing = missing[~now]
    kind.reshape(-1)[missing] = 0
    return {"margin_grown": grown - int(missing.size), "margin_unfilled": int(missing.size)}


# -- vertex bakes -----------------------------------------------------------------------------------

# The value stop: neighbours whose values differ by more than this many standard errors
# of the two estimates are kept apart (a contact shadow's edge), smaller differences are
# noise and averaged; the normal stop is the image denoiser's (edge_stops.glsl).
VALUE_STOP = 4.0
NORMAL_POWER = 128.0


def mesh_graph(slot_group: np.ndarray, group_vertex: np.ndarray, vertex_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges (a, b), a < b, between the groups (vertices or corner fans) of a vertex
    bake: along the triangles' edges (``slot_group`` (T, 3): the group of each triangle
    corner), and between groups whose vertices sit at the same position (a mesh split
    at a seam, as imported meshes often are, is one surface there)."""
    a = slot_group.ravel()
    b = np.roll(slot_group, -1, axis=1).ravel()
    position = core_bake.position_ids(vertex_positions)[group_vertex]
    order = np.argsort(position, kind="stable")
    same = position[order][1:] == position[order][:-1]
    a = np.concatenate([a, order[:-1][same]])
    b = np.concatenate([b, order[1:][same]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi
    pairs = np.unique(np.stack([lo[keep], hi[keep]], axis=1), axis=0)
    return pairs[:, 0], pairs[:, 1]


def smooth_vertices(values: np.ndarray, variance: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                    a: np.ndarray, b: np.ndarray, iterations: int) -> np.ndarray:
    """Edge-aware smoothing of per-group values on the mesh graph, ``iterations`` rounds
    of one ring each (the support grows by a ring per round, as the a-trous levels
    double theirs). A neighbour's weight: its distance relative to the mesh's typical
    edge (long edges reach farther than the neighbourhood a value stands for), the
    normal stop, and the value stop against the estimates' own noise (``variance``: each
    value's, from the spread of its points), which is filtered alongside with the
    squared weights as in the a-trous levels, so later rounds stop at smaller steps.
    A weighted mean: an unoccluded region stays exactly 1."""
    v = values.astype(np.float64)
    var = np.maximum(variance.astype(np.float64), 0.0)
    if a.size == 0:
        return v
    d = positions[b].astype(np.float64) - positions[a]
    length2 = np.einsum("ij,ij->i", d, d)
    # The typical edge: over real edges only (vertices split at seams are joined by
    # zero-length edges, which on split or flat-shaded meshes can be most of them).
    real = length2 > 0
    scale2 = max(float(np.median(length2[real])), 1e-30) if real.any() else 1e-30
    n = normals.astype(np.float64)
    facing = np.clip(np.einsum("ij,ij->i", n[a], n[b]), 0.0, 1.0)
    geometric = np.exp(-0.5 * length2 / scale2) * facing ** NORMAL_POWER
    for _ in range(int(iterations)):
        noise = VALUE_STOP * np.sqrt(var[a] + var[b]) + 1e-6
        w = geometric * np.exp(-np.abs(v[a] - v[b]) / noise)
        total = v + np.bincount(a, weights=w * v[b], minlength=v.size) + np.bincount(b, weights=w * v[a], minlength=v.size)
        weight = 1.0 + np.bincount(a, weights=w, minlength=v.size) + np.bincount(b, weights=w, minlength=v.size)
        w2 = w * w
        var = (var + np.bincount(a, weights=w2 * var[b], minlength=v.size)
               + np.bincount(b, weights=w2 * var[a], minlength=v.size)) / (weight * weight)
        v = total / weight
    return v
