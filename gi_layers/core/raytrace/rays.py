"""Rays and hits as the tracer's two modes share them: the ray arrays, their upload as
textures, and what comes back.

Both traversal modes (``gpu.trace_rays``'s single pass and ``staged.trace_staged``) read
rays from the same textures and return the same ``Hits``, so they can be compared bit
for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..gpu_layout import NO_TRIANGLE

# Rays to a row of the ray textures, unless the caller gives its image's width: rays
# from an image's pixels keep their rows then, so the rays a GPU (or llvmpipe, in 4x4
# blocks) shades together are neighbours that take similar paths, as in a render.
RAY_TEXTURE_WIDTH = 1024


@dataclass
class Hits:
    t: np.ndarray  # (N,) float32; tmax where nothing was hit
    triangle: np.ndarray  # (N,) uint32; NO_TRIANGLE where nothing was hit
    uv: np.ndarray  # (N, 2) float32 barycentric weights of v1 and v2 (as stored: an instance's in object space)
    instance: np.ndarray  # (N,) uint32 the hit's instance (Instances index); NO_INSTANCE for a world triangle

    @property
    def hit(self) -> np.ndarray:
        return self.triangle != NO_TRIANGLE


def ray_textures(origins, directions, tmin, tmax, width: int = RAY_TEXTURE_WIDTH):
    """Rays as two RGBA32F textures, one texel per ray (origin, tmin) and (direction,
    tmax), ``width`` to a row; the extra texels of the last row are padding."""
    if width < 1:
        raise ValueError(f"rays go at least one to a row, not {width}")
    n = origins.shape[0]
    rows = max(1, -(-n // width))
    size = (min(max(n, 1), width), rows)
    padded = size[0] * size[1]
    o = np.zeros((padded, 4), np.float32)
    d = np.zeros((padded, 4), np.float32)
    d[:, 2] = -1.0  # padding rays: harmless, never read back
    o[:n, :3], o[:n, 3] = origins, tmin
    d[:n, :3], d[:n, 3] = directions, tmax
    return size, [gl.data_texture(size, 4, data.tobytes()) for data in (o, d)]


def ray_arrays(origins, directions, tmin, tmax):
    """Rays as the tracer takes them: (N, 3) float32 origins and directions, and (N,)
    float32 tmin and tmax (scalars broadcast)."""
    origins = np.ascontiguousarray(origins, np.float32).reshape(-1, 3)
    directions = np.ascontiguousarray(directions, np.float32).reshape(-1, 3)
    n = origins.shape[0]
    tmin = np.broadcast_to(np.asarray(tmin, np.float32), (n,))
    tmax = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
    return origins, directions, tmin, tmax
