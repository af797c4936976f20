"""Do two Monte Carlo renders agree within their noise, pixel by pixel?

The test renderers use on themselves (Mitsuba 3's render tests: a z-test per pixel at
a significance level corrected for the number of pixels). With D = ours - theirs per
pixel and Var(D) its noise variance, three properties are asserted:

- bias: mean(D) within ``bias_se`` standard errors of 0, the standard error being
  sqrt(sum Var(D)) / N (pixels are independent estimates);
- variance ratio: mean(D^2) / mean(Var(D)) at most ``ratio_max``, or the mean squared
  z, mean(D^2 / Var(D)), at most ``mean_z2_max`` (each pixel weighted alike, for a
  variance that bounds the noise from above pixel by pixel): a bias confined to some
  pixels (an edge, a terminator, a thin plate) adds to both even where it cancels in
  the mean;
- outliers: |z| = |D| / sqrt(Var(D)) beyond the Sidak-corrected threshold of
  ``threshold(N, alpha)`` on at most ``outlier_share`` of the pixels.

The threshold: N independent standard-normal pixels all stay below T with
probability 1 - alpha when each exceeds it with probability p = 1 - (1 - alpha)^(1/N),
i.e. T = Phi^-1(1 - p / 2). The uncorrected per-pixel threshold Phi^-1(1 - alpha / 2)
(2.58 at alpha = 0.01) is exceeded by about alpha N pixels of a correct render.

ALPHA = 0.01, Mitsuba's level: the chance that a correct render puts any of its pixels
beyond T when z is standard normal. The comparisons also allow a small share of pixels
beyond T, as Mitsuba's tests do (0.25 % there): two renders a side give each pixel's
variance 2 degrees of freedom, up to 50 pooled over a 5x5 window, so z has Student-t
tails (about one pixel in ten such renders lands beyond T, tests/test_ztest.py), and
some pixels' noise changes faster than the window (contact edges). With that share,
noise alone practically never fails a comparison, and ALPHA sets how far out a pixel
must lie to count: 0.01 puts T at 4.1 to 4.9 for 256 to 9216 pixels, below the fixed
|z| = 5 these comparisons used before (0.001 would put it at 4.6 to 5.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

ALPHA = 0.01  # family-wise false-alarm rate of one comparison (all its pixels together)


def threshold(pixels: int, alpha: float = ALPHA) -> float:
    """|z| that N independent standard-normal pixels all stay below with probability 1 - alpha."""
    if pixels < 1:
        raise ValueError("no pixel to test")
    per_pixel = -math.expm1(math.log1p(-alpha) / pixels)  # 1 - (1 - alpha)^(1/N), without cancellation
    return -NormalDist().inv_cdf(per_pixel / 2)


def box_filter(values: np.ndarray, radius: int) -> np.ndarray:
    """Mean over the (2r+1)^2 window, edges extended."""
    padded = np.pad(values, radius, mode="edge")
    out = np.zeros(values.shape, np.float64)
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            out += padded[dy:dy + values.shape[0], dx:dx + values.shape[1]]
    return out / (2 * radius + 1) ** 2


def from_halves(ours: tuple, theirs: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(D, Var(D)) per pixel from two independent renders per side: D is the difference of
    the pairs' means, Var(D) = ((a1 - a2)^2 + (b1 - b2)^2) / 4, unbiased (each side's
    squared pair difference is twice its one-render variance, four times its mean's)."""
    (a1, a2), (b1, b2) = [tuple(np.asarray(x, np.float64) for x in pair) for pair in (ours, theirs)]
    return (a1 + a2) / 2 - (b1 + b2) / 2, ((a1 - a2) ** 2 + (b1 - b2) ** 2) / 4


def pooled(variance: np.ndarray, mask: np.ndarray, radius: int = 2, floor: float = 1e-7) -> np.ndarray:
    """A per-pixel variance estimate of two renders per side has 2 degrees of freedom, far
    too few for a per-pixel z; averaged over the masked pixels of a (2r+1)^2 window it has
    up to 2 (2r+1)^2. ``floor``: 1e-7, a deviation of 3e-4, far above float32 rounding of
    values near 1 (6e-8), for windows where neither side shows any noise (every ray
    escapes): there a difference of one ray in 256 still counts as an outlier."""
    m = mask.astype(np.float64)
    return box_filter(np.where(mask, variance, 0.0), radius) / np.maximum(box_filter(m, radius), 1e-12) + floor


