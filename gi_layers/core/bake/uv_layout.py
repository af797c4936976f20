"""Where a UV bake draws each triangle, worked out once before any pass: the triangles'
UV area (collapsed ones are never drawn), which lie on an island's border, the box each
is drawn as and which tiles of the image those boxes meet.

Each UV triangle is drawn as its bounding box grown by a texel, and only those on an
island's border (``uv_border``) grown by the margin, so a dense mesh costs a few
fragments per texel, not a margin-wide box per triangle. The image is baked tile by
tile, so memory stays bounded at any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import BakeError
from .mesh import BakeMesh
from .topology import uv_border
from .upload import BakeTextures

# Box growth in texels: a texel whose square meets a triangle has its centre within half
# a texel of it (plus rounding); island borders add the margin to that slack.
INNER_REACH = 1.5
BORDER_SLACK = 3.0


def image_tiles(size: tuple[int, int], tile: int):
    """The tiles (x0, y0, width, height) covering an image of ``size``, row by row."""
    w, h = size
    for y0 in range(0, h, tile):
        for x0 in range(0, w, tile):
            yield x0, y0, min(tile, w - x0), min(tile, h - y0)


@dataclass
class UVLayout:
    """The baked triangles' UVs in texels and how each is drawn, tile by tile."""

    size: tuple[int, int]
    uv: np.ndarray  # (T, 3, 2) float64 UVs in texel units
    area: np.ndarray  # (T,) float64 UV area in texels
    border: np.ndarray  # (T,) bool: on an island's border, drawn margin-wide
    border_reach: float
    tiles: list[tuple[int, int, int, int]]
    tile_triangles: list[np.ndarray]  # per tile: the triangles whose boxes meet it

    @property
    def zero_area(self) -> int:
        return int(np.count_nonzero(self.area == 0))

    @property
    def outside(self) -> int:
        """Triangles wholly outside the image (the 0..1 UV square)."""
        uv = self.uv
        return int(np.count_nonzero((uv.max(axis=1) <= 0).any(axis=1) | (uv.min(axis=1) >= self.size).any(axis=1)))

    def owner_boxes(self, ids: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """Boxes reaching the texels the triangles own (coverage, the shared texels' owners)."""
        return [(ids, INNER_REACH)]

    def locator_boxes(self, ids: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """Boxes reaching the owned texels, and for island borders the margin too."""
        border = self.border[ids]
        return [(ids[~border], INNER_REACH), (ids[border], self.border_reach)]


def plan_layout(textures: BakeTextures, meshes: list[BakeMesh], size: tuple[int, int], margin: int,
                tile: int) -> UVLayout:
    """The layout of ``textures``' UVs in an image of ``size`` cut into ``tile``-wide
    tiles; refuses a UV map without area."""
    w, h = size
    uv = textures.uv_texels.astype(np.float64)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    if np.count_nonzero(area == 0) == textures.count:
        raise BakeError(
            f"the UV map of {', '.join(repr(m.name) for m in meshes)} has no area (every face's UVs are "
            "collapsed to a point or a line): unwrap it first")
    border_reach = margin + BORDER_SLACK
    usable = np.flatnonzero(area > 0)
    border = np.zeros(textures.count, bool)
    border[usable] = uv_border(textures.uv_texels[usable])  # a collapsed face shares no edge
    reach = np.where(border, border_reach, INNER_REACH)[:, None]
    box_lo, box_hi = uv.min(axis=1) - reach, uv.max(axis=1) + reach
    tiles = list(image_tiles((w, h), tile))
    tile_triangles = []
    for x0, y0, tw, th in tiles:
        inside = (box_hi[usable, 0] >= x0) & (box_lo[usable, 0] <= x0 + tw) & \
                 (box_hi[usable, 1] >= y0) & (box_lo[usable, 1] <= y0 + th)
        tile_triangles.append(usable[inside])
    return UVLayout((w, h), uv, area, border, border_reach, tiles, tile_triangles)
