"""The per-pixel z-test of tests/ztest.py on images whose statistics are known exactly."""

import math
from statistics import NormalDist

import numpy as np
import pytest

from ztest import ALPHA, agreement, assert_agrees, from_halves, pooled, threshold


def test_the_threshold_is_the_sidak_corrected_normal_quantile():
    assert threshold(1) == pytest.approx(NormalDist().inv_cdf(1 - ALPHA / 2))  # one pixel: no correction
    for n in (10, 4096, 10 ** 6):
        t = threshold(n)
        per_pixel = 2 * (1 - NormalDist().cdf(t))
        assert 1 - (1 - per_pixel) ** n == pytest.approx(ALPHA, rel=1e-6)
        # Bonferroni (alpha / N per pixel) is the first-order approximation, a hair stricter.
        assert -NormalDist().inv_cdf(ALPHA / n / 2) == pytest.approx(t, abs=0.01)
    assert threshold(2000) < threshold(4096) < threshold(10 ** 6)


def test_a_correct_render_false_alarms_at_alpha_and_the_uncorrected_threshold_almost_always():
    # 4000 noise-only "renders" of 4096 pixels with the variance known: the share of them
    # with any pixel beyond the corrected threshold is alpha (binomial: 40 +- 6.3 of 4000).
    rng = np.random.default_rng(7)
    trials, n = 4000, 4096
    worst = np.abs(rng.standard_normal((trials, n), dtype=np.float32)).max(axis=1)
    alarms = int((worst > threshold(n)).sum())
    assert abs(alarms - ALPHA * trials) < 4 * math.sqrt(ALPHA * (1 - ALPHA) * trials), alarms
    uncorrected = NormalDist().inv_cdf(1 - ALPHA / 2)
    assert (worst > uncorrected).mean() == 1.0  # ~41 pixels a render beyond 2.58


def smooth_sigma(h=72, w=96):
    y, x = np.mgrid[0:h, 0:w]
    return 0.01 + 0.02 * (0.5 + 0.5 * np.sin(x / 7.0) * np.cos(y / 5.0))


def halves(rng, sigma, mean_ours=0.0, same_seed=False):
    ours = [mean_ours + rng.normal(0.0, sigma)]
    ours.append(ours[0] if same_seed else mean_ours + rng.normal(0.0, sigma))
    return ours, [rng.normal(0.0, sigma) for _ in range(2)]


def test_two_renders_per_side_estimate_the_noise_of_an_unbiased_pair():
    # Pooled pair variances: bias within 4 SE, mean D^2 / Var near 1 (its spread here is
    # 0.02), and the pooled estimate's Student-t tails put about one pixel in ten
    # renders beyond the corrected threshold, far below a share of 0.3 %.
    rng = np.random.default_rng(3)
    sigma = smooth_sigma()
    mask = np.ones(sigma.shape, bool)
    shares = []
    for _ in range(40):
        d, v = from_halves(*halves(rng, sigma))
        a = assert_agrees("null", d[mask], v[mask], z_variance=pooled(v, mask)[mask], ratio_max=1.1,
                          outlier_share=0.003)
        assert 0.9 < a.ratio
        shares.append(a.beyond())
    assert np.mean(shares) < 2e-4


def test_each_property_catches_what_the_others_miss():
    rng = np.random.default_rng(5)
    sigma = smooth_sigma()
    mask = np.ones(sigma.shape, bool)
    n = mask.sum()

    def check(ours, theirs, **limits):
        d, v = from_halves(ours, theirs)
        return assert_agrees("case", d, v, z_variance=pooled(v, mask), ratio_max=1.35, outlier_share=0.003, **limits)

    # A bias of half a pixel's standard deviation everywhere: invisible pixel by pixel
    # and in the ratio (1.25), 40 standard errors in the mean.
    ours, theirs = halves(rng, sigma, mean_ours=0.5 * sigma)
    with pytest.raises(AssertionError, match="bias beyond"):
        check(ours, theirs)
    # 0.5 % of the pixels 8 sigma off, half each way: the mean cancels, the ratio moves
    # by 0.32 only, but they lie beyond the corrected threshold.
    ours, theirs = halves(rng, sigma)
    spots = rng.choice(n, int(0.005 * n), replace=False)
    for k, i in enumerate(spots):
        for half in ours:
            half.reshape(-1)[i] += (-1) ** k * 8 * sigma.reshape(-1)[i]  # D's deviation is sigma
    with pytest.raises(AssertionError, match="beyond the corrected threshold"):
        check(ours, theirs)
    # Ours ignores its seed (two identical renders): the pairs explain only the other
    # side's noise, mean D^2 is twice the estimate.
    with pytest.raises(AssertionError, match="x what the noise explains"):
        check(*halves(rng, sigma, same_seed=True))


def test_exact_agreement_without_noise_is_z_zero_and_any_difference_stands_out():
    d = np.zeros(1000)
    a = agreement(d, np.zeros(1000), np.full(1000, 1e-7))
    assert a.beyond() == 0 and a.bias == 0
    d[3] = 0.01
    assert agreement(d, np.zeros(1000), np.full(1000, 1e-7)).beyond() == 1e-3
