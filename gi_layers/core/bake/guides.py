"""What a denoised UV bake keeps of its tiles for the denoiser: per texel, the face it
was baked from and its centre's surface sample (the filter's edge stops), and per
margin texel the point of the face the margin copies (``fill_margin``'s source). The
tiles are gone when the denoiser runs over the whole image, so this is gathered while
they are traced.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..gpu_layout import NO_TRIANGLE


@dataclass
class UVGuides:
    """What the denoiser needs of a UV bake, kept per texel (row 0 at the bottom) while
    the tiles are traced: the face each island texel was baked from, its surface sample
    (position in the bake frame, shading normal) and, per margin texel, the point of
    the face the margin copies (the locator's: nearest or unfolded)."""

    owner: np.ndarray  # (H, W) uint32: triangle of each island texel, NO_TRIANGLE elsewhere
    position: np.ndarray  # (H, W, 3) float32
    normal: np.ndarray  # (H, W, 3) float16 (the normal stop needs no more)
    margin_texels: list = field(default_factory=list)  # flat texel indices
    margin_points: list = field(default_factory=list)  # (N, 2) UV points in texel units
    margin_triangles: list = field(default_factory=list)  # (N,) the face each point lies on

    @classmethod
    def empty(cls, size: tuple[int, int]) -> "UVGuides":
        w, h = size
        return cls(np.full((h, w), NO_TRIANGLE, np.uint32), np.zeros((h, w, 3), np.float32),
                   np.zeros((h, w, 3), np.float16))

    def add_locator(self, x0: int, y0: int, locator: np.ndarray, kind: np.ndarray, uv_texels: np.ndarray) -> None:
        th, tw = kind.shape
        triangle = locator.view(np.uint32)[..., 0]
        self.owner[y0:y0 + th, x0:x0 + tw] = np.where(kind == 1, triangle, NO_TRIANGLE)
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
