"""Depth-buffer unsharp masking (``depth_darkening``) and its colour output (``color_darkened``)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gi_layers.core import output_files
from gi_layers.core.camera import Camera
from gi_layers.core.errors import GILayersError
from gi_layers.core.passes import GRAPH
from gi_layers.core.passes.depth_darkening import MAX_SIGMA, darken_colour, gaussian_weights
from gi_layers.core.preview import write_png
from gi_layers.core.render import render_layers
from synthetic import box, quad, rectangle, rotation_x, scene_of, step_edge, translation

FLOAT_NOISE = 1e-4
ENTRY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "gilayers.py")


def box_on_floor(offset=(0.0, 0.0, 0.0), unit=1.0, resolution=(96, 64)):
    """A box on a small floor seen from above at 40 degrees: silhouettes against the
    floor and against the background. Everything (camera too) moved by ``offset``
    and scaled by ``unit``."""
    camera_to_world = translation(*offset) @ rotation_x(np.radians(50)) @ translation(0, 0, 6 * unit)
    world_to_camera = np.linalg.inv(camera_to_world)
    objects = [(quad(5 * unit), world_to_camera @ translation(*offset)),
               (box(unit), world_to_camera @ translation(*offset) @ translation(0, 0, 0.5 * unit))]
    return scene_of(objects, camera_to_world=camera_to_world, resolution=resolution,
                    clip_start=0.01 * unit, clip_end=100 * unit)


def darkening(scene, settings=None, extra=()):
    result = render_layers(scene, ["depth_darkening", *extra], settings or {})
    return result.layers["depth_darkening"][..., 0], result


def test_the_far_side_of_a_step_darkens_and_the_near_side_stays_one():
    dd, result = darkening(step_edge(), extra=["depth"])
    depth = result.layers["depth"][..., 0]
    near, far = depth < 10, (depth > 10) & (depth < 1e9)
    assert near[:, :32].all() and far[:, 32:].all()
    assert np.all(dd[near] == 1.0)
    assert np.all(dd[:, 32] < 0.6), "the far plane right next to the edge must darken"
    # Darkening fades with the distance to the edge, and is gone beyond the kernel (3 sigma).
    row = dd[16, 32:]
    assert np.all(np.diff(row) >= 0) and row[0] < row[10] < 1.0
    assert np.all(dd[:, 32 + 19:] == 1.0)


@pytest.mark.parametrize("size", [2.0, 200.0])
def test_a_plane_facing_the_camera_is_exactly_one_everywhere(size):
    # size 2: a square with background around it; 200: the plane fills the frame.
    dd, _ = darkening(scene_of([(quad(size), translation(z=-5))]))
    assert np.all(dd == 1.0)


@pytest.mark.parametrize("angle", [30, 60])
def test_a_slanted_plane_leaving_the_frame_is_untouched_up_to_its_borders(angle):
    # Planar depth of a plane is convex across the image (1/z is linear): G*D >= D, and
    # the borders continue the ramp rather than clamping it, so nothing darkens.
    camera_to_world = rotation_x(np.radians(angle)) @ translation(0, 0, 3)
    scene = scene_of([(quad(200.0), np.linalg.inv(camera_to_world))], camera_to_world=camera_to_world,
                     resolution=(96, 64), clip_end=1000.0)
    dd, _ = darkening(scene)
    assert dd.min() > 1 - 1e-5


@pytest.mark.parametrize("settings", [{}, {"depth_darkening.sigma_px": 0.5}, {"depth_darkening.sigma_px": MAX_SIGMA},
                                      {"depth_darkening.strength": 1000.0, "depth_darkening.max_darkening": 1.0}])
def test_values_are_finite_in_range_and_the_background_behind_silhouettes_darkens(settings):
    dd, result = darkening(box_on_floor(), settings, extra=["depth"])
    depth = result.layers["depth"][..., 0]
    assert dd.shape == depth.shape and dd.dtype == np.float32
    assert np.isfinite(dd).all() and dd.min() >= 0.0 and dd.max() <= 1.0
    background = depth >= 1e9
    assert background.any() and (dd[background] < 0.99).any(), "the halo reaches into the background"
    assert (dd[~background] < 0.99).any() and (dd == 1.0).mean() > 0.3


def test_max_darkening_and_strength_bound_the_effect():
    scene = box_on_floor()
    limited, _ = darkening(scene, {"depth_darkening.strength": 1000.0, "depth_darkening.max_darkening": 0.25})
    assert limited.min() == pytest.approx(0.75)
    off, _ = darkening(scene, {"depth_darkening.strength": 0.0})
    assert np.all(off == 1.0)
    weak, _ = darkening(scene, {"depth_darkening.strength": 1.0, "depth_darkening.max_darkening": 1.0})
    strong, _ = darkening(scene, {"depth_darkening.strength": 2.0, "depth_darkening.max_darkening": 1.0})
    np.testing.assert_allclose(1 - strong, np.minimum(2 * (1 - weak), 1.0), atol=1e-5)


def test_scaling_or_moving_the_scene_changes_nothing():
    base, _ = darkening(box_on_floor())
    assert base.min() < 0.8
    moved, _ = darkening(box_on_floor(offset=np.array([1e5, -1e5, 3e4])))
    np.testing.assert_allclose(moved, base, atol=FLOAT_NOISE)
    for unit in (1e-3, 1e3):
        scaled, _ = darkening(box_on_floor(unit=unit))
        np.testing.assert_allclose(scaled, base, atol=FLOAT_NOISE)


def test_gaussian_weights_are_normalised_and_cover_three_sigma():
    for sigma in (0.5, 1.0, 6.0, MAX_SIGMA):
        w = gaussian_weights(sigma)
        assert w.size - 1 >= min(3 * sigma, 192) and w.size <= 193
        assert w[0] + 2 * w[1:].sum() == pytest.approx(1.0, abs=1e-6)
        assert np.all(np.diff(w) < 0)


def test_outside_a_render_border_nothing_darkens():
    scene = step_edge(border=(0.25, 0.0, 0.75, 1.0))
    dd, _ = darkening(scene)
    assert dd.shape == (32, 64)
    assert np.all(dd[:, :16] == 1.0) and np.all(dd[:, 48:] == 1.0) and dd[:, 32].max() < 0.6


# -- the colour image -------------------------------------------------------------


def _colour(h, w, channels=4, seed=3):
    rng = np.random.default_rng(seed)
    image = rng.uniform(0.05, 2.0, (h, w, channels)).astype(np.float32)
    if channels == 4:
        image[..., 3] = rng.uniform(0.1, 1.0, (h, w))
        image[..., :3] *= image[..., 3:]
    return image


@pytest.mark.parametrize("channels", [3, 4])
def test_colour_is_kept_where_nothing_darkens_and_darker_where_it_does(channels):
    scene = box_on_floor()
    colour = _colour(64, 96, channels)
    result = render_layers(scene, ["color_darkened", "depth_darkening"], {}, inputs={"color": colour})
    out, dd = result.layers["color_darkened"], result.layers["depth_darkening"][..., 0]
    assert out.shape == (64, 96, 4) and out.dtype == np.float32
    untouched = dd == 1.0
    assert untouched.any() and (~untouched).any()
    np.testing.assert_array_equal(out[untouched][:, :3], colour[untouched][:, :3])
    assert np.all(out[~untouched][:, :3] < colour[~untouched][:, :3])
    assert np.all(out[..., :3] >= 0)
    if channels == 4:
        np.testing.assert_array_equal(out[..., 3], colour[..., 3])
    else:
        assert np.all(out[..., 3] == 1.0)
    assert result.report["inputs"] == {"color": {"shape": [64, 96, channels]}}


def test_the_colour_term_is_the_additive_depth_darkening():
    colour = np.full((2, 3, 4), 0.8, np.float32)
    colour[..., 3] = 0.5
    dd = np.array([[1.0, 0.9, 0.5], [0.0, 0.75, 1.0]], np.float32)[..., None]
    out = darken_colour(colour, dd)
    expected = np.maximum(0.8 - (1 - dd[..., 0]) * 0.5, 0.0)
    for c in range(3):
        np.testing.assert_allclose(out[..., c], expected, atol=1e-7)
    red = darken_colour(colour, dd, (1.0, 0.0, 0.0))
    np.testing.assert_array_equal(red[..., 0], colour[..., 0])  # halos tinted towards red
    np.testing.assert_array_equal(darken_colour(colour, dd, (1.0, 1.0, 1.0)), colour)


def test_the_darkening_colour_setting_tints_the_halos():
    scene = box_on_floor()
    colour = _colour(64, 96, 3)
    result = render_layers(scene, ["color_darkened"], {"color_darkened.color_r": 1.0}, inputs={"color": colour})
    out = result.layers["color_darkened"]
    np.testing.assert_array_equal(out[..., 0], colour[..., 0])
    assert (out[..., 1] < colour[..., 1]).any()


def test_a_missing_colour_image_is_a_clear_error():
    with pytest.raises(GILayersError, match=r"layer color_darkened needs a colour image: pass --color FILE"):
        render_layers(box_on_floor(), ["depth", "color_darkened"])
    with pytest.raises(GILayersError, match="needs a colour image"):
        GRAPH.plan(["color_darkened"])
    plan = GRAPH.plan(["color_darkened"], ["color"])
    assert [p.name for p in plan.passes] == ["gbuffer", "depth_darkening", "color_darkened"]
    assert plan.inputs == ("color",)
    assert GRAPH.plan(["depth_darkening"], ["color"]).inputs == ()
    with pytest.raises(GILayersError, match="unknown input"):
        GRAPH.plan(["depth"], ["colour"])


@pytest.mark.parametrize("shape, message", [
    ((32, 96, 4), "96x32 pixels but the camera renders 96x64"),
    ((64, 95, 3), "95x64 pixels but the camera renders 96x64"),
    ((64, 96), "expected \\(height, width, 3 or 4\\)"),
    ((64, 96, 2), "expected \\(height, width, 3 or 4\\)"),
])
def test_a_colour_image_of_the_wrong_shape_is_refused(shape, message):
    with pytest.raises(GILayersError, match=message):
        render_layers(box_on_floor(), ["color_darkened"], inputs={"color": np.zeros(shape, np.float32)})


def test_the_colour_image_must_match_the_cropped_output_size():
    camera = Camera(resolution=(64, 32), border=(0.0, 0.0, 0.5, 1.0), crop_to_border=True, clip_end=100.0)
    scene = scene_of([(rectangle("near", -5, 0, 5), translation(z=-4)), (rectangle("far", 0, 50, 50), translation(z=-40))],
                     camera=camera)
    render_layers(scene, ["color_darkened"], inputs={"color": np.ones((32, 32, 3), np.float32)})
    with pytest.raises(GILayersError, match="32x32"):
        render_layers(scene, ["color_darkened"], inputs={"color": np.ones((32, 64, 3), np.float32)})


# -- reading images and the command line ----------------------------------------------


def test_read_image_decodes_png_srgb_and_premultiplies(tmp_path):
    png = tmp_path / "c.png"
    write_png(png, np.full((5, 7, 3), 0.5))
    image = output_files.read_image(png)
    assert image.shape == (5, 7, 3) and image.dtype == np.float32
    np.testing.assert_allclose(image, ((128 / 255 + 0.055) / 1.055) ** 2.4, rtol=1e-5)
    with pytest.raises(GILayersError, match="does not exist"):
        output_files.read_image(tmp_path / "missing.png")


def test_read_image_takes_the_rgba_of_an_exr(tmp_path):
    path = tmp_path / "c.exr"
    rgba = _colour(6, 8, 4)
    channels = {f"ViewLayer.Combined.{c}": rgba[..., i] for i, c in enumerate("RGBA")}
    channels["ViewLayer.Depth.Z"] = np.ones((6, 8), np.float32)
    output_files.write_multilayer(path, channels)
    np.testing.assert_array_equal(output_files.read_image(path), rgba)


def gilayers(*args):
    return subprocess.run([sys.executable, ENTRY, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_cli_color_end_to_end(tmp_path):
    colour = _colour(78, 120, 4)
    colour_path = tmp_path / "beauty.exr"
    output_files.write_multilayer(colour_path, {c: colour[..., i] for i, c in enumerate("RGBA")})
    out = tmp_path / "out" / "dd.exr"
    out.parent.mkdir()
    run = gilayers("render", "--demo", "persp", "--layers", "depth_darkening,color_darkened", "--color", colour_path,
                   "--out", out)
    assert run.returncode == 0, run.stderr
    assert sorted(os.listdir(out.parent)) == ["dd.exr", "dd.json", "dd.png"]
    channels = output_files.read_channels(out)
    assert sorted(channels) == sorted(["ViewLayer.DEPTH_DARKENING.V"] + [f"ViewLayer.ColorDarkened.{c}" for c in "RGBA"])
    dd = channels["ViewLayer.DEPTH_DARKENING.V"]
    result = np.stack([channels[f"ViewLayer.ColorDarkened.{c}"] for c in "RGBA"], axis=-1)
    assert dd.shape == (78, 120) and dd.min() < 0.9 and (dd == 1).any()
    np.testing.assert_array_equal(result[dd == 1], colour[dd == 1])
    assert np.all(result[dd < 1][:, :3] < colour[dd < 1][:, :3])
    np.testing.assert_array_equal(result[..., 3], colour[..., 3])
    report = json.loads((out.parent / "dd.json").read_text())
    assert [p["name"] for p in report["passes"]] == ["gbuffer", "depth_darkening", "color_darkened"]
    assert report["inputs"]["color"] == {"shape": [78, 120, 4], "file": str(colour_path)}


@pytest.mark.parametrize("make_args, message", [
    (lambda d: ["--color", d / "missing.png"], "does not exist"),
    (lambda d: [], "needs a colour image: pass --color FILE"),
    (lambda d: ["--color", d / "small.png"], "but the camera renders 120x78"),
])
def test_cli_bad_color_input_exits_2_and_writes_nothing(tmp_path, make_args, message):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    write_png(inputs / "small.png", np.full((10, 20, 3), 0.5))
    outputs = tmp_path / "outputs"
    outputs.mkdir()
    run = gilayers("render", "--demo", "persp", "--layers", "color_darkened", *make_args(inputs),
                   "--out", outputs / "x.exr")
    assert run.returncode == 2, run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert os.listdir(outputs) == []
