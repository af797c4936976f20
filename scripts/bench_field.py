"""Benchmark: ``ao_rt`` of a field of instances against one instance, and against Cycles.

    source scripts/lib/env.sh && ensure_venv 5.3
    $VENV/bin/python scripts/bench_field.py --instances 10000 --triangles 100000 --samples 16

A .blend made with bpy: one rock mesh (a bumped sphere of at least ``--triangles``
triangles) placed ``--instances`` times as collection instances, rotated and scaled at
random over a ground plane whose side grows with the square root of the count (so
the rocks' spacing, and what a pixel sees, stays alike), seen at 1920x1080 from above
the near edge at 30 degrees. The same file with a single rock is the baseline at the
same pixel count. For each: extraction, GI Layers' ``ao_rt`` (``--samples`` rays per
pixel, denoising off, its pass times and grid report), and Cycles' AO pass at the same
samples (CPU, the reference settings of ``gi_layers/blender/reference.py``); the mean
absolute difference between the two says both computed the same thing. A Markdown
table on stdout and ``--json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import bpy  # noqa: E402

from gi_layers.blender.extract import extract  # noqa: E402
from gi_layers.blender.reference import render_reference  # noqa: E402
from gi_layers.core import gl  # noqa: E402
from gi_layers.core.render import render_layers  # noqa: E402
from gilayers_dev.rock_field import AO_DISTANCE, build_field  # noqa: E402

RESOLUTION = (1920, 1080)


def timed(work):
    wall, cpu = time.perf_counter(), time.process_time()
    value = work()
    return value, time.perf_counter() - wall, time.process_time() - cpu


def run_one(instances: int, triangles: int, samples: int, with_cycles: bool) -> dict:
    scene, build_s, _ = timed(lambda: build_field(instances, triangles, RESOLUTION))
    view_layer = scene.view_layers[0]
    arrays, extract_s, _ = timed(lambda: extract(scene, view_layer))
    settings = {"ao_rt.samples": samples, "ao_rt.denoise": "off", "ao_distance": AO_DISTANCE}
    result, ours_s, ours_cpu = timed(lambda: render_layers(arrays, ["ao_rt"], settings))
    passes = {t["name"]: round(t["seconds"], 2) for t in result.report["passes"]}
    grid = result.report["scene"]["grid"]
    row = {"instances": instances, "triangles_each": arrays.meshes[0].triangle_count, "samples": samples,
           "blend_build_s": round(build_s, 1), "extract_s": round(extract_s, 2), "ours_s": round(ours_s, 2),
           "ours_cpu_s": round(ours_cpu, 2), "passes": passes,
           "grid": {k: grid[k] for k in ("triangles", "instanced_triangles", "instances", "gpu_bytes") if k in grid}}
    if with_cycles:
        reference, report = render_reference(scene, view_layer, samples, AO_DISTANCE, seed=1)
        ours = result.layers["ao_rt"][..., 0]
        theirs = reference["ao"][..., 0]
        row.update(cycles_s=round(report["render_seconds"], 2),
                   mean_abs_difference=round(float(np.abs(ours - theirs).mean()), 4),
                   mean_ours=round(float(ours.mean()), 4), mean_cycles=round(float(theirs.mean()), 4))
    return row


def markdown(rows) -> str:
    lines = ["| instances | triangles each | samples | extract s | ao_rt total s | grid s | ao_rt s | Cycles s "
             "| mean ours / Cycles | MAD |", "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['instances']:,} | {r['triangles_each']:,} | {r['samples']} | {r['extract_s']} "
                     f"| {r['ours_s']} | {r['passes'].get('grid', '')} | {r['passes'].get('ao_rt', '')} "
                     f"| {r.get('cycles_s', '')} | {r.get('mean_ours', '')} / {r.get('mean_cycles', '')} "
                     f"| {r.get('mean_abs_difference', '')} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--instances", default="1,10000", help="instance counts, comma-separated")
    parser.add_argument("--triangles", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--no-cycles", action="store_true")
    parser.add_argument("--json", type=Path, default=ROOT / "build" / "bench" / "field.json")
    args = parser.parse_args(argv)
    gl.probe()
    rows = []
    for instances in (int(x) for x in args.instances.split(",")):
        rows.append(run_one(instances, args.triangles, args.samples, not args.no_cycles))
        print(json.dumps(rows[-1]), flush=True)
    print(markdown(rows))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"renderer": gl.renderer_info(), "blender": bpy.app.version_string,
                                     "cpus": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
