"""The error-vs-time model the ``ao`` layer picks its method and tier by, derived from
the published bench and written to ``gi_layers/core/ao_measured.py``.

Why a derived module: the extension ships ``gi_layers/`` only (Python files), not
``docs/``, and the numbers must have one source. ``tests/test_ao_auto.py`` checks the
module is what this derives from the measurements, so a new bench run or a changed
preset shows up as a failing test until ``python -m gilayers_dev.ao_model`` is run again.

One source, so that every number compares with every other: ``docs/measurements/
bench.json``, every method at 1920x1080 against the same Cycles references (two halves
of ``reference_samples`` each, per scene), on ``SCENES``. A row of ``RERUNS`` (a focused
re-run of one method's presets, same resolution, same scenes, same references) replaces
that method's rows of ``bench.json``; each entry's ``measured`` says which file it is.

``SCENES`` are the bench's scenes where screen space sees the whole AO hemisphere
(unseen fraction 0.0000 with the default guard band, README "Screen space: what it
cannot see"): the ``ao`` layer adds the frame's own unseen fraction to a screen-space
method's error, so its measured error must not already hold that bias. Every method
and the budgets are taken on the same scenes.

Per method and tier (the method's preset of that name), the mean over ``SCENES`` of:

- MAE against the reference, as the bench measured it (the reference's own noise is in
  it, as in the budgets' Cycles rows: like is compared with like);
- seconds: every pass of the row but the G-buffer and the unseen fraction's measure
  (``SHARED_PASSES``: the choice itself needs them, whatever it picks). A screen-space
  method also pays the guard band's raster (``guard_band``): measured where the row has
  it, else estimated as the row's G-buffer time times ``guard_area()`` (a second raster
  over the frame's window widened by at most the default ``gbuffer.guard_band`` on each
  side), and the entry says so.

A ray-traced preset the bench did not measure (raw high ray counts) is extrapolated
from the raw row with the most rays, per scene: the reference's noise (``reference_noise
_mae``, independent of the method's) is taken out in quadrature (zero-mean errors: MAEs
add as RMSs do), the method's own part scaled by sqrt(n0 / n) (Monte Carlo noise) and
the reference's put back; the tracing pass' seconds times n / n0, the other passes' as
measured.

Per tier, the error budget: Cycles' own AO pass at ``TIER_SAMPLES`` samples per pixel
against the same references, beyond its largest measured count extrapolated the same
way. A tier thus promises "no worse than Cycles at N samples", N being what ``ao_rt``'s
raw presets trace (64, 256) and, below them, the counts where Cycles' noise stops
showing at a glance (8) and at a close look (16).
"""

from __future__ import annotations

import json
import math
import pprint
import statistics
import sys
import textwrap
from pathlib import Path

from . import ROOT
from .bench import ao_methods, is_ray_traced

BENCH = ROOT / "docs" / "measurements" / "bench.json"
# Focused re-runs (``gilayers bench --methods <one> --scenes <SCENES>``) whose rows
# replace that method's rows of BENCH.
RERUNS = (ROOT / "docs" / "measurements" / "bench_gtao.json",)
OUT = ROOT / "gi_layers" / "core" / "ao_measured.py"
SCENES = ("stairs_columns", "smooth_lowpoly")
TIER_SAMPLES = {"low": 8, "medium": 16, "high": 64, "ultra": 256}
# In every frame of the ``ao`` layer whatever it picks (the choice reads the unseen
# fraction off the G-buffer): not counted in a method's time.
SHARED_PASSES = ("gbuffer", "screen_visibility")
GUARD_PASS = "guard_band"


def _graph():
    from gi_layers.core.passes import GRAPH

    return GRAPH


def guard_area() -> float:
    """The guard band's raster in frame areas at most: the window widened by the
    default ``gbuffer.guard_band`` of its width and height on each side."""
    cap = _graph().producer["gbuffer"].parameters["guard_band"].default
    return (1 + 2 * cap) ** 2


def _is_screen_space(method: str) -> bool:
    from gi_layers.core.passes.ao_common import GUARD_GBUFFER

    return GUARD_GBUFFER in _graph().producer[method].needs


def _noise(bench: dict) -> dict[str, float]:
    return {s["scene"]: s["reference_noise_mae"] for s in bench["scenes"]}


def _rescaled(mae: float, noise: float, factor: float) -> float:
    """``mae`` measured against a reference of MAE ``noise``, the method's own part
    scaled by ``factor``."""
    own = math.sqrt(max(mae * mae - noise * noise, 0.0))
    return math.hypot(own * factor, noise)


def _own_seconds(row: dict) -> float:
    return sum(s for name, s in row["passes_s"].items() if name not in SHARED_PASSES)


