"""The extension zip: pinned wheels, Blender's validator, install, enable → disable → enable.

The zip is built for this machine's platform only (its wheels for every supported
Python), through the same script that builds the full one: the first run downloads
those wheels into build/wheels/, later runs use that cache. Installing and enabling
happen in a separate Blender process with its own user folder (tests/extension_probe.py),
so the leak checks see only what the installed extension did.
"""

import importlib.util
import json
import os
import platform
import subprocess
import sys
import zipfile
from pathlib import Path

import bpy
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "build_extension.py"
PROBE = Path(__file__).resolve().parent / "extension_probe.py"
PYTHONS = ("3.11", "3.13", "3.14")  # Blender 4.5 LTS, Blender 5.x, the next Python

_spec = importlib.util.spec_from_file_location("build_extension", SCRIPT)
build_extension = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(build_extension)


def this_platform() -> str:
    system = {"Linux": "linux", "Windows": "windows", "Darwin": "macos"}[platform.system()]
    machine = {"x86_64": "x64", "amd64": "x64", "arm64": "arm64", "aarch64": "arm64"}[platform.machine().lower()]
    return f"{system}-{machine}"


def blender_ext_tool() -> Path:
    return next(Path(bpy.utils.resource_path("LOCAL")).rglob("bl_pkg/cli/blender_ext.py"))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("extension") / "gi_layers.zip"
    run = subprocess.run([sys.executable, str(SCRIPT), "--platform", this_platform(), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert [p.name for p in out.parent.iterdir()] == ["gi_layers.zip"]  # no temporary left beside it
    return out


def test_the_manifest_lists_the_pinned_wheels_for_every_supported_python_and_platform():
    pins = build_extension.read_pins()
    manifest, listed = build_extension.manifest_wheels()
    build_extension.check_manifest_matches_pins(manifest, listed, pins)
    assert len(listed) == len(set(listed))
    cover = {}
    for wheel in listed:
        fields = build_extension.wheel_fields(wheel)
        cover.setdefault((fields["platform"], fields["python"]), []).append(fields["name"])
    expected = {(p, py) for p in ("linux-x64", "windows-x64", "macos-arm64") for py in PYTHONS}
    expected.add(("macos-x64", "3.11"))  # Blender 4.5 LTS is the last Blender for Intel Macs
    assert set(cover) == expected
    assert all(sorted(names) == ["glcontext", "moderngl"] for names in cover.values()), cover
    assert not any(w.startswith("numpy") for w in listed)  # Blender ships numpy


def test_the_zip_passes_blenders_validator_and_holds_only_the_package(built):
    run = subprocess.run([sys.executable, str(blender_ext_tool()), "validate", str(built)],
                         capture_output=True, text=True)
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr
    with zipfile.ZipFile(built) as zf:
        names = set(zf.namelist())
        manifest = zf.read("blender_manifest.toml").decode()
    package = {p.relative_to(ROOT / "gi_layers").as_posix() for p in (ROOT / "gi_layers").rglob("*")
               if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}
    wheels = {n for n in names if n.startswith("wheels/")}
    assert names == package | wheels | {"blender_manifest.toml"}
    assert names - wheels - {"blender_manifest.toml"} == set(build_extension.package_files())
    # No development tool: nothing of gilayers_dev/, by path or by module name.
    dev_modules = {p.name for p in (ROOT / "gilayers_dev").glob("*.py")} - {"__init__.py", "cli.py"}
    assert dev_modules >= {"bench.py", "bench_report.py", "figures.py", "compare.py", "bake_scenes.py"}
    assert not {n for n in names if n.rsplit("/", 1)[-1] in dev_modules or n.startswith("gilayers_dev")}, names
    assert {build_extension.wheel_fields(w[len("wheels/"):])["platform"] for w in wheels} == {this_platform()}
    assert sorted(build_extension.wheel_fields(w[len("wheels/"):])["python"] for w in wheels) == sorted(PYTHONS * 2)
    assert f'platforms = ["{this_platform()}"]' in manifest


def test_install_enable_disable_enable_leaves_nothing_behind(built, tmp_path):
    (tmp_path / "user").mkdir()
    (tmp_path / "repo").mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    run = subprocess.run([sys.executable, str(PROBE), str(built), str(tmp_path / "repo"), str(tmp_path / "probe.json")],
                         capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    record = json.loads((tmp_path / "probe.json").read_text())
    assert "error" not in record, record["error"] + run.stdout + run.stderr
    assert record["install"] == ["FINISHED"]
    assert {"__init__.py", "blender_manifest.toml", "core", "blender", "shaders", "wheels"} <= set(record["installed_files"])
    steps = {step["step"]: step for step in record["steps"]}
    assert steps["installed"]["changes"] == {}  # installing does not enable
    for round_ in (1, 2):
        enabled, disabled = steps[f"enabled {round_}"], steps[f"disabled {round_}"]
        # The checks see the add-on: enabled, its render engine (extraction) is registered.
        assert any("gi_layers.blender.extract.ExtractionEngine" in c
                   for c in enabled["changes after use"]["registered classes"]["added"])
        use = enabled["use"]
        assert use["shape"] == [48, 64] and use["covered"] > 0 and use["exr_round_trip"] and use["gl_context_made"]
        wheels = enabled["bundled_wheels"]
        assert wheels["returncode"] == 0, wheels["output"]
        assert wheels["output"].startswith(str(Path(wheels["site_packages"]) / "moderngl")), wheels["output"]
        # Disabled: Blender is as it was before, the GL context is gone.
        assert disabled["changes"] == {}, f"after disable {round_}, left behind: {disabled['changes']}"
        assert not any(a.endswith("gi_layers") for a in disabled["enabled_addons"])
        assert disabled["gl_module_context_is_none"]
        assert disabled["live_gl_contexts"] == []


def test_the_zip_takes_only_the_allowlisted_parts_of_the_package():
    assert build_extension.PACKAGE_ALLOWLIST == {
        "__init__.py": None, "cli.py": None, "blender": (".py",), "core": (".py",),
        "shaders": (".glsl", ".vert", ".frag")}
    files = build_extension.package_files()
    assert {"__init__.py", "cli.py", "core/render.py", "blender/extract.py", "shaders/common/fullscreen.vert"} <= set(files)
    assert all(f in ("__init__.py", "cli.py") or f.split("/")[0] in ("blender", "core", "shaders") for f in files)
    for name in ("blender/bench.py", "core/figures.py", "core/compare.py"):  # moved out to gilayers_dev/
        assert name not in files
    for name in ("gilayers_dev/bench.py", "tests/test_cli.py", "README.md", "core/notes.txt", "core/__pycache__/x.py",
                 "shaders/preview.png", "cli.py/x.py", ".hidden.py", "blender/.x.py"):
        assert not build_extension.allowed(name), name


def test_a_zip_holding_anything_outside_the_allowlist_is_refused(tmp_path):
    wheel = "moderngl-5.13.0-cp313-cp313-win_amd64.whl"
    good = ["blender_manifest.toml", "__init__.py", "cli.py", "core/render.py", "shaders/x.frag", f"wheels/{wheel}"]
    for extra in ([], ["gilayers_dev/bench.py"], ["tests/test_cli.py"], ["core/data.npz"], ["bench.py"],
                  ["blender/__pycache__/extract.cpython-313.pyc"]):
        path = tmp_path / "x.zip"
        with zipfile.ZipFile(path, "w") as zf:
            for name in good + extra:
                zf.writestr(name, "")
        if extra:
            with pytest.raises(build_extension.BuildError, match="do not belong in it: " + extra[0]):
                build_extension.check_zip(path, [wheel])
        else:
            assert build_extension.check_zip(path, [wheel]) == good


def test_a_cached_wheel_whose_hash_differs_is_deleted_and_refused(tmp_path):
    wheel = "moderngl-5.13.0-cp313-cp313-win_amd64.whl"
    (tmp_path / wheel).write_bytes(b"not the pinned file")
    with pytest.raises(build_extension.BuildError, match="not in"):
        build_extension.fetch_wheels({wheel: "0" * 64}, cache=tmp_path, offline=True)
    assert not (tmp_path / wheel).exists()


def test_a_manifest_that_disagrees_with_the_pins_is_refused():
    pins = build_extension.read_pins()
    manifest, listed = build_extension.manifest_wheels()
    with pytest.raises(build_extension.BuildError, match="pinned but not listed: glcontext"):
        build_extension.check_manifest_matches_pins(manifest, listed[1:], pins)
    with pytest.raises(build_extension.BuildError, match="declares platforms"):
        build_extension.check_manifest_matches_pins(dict(manifest, platforms=["linux-x64"]), listed, pins)
