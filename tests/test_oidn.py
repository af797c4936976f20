"""Open Image Denoise (``gi_layers.blender.oidn``) both ways, the library called directly
and the compositor's Denoise node, in both Blender versions, outside and inside a
render. Nothing is skipped: a Blender without OIDN, or whose library is not found, fails
these tests."""

from pathlib import Path

import bpy
import numpy as np
import pytest

import gi_layers.blender
from gi_layers.blender import oidn, oidn_library, scenes
from gi_layers.core import output_files
from gi_layers.core.errors import GILayersError

H, W = 96, 128
BOTH = pytest.mark.parametrize("via", [oidn.LIBRARY, oidn.NODE])


def _bernoulli(truth, seed=0):
    """One 0/1 sample per pixel of probability ``truth`` (H, W, 1): 1-spp AO's noise."""
    return (np.random.default_rng(seed).random(truth.shape) < truth).astype(np.float32)


def _datablocks():
    return {name: sorted(getattr(bpy.data, name).keys()) for name in ("scenes", "images", "node_groups")}


def _noisy_ao(seed=0):
    """1-spp AO of a smooth field over a floor and a wall (a normal step down the middle),
    with background (normal 0, AO 0) along the top: what ao_rt hands the quality denoiser."""
    y, x = np.mgrid[0:H, 0:W]
    truth = (0.55 + 0.35 * np.sin(x / 9.0) * np.cos(y / 7.0))[..., None].astype(np.float32)
    normal = np.zeros((H, W, 3), np.float32)
    normal[:, : W // 2], normal[:, W // 2:] = (0, 0, 1), (0.6, 0, 0.8)
    truth[: H // 6], normal[: H // 6] = 0, 0
    return _bernoulli(truth, seed), normal


def test_this_blender_has_oidn_and_its_library_is_the_one_loaded():
    """The library is the file Blender itself mapped (the bpy wheel's lib/), which the
    quality denoiser then takes by default."""
    assert oidn.available(oidn.NODE) and oidn.available(oidn.LIBRARY) and oidn.route() == oidn.LIBRARY
    library = oidn_library.path()
    with open("/proc/self/maps") as maps:
        mapped = {Path(line.split()[-1]) for line in maps if "OpenImageDenoise" in line}
    assert library in mapped and library.parent == Path(bpy.utils.resource_path("LOCAL")).parent / "lib"


@pytest.mark.parametrize("hdr", [True, False])
@pytest.mark.parametrize("guides", ["none", "normal", "normal and albedo"])
def test_the_library_gives_the_nodes_result_bit_for_bit(guides, hdr):
    """The same library with the same settings on the same bits in the same row order:
    OIDN's CPU filter is deterministic, so the tolerance is none: any difference is a
    setting (hdr, cleanAux, quality or the row order each move 85-98% of the pixels, by
    0.014 to 0.37 on average, measured; a wrong stride is refused or reads out of bounds)."""
    noisy, normal = _noisy_ao()
    albedo = np.full((H, W, 3), 0.8, np.float32) * (np.arange(W) < W // 3)[None, :, None] + 0.1
    kwargs = {"none": {}, "normal": {"normal": normal},
              "normal and albedo": {"normal": normal, "albedo": albedo}}[guides]
    node = oidn.denoise(noisy, hdr=hdr, via=oidn.NODE, **kwargs)
    library = oidn.denoise(noisy, hdr=hdr, via=oidn.LIBRARY, **kwargs)
    assert not np.array_equal(node, noisy)
    np.testing.assert_array_equal(library, node)


def test_the_quality_denoiser_takes_the_library_and_falls_back_to_the_node(monkeypatch):
    """Where the library is not found the quality denoiser goes through the node (the
    same result) and says so: the report's ``via``."""
    noisy, normal = _noisy_ao(seed=1)
    denoised, via = gi_layers.blender._quality_denoiser(noisy, normal)
    assert via == oidn.LIBRARY
    monkeypatch.setattr(oidn_library, "_found", None)
    monkeypatch.setattr(oidn_library, "_searched", True)
    assert oidn.route() == oidn.NODE and not oidn.available(oidn.LIBRARY)
    fallback, via = gi_layers.blender._quality_denoiser(noisy, normal)
    assert via == oidn.NODE
    np.testing.assert_array_equal(fallback, denoised)
    with pytest.raises(GILayersError, match="library was not found"):
        oidn.denoise(noisy, via=oidn.LIBRARY)


def test_an_oidn_error_is_one_line():
    """OIDN refuses a normal guide without an albedo (``oidn.denoise`` always adds one):
    its own message, in one GILayersError line naming the library and the step."""
    noisy, normal = _noisy_ao()
    images = {"color": np.ascontiguousarray(np.repeat(noisy, 3, -1)), "normal": normal}
    with pytest.raises(GILayersError, match=r"^Open Image Denoise \(libOpenImageDenoise[^)]*\) failed setting up "
                       r"the filter: invalid operation: \S") as raised:
        oidn_library.denoise(images, hdr=True)
    assert "\n" not in str(raised.value)
    with pytest.raises(GILayersError, match="color must be C-contiguous float32"):
        oidn_library.denoise({"color": images["color"][:, ::2]}, hdr=True)


@BOTH
def test_noisy_constant_comes_back_near_its_mean(via):
    noisy = _bernoulli(np.full((H, W, 1), 0.7, np.float32))
    denoised = oidn.denoise(noisy, via=via)
    rmse = lambda img: np.sqrt(((img - 0.7) ** 2).mean())
    assert rmse(denoised) < rmse(noisy) / 3
    assert abs(denoised.mean() - 0.7) < 0.02  # OIDN's LDR mode (hdr=False) comes back near 1


@BOTH
def test_step_in_the_normal_guide_keeps_the_edge_sharp(via):
    """A low-contrast step is blurred without guides (the columns next to it move a
    third of the way to the other side, measured) and kept with a normal step there."""
    lo, hi, half = 0.3, 0.7, W // 2
    truth = np.where(np.arange(W) < half, lo, hi).astype(np.float32)[None, :, None].repeat(H, 0)
    normal = np.zeros((H, W, 3), np.float32)
    normal[:, :half] = (1, 0, 0)
    normal[:, half:] = (0, 0, 1)
    denoised = oidn.denoise(_bernoulli(truth, seed=3), normal=normal, via=via)[..., 0]
    left, right = denoised[:, half - 1].mean(), denoised[:, half].mean()
    assert abs(left - lo) < 0.2 * (hi - lo) and abs(right - hi) < 0.2 * (hi - lo), (left, right)


@BOTH
@pytest.mark.parametrize("channels", [1, 3])
def test_shape_dtype_rows_and_channels_are_kept(channels, via):
    """A clean image with a bright top-left quadrant (its own colour per channel) comes
    back as it went in: not flipped, channels in order."""
    bright = np.array([1.0, 0.5, 0.25], np.float32)[:channels]
    image = np.full((H, W, channels), 0.1, np.float32)
    image[: H // 2, : W // 2] = bright
    denoised = oidn.denoise(image, via=via)
    assert denoised.shape == image.shape and denoised.dtype == np.float32
    assert np.any(denoised != denoised.astype(np.float16)), "read back through half floats"
    np.testing.assert_allclose(denoised[4: H // 2 - 4, 4: W // 2 - 4].mean(axis=(0, 1)), bright, atol=0.02)
    for quadrant in (denoised[H // 2 + 4:, : W // 2 - 4], denoised[: H // 2 - 4, W // 2 + 4:]):
        np.testing.assert_allclose(quadrant.mean(axis=(0, 1)), 0.1, atol=0.02)


def test_nothing_is_left_behind_even_when_it_fails(monkeypatch):
    scenes.empty_file()  # no leftovers of earlier tests to hide new ones
    before = _datablocks()
    for via in (oidn.LIBRARY, oidn.NODE):
        oidn.denoise(np.full((H, W, 1), 0.5, np.float32), normal=np.ones((H, W, 3), np.float32), via=via)
        assert _datablocks() == before

    def fail(path):
        raise RuntimeError("read failed")
    monkeypatch.setattr(oidn.output_files, "read_channels", fail)
    with pytest.raises(RuntimeError, match="read failed"):
        oidn.denoise(np.full((H, W, 3), 0.5, np.float32), via=oidn.NODE)
    assert _datablocks() == before

    with pytest.raises(GILayersError, match=r"normal must be \(96, 128, 3\) like color, got shape \(96, 128\)"):
        oidn.denoise(np.zeros((H, W, 1), np.float32), normal=np.zeros((H, W), np.float32))
    with pytest.raises(GILayersError, match=r"color must be \(H, W, 1\) or \(H, W, 3\)"):
        oidn.denoise(np.zeros((H, W, 2), np.float32))
    with pytest.raises(GILayersError, match="via must be 'library' or 'compositor node', got 'gpu'"):
        oidn.denoise(np.zeros((H, W, 1), np.float32), via="gpu")
    assert _datablocks() == before


def test_works_inside_a_render(tmp_path):
    """Called from ``render_pre`` during an animation and a still render of another
    scene, with the sequencer off (where removing a datablock during the render crashes
    Blender 5.3), both ways: the same result as outside; the library makes no
    datablock, the node one set reused across frames, removed by ``remove_leftovers``
    afterwards; the render's own frames intact."""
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
    expected = [oidn.denoise(image, via=oidn.LIBRARY) for image in sizes]
    before = _datablocks()
    assert not before["images"]
    results = []

    def render_pre(rendered, _depsgraph=None):
        if rendered == scene:
            image = sizes[len(results)]
            results.append([oidn.denoise(image, via=oidn.LIBRARY),  # made nothing: the checks below
                            oidn.denoise(image, inside_render=True, via=oidn.NODE)])

    bpy.app.handlers.render_pre.append(render_pre)
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        bpy.app.handlers.render_pre.remove(render_pre)  # bpy 4.5 hangs at exit with a handler left
    assert len(results) == 3
    for (library, node), wanted in zip(results, expected, strict=True):
        np.testing.assert_array_equal(library, wanted)
        np.testing.assert_array_equal(node, wanted)
    left = {name: [b[oidn.MARK] for b in getattr(bpy.data, name) if oidn.MARK in b] for name in before}
    assert left["scenes"] == ["scene"] and left["images"].count("Image") == 1 and len(left["node_groups"]) <= 1
    oidn.remove_leftovers()
    assert _datablocks() == dict(before, images=["Render Result"])  # the render's own
    for name in ("frame_0001.png", "frame_0002.png", "frame_.png"):
        assert output_files.read_image(tmp_path / name).shape[:2] == (30, 40)