def _by_scene(rows: list[dict], what: str) -> list[dict]:
    found = {r["scene"]: r for r in rows if r["scene"] in SCENES}
    missing = [s for s in SCENES if s not in found]
    if missing:
        raise ValueError(f"no row of {what} on {', '.join(missing)}")
    return [found[s] for s in SCENES]


def screen_space(bench: dict, method: str, source: str) -> dict:
    """tier -> entry for a screen-space method's presets."""
    pass_class = _graph().producer[method]
    w, h = bench["resolution"]
    entries = {}
    for tier, preset in pass_class.presets.items():
        rows = _by_scene([r for r in bench["rows"] if r["method"] == method
                          and r.get("settings") == {f"{method}.preset": tier}], f"{method} {tier}")
        guard_measured = all(GUARD_PASS in r["passes_s"] for r in rows)
        seconds = statistics.mean(_own_seconds(r) + (0.0 if guard_measured else r["passes_s"]["gbuffer"] * guard_area())
                                  for r in rows)
        guard = "guard band measured" if guard_measured else \
            f"guard band estimated (G-buffer x {guard_area():g}: the rows have none)"
        values = {**{n: p.default for n, p in pass_class.parameters.items()}, **preset}
        entries[tier] = {"mae": statistics.mean(r["mae"] for r in rows), "seconds_per_pixel": seconds / (w * h),
                         "settings": {k: values[k] for k in preset}, "screen_space": True,
                         "measured": f"{source}: preset {tier}, {w}x{h}, {len(rows)} scenes; {guard}"}
    return entries


def ray_traced(bench: dict, method: str, source: str) -> dict:
    """tier -> entry for a ray-traced method's presets."""
    pass_class = _graph().producer[method]
    noise = _noise(bench)
    w, h = bench["resolution"]
    entries = {}
    for tier, preset in pass_class.presets.items():
        values = {**{n: p.default for n, p in pass_class.parameters.items()}, **preset}
        samples, mode = int(values["samples"]), values.get("denoise", "off")
        point = {f"{method}.samples": samples, f"{method}.denoise": mode}
        exact = [r for r in bench["rows"] if r["method"] == method and r.get("settings") == point]
        if exact:
            rows = _by_scene(exact, f"{method} {tier}")
            mae = statistics.mean(r["mae"] for r in rows)
            seconds = statistics.mean(_own_seconds(r) for r in rows)
            how = f"{source}: {samples} rays, denoise {mode}, {w}x{h}, {len(rows)} scenes"
        elif mode == "off":
            raw = [r for r in bench["rows"] if r["method"] == method
                   and r.get("settings", {}).get(f"{method}.denoise") == "off"]
            if not raw:
                raise ValueError(f"{source} has no raw rows of {method} to extrapolate {tier} from")
            n0 = max(r["settings"][f"{method}.samples"] for r in raw)
            rows = _by_scene([r for r in raw if r["settings"][f"{method}.samples"] == n0], f"{method} {n0} rays")
            mae = statistics.mean(_rescaled(r["mae"], noise[r["scene"]], math.sqrt(n0 / samples)) for r in rows)
            seconds = statistics.mean(_own_seconds(r) + r["passes_s"][method] * (samples / n0 - 1) for r in rows)
            how = (f"{source}: extrapolated from {n0} raw rays to {samples} (reference noise taken out and put back), "
                   f"{w}x{h}, {len(rows)} scenes")
        else:
            raise ValueError(f"{source} has no {method} row at {samples} rays with denoise {mode} ({tier})")
        entries[tier] = {"mae": mae, "seconds_per_pixel": seconds / (w * h),
                         "settings": {"samples": samples, "denoise": mode}, "screen_space": False, "measured": how}
    return entries


def budgets(bench: dict) -> dict:
    """tier -> Cycles' AO MAE at that tier's samples per pixel."""
    noise = _noise(bench)
    cycles: dict[int, list[dict]] = {}
    for r in bench["rows"]:
        if r["method"] == "cycles":
            cycles.setdefault(int(r["samples"]), []).append(r)
    out = {}
    for tier, n in TIER_SAMPLES.items():
        if n in cycles:
            rows = _by_scene(cycles[n], f"Cycles {n} spp")
            mae = statistics.mean(r["mae"] for r in rows)
            how = f"bench.json: Cycles at {n} spp, {len(rows)} scenes"
        else:
            n0 = max(cycles)
            rows = _by_scene(cycles[n0], f"Cycles {n0} spp")
            mae = statistics.mean(_rescaled(r["mae"], noise[r["scene"]], math.sqrt(n0 / n)) for r in rows)
            how = f"bench.json: Cycles extrapolated from {n0} spp to {n} (reference noise out and back), {len(rows)} scenes"
        out[tier] = {"mae": mae, "cycles_samples": n, "measured": how}
    return out


