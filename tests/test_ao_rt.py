"""``ao_rt`` against Cycles' AO pass, pixel by pixel, and what makes it trustworthy.

The comparison is a statistical test, the way renderers test themselves (Mitsuba 3's
render tests: a per-pixel z-test at a significance level corrected for the number of
pixels; ``tests/ztest.py``). Each side is rendered twice with different seeds; the
spread of the two halves estimates each pixel's noise, so neither renderer's sampler
needs to be modelled (both stratify: their variance is far below the binomial bound).
With D = ours - Cycles per pixel:
- the mean of D (the bias) must lie within 4 standard errors of 0, and below 0.003;
- mean(D^2) / mean(expected D^2) must be close to 1: a per-pixel bias anywhere (an
  edge, a terminator, a thin plate) adds to the numerator even where it cancels in
  the mean;
- pixels with |z| beyond the Sidak-corrected threshold (4.2 to 4.9 for these frames),
  z from the locally pooled variance, must be rare (0.3 %).
"""

import numpy as np
import pytest

from gi_layers.blender import reference, scenes
from gi_layers.blender.extract import extract
from gilayers_dev.compare import dilate, silhouettes
from gi_layers.core.errors import GILayersError
from gi_layers.core.render import render_layers
from gi_layers.core.scene import build_mesh
import ztest
from synthetic import box, quad, rotation_x, scene_of, translation

RESOLUTION = (128, 72)
SAMPLES = 256  # per half: each side is the mean of two renders


def render_halves(scene, samples=SAMPLES):
    """Two ao_rt renders and two Cycles renders (different seeds), and the pixels to compare."""
    arrays = extract(scene)
    ours = [render_layers(arrays, ["ao_rt"], {"ao_rt.samples": samples, "ao_rt.seed": seed, "ao_rt.denoise": "off"}
                          ).layers["ao_rt"][..., 0] for seed in (11, 12)]
    theirs = [reference.render_reference(scene, scene.view_layers[0], samples=samples, seed=seed)[0]
              for seed in (21, 22)]
    depth = theirs[0]["depth"][..., 0]
    keep = (depth < 1e9) & ~dilate(silhouettes(depth), 1)
    return ours, [t["ao"][..., 0] for t in theirs], keep


def assert_agrees_within_noise(name, ours, theirs, keep, min_pixels=300):
    d, expected = ztest.from_halves(ours, theirs)
    ztest.assert_agrees(name, d[keep], expected[keep], z_variance=ztest.pooled(expected, keep)[keep],
                        bias_se=4.0, bias_floor=1e-4, ratio_max=1.35, outlier_share=0.003, min_pixels=min_pixels)
    bias = float(d[keep].mean())
    assert abs(bias) <= 0.003, f"{name}: bias {bias:+.5f}"


@pytest.fixture(scope="module", params=scenes.AO_SCENES)
def halves(request):
    scene = scenes.build(request.param)
    scenes.set_resolution(scene, *RESOLUTION)
    return (request.param, *render_halves(scene))


def test_converges_to_cycles_ao_within_joint_noise(halves):
    assert_agrees_within_noise(*halves)


