"""``ao_hbao`` against what horizon-based AO itself predicts, on scenes whose answer is known.

The reference values are not Cycles': HBAO converges to its own integral (the solid
angle between the tangent plane and the horizon, about the view vector), so the corner
is checked against a numpy model of that estimator evaluated on the exact geometry
(``synthetic_ao.hbao_model``). Cycles is compared separately, as a measurement.
"""

import itertools

import numpy as np
import pytest

from gi_layers.core.passes.hbao import HBAOPass
from gi_layers.core.params import resolve
from gi_layers.core.render import render_layers
from synthetic import quad, rotation_x, scene_of, translation
from synthetic_ao import Corner, hbao_model, render_raw, uv_sphere

RADIUS = 0.5  # AO distance of the corner tests; the wall (0.35) is lower, so some slices see its top
# Settings that leave the plain horizon integral: no angle bias, W = 1 inside R, the
# radius R itself, full resolution, and no blur (the blur mixes rows at different
# distances from the wall). MODEL_SAMPLING: the parameters' default steps and directions,
# which the model tests run with whatever the tuned presets choose.
PLAIN = {"ao_distance": RADIUS, "ao_hbao.angle_bias_deg": 0.0, "ao_hbao.attenuation": False,
         "ao_hbao.blur_radius": 0, "ao_hbao.radius_scale": 1.0, "ao_hbao.resolution": 1.0}
MODEL_SAMPLING = {"ao_hbao.steps": HBAOPass.parameters["steps"].default,
                  "ao_hbao.directions": HBAOPass.parameters["directions"].default}
CORNER_ROWS = (0.07, 0.15, 0.26, 0.36)  # distances x < R from the wall whose rows are checked
COLUMNS = slice(32, 128)  # the central 60% of the 160 columns: lines there leave the screen rarely
MODEL_COLUMNS = np.linspace(36, 124, 5)


def covered_ao(result):
    depth = result.layers["depth"][..., 0]
    return result.layers["ao_hbao"][..., 0], depth < 1e9


@pytest.mark.parametrize("projection", ["PERSP", "ORTHO"])
@pytest.mark.parametrize("settings", [{}, {"ao_hbao.angle_bias_deg": 0.0}, {"ao_hbao.preset": "low"}],
                         ids=["defaults", "no-bias", "low-half-res"])
def test_an_open_plane_seen_obliquely_is_unoccluded(projection, settings):
    # Every sample of a plane lies exactly on its tangent plane, so sin h = sin t in every
    # slice: the tangent term alone makes the plane unoccluded, the bias only adds margin.
    # 1e-3 allows float32 reconstruction noise (~1e-6 per sample), nothing more.
    scene = scene_of([(quad(200.0), translation(z=-5) @ rotation_x(-1.1))], resolution=(96, 72),
                     projection=projection, ortho_scale=4.0)
    ao, covered = covered_ao(render_layers(scene, ["ao_hbao", "depth"], {"ao_distance": 1.0, **settings}))
    assert covered.all()
    assert np.abs(ao - 1.0).max() < 1e-3


@pytest.fixture(scope="module")
def corner():
    c = Corner()
    rows = c.floor_rows()
    chosen = [min(rows, key=lambda r: abs(r[1] - x)) for x in CORNER_ROWS]
    camera, quads = c.camera(), c.quads_view()
    height = c.resolution[1]

    def model(row, **kwargs):
        return np.mean([hbao_model(quads, camera, (col + 0.5, height - row - 0.5), RADIUS, directions=128, **kwargs)
                        for col in MODEL_COLUMNS])

    expected = {row: model(row) for row, _ in chosen}
    return c, chosen, expected, model


def corner_errors(corner, settings):
    """(measured row means, signed errors against the continuous horizon expectation)."""
    c, chosen, expected, _ = corner
    ao = render_layers(c.scene(), ["ao_hbao"], {**PLAIN, **settings}).layers["ao_hbao"][..., 0]
    measured = np.array([ao[row, COLUMNS].mean() for row, _ in chosen])
    return measured, measured - np.array([expected[row] for row, _ in chosen]), ao


def test_a_concave_corner_matches_the_horizon_integral(corner):
    _, chosen, expected, model = corner
    steps = HBAOPass.parameters["steps"].default
    measured, errors, ao = corner_errors(corner, MODEL_SAMPLING)
    spread = np.array([ao[row, COLUMNS].std() for row, _ in chosen])
    for (row, x), value, _error, sd in zip(chosen, measured, errors, spread, strict=True):
        # The continuous expectation (infinitely many steps) is what HBAO converges to.
        # With Ns jittered steps a direction's highest sample falls short of the true
        # horizon point by a fraction of a step, R/Ns in size: the horizon is only ever
        # under-estimated, so AO is biased high by an amount the same model gives when
        # run with the shader's Ns steps (mean over the jitter); it is ~0.02 at Ns = 6.
        stepped = model(row, steps=steps, jitters=32)
        step_error = stepped - expected[row]
        assert 0.0 <= step_error < 0.5 / steps, (x, step_error)
        # Per-pixel noise (random rotation and jitter) averages out over the row: 4
        # standard errors of the row mean; 2e-3 more for texel snapping and the model's
        # own finite march.
        noise = 4 * sd / np.sqrt(ao[row, COLUMNS].size) + 2e-3
        assert expected[row] - noise <= value <= stepped + noise, (x, value, expected[row], stepped)
        # The stepped model is the estimator the shader runs, so it must agree to the noise.
        assert abs(value - stepped) <= noise, (x, value, stepped)
    # The corner really darkens towards the wall (guards against a pass returning ~1).
    assert measured[0] < 0.7 and np.all(np.diff(measured) > 0)


