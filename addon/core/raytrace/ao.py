"""Ray-traced AO from any set of surface samples (camera hits, bake texels).

Progressive: batches of rays are added into a running count (two textures, ping-pong:
reading and writing one texture in the same draw is undefined), so a large sample
count never runs as one long draw (GPU drivers reset draws that take seconds) and the
sequence continues across batches. The mean of n binary visibility samples is the
estimate; its standard error is at most sqrt(p (1 - p) / n) (stratification only
lowers it), which the tests use for their z-scores.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from .gpu import GridTextures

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
             seed: int = 0, batch: int = 8) -> np.ndarray:
    """Fraction of unoccluded rays per texel, (H, W) float32 with row 0 at the *bottom*
    (GL order; callers flip for images). Texels without a surface read 0."""
    ctx = gl.context()
    targets = []
    for _ in range(2):
        tex = ctx.texture(size, 1, dtype="f4")
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        targets.append((tex, ctx.framebuffer(color_attachments=[tex])))
    try:
        targets[0][1].clear(0.0, 0.0, 0.0, 0.0)
        done = 0
        current = 0
        while done < samples:
            count = min(batch, samples - done)
            source, (_, fbo) = targets[current][0], targets[1 - current]
            gl.fullscreen(
                "rt_ao.frag", fbo,
                {"u_previous": source, **surfaces, **grid.textures()},
                {**grid.uniforms(), "u_first_sample": done, "u_samples": count,
                 "u_distance": float(distance), "u_seed": int(seed) & 0xFFFFFFFF},
            )
            done += count
            current = 1 - current
        result = np.frombuffer(targets[current][0].read(), np.float32).reshape(size[1], size[0])
        return (result / max(1, samples)).astype(np.float32)
    finally:
        for tex, fbo in targets:
            fbo.release()
            tex.release()
