"""Tune each AO method's presets against Cycles' AO, by search rather than by hand.

Why: a preset is a claim that its settings are the best error for their time. As
XeGTAO tunes its settings by mean squared error against ray-traced ground truth, this
searches each method's parameters (their ranges from ``gi_layers/core/params.py``) at a
modest resolution against the bench's cached high-sample Cycles references
(``gilayers_dev/bench.py``), and records what it found.

Score: the RMSE against the truth (``compare.ao_errors``' ``rmse_vs_truth``: the mean
squared error against the reference minus the reference's own noise variance, which
the two halves of the reference measure), averaged over the scenes. Time: the AO pass
(G-buffer excluded: every setting shares it), summed over the scenes, median of
``--repeat`` runs.

Search, per method:

1. *Quality parameters* (everything but the cost parameters below: radii, biases,
   angle bias, attenuation, falloff, thickness, blur tolerance, noise tile) by
   coordinate descent at the medium preset's cost: each parameter in turn over a
   ladder of values inside its range, keeping any value that lowers the score by more
   than 0.2 %, two rounds. A setting under which an open plane is not unoccluded
   (also 1e5 units out) is inadmissible, whatever its score.
2. *Cost parameters* (``samples``, ``slices``, ``steps``, ``directions``,
   ``resolution``, ``blur_radius``) by a greedy path from the cheapest setting: at each
   step every one-notch increase is measured and the one that lowers the score most
   per second added is taken (the cheapest one when none lowers it), until every
   parameter is at the top of its ladder, the time passes ``TIME_CAP`` times the medium
   preset's, or ``PATIENCE`` steps in a row lowered the score by less than 0.2 %.
   Every setting measured is kept.
3. *Tiers* from the Pareto front of all measured settings (score against time): each
   tier is the cheapest setting whose score is within its tolerance of the best score
   found: ultra 1 %, high 4 %, medium 12 %, low 35 %. Medium, the default, is thus the
   best error-for-time point in the sense of "nearly the best error, at a fraction of
   its cost"; the tolerances, not time budgets, make the criterion independent of how
   fast this machine is.

Writes ``docs/measurements/tuning.json`` (every evaluation, the fronts, the tiers) and
``tuning.md``; the presets in ``gi_layers/core/passes/*.py`` are set from it (a test checks
that they match).

    source scripts/lib/env.sh && ensure_venv 5.3 && $VENV/bin/python scripts/tune_ao.py \\
        [--resolution 320x180] [--reference-samples 64] [--methods ao_gtao,...] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402,F401  (the bench's scenes and Cycles need it)

from gi_layers.blender import scenes  # noqa: E402
from gi_layers.blender.extract import extract  # noqa: E402
import numpy as np  # noqa: E402

from gi_layers.core.camera import Camera  # noqa: E402
from gi_layers.core.passes import GRAPH  # noqa: E402
from gi_layers.core.render import render_layers  # noqa: E402
from gi_layers.core.scene import SceneArrays  # noqa: E402
from gilayers_dev import bench  # noqa: E402
from gilayers_dev.bench_report import machine_line  # noqa: E402
from gilayers_dev.compare import ao_errors  # noqa: E402
from gilayers_dev.figures import pareto_front  # noqa: E402
sys.path.insert(0, str(ROOT / "tests"))
from synthetic import quad, rotation_x, translation  # noqa: E402  (the tests' array scenes)

COST = ("samples", "slices", "steps", "directions", "resolution", "blur_radius")
COUNT_LADDER = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64)
BLUR_LADDER = (0, 1, 2, 3, 4, 6, 8, 12)
TOLERANCES = {"ultra": 0.01, "high": 0.04, "medium": 0.12, "low": 0.35}
IMPROVES = 0.002  # a quality value is kept only if it lowers the score by this share
TIME_CAP = 8.0  # the cost path stops past this many times the medium preset's time ...
PATIENCE = 4  # ... or after this many steps without improvement
# Settings below these are never presets, whatever their RMSE: GTAO's per-pixel slice
# rotations repeat over a 4x4 tile that its denoise box (blur radius 2) averages
# exactly, as XeGTAO's denoise pass belongs to it (below it the tile shows as a regular
# dither, tests/test_ao_gtao.py measures it), and with one slice each tile cell holds a
# single direction, so where that direction starts meeting an occluder the tile's mean
# steps from tile to tile: blocks of 8 or 16 pixels at reduced resolution.
FLOORS = {"ao_gtao": {"blur_radius": 2, "slices": 2}}
OUT = ROOT / "docs" / "measurements"


def ladder(name: str, param) -> list:
    """The values searched for one parameter, inside its range."""
    lo = param.minimum if param.minimum is not None else -float("inf")
    hi = param.maximum if param.maximum is not None else float("inf")
    if param.choices:
        return sorted(param.choices)
    if isinstance(param.default, bool):
        return [False, True]
    if name == "blur_radius":
        return [v for v in BLUR_LADDER if lo <= v <= hi]
    if isinstance(param.default, int):
        return [v for v in COUNT_LADDER if lo <= v <= hi]
    base = param.default if param.default > 0 else (hi - lo) * 0.05 if hi < float("inf") else 1.0
    values = {base * f for f in (0.25, 0.5, 0.71, 1.0, 1.41, 2.0, 4.0)}
    if lo == 0:
        values.add(0.0)
    return sorted(round(v, 6) for v in values if lo <= v <= hi)


class Objective:
    """Score and time of one method's settings over the tuning scenes, memoised."""

    def __init__(self, layer: str, cases, repeat: int):
        self.layer, self.cases, self.repeat = layer, cases, repeat
        self.seen: dict[tuple, dict] = {}
        for arrays, _ in cases:  # compile the shaders before anything is timed
            render_layers(arrays, [layer], {f"{layer}.preset": "low"})

    def admissible(self, settings: dict) -> bool:
        """What no setting may break, whatever it scores: an open plane stays
        unoccluded, also 1e5 units from the origin (the AO tests' invariants). Without
        this the search trades self-occlusion (no depth bias) against the methods'
        lightness, which lowers the score and breaks flat surfaces."""
        for offset in (0.0, 1e5):
            camera_to_world = translation(offset, 0, 0) @ rotation_x(np.radians(60)) @ translation(0, 0, 3)
            plane = quad(200.0)
            scene = SceneArrays(Camera(resolution=(96, 64), clip_end=1000.0, camera_to_world=camera_to_world),
                                [plane], [0], [np.linalg.inv(camera_to_world) @ translation(offset, 0, 0)])
            ao = render_layers(scene, [self.layer], {**settings, "ao_distance": 0.5}).layers[self.layer]
            if ao.min() <= 1 - 1e-3:
                return False
        return True

    def __call__(self, values: dict) -> dict:
        key = tuple(sorted(values.items()))
        if key not in self.seen:
            settings = {f"{self.layer}.{k}": v for k, v in values.items()}
            if not self.admissible(settings):
                self.seen[key] = {"values": dict(values), "score": float("inf"), "mae": float("inf"),
                                  "seconds": float("inf"), "per_scene_score": [], "inadmissible": True}
                print(f"  {self.layer} {values}: inadmissible (an open plane is occluded)", file=sys.stderr, flush=True)
                return self.seen[key]
            scores, maes, seconds = [], [], []
            for arrays, ref in self.cases:
                runs = [render_layers(arrays, [self.layer], settings) for _ in range(self.repeat)]
                own = GRAPH.producer[self.layer].name
                seconds.append(statistics.median(next(p["seconds"] for p in r.report["passes"] if p["name"] == own)
                                                 for r in runs))
                errors = ao_errors(runs[-1].layers[self.layer][..., 0], ref["ao"], ref["depth"], ref["noise"])
                scores.append(errors["rmse_vs_truth"])
                maes.append(errors["mae"])
            self.seen[key] = {"values": dict(values), "score": statistics.mean(scores), "mae": statistics.mean(maes),
                              "seconds": sum(seconds), "per_scene_score": scores}
            r = self.seen[key]
            print(f"  {self.layer} {values}: RMSE vs truth {r['score']:.5f}, MAE {r['mae']:.4f}, "
                  f"{r['seconds'] * 1e3:.1f} ms", file=sys.stderr, flush=True)
        return self.seen[key]


