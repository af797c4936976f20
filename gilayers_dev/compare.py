"""Measures of agreement between two renders of the same layers (ours and Cycles').

Shared by the tests, which assert on them, and the benchmarks, which report them.
"""

from __future__ import annotations

import numpy as np

from gi_layers.core.passes.gbuffer import BACKGROUND_DEPTH

COVERED_BELOW = BACKGROUND_DEPTH * 0.5


def dilate(mask: np.ndarray, radius: int = 1) -> np.ndarray:
    """Binary dilation with a (2r+1)^2 square."""
    padded = np.pad(mask, radius)
    out = np.zeros_like(mask)
    h, w = mask.shape
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            out |= padded[dy : dy + h, dx : dx + w]
    return out


def silhouettes(depth: np.ndarray, jump: float = 0.02) -> np.ndarray:
    """Pixels within one pixel of a coverage edge or of a relative depth jump > ``jump``.

    There a point sample a fraction of a pixel off the centre may land on either side,
    so two correct renderers can disagree.
    """
    covered = depth < COVERED_BELOW
    edge = np.zeros_like(covered)
    for axis in (0, 1):
        n = depth.shape[axis]
        a, b = np.take(depth, range(n - 1), axis), np.take(depth, range(1, n), axis)
        ca, cb = a < COVERED_BELOW, b < COVERED_BELOW
        step = (ca != cb) | (ca & cb & (np.abs(a - b) > jump * np.minimum(a, b)))
        for pad in ((0, 1), (1, 0)):
            widths = [(0, 0), (0, 0)]
            widths[axis] = pad
            edge |= np.pad(step, widths)
    return dilate(edge)


def gbuffer_agreement(ours: dict, reference: dict) -> dict:
    """Coverage, depth and normal agreement of two depth/normal layer sets."""
    a, b = ours["depth"][..., 0], reference["depth"][..., 0]
    ca, cb = a < COVERED_BELOW, b < COVERED_BELOW
    both = ca & cb
    differs = ca != cb
    rel = np.abs(a[both] - b[both]) / b[both]
    na, nb = ours["normal"][both], reference["normal"][both]
    cos = np.sum(na * nb, axis=-1) / (np.linalg.norm(na, axis=-1) * np.linalg.norm(nb, axis=-1))
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return {
        "pixels": int(a.size),
        "covered": int(cb.sum()),
        "coverage_differs": int(differs.sum()),
        "coverage_differs_off_silhouette": int((differs & ~silhouettes(b)).sum()),
        "depth_rel_median": float(np.median(rel)) if rel.size else 0.0,
        "depth_rel_p99": float(np.percentile(rel, 99)) if rel.size else 0.0,
        "normal_deg_median": float(np.median(angle)) if angle.size else 0.0,
        "normal_deg_p99": float(np.percentile(angle, 99)) if angle.size else 0.0,
    }


def ao_errors(ours: np.ndarray, reference: np.ndarray, reference_depth: np.ndarray,
              reference_noise: np.ndarray | None = None) -> dict:
    """AO error statistics over covered pixels away from silhouettes.

    Silhouette pixels are left out: there a point sample and Cycles' filtered pixel may
    see different surfaces, which says nothing about the AO method.

    ``reference_noise`` is half the difference of the reference's two independent
    halves: its mean square is the variance of the reference's own error, which adds
    to every mean square error measured against it. Subtracting it gives
    ``rmse_vs_truth``, the RMSE against the noise-free truth (for anything whose error
    is independent of the reference's noise), which still separates renders whose
    error is near or below the reference's own.
    """
    mask = (reference_depth < COVERED_BELOW) & ~silhouettes(reference_depth)
    diff = (ours[mask] - reference[mask]).astype(np.float64)
    if diff.size == 0:
        return {"pixels": 0}
    magnitude = np.abs(diff)
    mse = float(np.mean(diff**2))
    extra = {}
    if reference_noise is not None:
        noise = reference_noise[mask].astype(np.float64)
        extra["rmse_vs_truth"] = float(np.sqrt(max(0.0, mse - float(np.mean(noise**2)))))
    return {
        "pixels": int(diff.size),
        "mae": float(magnitude.mean()),
        "rmse": float(np.sqrt(mse)),
        "bias": float(diff.mean()),
        "p99": float(np.percentile(magnitude, 99)),
        "share_over_0_1": float(np.mean(magnitude > 0.1)),
        **extra,
    }



def split_noise_mae(first: np.ndarray, second: np.ndarray, reference_depth: np.ndarray) -> float:
    """Expected MAE, against the truth, of the mean of two independent renders.

    Cycles' samples are stratified, so no simple per-sample model gives its noise; two
    renders with different seeds measure it: the difference has twice the variance of
    one, the mean half, so MAE(mean - truth) ~ MAE(first - second) / 2.
    """
    mask = (reference_depth < COVERED_BELOW) & ~silhouettes(reference_depth)
    return float(np.mean(np.abs(first[mask] - second[mask])) / 2) if mask.any() else 0.0
