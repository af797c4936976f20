"""Depth of ours against Cycles' Depth pass of the same render, for the tests that
check a render's layers are of the geometry Blender renders (bpy and real Blender)."""

import numpy as np

from gilayers_dev.compare import gbuffer_agreement, silhouettes

FLOAT32_UNIT = 2.0 ** -24  # float32's relative rounding unit
# Both rasterize the same float32 triangles at pixel centres; the depths differ by the
# rounding of two projections and an interpolation, a few units, never a geometry's
# worth. 32 units leave room for long chains of rounding and none for another surface.
DEPTH_UNITS = 32


def assert_same_depth(ours: np.ndarray, theirs: np.ndarray) -> dict:
    """Equal coverage off silhouettes, and every depth off silhouettes within float32
    rounding of Cycles'; returns the agreement measures."""
    normals = np.ones(ours.shape[:2] + (3,), np.float32)  # depth alone is compared
    agreement = gbuffer_agreement({"depth": ours, "normal": normals}, {"depth": theirs, "normal": normals})
    assert agreement["covered"] > 0.3 * agreement["pixels"], agreement
    assert agreement["coverage_differs_off_silhouette"] == 0, agreement
    a, b = ours[..., 0], theirs[..., 0]
    inner = ~silhouettes(b) & (b < 1e9)
    worst = float(np.max(np.abs(a[inner] - b[inner]) / b[inner]))
    assert worst < DEPTH_UNITS * FLOAT32_UNIT, (worst / FLOAT32_UNIT, agreement)
    return agreement
