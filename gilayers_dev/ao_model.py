"""The error-vs-time model the ``ao`` layer picks its method by, derived from the
published measurements and written to ``gi_layers/core/ao_measured.py``.

Why a derived module: the extension ships ``gi_layers/`` only (Python files), not
``docs/``, and the numbers must have one source. They come from the two measurement
files, and ``tests/test_ao_auto.py`` checks the module is what this derives from
them, so a new tuning or bench run, or a changed preset, shows up as a failing test
until ``python -m gilayers_dev.ao_model`` is run again.

Per method and tier (the method's preset of that name):

- Screen-space methods, from ``docs/measurements/tuning.json``: the tier's MAE against
  Cycles, the mean over the tuning scenes (open scenes, where screen space sees nearly
  the whole hemisphere: unseen fraction at most 0.0001 on each, README), and its AO pass'
  seconds summed over the scenes per pixel of that method's tuning resolution. The
  guard band's raster is not in it (a separate pass; about the cost of SSAO ``low``'s own
  pass at 1920x1080, the same for every screen-space method).
- Ray-traced methods, from ``docs/measurements/bench.json``: the bench row at the
  preset's ray count and denoiser, MAE the mean over the bench's scenes, seconds every
  pass but the G-buffer (grid, camera rays, tracing, denoising: the G-buffer is shared,
  the ``ao`` layer draws it anyway) per pixel. A preset the bench did not measure (raw
  high ray counts) is extrapolated from the raw row with the most rays: MAE times
  sqrt(n0 / n) (Monte Carlo noise), the tracing pass' seconds times n / n0, the other
  passes' as measured; the entry says so.

Per tier, the error budget (``BUDGETS``): the MAE of Cycles' own AO pass at
``TIER_SAMPLES`` samples per pixel, the mean over the bench's scenes (beyond its
largest measured count, extrapolated the same way). A tier thus promises "no worse
than Cycles at N samples", N being what ``ao_rt``'s raw presets trace (64, 256) and,
below them, the counts where Cycles' noise stops showing at a glance (8) and at a
close look (16).
"""

from __future__ import annotations

import json
import math
import pprint
import statistics
import sys
from pathlib import Path

from . import ROOT

TUNING = ROOT / "docs" / "measurements" / "tuning.json"
BENCH = ROOT / "docs" / "measurements" / "bench.json"
OUT = ROOT / "gi_layers" / "core" / "ao_measured.py"
TIER_SAMPLES = {"low": 8, "medium": 16, "high": 64, "ultra": 256}
SHARED_PASSES = ("gbuffer",)  # in every method's frame: not counted in a method's time


def _graph():
    from gi_layers.core.passes import GRAPH

    return GRAPH


def screen_space(tuning: dict) -> dict:
    """method -> tier -> entry, from the tuning run."""
    methods = {}
    for method, result in tuning["methods"].items():
        run = tuning.get("methods_runs", {}).get(method, {})
        w, h = run.get("resolution", tuning["resolution"])
        frames = len(tuning["scenes"])
        methods[method] = {
            tier: {"mae": t["mae"], "seconds_per_pixel": t["seconds"] / (frames * w * h),
                   "settings": result["presets"][tier], "screen_space": True,
                   "measured": f"tuning.json: tier {tier}, {w}x{h}, {frames} scenes"}
            for tier, t in result["tiers"].items()
        }
    return methods


def _rows(bench: dict, method: str, settings: dict) -> list[dict]:
    return [r for r in bench["rows"] if r["method"] == method and r.get("settings") == settings]


def _own_seconds(row: dict) -> float:
    return sum(s for name, s in row["passes_s"].items() if name not in SHARED_PASSES)


