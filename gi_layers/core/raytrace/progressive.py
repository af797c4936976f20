"""Progressive per-pixel sums: a shader adds a batch of samples to a running sum.

Two float textures ping-pong (a draw must not read the texture it writes), so a large
sample count never runs as one long draw (drivers reset draws that take seconds) and
sample ``u_first_sample + i`` continues one sequence across batches. The shader reads
``u_previous`` (the sum so far), ``u_first_sample`` and ``u_samples`` (this batch) and
writes the new sum; shaders that declare ``u_scale`` get 1 / samples on the last batch
and may write the mean there instead (``raytrace/ao.frag`` does). A shader keeping
several sums (``outputs``) writes them to as many draw buffers and reads them back as
``u_previous``, ``u_previous_1``, ...
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from ..readback import texture_rows


def accumulate(fragment: str, size: tuple[int, int], samples: int, batch: int, textures: dict, uniforms: dict,
               components: int = 4, first_sample: int = 0, outputs: int = 1) -> np.ndarray:
    """(H, W, outputs x components) float32 sums over ``samples`` (the outputs side by
    side), row 0 at the *bottom* (GL order). ``first_sample`` offsets the sequence
    (callers splitting one estimate over calls)."""
    samples, batch = max(1, int(samples)), max(1, int(batch))
    names = ["u_previous"] + [f"u_previous_{k}" for k in range(1, outputs)]
    with GLObjects() as scratch:
        sides = []
        for _ in range(2):
            sums = [scratch.texture(size, components) for _ in names]
            sides.append((sums, scratch.framebuffer(sums)))
        sides[0][1].clear(0.0, 0.0, 0.0, 0.0)
        done, current = 0, 0
        while done < samples:
            count = min(batch, samples - done)
            last = done + count == samples
            previous = dict(zip(names, sides[current][0], strict=True))
            gl.fullscreen(fragment, sides[1 - current][1], {**previous, **textures},
                          {**uniforms, "u_first_sample": first_sample + done, "u_samples": count,
                           "u_scale": 1.0 / samples if last else 1.0})
            done += count
            current = 1 - current
        return np.concatenate([texture_rows(t, components) for t in sides[current][0]], axis=-1)
