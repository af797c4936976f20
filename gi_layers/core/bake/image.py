"""Writing a UV bake to an image file: EXR (half or float) or PNG (8 or 16 bit, linear
values: AO is data, not colour), and checking the path and bit depth up front so a
long bake is never refused at the end.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..output_files import openimageio, check_output_path
from .errors import BakeError

IMAGE_BITS = {".exr": (16, 32), ".png": (8, 16)}


def check_image_path(path, bits: int | None):
    path = check_output_path(path, tuple(IMAGE_BITS))
    allowed = IMAGE_BITS[path.suffix.lower()]
    if bits is not None and bits not in allowed:
        raise BakeError(f"{path.suffix} images are written with {' or '.join(map(str, allowed))} bits, not {bits}")
    return path


def write_image(path, rgba_bottom_up: np.ndarray, bits: int | None = None) -> None:
    """Write an RGBA bake (row 0 at the bottom) to EXR (half or float) or PNG (8 or 16
    bit, linear values: AO is data, not colour). Not atomic: use ``output_files.atomic_paths``."""
    oiio = openimageio()
    path = Path(path)
    suffix = path.suffix.lower()
    bits = bits or (32 if suffix == ".exr" else 16)
    pixels = np.ascontiguousarray(np.clip(rgba_bottom_up[::-1], 0.0, None) if suffix == ".png" else rgba_bottom_up[::-1],
                                  dtype=np.float32)
    h, w, c = pixels.shape
    fmt = {".exr": {16: "half", 32: "float"}, ".png": {8: "uint8", 16: "uint16"}}[suffix][bits]
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.channelnames = ("R", "G", "B", "A")[:c]
    spec.alpha_channel = 3 if c == 4 else -1
    if suffix == ".exr":
        spec.attribute("compression", "zip")
    else:
        spec.attribute("oiio:ColorSpace", "Linear")
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise BakeError(f"cannot write {path}: {oiio.geterror()}")
    try:
        if not out.write_image(np.clip(pixels, 0.0, 1.0) if suffix == ".png" else pixels):
            raise BakeError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()
