"""Ray-traced AO from any set of surface samples (camera hits, bake texels).

Progressive (``progressive.accumulate``): batches of rays are added into a running
count and the sequence continues across batches. The mean of n binary visibility samples is the
estimate; its standard error is at most sqrt(p (1 - p) / n) (stratification only
lowers it), which the tests use for their z-scores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from ..readback import texture_rows
from .gpu import GridTextures
from .progressive import accumulate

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


@dataclass(frozen=True)
class SurfaceSamples:
    """Surface samples on the GPU (``raytrace/surfaces.glsl``): ``textures`` by sampler
    name (``SURFACE_TEXTURES``), as the shaders that start rays from them bind them."""

    textures: dict
    fbo: object
    size: tuple[int, int]

    @classmethod
    def create(cls, owner: GLObjects, size: tuple[int, int]) -> SurfaceSamples:
        return owner.own(cls(*surface_targets(size), size))

    def covered(self) -> np.ndarray:
        """(H, W) bool, GL row order: the texels that hold a surface (position.w = 1)."""
        return texture_rows(self.textures["u_surface_position"], 4)[..., 3] > 0.5

    def release(self) -> None:
        self.fbo.release()
        for tex in self.textures.values():
            tex.release()


def trace_ao(grid: GridTextures, surfaces: dict, size: tuple[int, int], samples: int, distance: float,
             seed: int = 0, batch: int = 8, first_sample: int = 0) -> np.ndarray:
    """Fraction of unoccluded rays per texel, (H, W) float32 with row 0 at the *bottom*
    (GL order; callers flip for images). Texels without a surface read 0.
    ``first_sample``: where in the per-texel sequence these rays start, so calls that
    split one estimate (a bake's sub-texel passes) keep one stratified sequence."""
    fraction = accumulate(
        "raytrace/ao.frag", size, samples, batch, {**surfaces, **grid.textures()},
        {**grid.uniforms(), "u_distance": float(distance), "u_seed": int(seed) & 0xFFFFFFFF}, components=1,
        first_sample=first_sample)
    return fraction.reshape(size[1], size[0])
