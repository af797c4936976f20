"""Ray-traced AO from any set of surface samples (camera hits, bake texels).

Progressive (``progressive.accumulate_texture``): batches of rays are added into a
running count and the sequence continues across batches. The mean of n binary visibility samples is the
estimate; its standard error is at most sqrt(p (1 - p) / n) (stratification only
lowers it), which the tests use for their z-scores.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from .gpu import GridTextures
from .progressive import accumulate_texture

SURFACE_TEXTURES = ("u_surface_position", "u_surface_normal", "u_surface_geometric", "u_surface_lift")


def surface_targets(size: tuple[int, int]) -> tuple[dict, object]:
    """Four empty RGBA32F surface-sample textures of ``size`` and a framebuffer over them."""
    ctx = gl.context()
    textures = {}
    for name in SURFACE_TEXTURES:
        tex = ctx.texture(size, 4, dtype="f4")
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        textures[name] = tex
    return textures, ctx.framebuffer(color_attachments=list(textures.values()))


def trace_ao(grid: GridTextures, surfaces: dict, size: tuple[int, int], samples: int, distance: float,
             seed: int = 0, batch: int = 8, first_sample: int = 0) -> np.ndarray:
    """Fraction of unoccluded rays per texel, (H, W) float32 with row 0 at the *bottom*
    (GL order; callers flip for images). Texels without a surface read 0.
    ``first_sample``: where in the per-texel sequence these rays start, so calls that
    split one estimate (a bake's sub-texel passes) keep one stratified sequence."""
    texture, release = trace_ao_texture(grid, surfaces, size, samples, distance, seed, batch, first_sample)
    try:
        return np.frombuffer(texture.read(), np.float32).reshape(size[1], size[0]).copy()
    finally:
        release()


def trace_ao_texture(grid: GridTextures, surfaces: dict, size: tuple[int, int], samples: int, distance: float,
                     seed: int = 0, batch: int = 8, first_sample: int = 0):
    """Like ``trace_ao`` but leaves the result on the GPU for further passes (a blur):
    returns (R32F texture of the unoccluded fraction, function releasing it)."""
    return accumulate_texture(
        "raytrace/ao.frag", size, samples, batch, {**surfaces, **grid.textures()},
        {**grid.uniforms(), "u_distance": float(distance), "u_seed": int(seed) & 0xFFFFFFFF}, components=1,
        first_sample=first_sample)
