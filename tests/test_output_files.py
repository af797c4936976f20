"""Multilayer EXR: Blender's channel names, round trips, and no half-written files."""

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from gi_layers.core import output_files
from gi_layers.core.errors import GILayersError, OutputError

ROOT = Path(__file__).resolve().parent.parent


def test_round_trip_keeps_names_and_values(tmp_path):
    rng = np.random.default_rng(1)
    channels = {
        "ViewLayer.Depth.Z": rng.random((5, 7), dtype=np.float32) * 1e10,
        "ViewLayer.Normal.X": rng.random((5, 7), dtype=np.float32),
        "ViewLayer.Normal.Y": -rng.random((5, 7), dtype=np.float32),
    }
    path = tmp_path / "layers.exr"
    with output_files.atomic_path(path) as tmp:
        output_files.write_multilayer(tmp, channels)
    back = output_files.read_channels(path)
    assert sorted(back) == sorted(channels)  # OpenEXR stores channel lists sorted by name
    for name, data in channels.items():
        np.testing.assert_array_equal(back[name], data)


def test_a_failed_write_keeps_the_previous_files_and_leaves_no_temporary(tmp_path):
    image, report = tmp_path / "layers.exr", tmp_path / "layers.json"
    with output_files.atomic_paths(image, report) as (image_tmp, report_tmp):
        output_files.write_multilayer(image_tmp, {"ViewLayer.Depth.Z": np.ones((2, 2))})
        output_files.write_json(report_tmp, {"ok": True})
    before = image.read_bytes(), report.read_bytes()
    with pytest.raises(OutputError):
        with output_files.atomic_paths(image, report) as (image_tmp, report_tmp):
            output_files.write_json(report_tmp, {"ok": False})
            output_files.write_multilayer(image_tmp,
                                          {"ViewLayer.A.X": np.ones((2, 2)), "ViewLayer.B.X": np.ones((3, 2))})
    assert (image.read_bytes(), report.read_bytes()) == before
    assert sorted(os.listdir(tmp_path)) == ["layers.exr", "layers.json"]


def test_written_files_get_the_mode_open_would_give_them(tmp_path):
    old = os.umask(0o022)
    try:
        with output_files.atomic_path(tmp_path / "r.json") as tmp:
            output_files.write_json(tmp, {})
    finally:
        os.umask(old)
    assert (tmp_path / "r.json").stat().st_mode & 0o777 == 0o644


def test_an_exception_inside_an_atomic_write_removes_the_temporary(tmp_path):
    target = tmp_path / "report.json"
    with pytest.raises(RuntimeError):
        with output_files.atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "make_path, message",
    [
        (lambda d: d / "missing" / "x.exr", "does not exist"),
        (lambda d: d / "x.png", "must end in"),
        (lambda d: d, "must end in"),
    ],
)
def test_unusable_output_paths_are_refused_before_any_work(tmp_path, make_path, message):
    with pytest.raises(OutputError, match=message):
        output_files.check_output_path(make_path(tmp_path))


def test_read_only_folder_is_refused(tmp_path, monkeypatch):
    # Runs as root in CI, where chmod cannot make a folder unwritable: ask os.access.
    monkeypatch.setattr(output_files.os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match="not writable"):
        output_files.check_output_path(tmp_path / "x.exr")


def test_a_file_in_place_of_the_folder_is_refused(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="does not exist"):
        output_files.check_output_path(tmp_path / "file" / "x.exr")


# A set as render writes it (EXR, report, preview) and as bench caches rows (report
# first, image): either way the report is the file that commits the set.
SETS = [("f.exr", "f.json", "f.png"), ("row.json", "row.exr")]


def _visible(folder):
    """The folder's files that are not hidden, by name: their text."""
    return {p.name: p.read_text() for p in folder.iterdir() if not p.name.startswith(".")}


