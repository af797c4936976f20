"""Progressive per-pixel sums: a shader adds a batch of samples to a running sum.

Two float textures ping-pong (a draw must not read the texture it writes), so a large
sample count never runs as one long draw (drivers reset draws that take seconds) and
sample ``u_first_sample + i`` continues one sequence across batches. The shader reads
``u_previous`` (the sum so far), ``u_first_sample`` and ``u_samples`` (this batch) and
writes the new sum; shaders that declare ``u_scale`` get 1 / samples on the last batch
and may write the mean there instead (``raytrace/ao.frag`` does, so a blur can follow on
the GPU).
"""

from __future__ import annotations

import numpy as np

from .. import gl


def accumulate_texture(fragment: str, size: tuple[int, int], samples: int, batch: int,
                       textures: dict, uniforms: dict, components: int = 4, first_sample: int = 0):
    """Run the batches; returns (the final texture, a function releasing it).
    ``first_sample`` offsets the sequence (callers splitting one estimate over calls)."""
    ctx = gl.context()
    samples, batch = max(1, int(samples)), max(1, int(batch))
    targets = []
    for _ in range(2):
        tex = ctx.texture(size, components, dtype="f4")
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        targets.append((tex, ctx.framebuffer(color_attachments=[tex])))

    def release():
        for tex, fbo in targets:
            fbo.release()
            tex.release()

    try:
        targets[0][1].clear(0.0, 0.0, 0.0, 0.0)
        done, current = 0, 0
        while done < samples:
            count = min(batch, samples - done)
            last = done + count == samples
            gl.fullscreen(fragment, targets[1 - current][1], {"u_previous": targets[current][0], **textures},
                          {**uniforms, "u_first_sample": first_sample + done, "u_samples": count,
                           "u_scale": 1.0 / samples if last else 1.0})
            done += count
            current = 1 - current
    except Exception:
        release()
        raise
    return targets[current][0], release


def accumulate(fragment: str, size: tuple[int, int], samples: int, batch: int,
               textures: dict, uniforms: dict, components: int = 4) -> np.ndarray:
    """(H, W, components) float32 sums over ``samples``, row 0 at the *bottom* (GL order)."""
    texture, release = accumulate_texture(fragment, size, samples, batch, textures, uniforms, components)
    try:
        return np.frombuffer(texture.read(), np.float32).reshape(size[1], size[0], components).copy()
    finally:
        release()