def ray_traced(bench: dict, method: str) -> dict:
    """tier -> entry for a ray-traced method's presets, from the bench's rows."""
    pass_class = _graph().producer[method]
    w, h = bench["resolution"]
    entries = {}
    for tier, preset in pass_class.presets.items():
        values = {**{n: p.default for n, p in pass_class.parameters.items()}, **preset}
        samples, mode = int(values["samples"]), values.get("denoise", "off")
        rows = _rows(bench, method, {f"{method}.samples": samples, f"{method}.denoise": mode})
        how = f"bench.json: {samples} rays, denoise {mode}, {w}x{h}, {len(rows)} scenes"
        if rows:
            mae = statistics.mean(r["mae"] for r in rows)
            seconds = sum(_own_seconds(r) for r in rows) / len(rows)
        elif mode == "off":
            raw = [r for r in bench["rows"] if r["method"] == method
                   and r.get("settings", {}).get(f"{method}.denoise") == "off"]
            if not raw:
                raise ValueError(f"bench.json has no raw rows of {method} to extrapolate {tier} from")
            n0 = max(r["settings"][f"{method}.samples"] for r in raw)
            rows = [r for r in raw if r["settings"][f"{method}.samples"] == n0]
            mae = statistics.mean(r["mae"] for r in rows) * math.sqrt(n0 / samples)
            seconds = statistics.mean(_own_seconds(r) + r["passes_s"][method] * (samples / n0 - 1) for r in rows)
            how = f"bench.json: extrapolated from {n0} raw rays to {samples}, {w}x{h}, {len(rows)} scenes"
        else:
            raise ValueError(f"bench.json has no {method} row at {samples} rays with denoise {mode} ({tier})")
        entries[tier] = {"mae": mae, "seconds_per_pixel": seconds / (w * h),
                         "settings": {"samples": samples, "denoise": mode}, "screen_space": False, "measured": how}
    return entries


def budgets(bench: dict) -> dict:
    """tier -> Cycles' AO MAE at that tier's samples per pixel, mean over the scenes."""
    cycles = {}
    for r in bench["rows"]:
        if r["method"] == "cycles":
            cycles.setdefault(int(r["point"].split()[0]), []).append(r["mae"])
    out = {}
    for tier, n in TIER_SAMPLES.items():
        if n in cycles:
            out[tier] = {"mae": statistics.mean(cycles[n]), "cycles_samples": n,
                         "measured": f"bench.json: Cycles at {n} spp, {len(cycles[n])} scenes"}
        else:
            n0 = max(cycles)
            out[tier] = {"mae": statistics.mean(cycles[n0]) * math.sqrt(n0 / n), "cycles_samples": n,
                         "measured": f"bench.json: Cycles extrapolated from {n0} spp to {n}, {len(cycles[n0])} scenes"}
    return out


def derive(tuning: dict, bench: dict) -> dict:
    methods = screen_space(tuning)
    for name in _graph().layer_specs:
        # The bench's ray-traced AO methods: ``ao_*_rt`` with a ray count (bench.is_ray_traced).
        if name.startswith("ao_") and name.endswith("_rt") and "samples" in _graph().producer[name].parameters:
            methods[name] = ray_traced(bench, name)
    return {"sources": {"tuning": f"docs/measurements/tuning.json ({tuning['date']}, {tuning['command']})",
                        "bench": f"docs/measurements/bench.json ({bench['date']}, {bench['command']})"},
            "methods": methods, "budgets": budgets(bench)}


def module_text(model: dict) -> str:
    return (f'"""The ``ao`` layer\'s measured error-vs-time model: written by\n'
            f'``python -m gilayers_dev.ao_model`` from the measurements (its docstring says how);\n'
            f'do not edit (``tests/test_ao_auto.py`` checks it is what they give)."""\n\n'
            f"MODEL = {pprint.pformat(model, width=110)}\n")


def load(path: Path) -> dict:
    return json.loads(path.read_text())


def main() -> int:
    OUT.write_text(module_text(derive(load(TUNING), load(BENCH))))
    print(f"wrote {OUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
