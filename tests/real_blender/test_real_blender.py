"""The extension in a real Blender binary: background animation renders and the GUI.

Run by ``tests/real_blender/run`` (``scripts/test --tier blender``), which finds or
provisions a Blender, installs the extension into a private user folder and sets:

- ``GILAYERS_REAL_COMMAND``: JSON list, the command prefix that runs a program the way
  Blender must run (``[]`` for ``$BLENDER``; ``["chroot", ROOT, "env", ...]`` for the
  provisioned Debian chroot),
- ``GILAYERS_REAL_BLENDER``: the Blender binary, as that command sees it,
- ``GILAYERS_REAL_REPO``: this repository's path as Blender sees it,
- ``GILAYERS_REAL_ADDON``: the extension's module (``bl_ext.user_default.gi_layers``),
- ``GILAYERS_REAL_XVFB``: ``xvfb-run`` as Blender's side sees it, empty when missing.

Outside that runner these tests skip, saying so. Blender writes under
``build/real-blender/`` (inside the repository, so the chroot sees it too); the
results are read here with the project's own EXR reader.
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gi_layers.core import output_files

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the helpers shared with the bpy tests
from depth_match import assert_same_depth  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
WORK = ROOT / "build" / "real-blender"
if "GILAYERS_REAL_BLENDER" not in os.environ:
    pytest.skip("real-Blender tier: run by scripts/test --tier blender (tests/real_blender/run)",
                allow_module_level=True)
COMMAND = json.loads(os.environ["GILAYERS_REAL_COMMAND"])
BLENDER = os.environ["GILAYERS_REAL_BLENDER"]
REPO = os.environ["GILAYERS_REAL_REPO"]
ADDON = os.environ["GILAYERS_REAL_ADDON"]
XVFB = os.environ.get("GILAYERS_REAL_XVFB", "")


def seen(path: Path) -> str:
    """``path`` (under the repository) as the Blender process sees it."""
    return f"{REPO}/{Path(path).resolve().relative_to(ROOT)}"


def blender(*args, timeout=300, gui=False):
    command = [BLENDER, "--factory-startup", "--addons", ADDON, *map(str, args)]
    if gui:
        command = [XVFB, "-a", "-s", "-screen 0 1280x900x24", *command]
    else:
        command.insert(1, "-b")
    t0 = time.perf_counter()
    run = subprocess.run(COMMAND + command, capture_output=True, text=True, timeout=timeout)
    seconds = time.perf_counter() - t0
    print(f"{' '.join(command[:3])} ... {seconds:.1f} s")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return run


@pytest.fixture(scope="module")
def shot():
    """The tier's .blend (tests/real_blender/make_scene.py), made once per run."""
    folder = WORK / "shot"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    blender("--python", seen(Path(__file__).with_name("make_scene.py")), "--", seen(folder / "shot.blend"))
    return folder


def test_background_animation_composites_the_frames_ao(shot):
    run = blender(seen(shot / "shot.blend"), "-a")
    assert "GI Layers: frame 1" in run.stdout and "GI Layers: frame 2" in run.stdout
    previous = None
    for frame in (1, 2):
        layers = output_files.read_channels(shot / "gilayers" / f"Scene_ViewLayer_{frame:04d}.exr")
        report = json.loads((shot / "gilayers" / f"Scene_ViewLayer_{frame:04d}.json").read_text())
        assert report["frame"] == frame and set(report["layers"]) == {"ao_gtao", "depth"}
        composited = output_files.read_channels(shot / "render" / f"f_{frame:04d}.exr")
        (image_file,) = (shot / "image").glob(f"*{frame:04d}.exr")
        image = output_files.read_channels(image_file)
        ao, alpha = layers["ViewLayer.AO_GTAO.V"], image["A"]
        covered = alpha == 1
        assert covered.mean() > 0.3 and ao[covered].min() < 0.9  # the box occludes the floor
        for c in "RGB":  # the Multiply AO operator's mix(image, image * AO, alpha)
            np.testing.assert_allclose(composited[c], image[c] * (1 - alpha + alpha * ao), rtol=1e-5, atol=1e-6)
        assert previous is None or not np.array_equal(previous, ao)  # the camera moved
        previous = ao


@pytest.fixture(scope="module")
def render_mode_shot():
    """The shot of tests/render_mode_scene.py: rendered geometry unlike the viewport's
    (render levels, visibility, particle amounts, Is Viewport), Cycles' Depth pass on."""
    folder = WORK / "render_mode"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    blender("--python", seen(Path(__file__).with_name("render_mode_shot.py")), "--", ADDON, seen(folder / "shot.blend"))
    return folder


def assert_layers_are_of_the_rendered_geometry(folder, rendered):
    """GI Layers' depth of the render is Cycles' Depth pass of the same render (the EXR
    ``rendered``), to float rounding, and its report counts the rendered instances."""
    theirs = output_files.read_channels(rendered)["ViewLayer.Depth.Z"][..., None]
    ours = output_files.read_channels(folder / "gilayers" / "Scene_ViewLayer_0001.exr")["ViewLayer.Depth.Z"][..., None]
    assert_same_depth(ours, theirs)
    report = json.loads((folder / "gilayers" / "Scene_ViewLayer_0001.json").read_text())
    assert report["evaluation"] == "render" and report["scene"]["instances"] == 30, report["scene"]


