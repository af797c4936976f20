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

from addon.core import exr
from addon.core.figures import error_time_plot, labelled_grid, pareto_front
from addon.core.params import PRESET_NAMES
from addon.core.passes import GRAPH

ENTRY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "gilayers.py")


def test_the_pareto_front_keeps_exactly_the_points_nothing_beats():
    points = [(1.0, 0.5), (2.0, 0.4), (2.5, 0.45), (3.0, 0.1), (0.5, 0.9), (3.0, 0.2), (4.0, 0.1)]
    front = pareto_front(points)
    assert front == [4, 0, 1, 3]
    for i, (t, e) in enumerate(points):
        beaten = any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in points)
        assert (i in front) == (not beaten)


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
        assert points and (set(points) == set(PRESET_NAMES) or all(p.endswith(("ray", "rays")) for p in points))
    assert {("cycles", "1 spp"), ("cycles", "2 spp")} <= measured
    for r in report["rows"]:
        assert r["pixels"] > 0 and 0 <= r["mae"] <= 1 and r["rmse"] >= r["rmse_vs_truth"] >= 0
        assert r["frame_s"] > 0 and (r["method"] == "cycles" or abs(sum(r["passes_s"].values()) - r["frame_s"]) < 0.5)
    assert report["machine"]["cores"] >= 1 and report["resolution"] == [96, 54]
    tables = subprocess.run([sys.executable, ENTRY, "bench", "--tables-from", out / "bench.json"],
                            capture_output=True, text=True, timeout=300)
    assert tables.returncode == 0 and tables.stdout.strip() == (out / "bench.md").read_text().strip()
    assert exr._openimageio().ImageInput.open(str(out / "error_time.png")) is not None