def tune(layer: str, cases, repeat: int) -> dict:
    pass_class = GRAPH.producer[layer]
    params = pass_class.parameters
    objective = Objective(layer, cases, repeat)
    medium = {**{n: p.default for n, p in params.items()}, **pass_class.presets.get("medium", {})}
    cost = [n for n in COST if n in params]
    quality = [n for n in params if n not in cost]

    current = dict(medium)
    best = objective(current)["score"]
    for _ in range(2):  # coordinate descent over the quality parameters
        changed = False
        for name in quality:
            for value in ladder(name, params[name]):
                trial = {**current, name: value}
                score = objective(trial)["score"]
                if score < best * (1 - IMPROVES):
                    current, best, changed = trial, score, True
        if not changed:
            break
    chosen_quality = {n: current[n] for n in quality}

    floors = FLOORS.get(layer, {})
    ladders = {n: [v for v in ladder(n, params[n]) if v >= floors.get(n, v)] for n in cost}
    position = {n: 0 for n in cost}
    settings = lambda pos: {**chosen_quality, **{n: ladders[n][i] for n, i in pos.items()}}  # noqa: E731
    here = objective(settings(position))
    cap = TIME_CAP * objective({**medium, **chosen_quality})["seconds"]
    best_on_path, stale = here["score"], 0
    while here["seconds"] < cap and stale < PATIENCE:  # greedy path through the cost parameters
        moves = []
        for n in cost:
            if position[n] + 1 < len(ladders[n]):
                trial = {**position, n: position[n] + 1}
                moves.append((trial, objective(settings(trial))))
        if not moves:
            break
        gains = [(here["score"] - r["score"]) / max(r["seconds"] - here["seconds"], 1e-4) for _, r in moves]
        if max(gains) > 0:
            position, here = moves[gains.index(max(gains))]
        else:
            position, here = min(moves, key=lambda m: m[1]["seconds"])
        if here["score"] < best_on_path * (1 - IMPROVES):
            best_on_path, stale = here["score"], 0
        else:
            stale += 1
    return {"quality": chosen_quality, "medium_before": medium, "score_before": objective(medium)["score"],
            "evaluations": list(objective.seen.values()),
            **tiers_of(layer, list(objective.seen.values()), chosen_quality, params)}


