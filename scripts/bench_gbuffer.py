"""G-buffer against Cycles' Depth and Normal passes: agreement and time, per scene.

The tests assert the thresholds; this script reports the numbers behind them (for the
README) and the G-buffer's cost at a given resolution. Cycles renders one sample per
pixel with its smallest filter, the G-buffer's point-sampling equivalent.

    source scripts/lib/env.sh && ensure_venv 5.3 && \\
        $VENV/bin/python scripts/bench_gbuffer.py [--resolution 1920x1080] [--json FILE]
"""

import argparse
import json
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import bpy  # noqa: E402

from gi_layers.blender import reference, scenes  # noqa: E402
from gi_layers.blender.extract import extract  # noqa: E402
from gi_layers.core import gl  # noqa: E402
from gilayers_dev.compare import gbuffer_agreement  # noqa: E402
from gi_layers.core.render import render_layers  # noqa: E402


def measure(name: str, resolution, repeat: int) -> dict:
    scene = scenes.build(name)
    if resolution:
        scenes.set_resolution(scene, *resolution)
    t0 = time.perf_counter()
    arrays = extract(scene)
    extraction = time.perf_counter() - t0
    render_layers(arrays, ["depth", "normal"])  # warm-up: shader compilation
    runs = [render_layers(arrays, ["depth", "normal"]) for _ in range(repeat)]
    gbuffer = statistics.median(next(p["seconds"] for p in r.report["passes"] if p["name"] == "gbuffer") for r in runs)
    total = statistics.median(r.report["total_seconds"] for r in runs)
    theirs, cycles = reference.render_reference(scene, scene.view_layers[0], samples=1)
    row = gbuffer_agreement(runs[-1].layers, theirs)
    row.update(
        scene=name, resolution=runs[-1].report["resolution"], triangles=arrays.triangle_count,
        extraction_s=extraction, gbuffer_s=gbuffer, layers_total_s=total, cycles_1spp_s=cycles["render_seconds"],
    )
    return row


def markdown(rows) -> str:
    head = ("scene", "pixels", "triangles", "coverage differs (off silhouette)", "depth rel. median / p99",
            "normal ° median / p99", "G-buffer ms", "depth+normal ms", "Cycles 1 spp ms")
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['resolution'][0]}x{r['resolution'][1]} | {r['triangles']:,} | "
            f"{r['coverage_differs']} ({r['coverage_differs_off_silhouette']}) | "
            f"{r['depth_rel_median']:.1e} / {r['depth_rel_p99']:.1e} | "
            f"{r['normal_deg_median']:.2f} / {r['normal_deg_p99']:.2f} | {r['gbuffer_s'] * 1e3:.1f} | "
            f"{r['layers_total_s'] * 1e3:.1f} | {r['cycles_1spp_s'] * 1e3:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", default=None, help="WIDTHxHEIGHT for every scene (default: each scene's own)")
    p.add_argument("--scenes", default=",".join(n for n in scenes.SCENES), help="comma-separated demo scenes")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--json", default=os.path.join(ROOT, "build", "bench", "gbuffer.json"))
    args = p.parse_args(argv)
    resolution = tuple(int(v) for v in args.resolution.split("x")) if args.resolution else None
    rows = []
    for name in args.scenes.split(","):
        rows.append(measure(name, resolution, args.repeat))
        print(f"{name}: done", file=sys.stderr, flush=True)
    print(markdown(rows))
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump({"blender": bpy.app.version_string, "gl": gl.renderer_info(), "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