def _assert_no_report_beside_other_files(folder, names):
    """Wherever a report stands, every file of its set stands beside it, written with it."""
    files = _visible(folder)
    report = next(n for n in names if n.endswith(".json"))
    if report in files:
        generation = files[report].split()[0]
        assert {n: files.get(n) for n in names} == {n: f"{generation} {n}" for n in names}, files


def _write_set(folder, names, generation):
    for name in names:
        (folder / name).write_text(f"{generation} {name}")


def _commit(folder, names, monkeypatch, failing_calls):
    """Write the new set through ``atomic_paths`` with the ``os.replace`` calls numbered
    in ``failing_calls`` (from 0) raising as a full disk would; check after every call
    that no report stands beside files not its own. Returns (raised, calls made)."""
    real_replace = os.replace
    calls = []

    def replace(src, dst):
        calls.append((src, dst))
        if len(calls) - 1 in failing_calls:
            raise OSError(28, "No space left on device (injected)")
        real_replace(src, dst)
        _assert_no_report_beside_other_files(folder, names)

    monkeypatch.setattr(os, "replace", replace)
    try:
        with output_files.atomic_paths(*(folder / n for n in names)) as temporaries:
            for tmp, name in zip(temporaries, names, strict=True):
                tmp.write_text(f"new {name}")
    except OSError:
        return True, len(calls)
    finally:
        monkeypatch.setattr(os, "replace", real_replace)
    return False, len(calls)


@pytest.mark.parametrize("names", SETS)
@pytest.mark.parametrize("with_previous_set", [True, False], ids=["over-previous-set", "into-empty-folder"])
def test_a_commit_failing_at_any_rename_leaves_one_whole_set_and_no_temporary(tmp_path, monkeypatch, names,
                                                                             with_previous_set):
    failed_at = 0
    while True:
        folder = tmp_path / str(failed_at)
        folder.mkdir()
        if with_previous_set:
            _write_set(folder, names, "old")
        raised, calls = _commit(folder, names, monkeypatch, {failed_at})
        if not raised:
            break
        expected = {n: f"old {n}" for n in names} if with_previous_set else {}
        assert _visible(folder) == expected, f"rename {failed_at} of {calls} failed"
        assert sorted(os.listdir(folder)) == sorted(expected), "temporaries left behind"
        failed_at += 1
    assert failed_at >= len(names)  # every file's rename into place was made to fail once
    assert sorted(os.listdir(folder)) == sorted(names)
    assert _visible(folder) == {n: f"new {n}" for n in names}


@pytest.mark.parametrize("names", SETS)
def test_a_roll_back_that_fails_too_never_puts_a_report_beside_files_not_its_own(tmp_path, monkeypatch, names):
    # Two renames fail: one during the commit, one while the previous set is put back.
    # Whatever is left, no report stands beside another run's files, and the previous
    # report is kept (visible, or hidden beside the files) rather than lost.
    cases = 0
    for first in range(2 * len(names)):
        for second in range(first + 1, 4 * len(names)):
            folder = tmp_path / f"{first}-{second}"
            folder.mkdir()
            _write_set(folder, names, "old")
            raised, _ = _commit(folder, names, monkeypatch, {first, second})
            _assert_no_report_beside_other_files(folder, names)
            report = next(n for n in names if n.endswith(".json"))
            texts = [p.read_text() for p in folder.iterdir()]
            assert f"new {report}" in texts if not raised else f"old {report}" in texts
            cases += raised
    assert cases > 0


def test_without_openimageio_the_message_says_what_installs_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "OpenImageIO", None)  # import OpenImageIO raises ImportError
    monkeypatch.delitem(sys.modules, "bpy", raising=False)  # not inside Blender: no bundled copy to find
    with pytest.raises(GILayersError) as refused:
        output_files.openimageio()
    message = str(refused.value)
    assert f"{sys.executable} -m pip install OpenImageIO" in message
    named = re.findall(r"(?:scripts|requirements)/[\w.-]*", message)
    assert named and all((ROOT / path).exists() for path in named), named