def test_a_frame_render_hands_over_layers_of_the_rendered_geometry(render_mode_shot):
    for old in ("render", "gilayers"):
        shutil.rmtree(render_mode_shot / old, ignore_errors=True)
    run = blender(seen(render_mode_shot / "shot.blend"), "-f", "1")
    assert "GI Layers: frame 1 ViewLayer: depth" in run.stdout
    assert_layers_are_of_the_rendered_geometry(render_mode_shot, render_mode_shot / "render" / "f_0001.exr")


def test_f12_in_the_window_hands_over_layers_of_the_rendered_geometry(render_mode_shot):
    if not XVFB:
        pytest.skip("xvfb-run is not installed where Blender runs (apt-get install xvfb)")
    for old in ("render", "gilayers"):
        shutil.rmtree(render_mode_shot / old, ignore_errors=True)
    out = render_mode_shot / "f12.json"
    blender(seen(render_mode_shot / "shot.blend"), "--python", seen(Path(__file__).with_name("gui_render_check.py")),
            "--", seen(out), gui=True)
    result = json.loads(out.read_text())
    assert "error" not in result, result["error"]
    assert result["invoke"] == ["RUNNING_MODAL"] and "Scene" in result["ended"], result
    assert result["scenes_after"] == ["Scene"]  # the evaluation's copy of the scene is gone
    assert result["image"] == f"{REPO}/{(render_mode_shot / 'render' / 'f_.exr').relative_to(ROOT)}", result
    assert_layers_are_of_the_rendered_geometry(render_mode_shot, render_mode_shot / "render" / "f_.exr")


def test_scripting_api_from_python_expr_without_ui(shot):
    out = shot / "api"
    expr = ("import bpy; bpy.ops.gi_layers.render(frame_start=1, frame_end=2, "
            f"directory={seen(out)!r})")
    run = blender(seen(shot / "shot.blend"), "--python-expr", expr)
    assert "GI Layers: frame 2 (2/2)" in run.stdout
    for frame in (1, 2):
        report = json.loads((out / f"Scene_ViewLayer_{frame:04d}.json").read_text())
        assert report["evaluation"] == "render" and report["frame"] == frame
        assert sorted(output_files.read_channels(out / f"Scene_ViewLayer_{frame:04d}.exr")) == [
            "ViewLayer.AO_GTAO.V", "ViewLayer.Depth.Z"]


def test_uv_bake_matches_cycles_bake_in_the_same_blender():
    # The extension's bake beside Cycles' AO bake in this binary (bake_check.py): the
    # same texels (this version's raster rules) and the same AO within the noise of two
    # 64-sample estimates, whose standard error is at most sqrt(p (1 - p) / 64) each.
    out = WORK / "bake"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    run = blender("--python", seen(Path(__file__).with_name("bake_check.py")), "--", ADDON, seen(out / "bake.npz"))
    assert "GI Layers: bake check written" in run.stdout
    data = np.load(out / "bake.npz")
    kind, mask, ours, theirs = data["kind"], data["mask"], data["ours"], data["theirs"]
    assert np.count_nonzero((kind > 0) != mask) <= max(2, 0.002 * mask.sum())
    both = (kind == 1) & mask
    assert both.sum() > 1000
    np.testing.assert_array_equal(data["image"][..., 0], ours)  # the image datablock holds the bake
    p = np.clip(0.5 * (ours + theirs)[both], 0.02, 0.98)
    z = (ours - theirs)[both] / np.sqrt(2 * p * (1 - p) / 64)
    assert abs(z.mean()) < 4.5 / np.sqrt(z.size) + 0.05
    assert np.mean(np.abs(z) > 4.5) < 0.005


def test_gui_panel_and_compositor_node(shot):
    if not XVFB:
        pytest.skip("xvfb-run is not installed where Blender runs (apt-get install xvfb)")
    out = WORK / "gui"
    shutil.rmtree(out, ignore_errors=True)
    blender(seen(shot / "shot.blend"), "--python", seen(Path(__file__).with_name("gui_check.py")), "--", seen(out),
            gui=True)
    result = json.loads((out / "gui.json").read_text())
    assert "error" not in result, result.get("error")
    assert result["panel"] == {"registered": True, "space": "PROPERTIES", "context": "view_layer"}
    assert result["properties_context"] == "VIEW_LAYER"
    for widget in ("use_ao", "ao_method", "preset", "use_world_distance", "samples", "blur_radius",
                   "resolution", "denoise", "output_directory", "layer_depth"):
        assert widget in result["drawn"], widget
    assert result["operators"][:3] == ["gi_layers.render", "gi_layers.add_compositor_node", "gi_layers.multiply_ao"]
    assert result["render_invoke"] == ["RUNNING_MODAL"]  # the button's modal run, with progress
    assert result["modal_files"] == [f"Scene_ViewLayer_{f:04d}.{x}" for f in (1, 2) for x in ("exr", "json")]
    groups = [n for n in result["nodes"].values() if n["type"] == "CompositorNodeGroup"]
    assert [g["outputs"] for g in groups] == [["AO", "AO_GTAO", "Depth"]]
    for shot_file in result["screenshots"]:  # a drawn UI, not a black or blank frame
        assert Path(ROOT / Path(shot_file["file"]).relative_to(REPO)).is_file()
        assert shot_file["std"] > 0.05, shot_file
