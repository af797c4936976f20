"""AO bakes against Cycles' AO bake: error and time, at equal samples and at equal error.

    source scripts/lib/env.sh && ensure_venv 5.3 && $VENV/bin/python scripts/bench_bake.py \
        [--size 2048] [--samples 16] [--reference-samples 256] [--scenes scan,lowpoly,occluders] [--out build/bench/bake.json]

Per scene (``addon/blender/bake_scenes.py``): a Cycles AO bake at ``--reference-samples``
is the reference; GI Layers and Cycles each bake at ``--samples``. Inside the UV islands
(texels both bake, margin 0) the table gives each method's mean absolute error, bias
(mean signed error) and 99th percentile of |error| against the reference, and its time.

Equal error. Both estimators are unbiased (the bias column checks it), so each one's
error variance is inversely proportional to its samples; the reference's own noise is
removed by subtracting its binomial variance p (1 - p) / M per texel. GI Layers reaches
Cycles' error at ``samples * var_ours / var_cycles`` samples, and its time scales with
samples (measured: the trace dominates), which gives the equal-error time and speed-up.
Cycles is run once per scene at each sample count (2 CPU cores: big bakes are costly).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def stats(x, ref, both, ref_samples):
    d = (x - ref)[both]
    p = ref[both]
    ref_var = float(np.mean(p * (1 - p) / ref_samples))
    return {
        "mae": float(np.abs(d).mean()),
        "bias": float(d.mean()),
        "p99": float(np.percentile(np.abs(d), 99)),
        "error_variance": max(float(np.mean(d * d)) - ref_var, 1e-12),
    }


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=2048)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--reference-samples", type=int, default=256)
    p.add_argument("--scenes", default="scan,lowpoly,occluders")
    p.add_argument("--out", type=Path, default=ROOT / "build" / "bench" / "bake.json")
    args = p.parse_args()

    import bpy

    from addon.blender import bake, bake_scenes
    from addon.core import gl

    rows = []
    for scene_name in args.scenes.split(","):
        builder = bake_scenes.SCENES[scene_name]
        size = (args.size, args.size)
        _, name = builder()
        ref, ref_mask, ref_seconds = bake.cycles_bake(name, size, args.reference_samples, 0, seed=7)
        cycles, cycles_mask, cycles_seconds = bake.cycles_bake(name, size, args.samples, 0, seed=11)
        builder()
        started = time.perf_counter()
        result, _ = bake.bake_uv([name], size, args.samples, margin=0, seed=3)  # reads its result back: finished
        ours_seconds = time.perf_counter() - started
        both = (result.kind == 1) & ref_mask & cycles_mask
        ours_stats = stats(result.ao, ref, both, args.reference_samples)
        cycles_stats = stats(cycles, ref, both, args.reference_samples)
        ratio = ours_stats["error_variance"] / cycles_stats["error_variance"]
        equal_error_seconds = ours_seconds * ratio
        rows.append({
            "scene": scene_name, "object": name, "size": args.size, "samples": args.samples,
            "reference_samples": args.reference_samples, "texels": int(both.sum()),
            "mask_differs": int(np.count_nonzero((result.kind > 0) != ref_mask)),
            "ours": {**ours_stats, "seconds": ours_seconds, "report": result.report},
            "cycles": {**cycles_stats, "seconds": cycles_seconds},
            "reference_seconds": ref_seconds,
            "variance_ratio": ratio, "ours_equal_error_samples": args.samples * ratio,
            "ours_equal_error_seconds": equal_error_seconds,
            "speedup_equal_samples": cycles_seconds / ours_seconds,
            "speedup_equal_error": cycles_seconds / equal_error_seconds,
        })
        print(json.dumps({k: v for k, v in rows[-1].items() if k not in ("ours", "cycles")}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"blender": bpy.app.version_string, "renderer": gl.renderer_info(), "rows": rows}, indent=2))
    print(table(rows))
    return 0


def table(rows) -> str:
    lines = ["| scene | texels | method | samples | MAE | bias | p99 | seconds | speed-up |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        o, c = r["ours"], r["cycles"]
        lines.append(f"| {r['scene']} | {r['texels']:,} | Cycles | {r['samples']} | {c['mae']:.4f} | {c['bias']:+.4f} | "
                     f"{c['p99']:.3f} | {c['seconds']:.1f} | 1 |")
        lines.append(f"| | | GI Layers | {r['samples']} | {o['mae']:.4f} | {o['bias']:+.4f} | {o['p99']:.3f} | "
                     f"{o['seconds']:.1f} | {r['speedup_equal_samples']:.1f}x |")
        lines.append(f"| | | GI Layers, equal error | {r['ours_equal_error_samples']:.1f} | | | | "
                     f"{r['ours_equal_error_seconds']:.1f} | {r['speedup_equal_error']:.1f}x |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
