"""``gilayers bench`` end to end at a tiny size, and the figures it draws.

The bench's numbers are measurements (they belong in its reports, not in asserts);
what is tested is that every AO method of the pass graph and every Cycles peer is
measured, that the outputs are whole and consistent, and that the Pareto front and
the plot say what they should.
"""

import json
import os
import subprocess
import sys

import numpy as np

from gi_layers.core import output_files
from gilayers_dev.figures import error_time_plot, labelled_grid, pareto_front
from gi_layers.core.params import PRESET_NAMES
from gi_layers.core.passes import GRAPH

ENTRY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "gilayers.py")


def test_the_pareto_front_keeps_exactly_the_points_nothing_beats():
    points = [(1.0, 0.5), (2.0, 0.4), (2.5, 0.45), (3.0, 0.1), (0.5, 0.9), (3.0, 0.2), (4.0, 0.1)]
    front = pareto_front(points)
    assert front == [4, 0, 1, 3]
    for i, (t, e) in enumerate(points):
        beaten = any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in points)
        assert (i in front) == (not beaten)


def test_equal_error_speed_up_interpolates_the_peers_curve():
    from gilayers_dev.bench_report import equal_error_rows, time_at_mae

    peer = [{"mae": 0.1, "frame_s": 1.0}, {"mae": 0.05, "frame_s": 4.0}, {"mae": 0.025, "frame_s": 16.0}]
    assert time_at_mae(peer, 0.05) == (4.0, False)
    t, extrapolated = time_at_mae(peer, 0.05 / np.sqrt(2))
    assert abs(t - 8.0) < 1e-9 and not extrapolated  # halfway on log-log: error ~ 1/sqrt(time)
    t, extrapolated = time_at_mae(peer, 0.0125)  # the power law on: 4x the time for half the error
    assert abs(t - 64.0) < 1e-9 and extrapolated
    assert time_at_mae(peer, 0.2) is None and time_at_mae(peer, 0.01) is None  # above its range, or too far below
    rows = [{"scene": s, "method": "cycles", "point": f"{i}", **p} for s in "ab" for i, p in enumerate(peer)]
    rows += [{"scene": "a", "method": "ao_rt", "point": "1 ray + fast", "mae": 0.05, "frame_s": 0.5},
             {"scene": "b", "method": "ao_rt", "point": "1 ray + fast", "mae": 0.2, "frame_s": 0.5}]
    (entry,) = equal_error_rows(rows)
    assert entry["cycles"] == {"median": 8.0, "min": 8.0, "max": 8.0, "scenes": 1, "of": 2, "extrapolated": 0}
    assert entry["cycles + oidn"]["scenes"] == 0


def test_the_plot_draws_every_series_in_its_colour():
    series = {"a": [(0.01, 0.1, "x"), (0.1, 0.05, "y")], "b": [(1.0, 0.02, "z")]}
    image = error_time_plot(series, "title")
    assert image.shape == (760, 1200, 3) and np.isfinite(image).all()
    for colour in ((0.12, 0.47, 0.71), (1.00, 0.50, 0.05)):
        assert (np.abs(image - np.array(colour, np.float32)).max(axis=-1) < 0.02).sum() > 50
    sheet = labelled_grid([("row", [("a", np.zeros((18, 32, 3))), ("b", np.ones((18, 32, 3)))])], tile_width=64)
    assert sheet.shape[1] == 150 + 2 * (64 + 6)


