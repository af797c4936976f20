"""PNG previews of layers, to look at what a render made.

Layers sit side by side in request order. Depth is shown as inverse depth scaled to
the covered range (near bright, background black), normals as 0.5 + 0.5 n, colour
layers through the sRGB curve, and one-channel layers in [0, 1] (AO) as grey.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from . import output_files
from .errors import OutputError
from .passes.gbuffer import BACKGROUND_DEPTH


def visualize(name: str, data: np.ndarray) -> np.ndarray:
    """One layer as an (H, W, 3) float image in [0, 1]."""
    if name == "depth" or name.endswith("depth"):
        depth = data[..., 0].astype(np.float64)
        covered = depth < BACKGROUND_DEPTH * 0.5
        out = np.zeros(depth.shape)
        if covered.any():
            inv = 1.0 / depth[covered]
            lo, hi = inv.min(), inv.max()
            out[covered] = 0.15 + 0.85 * (inv - lo) / (hi - lo) if hi > lo else 1.0
        rgb = np.repeat(out[..., None], 3, axis=-1)
    elif data.shape[-1] == 4:  # a colour layer: linear, premultiplied; shown with the sRGB curve
        linear = np.clip(data[..., :3], 0.0, 1.0)
        rgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    elif data.shape[-1] == 3:
        rgb = np.where(np.any(data != 0, axis=-1, keepdims=True), 0.5 + 0.5 * data, 0.0)
    else:
        rgb = np.repeat(data[..., :1], 3, axis=-1)
    return np.clip(np.nan_to_num(rgb), 0.0, 1.0)


def contact_sheet(layers: dict[str, np.ndarray], gap: int = 4) -> np.ndarray:
    tiles = [visualize(name, data) for name, data in layers.items()]
    h = max(t.shape[0] for t in tiles)
    sheet = np.ones((h, sum(t.shape[1] for t in tiles) + gap * (len(tiles) - 1), 3))
    x = 0
    for tile in tiles:
        sheet[: tile.shape[0], x : x + tile.shape[1]] = tile
        x += tile.shape[1] + gap
    return sheet


def write_png(path, rgb: np.ndarray) -> None:
    """8-bit PNG of an (H, W, 3) image in [0, 1] (not atomic: see ``output_files.atomic_paths``)."""
    pixels = np.ascontiguousarray((np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8))
    h, w, c = pixels.shape
    oiio = output_files.openimageio_or_none()
    if oiio is None:
        _write_png_zlib(path, pixels)
        return
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), oiio.ImageSpec(w, h, c, oiio.UINT8)):
        raise OutputError(f"cannot write {path}: {oiio.geterror()}")
    out.write_image(pixels)
    out.close()


def _write_png_zlib(path, pixels: np.ndarray) -> None:
    """The same PNG without OpenImageIO: 8-bit RGB, every row unfiltered (filter byte 0).

    PNG (ISO/IEC 15948): signature, then IHDR, one IDAT with the zlib stream of the
    rows, IEND; each chunk is length, type, data and the CRC-32 of type and data.
    """
    h, w, c = pixels.shape
    if c != 3:
        raise OutputError(f"a preview must have 3 channels, not {c}")
    rows = np.concatenate([np.zeros((h, 1), np.uint8), pixels.reshape(h, w * 3)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b""))
    try:
        with open(path, "wb") as fh:
            fh.write(png)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
