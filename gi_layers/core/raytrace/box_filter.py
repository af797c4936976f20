"""Images too large for the GPU's side of them, box-filtered down by a whole factor:
the world map and the base colour images follow one rule, so a report's sizes and the
texels the shaders read agree."""

from __future__ import annotations

import numpy as np

SIDE_LIMIT = 2048  # the longest side, in texels, an image is sampled at


def reduction(side: int, limit: int = SIDE_LIMIT) -> int:
    """The side of the pixel blocks an image whose longest side (as it counts) is
    ``side`` is box-filtered by, to at most ``limit`` (1: none)."""
    return max(1, -(-int(side) // limit))


def filtered_size(width: int, height: int, factor: int) -> tuple[int, int]:
    """(width, height) of an image after ``box_filtered`` by ``factor``: the last block
    of a row or column keeps the pixels it has."""
    return -(-width // factor), -(-height // factor)


def box_filtered(pixels: np.ndarray, factor: int) -> np.ndarray:
    """(H, W, C) pixels averaged over ``factor`` x ``factor`` blocks (the last block of
    a row or column averages the pixels it has); unchanged for a factor of 1."""
    if factor == 1:
        return pixels
    rows = np.arange(0, pixels.shape[0], factor)
    columns = np.arange(0, pixels.shape[1], factor)
    sums = np.add.reduceat(np.add.reduceat(pixels.astype(np.float64), rows, axis=0), columns, axis=1)
    counts = np.outer(np.diff(np.append(rows, pixels.shape[0])), np.diff(np.append(columns, pixels.shape[1])))
    return (sums / counts[..., None]).astype(np.float32)