@pytest.mark.parametrize("hidden_from", ["visible_camera", "visible_shadow"])
def test_ray_visibility_follows_cycles(hidden_from):
    """An object hidden from the camera still occludes AO (AO rays are shadow rays in
    Cycles); one hidden from shadow rays is seen but occludes nothing."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 1.0
    scenes.link(scene, "Floor", scenes.grid_mesh("Floor", 1, 1, (6, 6)))
    cube = scenes.primitive("cube", "Cube", size=1.0, location=(0, 0, 0.7))
    setattr(cube, hidden_from, False)
    scenes.add_camera(scene, (0, -2.5, 5.5), (0, 0, 0), lens=35)
    scenes.set_resolution(scene, 96, 64)
    ours, theirs, keep = render_halves(scene, samples=128)
    assert_agrees_within_noise(hidden_from, ours, theirs, keep)
    floor_near_cube = keep & (np.abs(np.arange(96) - 48)[None, :] < 30)
    if hidden_from == "visible_camera":  # the cube is gone from view, its contact shadow is not
        assert ours[0][floor_near_cube].min() < 0.8
    else:
        assert ours[0][keep & (ours[0] > 0)].min() > 0.999  # nothing occludes


def box_scene(resolution=(64, 48)):
    camera_to_world = translation(0, 0, 0) @ rotation_x(np.radians(55)) @ translation(0, 0, 4)
    world_to_camera = np.linalg.inv(camera_to_world)
    objects = [(quad(10.0), world_to_camera), (box(1.0), world_to_camera @ translation(0, 0, 0.5))]
    return scene_of(objects, camera_to_world=camera_to_world, resolution=resolution, clip_start=0.01, clip_end=100)


def test_batches_continue_one_sequence():
    """Progressive accumulation: 32 rays in batches of 4 are the same 32 rays as one batch."""
    scene = box_scene()
    one = render_layers(scene, ["ao_rt"], {"ao_rt.samples": 32, "ao_rt.batch": 32, "ao_distance": 1.0}).layers["ao_rt"]
    many = render_layers(scene, ["ao_rt"], {"ao_rt.samples": 32, "ao_rt.batch": 4, "ao_distance": 1.0}).layers["ao_rt"]
    np.testing.assert_allclose(many, one, atol=1e-6)


def test_the_denoiser_cuts_noise_without_moving_the_mean():
    """Denoised presets: at 2 rays the denoised estimate is far closer to a 1024-ray one
    than the raw one, and denoising moves the image mean (the report's ``mean_shift``,
    the filter's own bias on average) by less than 0.003."""
    scene = box_scene((192, 144))  # the filter's bias is at creases: a share that shrinks with pixels
    base = {"ao_distance": 1.0, "ao_rt.seed": 3}
    truth = render_layers(scene, ["ao_rt"], {**base, "ao_rt.samples": 1024, "ao_rt.denoise": "off",
                                             "ao_rt.seed": 8}).layers["ao_rt"]
    raw = render_layers(scene, ["ao_rt"], {**base, "ao_rt.samples": 2, "ao_rt.denoise": "off"}).layers["ao_rt"]
    result = render_layers(scene, ["ao_rt"], {**base, "ao_rt.samples": 2, "ao_rt.denoise": "fast"})
    denoised = result.layers["ao_rt"]
    covered = truth[..., 0] > 0
    assert np.abs(denoised - truth)[covered].mean() < 0.25 * np.abs(raw - truth)[covered].mean()
    note = result.report["scene"]["denoise"]["ao_rt"]
    assert abs(note["mean_shift"]) < 0.003, note
    assert note["mode"] == "fast"
    assert note["mean_shift"] == pytest.approx(float(denoised[covered].mean() - raw[covered].mean()), abs=1e-5)


def test_quality_denoising_runs_open_image_denoise():
    """``denoise=quality`` goes through Blender's OIDN (the Blender side registers it):
    at 2 rays it is far closer to the converged AO than the raw estimate."""
    scene = box_scene((96, 72))
    base = {"ao_distance": 1.0, "ao_rt.seed": 3, "ao_rt.samples": 2}
    truth = render_layers(scene, ["ao_rt"], {**base, "ao_rt.samples": 1024, "ao_rt.denoise": "off"}).layers["ao_rt"]
    raw = render_layers(scene, ["ao_rt"], {**base, "ao_rt.denoise": "off"}).layers["ao_rt"]
    result = render_layers(scene, ["ao_rt"], {**base, "ao_rt.denoise": "quality"})
    covered = truth[..., 0] > 0
    assert np.abs(result.layers["ao_rt"] - truth)[covered].mean() < 0.5 * np.abs(raw - truth)[covered].mean()
    assert np.all(result.layers["ao_rt"][~covered] == 0)  # background stays background
    assert result.report["scene"]["denoise"]["ao_rt"]["mode"] == "quality"
    assert result.report["scene"]["denoise"]["ao_rt"]["via"] == "library"  # Blender's OIDN called directly


def test_error_falls_with_samples():
    """Against a 2048-ray render, 64 rays are closer than 4: the estimate converges."""
    scene = box_scene()
    settings = {"ao_distance": 1.0, "ao_rt.seed": 5, "ao_rt.denoise": "off"}
    truth = render_layers(scene, ["ao_rt"], {**settings, "ao_rt.samples": 2048, "ao_rt.seed": 9}).layers["ao_rt"]
    errors = [np.abs(render_layers(scene, ["ao_rt"], {**settings, "ao_rt.samples": n}).layers["ao_rt"] - truth).mean()
              for n in (4, 64)]
    assert errors[1] < errors[0] / 3, errors  # stratified: at least the 1/sqrt(n) rate (4x here)


def test_the_grid_holds_only_what_ao_rays_can_reach():
    """Geometry farther than the AO distance from every visible point is not flattened."""
    camera_to_world = rotation_x(np.radians(55)) @ translation(0, 0, 4)
    world_to_camera = np.linalg.inv(camera_to_world)
    objects = [(quad(10.0), world_to_camera), (box(1.0), world_to_camera @ translation(0, 0, 0.5)),
               (box(1.0), world_to_camera @ translation(0, 0, 50.0)),  # far above, out of view and reach
               (box(1.0), world_to_camera @ translation(0, -80.0, 0))]  # far behind the camera
    scene = scene_of(objects, camera_to_world=camera_to_world, resolution=(64, 48), clip_start=0.01, clip_end=500)
    result = render_layers(scene, ["ao_rt"], {"ao_distance": 1.0, "ao_rt.samples": 1})
    assert result.report["scene"]["grid"]["triangles"] == 2 + 12


def bumpy_grid(n: int):
    """A +Z-facing n x n grid of quads (2 n^2 triangles) with a bumpy height, side 10."""
    x, y = np.meshgrid(np.linspace(-5, 5, n + 1), np.linspace(-5, 5, n + 1))
    vertices = np.stack([x, y, 0.1 * np.sin(3 * x) * np.cos(2 * y)], axis=-1).reshape(-1, 3)
    i = np.arange(n)[None, :] + (n + 1) * np.arange(n)[:, None]
    quads = np.stack([i, i + 1, i + n + 2, i + n + 1], axis=-1).reshape(-1, 4)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    corners = triangles.reshape(-1)
    return build_mesh("bumpy", vertices, corners, np.tile([0.0, 0.0, 1.0], (corners.size, 1)),
                      np.arange(corners.size).reshape(-1, 3))


def test_a_grid_over_the_memory_limit_is_refused_with_the_numbers():
    camera_to_world = rotation_x(np.radians(55)) @ translation(0, 0, 4)
    scene = scene_of([(bumpy_grid(150), np.linalg.inv(camera_to_world))], camera_to_world=camera_to_world)
    with pytest.raises(GILayersError, match=r"45,000 triangles would need about .* MB .*over the limit of 16 MB: "
                                            r"lower grid.density \(now 64\) or raise grid.memory_mb"):
        render_layers(scene, ["ao_rt"], {"grid.density": 64.0, "grid.memory_mb": 16.0, "ao_rt.samples": 1})
