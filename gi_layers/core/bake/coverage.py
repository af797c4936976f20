"""Step 1 of a UV bake, over every tile before any ray is traced: how many UV triangles
own each texel centre (``bake/coverage.frag``). Two or more make a shared texel.

Islands that touch within a texel share a few (Smart UV Project packs islands edge to
edge: a Suzanne subdivided three times shares 0.14 % of its texels at 512²); those are
baked, each from one face, with a warning. More than ``SHARED_TEXELS_LIMIT`` of the
baked texels means a stacked or mirrored layout, refused (unless allowed) here, so a
bad layout costs no trace. A shared texel goes to the highest-numbered of its faces
(``SHARED_TEXEL_RULE``), as in Blender's bake; the report lists the first ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from .drawing import draw_boxes
from .errors import BakeError
from .mesh import BakeMesh, owner_of
from .upload import BakeTextures
from .uv_layout import UVLayout

# Above this share of the baked texels, texel centres covered by two or more faces are
# not islands touching within a texel but a stacked or mirrored layout: refused unless
# overlaps are allowed.
SHARED_TEXELS_LIMIT = 0.01
SHARED_TEXEL_RULE = ("each is baked from the last face covering its centre (the highest face index, as in Blender's "
                     "bake; in an atlas, of the last object named)")
SHARED_TEXELS_LISTED = 100_000  # at most this many shared texels (the first, tile by tile) are listed in a report
ALLOW_OVERLAP_HINT = "--allow-overlap (Python: allow_overlap=True; bake panel: Allow Overlap)"


@dataclass
class Coverage:
    """The texels some face owns and those two or more do, and the first shared texels
    with the face each was baked from (listed as the locator finds their owners)."""

    covered: int
    overlapping: int
    shared_bits: dict[int, np.ndarray]  # tile index -> its shared texels, packed bits
    listed_x: list = field(default_factory=list)
    listed_y: list = field(default_factory=list)
    listed_triangle: list = field(default_factory=list)

    @property
    def share(self) -> float:
        return self.overlapping / self.covered

    def has_shared(self, tile_index: int) -> bool:
        return tile_index in self.shared_bits

    def check(self, meshes: list[BakeMesh], size: tuple[int, int], allow_overlap: bool) -> list[str]:
        """Refuse a layout that covers nothing, or a stacked one unless overlaps are
        allowed; the warnings for the user about the shared texels baked."""
        if self.covered == 0:
            raise BakeError(
                f"the UV map of {', '.join(repr(m.name) for m in meshes)} covers no texel of the {size[0]}x{size[1]} "
                "image (its islands lie outside the 0..1 UV square or are smaller than a texel)")
        share, overlapping, covered = self.share, self.overlapping, self.covered
        names = ", ".join(repr(m.name) for m in meshes)
        if share > SHARED_TEXELS_LIMIT and not allow_overlap:
            raise BakeError(
                f"overlapping UVs: {overlapping:,} of {covered:,} baked texels ({share:.2%}) are covered by more than "
                f"one face of {names}, over the {SHARED_TEXELS_LIMIT:.0%} that islands touching within a texel share: "
                "the layout is stacked or mirrored. Unwrap without overlaps (UV > Pack Islands), or bake anyway with "
                f"{ALLOW_OVERLAP_HINT}, each such texel from the last face covering it")
        if not overlapping:
            return []
        why = ("UV islands touching within a texel" if share <= SHARED_TEXELS_LIMIT else
               "a stacked or mirrored layout, baked as overlaps are allowed")
        return [f"{overlapping:,} of {covered:,} baked texels ({share:.2%}) are covered by more than one "
                f"face of {names} ({why}): {SHARED_TEXEL_RULE}"]

    def list_shared(self, tile_index: int, tile: tuple[int, int, int, int], locator: np.ndarray) -> None:
        """Note a tile's shared texels and their faces (``locator``: the tile's located
        texels), while fewer than ``SHARED_TEXELS_LISTED`` are listed."""
        room = SHARED_TEXELS_LISTED - sum(a.size for a in self.listed_x)
        if not self.has_shared(tile_index) or room <= 0:
            return
        x0, y0, tw, th = tile
        shared = np.unpackbits(self.shared_bits[tile_index], count=tw * th).astype(bool).reshape(th, tw)
        ys, xs = (a[:room] for a in np.nonzero(shared))
        self.listed_x.append(x0 + xs)
        self.listed_y.append(y0 + ys)
        self.listed_triangle.append(locator.view(np.uint32)[ys, xs, 0].astype(np.int64))

    def report(self, meshes: list[BakeMesh]) -> dict:
        xs, ys, tris = (np.concatenate(a) if a else np.zeros(0, np.int64)
                        for a in (self.listed_x, self.listed_y, self.listed_triangle))
        order = np.lexsort((xs, ys))
        objs, faces = owner_of(meshes, tris[order])
        named_faces = all(m.triangle_faces is not None for m in meshes)
        return {
            "count": self.overlapping, "covered_texels": self.covered, "share": self.share,
            "limit": SHARED_TEXELS_LIMIT, "rule": SHARED_TEXEL_RULE, "listed": int(order.size),
            # x, y: the texel (row 0 at the bottom); the face it was baked from: a mesh face index
            # where the caller gave the faces (the Blender side does), else a triangle index.
            "columns": ["x", "y", "object", "face" if named_faces else "triangle"],
            "texels": [[int(x), int(y), meshes[o].name, int(f)]
                       for x, y, o, f in zip(xs[order], ys[order], objs, faces, strict=True)],
        }


def _owner_counts(prog, textures: BakeTextures, layout: UVLayout, tile: tuple[int, int, int, int],
                  ids: np.ndarray) -> np.ndarray:
    """How many of the triangles ``ids`` own each texel centre of one tile (flat)."""
    ctx = gl.context()
    _, _, tw, th = tile
    with GLObjects() as scratch:
        counts = scratch.target((tw, th))
        counts.fbo.clear(0.0, 0.0, 0.0, 0.0)
        ctx.enable(ctx.BLEND)
        try:
            ctx.blend_func = ctx.ONE, ctx.ONE
            draw_boxes(prog, counts.fbo, tile, layout.owner_boxes(ids),
                       {"u_bake_uvs": textures.uvs, "u_bake_adjacent": textures.adjacent}, {})
        finally:
            ctx.disable(ctx.BLEND)
        return np.frombuffer(counts.texture.read(), np.float32)


def measure_coverage(layout: UVLayout, textures: BakeTextures) -> Coverage:
    """Count the owners of every texel centre of the image, tile by tile."""
    prog = gl.program("bake/locate.vert", "bake/coverage.frag")
    covered = overlapping = 0
    shared_bits = {}
    for tile_index, (tile, ids) in enumerate(zip(layout.tiles, layout.tile_triangles, strict=True)):
        if ids.size == 0:
            continue
        counts = _owner_counts(prog, textures, layout, tile, ids)
        covered += int(np.count_nonzero(counts >= 1))
        shared = counts >= 2
        if shared.any():
            overlapping += int(np.count_nonzero(shared))
            shared_bits[tile_index] = np.packbits(shared)
    return Coverage(covered, overlapping, shared_bits)
