"""GPU results back as image arrays, and the rendered window placed in the output frame.

GL stores a texture's rows bottom first; layers are images, row 0 at the top. A
cropped render (Blender's border) draws only its window, which ``place_in_output``
puts where it belongs in the full frame.
"""

from __future__ import annotations

import numpy as np

from .graph import Frame

GBUFFER_COMPONENTS = {"normal": 4, "depth": 1}


def texture_rows(tex, components: int) -> np.ndarray:
    """A float texture as GL stores it: (H, W, C), row 0 at the *bottom*."""
    w, h = tex.size
    return np.frombuffer(tex.read(), dtype=np.float32).reshape(h, w, components)


def read_texture(tex, components: int) -> np.ndarray:
    """A float texture as an image array: (H, W, C), row 0 at the top."""
    return texture_rows(tex, components)[::-1]


def gbuffer_pixels(frame: Frame, attachment: str) -> np.ndarray:
    """The full-resolution G-buffer's ``depth`` (H, W, 1) or ``normal`` (H, W, 4) as an
    image array, read back from the GPU once per frame however many passes want it."""
    key = f"gbuffer:{attachment}:pixels"
    if key not in frame.resources:
        texture = getattr(frame.resources["gbuffer"], attachment)
        frame.resources[key] = read_texture(texture, GBUFFER_COMPONENTS[attachment])
    return frame.resources[key]


def place_in_output(frame: Frame, window_pixels: np.ndarray, background) -> np.ndarray:
    """Put the rendered window into the output image (the full frame when not cropping)."""
    camera = frame.scene.camera
    out_w, out_h = camera.output_size()
    win = camera.window()
    if (out_w, out_h) == (win.width, win.height):
        return np.ascontiguousarray(window_pixels)
    full = np.empty((out_h, out_w, window_pixels.shape[2]), dtype=np.float32)
    full[...] = background
    top = out_h - win.y1  # window rows counted from the top of the frame
    full[top:top + win.height, win.x0:win.x1] = window_pixels
    return full