def _same_references(bench: dict, rerun: dict, name: str) -> None:
    """A re-run replaces rows only if it measured against the same references."""
    if rerun["resolution"] != bench["resolution"]:
        raise ValueError(f"{name} is at {rerun['resolution']}, bench.json at {bench['resolution']}")
    ours = {s["scene"]: s for s in bench["scenes"]}
    for s in rerun["scenes"]:
        if s["scene"] in SCENES and (s["reference_samples"] != ours[s["scene"]]["reference_samples"]
                                     or not math.isclose(s["reference_noise_mae"],
                                                         ours[s["scene"]]["reference_noise_mae"], rel_tol=1e-3)):
            raise ValueError(f"{name}: {s['scene']}'s reference is not bench.json's")


def derive(bench: dict, reruns: dict[str, dict] | None = None) -> dict:
    """The model from ``bench`` and the re-runs (file name -> its JSON)."""
    source = {}  # method -> (its measurements, their file's name)
    for name, rerun in (reruns or {}).items():
        _same_references(bench, rerun, name)
        for method in {r["method"] for r in rerun["rows"]}:
            source[method] = (rerun, name)
    methods = {}
    for method in ao_methods():
        measured, name = source.get(method, (bench, "bench.json"))
        if is_ray_traced(method):
            methods[method] = ray_traced(measured, method, name)
        elif _is_screen_space(method):
            methods[method] = screen_space(measured, method, name)
    sources = {"bench": f"docs/measurements/bench.json ({bench['date']}, {bench['command']})"}
    for name, rerun in (reruns or {}).items():
        sources[name] = f"docs/measurements/{name} ({rerun['date']}, {rerun['command']})"
    return {"sources": sources, "scenes": list(SCENES), "methods": methods, "budgets": budgets(bench)}


def load(path: Path) -> dict:
    return json.loads(path.read_text())


def load_reruns() -> dict[str, dict]:
    return {path.name: load(path) for path in RERUNS if path.exists()}


def module_text(model: dict, note: str = "") -> str:
    return (f'"""The ``ao`` layer\'s measured error-vs-time model: written by\n'
            f'``python -m gilayers_dev.ao_model`` from the measurements (its docstring says how);\n'
            f'do not edit (``tests/test_ao_auto.py`` checks it is what they give).{note}"""\n\n'
            f"MODEL = {pprint.pformat(model, width=110)}\n")


def stale_note(model: dict) -> str:
    """What in the model predates the code it stands for, for the module's docstring."""
    lines = []
    for method, tiers in model["methods"].items():
        if any("bench.json" in e["measured"] and "guard band estimated" in e["measured"] for e in tiers.values()):
            lines.append(f"{method}: bench.json's rows predate the guard band (its raster is estimated, the slower "
                         f"edge searches it brings are not in them)")
    if "bench_gtao.json" not in model["sources"]:
        lines.append("ao_gtao: bench.json's rows predate the GTAO preset retune (a1fc8b9): its presets now are "
                     "other settings than the ones those rows timed")
    return "".join("\n\n" + textwrap.fill(f"Stale: {line}.", 88) for line in lines)


# Unseen fractions the picks are shown at: the open bench scenes', and the closed room's
# at 960x540 with the default guard band (README "Screen space: what it cannot see").
SHOWN_UNSEEN = {"open": 0.0, "closed room": 0.3364}


def choices_table() -> str:
    """What each tier picks at 1920x1080 by the written model, as a Markdown table."""
    from gi_layers.core import ao_choice
    from gi_layers.core.passes.offscreen import WARN_UNSEEN_FRACTION

    lines = [f"| tier | {' | '.join(f'{k} (f = {f:g})' for k, f in SHOWN_UNSEEN.items())} |",
             f"|---|{'---|' * len(SHOWN_UNSEEN)}"]
    for tier in TIER_SAMPLES:
        cells = []
        for f in SHOWN_UNSEEN.values():
            c = ao_choice.choose(tier, 1920 * 1080, f, WARN_UNSEEN_FRACTION)
            cells.append(f"{c.method} {c.method_tier}: MAE {c.pick.mae:.4f} / {c.budget:.4f}, {c.pick.seconds:.3g} s")
        lines.append(f"| {tier} | {' | '.join(cells)} |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if argv == ["--choices"]:
        print(choices_table())
        return 0
    model = derive(load(BENCH), load_reruns())
    OUT.write_text(module_text(model, stale_note(model)))
    print(f"wrote {OUT}; `python -m gilayers_dev.ao_model --choices` shows what each tier picks", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
