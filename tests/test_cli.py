"""``gilayers`` end to end: files written whole, bad input refused with nothing written."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from gi_layers import cli
from gi_layers.blender import scenes
from gi_layers.core import gl, output_files
from gi_layers.core.errors import GLContextError
from gi_layers.core.passes import GRAPH

ROOT = Path(__file__).resolve().parent.parent
ENTRY = str(ROOT / "scripts" / "gilayers.py")


def gilayers(*args):
    return subprocess.run([sys.executable, ENTRY, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_render_writes_exr_report_and_preview(tmp_path):
    out = tmp_path / "demo.exr"
    run = gilayers("render", "--demo", "persp", "--layers", "depth,normal", "--out", out)
    assert run.returncode == 0, run.stderr
    assert sorted(os.listdir(tmp_path)) == ["demo.exr", "demo.json", "demo.png"]
    report = json.loads((tmp_path / "demo.json").read_text())
    channels = output_files.read_channels(out)
    assert sorted(channels) == sorted(report["layers"]["depth"]["channels"] + report["layers"]["normal"]["channels"])
    assert [p["name"] for p in report["passes"]] == ["gbuffer", "depth", "normal"]
    ran = {p["name"] for p in report["passes"]}
    assert {s["name"] for s in report["skipped"]} == {p.name for p in GRAPH.passes} - ran
    assert report["total_seconds"] > 0 and report["resolution"] == [120, 78]
    assert channels["ViewLayer.Depth.Z"].shape == (78, 120)


def test_only_requested_layers_are_made_and_the_rest_reported_skipped(tmp_path):
    out = tmp_path / "depth.exr"
    run = gilayers("render", "--demo", "persp", "--layers", "depth", "--out", out, "--no-preview",
                   "--report", tmp_path / "r.json", "--resolution", "33x17")
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert {"name": "normal", "why": "no requested layer depends on it"} in report["skipped"]
    assert list(output_files.read_channels(out)) == ["ViewLayer.Depth.Z"]
    assert report["resolution"] == [33, 17]


def _save(path, build):
    scene = scenes.empty_file()
    build(scene)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _cube(scene):
    scenes.primitive("cube", "Cube")


def _camera(scene):
    scenes.add_camera(scene, (0, -5, 0), (0, 0, 0))


def _nan_cube(scene):
    cube = scenes.primitive("cube", "NaNCube")
    co = np.zeros(len(cube.data.vertices) * 3, dtype=np.float32)
    co[1] = np.nan
    cube.data.vertices.foreach_set("co", co)
    _camera(scene)


def _panoramic(scene):
    _cube(scene)
    _camera(scene)
    scene.camera.data.type = "PANO"


@pytest.mark.parametrize(
    "make_args, message",
    [
        (lambda d: ["--demo", "persp", "--layers", "depth,ao_typo"], "unknown layer"),
        (lambda d: ["--demo", "no_such_scene"], "unknown demo scene"),
        (lambda d: ["--blend", d / "missing.blend"], "does not exist"),
        (lambda d: ["--blend", _save(d / "nocam.blend", _cube)], "no active camera"),
        (lambda d: ["--blend", _save(d / "empty.blend", _camera)], "no renderable geometry"),
        (lambda d: ["--blend", _save(d / "nan.blend", _nan_cube)], "NaN"),
        (lambda d: ["--blend", _save(d / "pano.blend", _panoramic)], "panoramic"),
        (lambda d: ["--demo", "persp", "--resolution", "0x5"], "resolution"),
    ],
)
def test_bad_input_is_refused_clearly_and_writes_nothing(tmp_path, make_args, message):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    outputs = tmp_path / "outputs"
    outputs.mkdir()
    run = gilayers("render", *make_args(inputs), "--out", outputs / "x.exr")
    assert run.returncode == 2
    assert message in run.stderr and "Traceback" not in run.stderr
    assert os.listdir(outputs) == []


def test_an_unwritable_output_is_refused_before_loading_anything(tmp_path):
    run = gilayers("render", "--demo", "persp", "--out", tmp_path / "missing" / "x.exr")
    assert run.returncode == 2 and "does not exist" in run.stderr


def test_the_frame_option_renders_that_frame(tmp_path):
    path = tmp_path / "anim.blend"

    def animated(scene):
        cube = scenes.primitive("cube", "Mover")
        for frame, y in ((1, 0.0), (10, 3.0)):
            cube.location.y = y
            cube.keyframe_insert("location", frame=frame)
        scenes.set_resolution(scene, 40, 30)
        _camera(scene)

    _save(path, animated)
    depths = []
    for frame in (1, 10):
        out = tmp_path / f"f{frame}.exr"
        assert gilayers("render", "--blend", path, "--frame", frame, "--layers", "depth", "--out", out).returncode == 0
        depths.append(output_files.read_channels(out)["ViewLayer.Depth.Z"])
    centre = [d[15, 20] for d in depths]
    assert math.isclose(centre[0], 4.0, rel_tol=1e-5) and math.isclose(centre[1], 7.0, rel_tol=1e-5)


def test_without_a_scene_option_the_open_file_is_used_as_inside_blender(tmp_path):
    # `blender -b scene.blend -P scripts/gilayers.py -- render --out ...` renders the open file.
    scenes.negative_scale()
    assert cli.main(["render", "--out", str(tmp_path / "open.exr"), "--layers", "normal", "--no-preview"]) == 0
    assert output_files.read_channels(tmp_path / "open.exr")["ViewLayer.Normal.X"].shape == (100, 150)


def test_reference_writes_cycles_passes_under_gi_layers_names(tmp_path):
    out = tmp_path / "ref.exr"
    run = gilayers("reference", "--demo", "persp", "--samples", "2", "--out", out, "--resolution", "40x26")
    assert run.returncode == 0, run.stderr
    channels = output_files.read_channels(out)
    # OpenEXR keeps a file's channel list sorted by name, whatever order it was written in.
    assert sorted(channels) == ["ViewLayer.AO.V", "ViewLayer.Depth.Z", "ViewLayer.Normal.X", "ViewLayer.Normal.Y", "ViewLayer.Normal.Z"]
    ao = channels["ViewLayer.AO.V"]
    assert ao.shape == (26, 40) and 0 <= ao.min() and ao.max() <= 1 and ao.min() < 1
    report = json.loads((tmp_path / "ref.json").read_text())
    assert report["samples"] == 2 and report["render_seconds"] > 0


def test_no_usable_gl_context_is_a_clear_error(tmp_path):
    env = {**os.environ, "GILAYERS_GL_BACKEND": "no-such-backend"}
    run = subprocess.run([sys.executable, ENTRY, "render", "--demo", "persp", "--out", tmp_path / "x.exr"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 2 and "no OpenGL 4.1+ context" in run.stderr and "libegl-mesa0" in run.stderr
    assert os.listdir(tmp_path) == []


def test_nothing_is_written_to_the_home_directory(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    env = {**os.environ, "HOME": str(home)}
    run = subprocess.run([sys.executable, ENTRY, "render", "--demo", "showcase", "--resolution", "64x36",
                          "--out", tmp_path / "x.exr"], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert list(home.rglob("*")) == []


def _main(argv):
    """``cli.main``'s exit status, whether it returns it or raises SystemExit."""
    try:
        return cli.main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(
    "argv, message",
    [
        (["render", "--demo", "persp", "--out", "x.exr", "--no-such-option"], "unrecognized arguments: --no-such-option"),
        (["render", "--demo", "persp"], "the following arguments are required: --out"),
        (["render", "--demo", "persp", "--out", "x.exr", "--preset", "extreme"], "invalid choice: 'extreme'"),
        (["render", "--demo", "persp", "--out", "x.exr", "--frame", "ten"], "invalid int value: 'ten'"),
        (["render", "--demo", "persp", "--out", "x.exr", "--resolution", "wide"], "expected WIDTHxHEIGHT"),
        (["render", "--demo", "persp", "--blend", "a.blend", "--out", "x.exr"], "not allowed with argument"),
        (["bake", "--demo", "persp", "--object", "Cube", "--out", "x.png"], "one of the arguments --size --target"),
        (["bake", "--demo", "persp", "--object", "Cube", "--size", "0", "--out", "x.png"], "must be positive"),
        (["draw", "--out", "x.exr"], "invalid choice: 'draw'"),
        ([], "the following arguments are required: command"),
    ],
    ids=["unknown-option", "missing-required", "bad-choice", "bad-type", "bad-value", "exclusive",
         "missing-group", "non-positive", "unknown-subcommand", "no-subcommand"],
)
def test_an_argument_error_is_one_line_and_status_2(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert _main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gilayers: error: ") and message in lines[0], captured.err
    assert os.listdir(tmp_path) == []


def test_an_argument_error_from_the_command_line_is_one_line_and_status_2(tmp_path):
    run = subprocess.run([sys.executable, ENTRY, "render", "--demo", "persp", "--out", "x.exr", "--sett", "a=1"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.splitlines() == ["gilayers: error: unrecognized arguments: --sett a=1"], run.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv", [["--help"], ["render", "--help"], ["bake", "--help"]])
def test_help_still_shows_the_usage(capsys, argv):
    assert _main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: gilayers") and "-h, --help" in out and len(out.splitlines()) > 3


def _not_a_blend(folder):
    """A file named .blend that Blender cannot open: loading it gives its own error."""
    path = folder / "broken.blend"
    path.write_text("not a .blend file\n")
    return path


@pytest.mark.parametrize(
    "command",
    [
        lambda blend, out: ["render", "--blend", blend, "--out", out / "x.exr"],
        lambda blend, out: ["bake", "--blend", blend, "--object", "Cube", "--size", 8, "--out", out / "x.png"],
        lambda blend, out: ["bench", "--scenes", "", "--blend", blend, "--out-dir", out / "bench"],
    ],
    ids=["render", "bake", "bench"],
)
def test_no_gl_context_is_refused_before_the_scene_is_loaded(tmp_path, command):
    # Loading the file first would fail on the file ("cannot open"); the GL check must
    # come first, so a machine without GL is told so before any slow scene load.
    inputs, outputs = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    outputs.mkdir()
    env = {**os.environ, "GILAYERS_GL_BACKEND": "no-such-backend"}
    run = subprocess.run([sys.executable, ENTRY, *map(str, command(_not_a_blend(inputs), outputs))],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gilayers: error: no OpenGL 4.1+ context"), run.stderr
    assert os.listdir(outputs) == []


def test_the_installed_cli_refuses_the_development_bench_in_one_line(capsys):
    # gi_layers.cli alone is what the extension ships; scripts/gilayers.py adds gilayers_dev's bench.
    assert cli.main(["bench", "--scenes", "corner_room"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    assert err.startswith("gilayers: error: 'bench' is a development tool") and "scripts/gilayers bench" in err, err
    assert "bench" not in cli.parser().format_help()


def test_without_moderngl_the_message_says_what_installs_it(monkeypatch):
    monkeypatch.setattr(gl, "_context", None)  # the test process' context comes back afterwards
    monkeypatch.setitem(sys.modules, "moderngl", None)  # import moderngl raises ImportError
    with pytest.raises(GLContextError) as refused:
        gl.context()
    message = str(refused.value)
    assert "install the GI Layers extension" in message
    assert f"{sys.executable} -m pip install moderngl" in message
    named = re.findall(r"(?:scripts|requirements)/[\w.-]*", message)
    assert named and all((ROOT / path).exists() for path in named), named


def test_a_render_failing_as_it_commits_leaves_the_previous_files(tmp_path, monkeypatch):
    out = tmp_path / "r.exr"
    common = ["render", "--demo", "persp", "--resolution", "24x16", "--out", out]
    assert _main(common + ["--layers", "depth"]) == 0
    before = {name: (tmp_path / name).read_bytes() for name in ("r.exr", "r.json", "r.png")}
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == tmp_path / "r.json" and ".partial-" in str(src):  # the new report's rename fails
            raise OSError(28, "No space left on device (injected)")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="injected"):
        cli.main([str(a) for a in common + ["--layers", "depth,normal"]])
    monkeypatch.setattr(os, "replace", real_replace)
    assert sorted(os.listdir(tmp_path)) == sorted(before)
    assert {name: (tmp_path / name).read_bytes() for name in before} == before


def test_a_vertex_bake_writes_its_blend_and_report_and_nothing_else(tmp_path):
    run = gilayers("bake", "--demo", "persp", "--object", "Cube", "--target", "vertex", "--samples", 2,
                   "--out", tmp_path / "baked.blend")
    assert run.returncode == 0, run.stderr
    assert sorted(os.listdir(tmp_path)) == ["baked.blend", "baked.json"]
