"""Steps 2 and 3 of a UV bake, one tile at a time (one tile's textures live only while
it is baked):

2. the locator (``bake/locate.vert/.frag``): the triangle of each texel, and for margin
   texels the nearest triangle's point, extended or unfolded into the adjacent face;
   a shared texel goes to the last face covering its centre (``coverage``);
3. for each sub-texel pass (``sampling``): the texels' sample points
   (``bake/subtexel.frag``), the surface samples (``bake/points.frag``) and
   ``raytrace.ao.trace_ao`` against the whole scene's grid, which holds every object
   within the AO distance of the baked ones (other objects occlude too).

With denoising the tiles also keep each texel's face and its centre's surface sample
(``UVGuides``), and margin texels are located but not traced: the denoiser fills them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .. import gl
from ..gl_objects import GLObjects, RenderTarget
from ..raytrace.ao import SurfaceSamples, trace_ao
from .coverage import Coverage
from .drawing import draw_boxes
from .guides import UVGuides
from .sampling import SubtexelPasses, trace_seed
from .upload import BakeTextures
from .uv_layout import UVLayout


def locator_rules(margin: int, margin_type: str, conservative: bool) -> dict:
    """The locator's uniforms: how far the margin reaches, whether it unfolds into the
    adjacent faces, and which texels a face owns (those its square meets, or its centre)."""
    return {"u_margin": float(margin), "u_adjacent": int(margin_type == "ADJACENT_FACES"),
            "u_conservative": int(bool(conservative))}


@dataclass(frozen=True)
class _TileTargets:
    """What one tile is located and traced in: the locator (each texel's triangle, drawn
    with a depth test that picks the face owning a shared texel), the sub-texel pass's
    sample points, and the surface samples the rays leave from."""

    locator: object
    locator_fbo: object
    points: RenderTarget
    surfaces: SurfaceSamples

    @classmethod
    def create(cls, owner: GLObjects, size: tuple[int, int]) -> _TileTargets:
        """Empty targets of one tile's ``size``, ``owner``'s to release."""
        locator = owner.texture(size, 4)
        depth = owner.own(gl.context().depth_texture(size))
        return cls(locator, owner.framebuffer([locator], depth), owner.target(size, 4),
                   SurfaceSamples.create(owner, size))


class UVTiles:
    """A UV bake's ``ao`` (H, W) and ``kind`` (0 nothing, 1 inside a UV triangle, 2
    margin), row 0 at the bottom, baked tile by tile: ``bake`` yields after every pass."""

    def __init__(self, layout: UVLayout, textures: BakeTextures, coverage: Coverage, grid, passes: SubtexelPasses,
                 rules: dict, distance: float, seed: int, batch: int, guides: UVGuides | None):
        self.layout, self.textures, self.coverage, self.grid = layout, textures, coverage, grid
        self.passes, self.rules, self.guides = passes, rules, guides
        self.distance, self.seed, self.batch = distance, seed, batch
        self.uv_textures = {"u_bake_uvs": textures.uvs, "u_bake_adjacent": textures.adjacent}
        w, h = layout.size
        self.ao = np.zeros((h, w), np.float32)
        self.kind = np.zeros((h, w), np.uint8)
        self.locate_seconds = self.trace_seconds = 0.0

    @property
    def steps(self) -> int:
        """How many times ``bake`` yields: every pass of every tile with triangles."""
        return sum(ids.size > 0 for ids in self.layout.tile_triangles) * self.passes.count

    def bake(self) -> Iterator[None]:
        for tile_index, (tile, ids) in enumerate(zip(self.layout.tiles, self.layout.tile_triangles, strict=True)):
            if ids.size:
                yield from self._bake_tile(tile_index, tile, ids)

    def _bake_tile(self, tile_index: int, tile: tuple[int, int, int, int], ids: np.ndarray) -> Iterator[None]:
        x0, y0, tw, th = tile
        total = np.zeros((th, tw), np.float64)
        with GLObjects() as scratch:
            targets = _TileTargets.create(scratch, (tw, th))
            t0 = time.perf_counter()
            self._locate(tile_index, tile, ids, targets)
            self.locate_seconds += time.perf_counter() - t0
            yield from self._trace(tile_index, tile, targets, total)
        self.ao[y0:y0 + th, x0:x0 + tw] = (total / self.passes.samples).astype(np.float32)

    def _locate(self, tile_index: int, tile: tuple[int, int, int, int], ids: np.ndarray,
                targets: _TileTargets) -> None:
        """Locate the tile's texels into ``targets.locator`` and ``kind`` (and the guides)."""
        ctx = gl.context()
        x0, y0, tw, th = tile
        prog = gl.program("bake/locate.vert", "bake/locate.frag")
        targets.locator_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        try:
            ctx.depth_func = "<"
            draw_boxes(prog, targets.locator_fbo, tile, self.layout.locator_boxes(ids), self.uv_textures,
                       {**self.rules, "u_owners_only": 0})
            if self.coverage.has_shared(tile_index):
                # Texel centres two or more faces own go to the last face: only owners
                # drawn again, in triangle order, equal depths passing (bake/locate.frag).
                ctx.depth_func = "<="
                draw_boxes(prog, targets.locator_fbo, tile, self.layout.owner_boxes(ids), self.uv_textures,
                           {**self.rules, "u_owners_only": 1})
        finally:
            ctx.disable(ctx.DEPTH_TEST)
        loc = np.frombuffer(targets.locator.read(), np.float32).reshape(th, tw, 4)
        kind = self.kind[y0:y0 + th, x0:x0 + tw]
        kind[...] = np.rint(loc[..., 3]).astype(np.uint8)
        if self.guides is not None:
            self.guides.add_locator(x0, y0, loc, kind, self.textures.uv_texels)
            # Margin texels are filled from the denoised island texels: none is traced.
            traced = loc.copy()
            traced[..., 3] = np.where(traced[..., 3] == 1.0, 1.0, 0.0)
            targets.locator.write(traced.tobytes())
        self.coverage.list_shared(tile_index, tile, loc)

    def _trace(self, tile_index: int, tile: tuple[int, int, int, int], targets: _TileTargets,
               total: np.ndarray) -> Iterator[None]:
        """Trace the located texels pass by pass, summing each pass's rays into ``total``."""
        x0, y0, tw, th = tile
        for j, (rays, offset) in enumerate(zip(self.passes.rays, self.passes.offsets, strict=True)):
            gl.fullscreen("bake/subtexel.frag", targets.points.fbo, {"u_locator": targets.locator, **self.uv_textures},
                          {"u_tile_origin": (float(x0), float(y0)), "u_jitter": tuple(float(x) for x in offset)})
            gl.fullscreen("bake/points.frag", targets.surfaces.fbo,
                          {"u_locator": targets.points.texture, "u_bake_vertices": self.textures.vertices,
                           "u_bake_normals": self.textures.normals})
            t0 = time.perf_counter()
            # One seed per tile and the sequence continued across passes: the
            # directions stay one stratified set while the passes move the points.
            part = trace_ao(self.grid, targets.surfaces.textures, (tw, th), rays, self.distance,
                            trace_seed(self.seed, tile_index), self.batch, first_sample=self.passes.first_sample(j))
            self.trace_seconds += time.perf_counter() - t0
            total += part.astype(np.float64) * rays
            if self.guides is not None and j == 0:  # pass 0 samples the texel centres: the guides
                self.guides.add_surfaces(x0, y0, *(np.frombuffer(targets.surfaces.textures[name].read(), np.float32)
                                                   .reshape(th, tw, 4)
                                                   for name in ("u_surface_position", "u_surface_normal")))
            yield