def tiers_of(layer: str, evaluations: list, chosen_quality: dict, params) -> dict:
    """The Pareto front of the admissible settings measured with the chosen quality
    values, each tier's pick on it and its preset."""
    floors = FLOORS.get(layer, {})
    evaluated = [r for r in evaluations
                 if not r.get("inadmissible") and all(r["values"].get(n) == v for n, v in chosen_quality.items())
                 and all(r["values"].get(n, f) >= f for n, f in floors.items())]
    front = [evaluated[i] for i in pareto_front([(r["seconds"], r["score"]) for r in evaluated])]
    best_score = min(r["score"] for r in front)
    tiers = {}
    for tier, tolerance in TOLERANCES.items():
        pick = next(r for r in front if r["score"] <= best_score * (1 + tolerance))
        tiers[tier] = {"values": pick["values"], "score": pick["score"], "mae": pick["mae"], "seconds": pick["seconds"]}
    return {"front": front, "tiers": tiers, "presets": {tier: preset_of(t["values"], params) for tier, t in tiers.items()}}


def preset_of(values: dict, params) -> dict:
    """The preset dict for a tier: every value that differs from the parameter's default."""
    return {n: v for n, v in values.items() if v != params[n].default}


def markdown(result: dict) -> str:
    lines = ["# AO presets tuned against Cycles (`scripts/tune_ao.py`)", "",
             f"`{result['command']}`; {result['resolution'][0]}x{result['resolution'][1]}, scenes "
             f"{', '.join(result['scenes'])}, reference 2x{result['reference_samples']} spp; {result['machine']}; "
             f"{result['date']}.", "",
             "Score: RMSE against the truth (reference noise variance subtracted), mean over the scenes; time: the AO "
             "pass summed over the scenes. Tiers: the cheapest measured setting within "
             + ", ".join(f"{t} {100 * v:g} %" for t, v in TOLERANCES.items()) + " of the best score found.", ""]
    for layer, r in result["methods"].items():
        lines += [f"## {layer}", "", f"Quality parameters chosen: `{r['quality']}`; medium before tuning: score "
                  f"{r['score_before']:.5f}. {len(r['evaluations'])} settings measured.", "",
                  "| tier | score | MAE | AO ms (all scenes) | preset |", "|---|---:|---:|---:|---|"]
        for tier, t in r["tiers"].items():
            lines.append(f"| {tier} | {t['score']:.5f} | {t['mae']:.4f} | {t['seconds'] * 1e3:.1f} | "
                         f"`{r['presets'][tier]}` |")
        lines += ["", "Pareto front:", "", "| score | MAE | AO ms | cost settings |", "|---:|---:|---:|---|"]
        for f in r["front"]:
            cost = {k: v for k, v in f["values"].items() if k in COST}
            lines.append(f"| {f['score']:.5f} | {f['mae']:.4f} | {f['seconds'] * 1e3:.1f} | `{cost}` |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", default="320x180")
    p.add_argument("--reference-samples", type=int, default=64)
    p.add_argument("--scenes", default=",".join(scenes.AO_SCENES))
    p.add_argument("--methods", default=",".join(m for m in bench.ao_methods() if not bench.is_ray_traced(m)),
                   help="default: the screen-space methods (a ray-traced method's cost is its ray count, swept by the bench)")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    started = time.perf_counter()
    cases = []
    for name in args.scenes.split(","):
        source = bench.Source(name)
        scene = source.load(resolution)
        arrays = extract(scene)
        ref, _ = bench.cached_reference(source, scene, args.reference_samples)
        cases.append((arrays, ref))
        print(f"{name}: reference ready", file=sys.stderr, flush=True)
    result = {"command": "scripts/tune_ao.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "resolution": list(resolution), "scenes": args.scenes.split(","),
              "reference_samples": args.reference_samples, "date": time.strftime("%Y-%m-%d"),
              "machine": machine_line({"machine": bench.machine(), "date": ""}).rstrip(", "),
              "tolerances": TOLERANCES, "methods": {}}
    for layer in args.methods.split(","):
        print(f"{layer} ...", file=sys.stderr, flush=True)
        result["methods"][layer] = tune(layer, cases, args.repeat)
    result["seconds"] = time.perf_counter() - started
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "tuning.json").write_text(json.dumps(result, indent=1))
    (OUT / "tuning.md").write_text(markdown(result))
    for layer, r in result["methods"].items():
        print(f"{layer} presets = {json.dumps(r['presets'])}")
    print(f"wrote {OUT / 'tuning.json'} and tuning.md in {result['seconds'] / 60:.1f} min", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