@dataclass(frozen=True)
class Agreement:
    pixels: int
    bias: float
    standard_error: float
    ratio: float  # mean(D^2) / mean(Var(D))
    mean_z2: float  # mean(D^2 / Var(D)) with the z variance
    threshold: float  # Sidak-corrected |z| for these pixels at alpha
    z: np.ndarray

    def beyond(self, limit: float | None = None) -> float:
        """Share of pixels with |z| beyond ``limit`` (default: the corrected threshold)."""
        return float(np.mean(np.abs(self.z) > (self.threshold if limit is None else limit)))

    def __str__(self) -> str:
        return (f"{self.pixels} px, bias {self.bias:+.5f} (SE {self.standard_error:.5f}), "
                f"mean D^2 / Var {self.ratio:.3f}, mean z^2 {self.mean_z2:.3f}, "
                f"{self.beyond():.4f} beyond |z| = {self.threshold:.2f}, "
                f"max |z| {float(np.abs(self.z).max()):.2f}")


def agreement(d: np.ndarray, variance: np.ndarray, z_variance: np.ndarray | None = None,
              alpha: float = ALPHA) -> Agreement:
    """The statistics of D over the tested pixels (1-D arrays, or any shape, flattened).
    ``z_variance``: the variance the per-pixel z divides by (a pooled estimate), by
    default ``variance``; bias and ratio always use ``variance`` itself, unbiased."""
    d = np.asarray(d, np.float64).reshape(-1)
    variance = np.asarray(variance, np.float64).reshape(-1)
    zv = variance if z_variance is None else np.asarray(z_variance, np.float64).reshape(-1)
    if not (d.shape == variance.shape == zv.shape):
        raise ValueError("D and its variances differ in shape")
    n = d.size
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(d == 0, 0.0, d / np.sqrt(zv))
    return Agreement(pixels=n, bias=float(d.mean()), standard_error=float(np.sqrt(variance.sum()) / n),
                     ratio=float((d ** 2).mean() / max(variance.mean(), 1e-300)), mean_z2=float((z ** 2).mean()),
                     threshold=threshold(n, alpha), z=z)


def assert_agrees(name: str, d, variance, *, z_variance=None, alpha: float = ALPHA, bias_se: float = 4.0,
                  bias_floor: float = 0.0, ratio_max: float | None = None, mean_z2_max: float | None = None,
                  outlier_share: float = 0.0, min_pixels: int = 50) -> Agreement:
    """Assert the three properties (see the module); returns the statistics.

    ``bias_floor``: an absolute allowance added to ``bias_se`` standard errors, for what
    no noise explains (float rounding; pixels whose difference is deterministic);
    ``ratio_max`` / ``mean_z2_max`` None leave them unchecked; ``outlier_share``: the share
    of pixels allowed beyond the corrected threshold."""
    a = assert_unbiased(name, d, variance, z_variance=z_variance, alpha=alpha, bias_se=bias_se,
                        bias_floor=bias_floor, min_pixels=min_pixels)
    if ratio_max is not None:
        assert a.ratio <= ratio_max, \
            f"{name}: mean D^2 is {a.ratio:.3f} x what the noise explains (limit {ratio_max}): {a}"
    if mean_z2_max is not None:
        assert a.mean_z2 <= mean_z2_max, f"{name}: mean z^2 is {a.mean_z2:.3f} (limit {mean_z2_max}): {a}"
    assert a.beyond() <= outlier_share, \
        f"{name}: more than {outlier_share:.4f} of pixels beyond the corrected threshold: {a}"
    return a


def assert_unbiased(name: str, d, variance, *, z_variance=None, alpha: float = ALPHA, bias_se: float = 4.0,
                    bias_floor: float = 0.0, min_pixels: int = 50) -> Agreement:
    """The bias property alone, for comparisons whose pixels are not all noise-limited
    (a deterministic difference somewhere has no variance to be judged by)."""
    a = agreement(d, variance, z_variance, alpha)
    assert a.pixels >= min_pixels, f"{name}: too few comparable pixels ({a.pixels})"
    assert abs(a.bias) <= bias_se * a.standard_error + bias_floor, f"{name}: bias beyond {bias_se} SE: {a}"
    return a
