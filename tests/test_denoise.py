"""The fast denoiser (``core/denoise.py``, ``shaders/denoise/``), on synthetic surfaces.

The GLSL filter is checked against a float64 numpy transcription of the same method
(SVGF's spatial variance, edge-avoiding a-trous levels), so every Blender version in CI
runs the same filter; then its properties: exact on constants, no transfer across a
depth step or between two objects, bias on a noisy ramp within what the method allows.
"""

import numpy as np
import pytest

from gi_layers.core import denoise, gl
from gi_layers.core.gl_objects import GLObjects

SIGMA_PLANE, SIGMA_NORMAL = 1.0, 128.0  # edge_stops.glsl
KERNEL = (3 / 8, 1 / 4, 1 / 16)  # the B3 spline, atrous.frag


def plane_surface(w, h, depth, normal=(0.0, 0.0, 1.0), footprint=0.01):
    """Positions of pixels on a camera-facing orthographic view: x, y from the pixel,
    z = -depth (per pixel array or scalar), w = 1."""
    x, y = np.meshgrid((np.arange(w) + 0.5) * footprint, (np.arange(h) + 0.5) * footprint)
    depth = np.broadcast_to(np.asarray(depth, np.float64), (h, w))
    position = np.stack([x, y, -depth, np.ones_like(x)], axis=-1).astype(np.float32)
    normal = np.broadcast_to(np.asarray(normal, np.float32), (h, w, 3)).copy()
    return position, normal


FOOTPRINT = denoise.Footprint(0.01)  # a plane's footprint when a test names none


def run_fast(image, position, normal, footprint=FOOTPRINT, iterations=4, stops=denoise.LUMINANCE_STOPS):
    with gl.current(), GLObjects() as scratch:
        return denoise.atrous(image, denoise.upload_guides(scratch, position, normal), footprint, iterations, stops)


def luminance(c):
    return c @ np.array([0.2126, 0.7152, 0.0722])


def geometry_weight(pc, nc, fc, pq, nq, offset, stretch):
    d = pq - pc
    span = fc * offset
    if stretch > 0 and np.linalg.norm(d) > stretch * span + fc:
        return 0.0
    return np.exp(-abs(d @ nc) / (SIGMA_PLANE * span)) * max(nc @ nq, 0.0) ** SIGMA_NORMAL


def reference_variance(rgb, p, n, valid, fp, stretch_limit):
    """The spatial variance estimate of luminance over 7x7 taps (geometry-weighted)."""
    h, w = valid.shape
    var = np.zeros((h, w))
    lum = luminance(rgb)
    for y in range(h):
        for x in range(w):
            if not valid[y, x]:
                continue
            sw, sl, sl2 = 1.0, lum[y, x], lum[y, x] ** 2
            for dy in range(-3, 4):
                for dx in range(-3, 4):
                    qy, qx = y + dy, x + dx
                    if (dx, dy) == (0, 0) or not (0 <= qy < h and 0 <= qx < w) or not valid[qy, qx]:
                        continue
                    wt = geometry_weight(p[y, x], n[y, x], fp[y, x], p[qy, qx], n[qy, qx], np.hypot(dx, dy),
                                         stretch_limit)
                    sw += wt; sl += wt * lum[qy, qx]; sl2 += wt * lum[qy, qx] ** 2
            var[y, x] = max(sl2 / sw - (sl / sw) ** 2, 0.0)
    return var