def test_bench_measures_every_ao_method_and_peer_and_rerenders_its_tables(tmp_path):
    out = tmp_path / "bench"
    run = subprocess.run([sys.executable, ENTRY, "bench", "--scenes", "thin_plates", "--resolution", "96x54",
                          "--reference-samples", "2", "--peer-samples", "1,2", "--repeat", "1", "--max-rays", "2",
                          "--out-dir", out], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "[1/" in run.stderr  # progress
    assert sorted(os.listdir(out)) == ["bench.json", "bench.md", "contact_sheet.png", "error_time.png"]
    report = json.loads((out / "bench.json").read_text())
    methods = [n for n in GRAPH.layer_specs if n.startswith("ao_")]
    measured = {(r["method"], r["point"]) for r in report["rows"]}
    for m in methods:
        points = [p for (method, p) in measured if method == m]
        assert points and (set(points) == set(PRESET_NAMES) or all(p.endswith(("ray", "rays", "+ fast")) for p in points))
    assert {("ao_rt", "1 ray"), ("ao_rt", "1 ray + fast"), ("ao_rt", "2 rays + fast")} <= measured
    assert {("cycles", "1 spp"), ("cycles", "2 spp"), ("cycles + oidn", "1 spp"), ("cycles + oidn", "2 spp")} <= measured
    raw, denoised = (next(r for r in report["rows"] if (r["method"], r["point"]) == ("cycles" + x, "1 spp"))
                     for x in ("", " + oidn"))
    assert denoised["mae"] < raw["mae"]  # the node did denoise: 1 spp is mostly noise
    for r in report["rows"]:
        assert r["pixels"] > 0
        assert r["frame_s"] > 0 and (r["method"] == "cycles" or abs(sum(r["passes_s"].values()) - r["frame_s"]) < 0.5)
    # The reference is the mean of two 2-spp renders, its noise variance half a 2-spp
    # render's; Cycles' own 2-spp peer has a whole one: its RMSE^2 is 1.5 of them, the
    # part left against the truth 1, so rmse_vs_truth / rmse = sqrt(2 / 3) = 0.82. Over
    # the ~840 pixels compared the ratio scatters by 0.02 from seed to seed (measured
    # over five peer seeds: 0.76 to 0.82); not subtracting the noise gives 1, subtracting
    # a whole render's 0.58.
    peer = next(r for r in report["rows"] if (r["method"], r["point"]) == ("cycles", "2 spp"))
    assert abs(peer["rmse_vs_truth"] / peer["rmse"] - np.sqrt(2 / 3)) < 0.1, peer
    assert report["machine"]["cores"] >= 1 and report["resolution"] == [96, 54]
    tables = subprocess.run([sys.executable, ENTRY, "bench", "--tables-from", out / "bench.json"],
                            capture_output=True, text=True, timeout=300)
    assert tables.returncode == 0 and tables.stdout.strip() == (out / "bench.md").read_text().strip()
    assert output_files.openimageio().ImageInput.open(str(out / "error_time.png")) is not None


# -- cache keys ------------------------------------------------------------------------------


def _repository_copy(tmp_path):
    """The files the bench's keys may read, copied, so a test can change them."""
    import shutil

    root = tmp_path / "repo"
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for package in ("gi_layers", "gilayers_dev"):
        shutil.copytree(os.path.join(repo, package), root / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(os.path.join(repo, "README.md"), root / "README.md")
    return root


def _append(path, text="\n# changed\n"):
    with open(path, "a") as f:
        f.write(text)


def test_cycles_images_are_rendered_again_for_another_blender_or_a_changed_scene_only(tmp_path, monkeypatch):
    # A stand-in for Cycles counts the renders: the cached reference and peer are reused
    # until the Blender build or a scene builder changes, and not for an unrelated file.
    from types import SimpleNamespace

    from gilayers_dev import bench

    renders = []

    def render(scene, view_layer, samples, seed=0):
        renders.append((samples, seed))
        depth = np.ones((4, 8, 1), np.float32)
        return {"depth": depth, "ao": np.full((4, 8, 1), 0.5 + 0.01 * seed, np.float32),
                "normal": np.zeros((4, 8, 3), np.float32)}, {"render_seconds": 0.1, "seed": seed}

    root = _repository_copy(tmp_path)
    monkeypatch.setattr(bench.reference, "render_reference", render)
    monkeypatch.setattr(bench, "REFERENCE_DIR", tmp_path / "reference")
    monkeypatch.setattr(bench, "CACHE_DIR", tmp_path / "cache")
    monkeypatch.setattr(bench, "ROOT", root)
    scene = SimpleNamespace(render=SimpleNamespace(resolution_x=8, resolution_y=4), view_layers=[None])
    source = bench.Source("corner_room")

    def rendered():
        before = len(renders)
        bench.cached_reference(source, scene, 4)
        bench.cached_peer(source, scene, 2)
        return len(renders) - before

    assert rendered() == 3  # the reference's two seeds and the peer
    assert rendered() == 0
    _append(root / "README.md")
    _append(root / "gi_layers" / "shaders" / "raytrace/ao.frag", "\n// changed\n")
    assert rendered() == 0  # our shaders do not change Cycles' pixels
    real = bench.blender_build()
    monkeypatch.setattr(bench, "blender_build", lambda: "4.5.15 LTS 0123456789ab")
    assert rendered() == 3
    monkeypatch.setattr(bench, "blender_build", lambda: real)
    assert rendered() == 0
    _append(root / "gi_layers" / "blender" / "scenes.py")
    assert rendered() == 3


def test_cache_keys_change_with_what_changes_their_numbers_and_nothing_else(tmp_path):
    from gilayers_dev import bench

    root = _repository_copy(tmp_path)
    source = bench.Source("corner_room")

    def keys(blender="5.3.0 02f0899d78e3", reference_samples=64, repeat=3, renderer="llvmpipe", src=source):
        return (bench.cycles_key(src, root, blender),
                bench.rows_key(src, reference_samples, repeat, renderer, root, blender))

    base = keys()
    assert keys() == base
    cycles, rows = base
    for changed in (keys(blender="4.5.15 LTS 3c1a2e9f0b7d"), keys(blender="5.3.0 another-build")):
        assert changed[0] != cycles and changed[1] != rows
    for changed in (keys(reference_samples=512), keys(repeat=5), keys(renderer="a GPU")):
        assert changed[0] == cycles and changed[1] != rows
    assert keys(src=bench.Source("stairs_columns")) != base
    # (file, does it change Cycles' images, does it change the measured rows)
    for rel, text, cycles_change in (
            ("README.md", "\nchanged\n", False),
            ("gi_layers/shaders/raytrace/ao.frag", "\n// changed\n", False),
            ("gilayers_dev/compare.py", "\n# changed\n", False),
            ("gi_layers/blender/extract.py", "\n# changed\n", False),
            ("gilayers_dev/bench.py", "\n\ndef tables_footnote():\n    return 1\n", False),
            ("gi_layers/blender/reference.py", "\n# changed\n", True),
            ("gi_layers/blender/scenes.py", "\n# changed\n", True)):
        path = root / rel
        before = path.read_text()
        _append(path, text)
        new_cycles, new_rows = keys()
        assert (new_cycles != cycles) == cycles_change, rel
        assert (new_rows != rows) == (rel != "README.md"), rel
        path.write_text(before)
        assert keys() == base
    # What renders the references, in bench.py itself: its seeds change Cycles' images.
    path = root / "gilayers_dev" / "bench.py"
    text = path.read_text()
    path.write_text(text.replace("seed=100 + samples", "seed=200 + samples"))
    assert keys()[0] != cycles
    path.write_text(text)
    # A .blend: keyed by its bytes, not its time.
    blend = tmp_path / "room.blend"
    blend.write_bytes(b"BLENDER-v503 one")
    first = keys(src=bench.Source("room", blend))
    os.utime(blend, ns=(1, 1))
    assert keys(src=bench.Source("room", blend)) == first
    blend.write_bytes(b"BLENDER-v503 two")
    assert keys(src=bench.Source("room", blend)) != first


# -- scaling: the instancing axis ----------------------------------------------------------


def test_the_instancing_axis_measures_time_and_memory_against_the_instance_count(tmp_path):
    # Through the command line, so an option the axis does not read, or an axis left out
    # of the run or the tables, fails here. 40 copies of a 32,768-triangle rock add more
    # than grid.instancing=auto's 2^20 triangles, so the rock is instanced (its mesh
    # grid built once, then reused) and the G-buffer traced; one rock is flattened.
    out = tmp_path / "instances"
    run = subprocess.run([sys.executable, ENTRY, "bench", "--scenes", "", "--methods", "ao_rt,ao_ssao", "--scaling",
                          "--scaling-axes", "instances", "--scaling-instances", "1,40",
                          "--scaling-instance-triangles", "30000", "--resolution", "64x36", "--repeat", "2",
                          "--out-dir", out], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert sorted(os.listdir(out)) == ["bench.json", "bench.md"]  # no scenes: no plot, no contact sheet
    report = json.loads((out / "bench.json").read_text())
    rows = report["scaling"]
    assert report["rows"] == [] and {r["axis"] for r in rows} == {"instances"}
    assert sorted((r["method"], r["instances"]) for r in rows) == [("ao_rt", 1), ("ao_rt", 40), ("ao_ssao", 1),
                                                                 ("ao_ssao", 40)]
    rock = 32768  # 30,000 rounded up to 8 * 4^k
    for r in rows:
        assert r["x"] == r["instances"] and r["triangles_each"] == rock
        assert r["unique_triangles"] == rock + 2  # the rock and the ground's two, whatever the count
        assert r["total_triangles"] == r["instances"] * rock + 2
        assert r["frame_s"] > 0 and r["gbuffer_s"] > 0 and r["extraction_s"] > 0
        assert 0 < r["rss_mb"] <= r["peak_rss_mb"]
        assert r["gbuffer_method"] == ("traced" if r["instances"] == 40 else "rasterised")
        if r["method"] == "ao_rt" or r["gbuffer_method"] == "traced":
            assert r["grid_gpu_mb"] > 0
    field = [r for r in rows if r["instances"] == 40]
    assert all(r["mesh_grids_built"] + r["mesh_grids_reused"] == 2 for r in field)  # one rock grid per timed run
    assert sum(r["mesh_grids_built"] for r in field) <= 1  # built once in the process, reused after
    one = next(r for r in rows if (r["method"], r["instances"]) == ("ao_rt", 1))
    many = next(r for r in rows if (r["method"], r["instances"]) == ("ao_rt", 40))
    assert many["grid_gpu_mb"] < 2 * one["grid_gpu_mb"]  # the rock's grid once, not 40 copies of it
    md = (out / "bench.md").read_text()
    assert "| instances | ao_rt, 32,768 triangles each | frame | 1: " in md  # with its fitted exponent
    assert "| ao_rt | 40 × 32,768 | 32,770 | 1,310,722 | traced |" in md
    tables = subprocess.run([sys.executable, ENTRY, "bench", "--tables-from", out / "bench.json"],
                            capture_output=True, text=True, timeout=300)
    assert tables.returncode == 0 and tables.stdout.strip() == md.strip()
