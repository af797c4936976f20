"""Seam-free denoising of a UV bake (``denoise="fast"``), in texture space.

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
denoised island texels, as the user's margin type prescribes (``margin.fill_margin``).

The canvas is denoised tile by tile (as the image is baked: ``image_tiles``), each tile
uploaded with an apron of the filter's reach and only its interior kept, so the result
has no tile seams and GPU memory stays bounded; every island keeps its texels' grid on
the canvas (it is moved by whole texels).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .. import denoise, gl
from ..gl_objects import GLObjects
from .denoise_settings import LUMINANCE_STOPS, reach
from .drawing import bind
from .errors import BakeError
from .guides import UVGuides
from .uv_layout import image_tiles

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


class UVDenoiser:
    """Seam-free denoising of one UV bake; ``run`` is a generator of progress fractions
    returning the denoised AO (island texels; the rest as given).

    ``island``, ``border_edges``: ``topology.uv_islands``'s, per baked triangle. Edge stops are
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
            raise BakeError(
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
        for x0, y0, tw, th in image_tiles(canvas.size, self.tile):
            rects = canvas.rects[border_island]
            mine = (rects[:, 2] > x0) & (rects[:, 0] < x0 + tw) & (rects[:, 3] > y0) & (rects[:, 1] < y0 + th)
            if not mine.any():
                continue
            with GLObjects() as scratch:
                out = scratch.texture((tw, th), 4)
                fbo = scratch.framebuffer([out], scratch.own(ctx.depth_texture((tw, th))))
                buffers = [scratch.own(ctx.buffer(np.ascontiguousarray(a).tobytes())) for a in
                           (border[mine].astype(np.int32), canvas.offsets[border_island[mine]].astype(np.float32),
                            rects[mine].astype(np.float32), bits[mine])]
                vao = scratch.own(ctx.vertex_array(prog, [
                    (buffers[0], "1i /i", "in_triangle"), (buffers[1], "2f /i", "in_offset"),
                    (buffers[2], "4f /i", "in_rect"), (buffers[3], "1i /i", "in_border")]))
                fbo.use()
                fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                ctx.viewport = (0, 0, tw, th)
                ctx.enable(ctx.DEPTH_TEST)
                try:
                    ctx.depth_func = "<"
                    bind(prog, {"u_bake_uvs": self.data.uvs, "u_bake_adjacent": self.data.adjacent},
                         {"u_tile_origin": (float(x0), float(y0)), "u_tile_size": (float(tw), float(th)),
                          "u_reach": float(self.reach + 1)})
                    vao.render(ctx.TRIANGLES, vertices=6, instances=int(mine.sum()))
                finally:
                    ctx.disable(ctx.DEPTH_TEST)
                link = np.frombuffer(out.read(), np.float32).reshape(th, tw, 4)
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
        for x0, y0, tw, th in image_tiles(canvas.size, self.tile):
            own = canvas.own[y0:y0 + th, x0:x0 + tw]
            if not own.any():
                continue
            ax0, ay0, ax1, ay1 = max(0, x0 - r), max(0, y0 - r), min(cw, x0 + tw + r), min(ch, y0 + th + r)
            source = canvas.source[ay0:ay1, ax0:ax1]
            valid = source >= 0
            at = np.where(valid, source, 0)
            scale = self.texel[np.maximum(canvas.island[ay0:ay1, ax0:ax1], 0)][..., None]
            signal = np.where(valid, ao[at], 0.0).astype(np.float32)[..., None]
            with GLObjects() as scratch:
                guides = denoise.upload_guides(
                    scratch, np.concatenate([position[at] / scale, valid[..., None]], axis=-1), normal[at])
                result = denoise.atrous(signal, guides, footprint, self.iterations, LUMINANCE_STOPS)
            interior = result[y0 - ay0:y0 - ay0 + th, x0 - ax0:x0 - ax0 + tw, 0]
            flat_out[canvas.source[y0:y0 + th, x0:x0 + tw][own]] = interior[own]
            yield

    def run(self) -> Iterator[float]:
        out = self.ao.copy()
        if self.islands.size == 0:
            return out
        canvas = self.canvas()
        steps = 2 * sum(1 for _ in image_tiles(canvas.size, self.tile))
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
