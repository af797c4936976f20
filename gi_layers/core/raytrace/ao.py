"""Ray-traced AO from any set of surface samples (camera hits, bake texels).

Progressive (``progressive.accumulate``): batches of rays are added into a running
count and the sequence continues across batches. The mean of n binary visibility samples is the
estimate; its standard error is at most sqrt(p (1 - p) / n) (stratification only
lowers it), which the tests use for their z-scores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gl_objects import GLObjects
from ..readback import texture_rows
from .gpu import GridTextures
from .progressive import accumulate

SURFACE_TEXTURES = ("u_surface_position", "u_surface_normal", "u_surface_geometric", "u_surface_lift")


@dataclass(frozen=True)
class SurfaceSamples:
    """Surface samples on the GPU (``raytrace/surfaces.glsl``): ``textures`` by sampler
    name (``SURFACE_TEXTURES``), as the shaders that start rays from them bind them, and
    ``fbo``, the framebuffer a shader writes them through. Samples of camera rays also
    keep ``hits`` (RGBA32UI, the fbo's last attachment): the hit each one is (triangle,
    instance, barycentrics' float bits; NO_TRIANGLE where none), so that passes shading
    the camera's hits read them rather than trace the camera rays again
    (``raytrace/camera_ray.glsl``, ``recorded_camera_hit``)."""

    textures: dict
    fbo: object
    size: tuple[int, int]
    hits: object | None = None

    @classmethod
    def create(cls, owner: GLObjects, size: tuple[int, int], camera_hits: bool = False) -> SurfaceSamples:
        """Empty RGBA32F surface samples of ``size``, ``owner``'s to release, with
        ``hits`` when ``camera_hits``."""
        textures = {name: owner.texture(size, 4) for name in SURFACE_TEXTURES}
        hits = owner.texture(size, 4, dtype="u4") if camera_hits else None
        attachments = list(textures.values()) + ([hits] if hits is not None else [])
        return cls(textures, owner.framebuffer(attachments), size, hits)

    def covered(self) -> np.ndarray:
        """(H, W) bool, GL row order: the texels that hold a surface (position.w = 1)."""
        return texture_rows(self.textures["u_surface_position"], 4)[..., 3] > 0.5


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