def reference_fast(image, position, normal, footprint: denoise.Footprint, iterations, stops):
    """The filter in float64, loop by loop, as the shaders define it."""
    h, w, c = image.shape
    rgb = np.repeat(image, 3, axis=2) if c == 1 else image.astype(np.float64)
    p, n, valid = position[..., :3].astype(np.float64), normal[..., :3].astype(np.float64), position[..., 3] > 0.5
    fp = footprint.constant + footprint.per_depth * np.abs(p[..., 2])
    estimate = stops[0] == 0  # the first level estimates the variance from its own taps
    var = np.zeros((h, w)) if estimate else reference_variance(rgb, p, n, valid, fp, footprint.stretch_limit)
    for level in range(iterations):
        step = 1 << level
        sigma_l = stops[min(level, len(stops) - 1)]
        out_rgb, out_var = rgb.copy(), var.copy()
        lum = luminance(rgb)
        for y in range(h):
            for x in range(w):
                if not valid[y, x]:
                    continue
                vs, vw = var[y, x] * 0.25, 0.25
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        qy, qx = y + dy, x + dx
                        if (dx, dy) == (0, 0) or not (0 <= qy < h and 0 <= qx < w) or not valid[qy, qx]:
                            continue
                        k = (0.5 if dx == 0 else 0.25) * (0.5 if dy == 0 else 0.25) * geometry_weight(
                            p[y, x], n[y, x], fp[y, x], p[qy, qx], n[qy, qx], np.hypot(dx, dy), footprint.stretch_limit)
                        vs += k * var[qy, qx]; vw += k
                scale = sigma_l * np.sqrt(vs / vw) + 1e-6
                k0 = KERNEL[0] ** 2
                s, sw, sw2, sv = rgb[y, x] * k0, k0, k0 * k0, var[y, x] * k0 * k0
                ml, ml2 = lum[y, x] * k0, lum[y, x] ** 2 * k0
                for dy in range(-2, 3):
                    for dx in range(-2, 3):
                        qy, qx = y + dy * step, x + dx * step
                        if (dx, dy) == (0, 0) or not (0 <= qy < h and 0 <= qx < w) or not valid[qy, qx]:
                            continue
                        wt = KERNEL[abs(dx)] * KERNEL[abs(dy)] * geometry_weight(
                            p[y, x], n[y, x], fp[y, x], p[qy, qx], n[qy, qx], np.hypot(dx, dy) * step,
                            footprint.stretch_limit)
                        if sigma_l > 0:
                            wt *= np.exp(-abs(lum[y, x] - lum[qy, qx]) / scale)
                        s = s + wt * rgb[qy, qx]; sw += wt; sw2 += wt * wt; sv += wt * wt * var[qy, qx]
                        ml += wt * lum[qy, qx]; ml2 += wt * lum[qy, qx] ** 2
                out_rgb[y, x] = s / sw  # = c + sum w (s - c) / sum w
                if estimate and level == 0:
                    out_var[y, x] = max(ml2 / sw - (ml / sw) ** 2, 0.0) * sw2 / (sw * sw)
                else:
                    out_var[y, x] = sv / (sw * sw)
        rgb, var = out_rgb, out_var
    return rgb[..., :c] if c == 3 else rgb[..., :1]


@pytest.mark.parametrize("channels, stops", [(3, denoise.LUMINANCE_STOPS), (1, denoise.LUMINANCE_STOPS),
                                             (3, denoise.IMAGE_LUMINANCE_STOPS)])
def test_the_shaders_compute_the_method(channels, stops):
    """A small scene with everything the stops react to (a depth step, a crease, a
    hole with no surface, a slanted part, noise), against the float64 transcription,
    for one- and three-channel layers and both luminance-stop schedules."""
    rng = np.random.default_rng(1)
    w, h = 24, 18
    depth = np.where(np.arange(w)[None, :] < 12, 2.0, 2.0 + 0.02 * np.arange(w)[None, :])
    depth = np.where(np.arange(h)[:, None] < 6, depth, depth + 0.5)
    position, normal = plane_surface(w, h, depth)
    normal[:, 18:] = (0.0, 0.6, 0.8)
    position[2:4, 3:5, 3] = 0.0
    image = rng.random((h, w, channels)).astype(np.float32)
    footprint = denoise.Footprint(0.002, 0.004, 3.0)
    ours = run_fast(image, position, normal, footprint, iterations=3, stops=stops)
    expected = reference_fast(image, position, normal, footprint, iterations=3, stops=stops)
    valid = position[..., 3] > 0.5
    np.testing.assert_allclose(ours[valid], expected[valid], rtol=2e-4, atol=2e-5)
    np.testing.assert_array_equal(ours[~valid], image[~valid])  # holes pass through untouched


@pytest.mark.parametrize("value", [1.0, 0.0, 0.37])
def test_a_constant_stays_that_constant(value):
    """An unoccluded floor stays exactly 1, a fully occluded one exactly 0, and any other
    constant exactly itself (the filter sums differences from the centre)."""
    position, normal = plane_surface(64, 48, 3.0)
    normal[:, 32:] = (0.0, 0.6, 0.8)
    image = np.full((48, 64, 1), value, np.float32)
    out = run_fast(image, position, normal)
    assert np.all(out == np.float32(value))


def noisy(truth, rng, rays=1):
    """Means of ``rays`` Bernoulli draws with the truth's probability: 1-ray AO noise."""
    return (rng.random(truth.shape + (rays,)) < truth[..., None]).mean(axis=-1).astype(np.float32)[..., None]


