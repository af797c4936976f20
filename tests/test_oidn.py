"""Open Image Denoise through the compositor's Denoise node (``gi_layers.blender.oidn``), in
both Blender versions, outside and inside a render. Nothing is skipped: a Blender
without OIDN fails these tests."""

import bpy
import numpy as np
import pytest

from gi_layers.blender import oidn, scenes
from gi_layers.core import output_files
from gi_layers.core.errors import GILayersError

H, W = 96, 128


def _bernoulli(truth, seed=0):
    """One 0/1 sample per pixel of probability ``truth`` (H, W, 1): 1-spp AO's noise."""
    return (np.random.default_rng(seed).random(truth.shape) < truth).astype(np.float32)


def _datablocks():
    return {name: sorted(getattr(bpy.data, name).keys()) for name in ("scenes", "images", "node_groups")}


def test_this_blender_has_oidn():
    assert oidn.available()


def test_noisy_constant_comes_back_near_its_mean():
    noisy = _bernoulli(np.full((H, W, 1), 0.7, np.float32))
    denoised = oidn.denoise(noisy)
    rmse = lambda img: np.sqrt(((img - 0.7) ** 2).mean())
    assert rmse(denoised) < rmse(noisy) / 3
    assert abs(denoised.mean() - 0.7) < 0.02  # OIDN's LDR mode (hdr=False) comes back near 1


def test_step_in_the_normal_guide_keeps_the_edge_sharp():
    """A low-contrast step is blurred without guides (the columns next to it move a
    third of the way to the other side, measured) and kept with a normal step there."""
    lo, hi, half = 0.3, 0.7, W // 2
    truth = np.where(np.arange(W) < half, lo, hi).astype(np.float32)[None, :, None].repeat(H, 0)
    normal = np.zeros((H, W, 3), np.float32)
    normal[:, :half] = (1, 0, 0)
    normal[:, half:] = (0, 0, 1)
    denoised = oidn.denoise(_bernoulli(truth, seed=3), normal=normal)[..., 0]
    left, right = denoised[:, half - 1].mean(), denoised[:, half].mean()
    assert abs(left - lo) < 0.2 * (hi - lo) and abs(right - hi) < 0.2 * (hi - lo), (left, right)


@pytest.mark.parametrize("channels", [1, 3])
def test_shape_dtype_rows_and_channels_are_kept(channels):
    """A clean image with a bright top-left quadrant (its own colour per channel) comes
    back as it went in: not flipped, channels in order."""
    bright = np.array([1.0, 0.5, 0.25], np.float32)[:channels]
    image = np.full((H, W, channels), 0.1, np.float32)
    image[: H // 2, : W // 2] = bright
    denoised = oidn.denoise(image)
    assert denoised.shape == image.shape and denoised.dtype == np.float32
    assert np.any(denoised != denoised.astype(np.float16)), "read back through half floats"
    np.testing.assert_allclose(denoised[4: H // 2 - 4, 4: W // 2 - 4].mean(axis=(0, 1)), bright, atol=0.02)
    for quadrant in (denoised[H // 2 + 4:, : W // 2 - 4], denoised[: H // 2 - 4, W // 2 + 4:]):
        np.testing.assert_allclose(quadrant.mean(axis=(0, 1)), 0.1, atol=0.02)


def test_nothing_is_left_behind_even_when_it_fails(monkeypatch):
    scenes.empty_file()  # no leftovers of earlier tests to hide new ones
    before = _datablocks()
    oidn.denoise(np.full((H, W, 1), 0.5, np.float32), normal=np.ones((H, W, 3), np.float32))
    assert _datablocks() == before

    def fail(path):
        raise RuntimeError("read failed")
    monkeypatch.setattr(oidn.output_files, "read_channels", fail)
    with pytest.raises(RuntimeError, match="read failed"):
        oidn.denoise(np.full((H, W, 3), 0.5, np.float32))
    assert _datablocks() == before

    with pytest.raises(GILayersError, match=r"normal must be \(96, 128, 3\) like color, got shape \(96, 128\)"):
        oidn.denoise(np.zeros((H, W, 1), np.float32), normal=np.zeros((H, W), np.float32))
    with pytest.raises(GILayersError, match=r"color must be \(H, W, 1\) or \(H, W, 3\)"):
        oidn.denoise(np.zeros((H, W, 2), np.float32))
    assert _datablocks() == before


def test_works_inside_a_render(tmp_path):
    """Called from ``render_pre`` during an animation and a still render of another
    scene, with the sequencer off (where removing a datablock during the render crashes
    Blender 5.3): the same result as outside, one set of datablocks reused across
    frames, removed by ``remove_leftovers`` afterwards; the render's own frames intact."""
    scene = scenes.empty_file()
    scenes.primitive("cube", "Box", size=1)
    scenes.add_camera(scene, (3, -4, 3), (0, 0, 0))
    scenes.set_resolution(scene, 40, 30)
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.use_sequencer = False
    scene.render.filepath = str(tmp_path / "frame_")
    scene.frame_start, scene.frame_end = 1, 2
    noisy = _bernoulli(np.full((H, W, 1), 0.7, np.float32))
    sizes = [noisy, noisy[:, : W // 2], noisy]  # the reused images change size and back
    expected = [oidn.denoise(image) for image in sizes]
    before = _datablocks()
    assert not before["images"]
    results = []

    def render_pre(rendered, _depsgraph=None):
        if rendered == scene:
            results.append(oidn.denoise(sizes[len(results)], inside_render=True))

    bpy.app.handlers.render_pre.append(render_pre)
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        bpy.app.handlers.render_pre.remove(render_pre)  # bpy 4.5 hangs at exit with a handler left
    assert len(results) == 3
    for result, wanted in zip(results, expected, strict=True):
        np.testing.assert_array_equal(result, wanted)
    left = {name: [b[oidn.MARK] for b in getattr(bpy.data, name) if oidn.MARK in b] for name in before}
    assert left["scenes"] == ["scene"] and left["images"].count("Image") == 1 and len(left["node_groups"]) <= 1
    oidn.remove_leftovers()
    assert _datablocks() == dict(before, images=["Render Result"])  # the render's own
    for name in ("frame_0001.png", "frame_0002.png", "frame_.png"):
        assert output_files.read_image(tmp_path / name).shape[:2] == (30, 40)