@pytest.mark.parametrize("extra", [
    {"ao_hbao.attenuation": True},
    {"ao_hbao.angle_bias_deg": 30.0},
    {"ao_hbao.attenuation": True, "ao_hbao.angle_bias_deg": 30.0},
], ids=["attenuation", "angle-bias", "both"])
def test_attenuation_and_angle_bias_follow_the_paper_and_only_lighten(corner, extra):
    # W(r) = 1 - r^2/R^2 accumulated as the horizon rises, and t raised by the bias:
    # the same model with the same options and Ns steps is the expectation (tolerance
    # as above); both can only remove occlusion.
    _, chosen, _, model = corner
    steps = HBAOPass.parameters["steps"].default
    plain, _, _ = corner_errors(corner, MODEL_SAMPLING)
    measured, _, ao = corner_errors(corner, {**MODEL_SAMPLING, **extra})
    options = {"attenuation": extra.get("ao_hbao.attenuation", False),
               "angle_bias": np.radians(extra.get("ao_hbao.angle_bias_deg", 0.0))}
    for (row, x), value in zip(chosen, measured, strict=True):
        stepped = model(row, steps=steps, jitters=32, **options)
        noise = 4 * ao[row, COLUMNS].std() / np.sqrt(ao[row, COLUMNS].size) + 2e-3
        assert abs(value - stepped) <= noise, (x, value, stepped)
    assert np.all(measured >= plain - 2e-3) and np.mean(measured - plain) > 0.05


@pytest.mark.parametrize("settings", [
    {},
    {"ao_hbao.angle_bias_deg": 0.0, "ao_hbao.attenuation": False},
    {"ao_hbao.preset": "low"},
    {"ao_hbao.preset": "ultra", "ao_hbao.radius_scale": 100.0},
    {"ao_hbao.radius_scale": 1e-3},
], ids=["defaults", "plain", "low", "huge-radius", "tiny-radius"])
def test_every_pixel_is_finite_and_in_range_including_silhouettes(settings):
    # Spheres (smooth normals that turn away from the viewer at their silhouettes), one
    # floating over the floor and one cut by the image border, in front of the corner
    # and the background above it. The raw shader output is checked before the blur and
    # the final clamp could hide a NaN.
    spheres = ((uv_sphere(0.3), translation(0.6, -0.5, 0.3)), (uv_sphere(0.25), translation(-1.3, -0.8, 0.9)),
               (uv_sphere(0.4), translation(1.55, -0.2, 0.6)))
    scene = Corner(resolution=(96, 72), extra=spheres).scene()
    raw, layer = render_raw(scene, "ao_hbao", {"ao_distance": RADIUS, **settings})
    assert np.isfinite(raw).all() and raw.min() >= 0.0 and raw.max() <= 1.0
    depth = render_layers(scene, ["depth"]).layers["depth"][..., 0]
    covered = depth < 1e9
    assert (~covered).sum() > 100 and covered.sum() > 1000
    assert np.all(layer[~covered] == 0.0)
    assert np.isfinite(layer).all() and layer[covered].min() >= 0.0 and layer[covered].max() <= 1.0


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_moving_far_away_and_rescaling_changes_nothing_but_float_noise(scale):
    # The estimator is a function of angles and of r/R only, and every view-space
    # position is made from float64 camera-relative matrices: 1e5 units from the origin
    # and at 1e-3 or 1e3 times the size, the layer must be the same up to float32
    # rounding of the reconstructed positions (~1e-7 relative; measured 4e-7 at most).
    # The per-pixel noise is seeded by the pixel, never by the geometry, so it cancels.
    sphere = ((uv_sphere(0.3), translation(0.6, -0.5, 0.3)),)
    near = Corner(resolution=(96, 72), extra=sphere)
    far = Corner(resolution=(96, 72), extra=sphere, offset=(1e5, -2e5, 1e5), scale=scale)
    # Half resolution's min/max picks are tested elsewhere. Without the guard band: its
    # second raster, through a projection of its own, may cover a silhouette pixel at one
    # scale and not at the other (one pixel moves by 5e-5 here); test_ao.py's invariance
    # test covers the layers with it.
    full = {"ao_hbao.resolution": 1.0, "gbuffer.guard_band": 0.0}
    a = render_layers(near.scene(), ["ao_hbao"], {"ao_distance": RADIUS, **full}).layers["ao_hbao"]
    b = render_layers(far.scene(), ["ao_hbao"], {"ao_distance": RADIUS * scale, **full}).layers["ao_hbao"]
    assert np.array_equal(a == 0, b == 0)  # same coverage
    assert np.abs(a - b).max() < 1e-5


def test_presets_run_and_more_samples_do_not_increase_the_corner_error(corner):
    errors = {}
    for preset in HBAOPass.presets:
        _, signed, _ = corner_errors(corner, {"ao_hbao.preset": preset})
        errors[preset] = float(np.mean(np.abs(signed)))
    names = list(HBAOPass.presets)
    resolved = [resolve("ao_hbao", HBAOPass.parameters, HBAOPass.presets, {"ao_hbao.preset": n}) for n in names]
    counts = [v["directions"] * v["steps"] * v["resolution"] ** 2 for v in resolved]
    assert counts == sorted(counts)
    # Row means carry ~1e-3 of noise; more directions and steps may tie but not lose.
    for lower, higher in itertools.pairwise(names):
        assert errors[higher] <= errors[lower] + 2e-3, errors
    assert errors[names[-1]] < 0.5 * errors[names[0]], errors