def test_no_transfer_across_a_depth_step():
    """Left half a near plane whose truth is 0.2, right half a plane 20 cm behind it (200
    pixel footprints) at 0.9: even the columns next to the step keep their own side's
    value. The largest tap offset, 8 * 2 * sqrt(2) = 23 footprints, gives a weight of
    exp(-200 / 23) < 2e-4 across the step: what leaks is far below the noise left."""
    rng = np.random.default_rng(2)
    w, h = 96, 64
    near = np.broadcast_to(np.arange(w)[None, :] < w // 2, (h, w))
    position, normal = plane_surface(w, h, np.where(near, 2.0, 2.2), footprint=0.001)
    truth = np.where(near, 0.2, 0.9)
    out = run_fast(noisy(truth, rng, 2), position, normal, denoise.Footprint(0.001))[..., 0]
    for column, value in ((w // 2 - 1, 0.2), (w // 2, 0.9)):
        assert abs(out[:, column].mean() - value) < 0.03, (column, out[:, column].mean())


def test_no_transfer_between_two_objects():
    """A box's face standing on a floor, seen obliquely: they meet along a line where
    their depths agree, and only the normals tell them apart. Every floor sample is 1,
    so every floor texel, the row at the contact too, comes out exactly 1, and the box's
    darker AO does not lift near the floor either."""
    rng = np.random.default_rng(3)
    w, h = 96, 64
    box = np.broadcast_to(np.arange(h)[:, None] >= h // 2, (h, w))
    fp = 0.01
    x, y = np.meshgrid((np.arange(w) + 0.5) * fp, (np.arange(h) + 0.5) * fp)
    y0 = (h // 2) * fp
    # Floor below the contact row tilted 45 degrees away from the camera; the box's face
    # above it faces the camera. Both at depth 3 along the contact.
    depth = np.where(box, 3.0, 3.0 + (y0 - y))
    position = np.stack([x, y, -depth, np.ones_like(x)], axis=-1).astype(np.float32)
    normal = np.where(box[..., None], np.float32((0.0, 0.0, 1.0)), np.float32((0.0, 0.70710677, 0.70710677)))
    truth = np.where(box, 0.3, 1.0)
    out = run_fast(noisy(truth, rng, 1), position, normal, denoise.Footprint(fp))[..., 0]
    assert np.all(out[~box] == 1.0)
    assert abs(out[h // 2: h // 2 + 2].mean() - 0.3) < 0.05


def test_bias_on_a_noisy_ramp_is_within_the_methods_bound():
    """A linear ramp along a plane (AO rising away from a wall, 0.55 to 0.95), one ray per texel. A
    symmetric kernel keeps a linear signal, so away from the image border the filter
    may move the mean only by noise: the filtered and raw means of the inner region
    differ by at most 4 standard errors of the raw mean there (the filter redistributes
    the same samples; a stop on raw 0/1 values would add the majority's +0.02). The
    error per texel falls by far more than the 1-ray noise."""
    rng = np.random.default_rng(4)
    w, h = 512, 256
    position, normal = plane_surface(w, h, 3.0)
    # Mostly unoccluded, as AO is: a majority bias would not cancel between the halves.
    truth = np.broadcast_to(0.55 + 0.4 * np.arange(w)[None, :] / (w - 1), (h, w))
    raw = noisy(truth, rng, 1)
    out = run_fast(raw, position, normal)[..., 0]
    inner = (slice(32, h - 32), slice(32, w - 32))
    d = (out - truth)[inner]
    raw_error = np.abs(raw[..., 0] - truth)[inner].mean()
    assert np.abs(d).mean() < raw_error / 8, (np.abs(d).mean(), raw_error)
    standard_error = np.sqrt((truth * (1 - truth))[inner].mean() / d.size)
    shift = float(out[inner].mean() - raw[..., 0][inner].mean())
    assert abs(shift) < 4 * standard_error, (shift, standard_error)
    assert abs(float(d.mean())) < 8 * standard_error, (d.mean(), standard_error)


def test_stretch_limit_keeps_islands_apart():
    """Texels side by side in an image but far apart on the object (two UV islands)
    never mix when the stretch limit is set: the left island comes out as if the right
    one were not there. Without the limit (on screen) the coplanar layout is averaged."""
    rng = np.random.default_rng(5)
    w, h = 64, 32
    position, normal = plane_surface(w, h, 1.0)
    right = np.broadcast_to(np.arange(w)[None, :] >= w // 2, (h, w))
    position[..., 0] = np.where(right, position[..., 0] + 50.0, position[..., 0])  # the second island elsewhere
    image = noisy(np.where(right, 0.9, 0.3), rng, 2)
    limit = denoise.Footprint(0.01, 0.0, 3.0)
    apart = run_fast(image, position, normal, limit)[..., 0]
    alone_position = position.copy()
    alone_position[right, 3] = 0.0
    alone = run_fast(image, alone_position, normal, limit)[..., 0]
    np.testing.assert_allclose(apart[~right], alone[~right], atol=1e-5)
    mixed = run_fast(image, position, normal, denoise.Footprint(0.01, 0.0, 0.0))[..., 0]
    edge = (slice(None), slice(w // 2 - 2, w // 2))
    assert mixed[edge].mean() > alone[edge].mean() + 0.1  # what the limit prevents


def test_the_quality_mode_says_what_it_needs_without_a_host(monkeypatch):
    from gi_layers.core.errors import GILayersError

    monkeypatch.setattr(denoise, "QUALITY_DENOISER", None)
    with pytest.raises(GILayersError, match="Open Image Denoise"):
        denoise.quality(np.zeros((4, 4, 1), np.float32), None)
