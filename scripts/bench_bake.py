"""AO bakes against Cycles' AO bake: error and time, at equal samples and at equal error.

    source scripts/lib/env.sh && ensure_venv 5.3 && $VENV/bin/python scripts/bench_bake.py \
        [--size 2048] [--samples 16] [--our-samples 8,16,32] [--denoised-samples 4,8,16] [--reference-samples 256] \
        [--scenes scan,lowpoly,occluders] [--out build/bench/bake.json]

Per scene (``gilayers_dev/bake_scenes.py``): a Cycles AO bake at ``--reference-samples``
is the reference; GI Layers and Cycles each bake twice at ``--samples`` with different
seeds. Inside the UV islands (texels all bakes bake, margin 0) the table gives each
method's mean absolute error, bias (mean signed error) and 99th percentile of |error|
against the reference, and its time.

Equal error. Both estimators are unbiased (the bias column checks it), so equal error
is equal noise variance. Each method's noise variance is measured from its own two
runs, mean((a - b)^2) / 2 per texel, which needs no model of the sampler: a binomial
p (1 - p) / n would overstate the noise of stratified samplers (Cycles' and ours) and,
subtracted from an error against a reference, distort the ratio. The variance of both
falls faster than 1 / samples for stratified samples, so GI Layers is run at several
sample counts (``--our-samples``) and the count at which its noise variance equals
Cycles' at ``--samples`` is interpolated in log-log between the two nearest measured
counts (extrapolated along the end segment outside them); its time there comes from a
straight line fitted to the measured (samples, seconds). Cycles' time is its bake
operator's, ours the whole bake including the extraction.

Cycles + OIDN: Cycles' bake at ``--samples`` (with a 16-texel margin, so the node does
not average island borders with the black outside them; same seed, so the same island
texels) through Blender's Denoise node (Open Image Denoise, HDR, no guides: a baked image
has no normal or albedo pass beside it), as a user denoises a baked map in the
compositor; its seconds are that bake's plus the node's. The node sees the image, not
the surface: it averages across UV seams and between islands side by side.

Denoised (``--denoised-samples``, ``denoise="fast"``): a denoised bake is not unbiased
(the filter trades noise for a little blur), so its equal error is equal MAE against
the reference, at the sample count where its MAE meets Cycles' at ``--samples``
(log-log interpolation as above; MAE against a finite reference includes the
reference's noise, for both). Its seconds include the denoising.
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


def stats(x, ref, both):
    d = (x - ref)[both]
    return {"mae": float(np.abs(d).mean()), "bias": float(d.mean()), "p99": float(np.percentile(np.abs(d), 99))}


def noise_variance(a, b, both) -> float:
    """Per-texel noise variance of one run from two independent runs of it."""
    d = (a - b)[both].astype(np.float64)
    return float(np.mean(d * d) / 2.0)


def equal_variance_samples(samples, variances, target) -> float:
    """The sample count at which the variance measured at ``samples`` meets ``target``
    (log-log interpolation between neighbours, the end segments extended)."""
    x, y = np.log(np.asarray(samples, float)), np.log(np.asarray(variances, float))
    if x.size == 1:  # one count: variance as 1 / samples
        return float(np.exp(x[0] + y[0] - np.log(target)))
    t = np.log(target)
    i = int(np.clip(np.searchsorted(-y, -t), 1, x.size - 1))  # variances fall as samples grow
    slope = (y[i] - y[i - 1]) / (x[i] - x[i - 1])
    return float(np.exp(x[i - 1] + (t - y[i - 1]) / slope))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=2048)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--our-samples", default="8,16,32", help="GI Layers' sample counts (comma-separated)")
    p.add_argument("--denoised-samples", default="4,8,16",
                   help="GI Layers' sample counts with denoise=fast (comma-separated; empty: none)")
    p.add_argument("--reference-samples", type=int, default=256)
    p.add_argument("--scenes", default="scan,lowpoly,occluders")
    p.add_argument("--out", type=Path, default=ROOT / "build" / "bench" / "bake.json")
    args = p.parse_args()

    import bpy

    from gi_layers.blender import bake, oidn
    from gilayers_dev import bake_scenes
    from gi_layers.core import gl

    if not oidn.available(oidn.NODE):  # its probe is a render of its own: never inside a timing
        raise SystemExit("this Blender's Denoise node does not denoise: the Cycles + OIDN peer cannot run")
    rows = []
    for scene_name in args.scenes.split(","):
        builder = bake_scenes.SCENES[scene_name]
        size = (args.size, args.size)
        _, name = builder()
        our_samples = sorted({int(x) for x in args.our_samples.split(",")})
        ref, ref_mask, ref_seconds = bake.cycles_bake(name, size, args.reference_samples, 0, seed=7)
        cycles, cycles_mask, cycles_seconds = bake.cycles_bake(name, size, args.samples, 0, seed=11)
        cycles_again, _, _ = bake.cycles_bake(name, size, args.samples, 0, seed=12)
        with_margin, _, with_margin_seconds = bake.cycles_bake(name, size, args.samples, 16, seed=11)
        started = time.perf_counter()
        cycles_oidn = oidn.denoise(with_margin[..., None].astype(np.float32), hdr=True, via=oidn.NODE)[..., 0]
        oidn_seconds = time.perf_counter() - started
        builder()
        both = ref_mask & cycles_mask
        ours, kinds, pairs = [], [], []
        for n in our_samples:
            runs = []
            for seed in (3, 4):
                started = time.perf_counter()
                result, _ = bake.bake_uv([name], size, n, margin=0, seed=seed)  # reads its result back: finished
                runs.append((result, time.perf_counter() - started))
            (result, seconds), (result_again, _) = runs
            ours.append({"samples": n, "seconds": seconds, "report": result.report})
            kinds.append(result.kind)
            pairs.append((result.ao, result_again.ao))
        denoised = []
        if args.denoised_samples.strip():  # compiles the denoiser's shaders outside the timings
            bake.bake_uv([name], (64, 64), 1, margin=0, denoise="fast")
        for n in sorted({int(x) for x in args.denoised_samples.split(",") if x.strip()}):
            started = time.perf_counter()
            result, _ = bake.bake_uv([name], size, n, margin=0, seed=5, denoise="fast")
            denoised.append({"samples": n, "seconds": time.perf_counter() - started, "report": result.report})
            kinds.append(result.kind)
            pairs.append((result.ao, None))
        inside = both & np.logical_and.reduce([kind == 1 for kind in kinds])
        cycles_stats = {**stats(cycles, ref, inside), "noise_variance": noise_variance(cycles, cycles_again, inside)}
        oidn_stats = {**stats(cycles_oidn, ref, inside), "seconds": with_margin_seconds + oidn_seconds,
                      "node_seconds": oidn_seconds}
        for o, (a, b) in zip(ours, pairs[:len(ours)], strict=True):
            o.update(stats(a, ref, inside), noise_variance=noise_variance(a, b, inside))
        for d, (a, _) in zip(denoised, pairs[len(ours):], strict=True):
            d.update(stats(a, ref, inside))
        equal_samples = equal_variance_samples([o["samples"] for o in ours], [o["noise_variance"] for o in ours],
                                               cycles_stats["noise_variance"])
        slope, intercept = np.polyfit([o["samples"] for o in ours], [o["seconds"] for o in ours], 1)
        equal_error_seconds = float(intercept + slope * equal_samples)
        at_cycles_samples = next((o for o in ours if o["samples"] == args.samples), None)
        denoised_equal = {}
        if denoised:
            fit = np.polyfit([d["samples"] for d in denoised], [d["seconds"] for d in denoised], 1) if len(denoised) > 1 \
                else (0.0, denoised[0]["seconds"])
            at_cycles = denoised_at_mae(denoised, fit, cycles_stats["mae"])
            at_oidn = denoised_at_mae(denoised, fit, oidn_stats["mae"])
            denoised_equal = {"denoised_equal": {**at_cycles, "speedup": cycles_seconds / at_cycles["seconds"]},
                              "oidn_equal": {**at_oidn, "speedup": oidn_stats["seconds"] / at_oidn["seconds"]}}
        rows.append({
            "scene": scene_name, "object": name, "size": args.size, "samples": args.samples,
            "reference_samples": args.reference_samples, "texels": int(inside.sum()),
            "mask_differs": int(np.count_nonzero((kinds[0] > 0) != ref_mask)),
            "ours": ours, "denoised": denoised, **denoised_equal,
            "cycles": {**cycles_stats, "seconds": cycles_seconds}, "cycles_oidn": oidn_stats,
            "reference_seconds": ref_seconds,
            "ours_equal_error_samples": equal_samples,
            "ours_equal_error_seconds": equal_error_seconds,
            "speedup_equal_samples": None if at_cycles_samples is None else cycles_seconds / at_cycles_samples["seconds"],
            "speedup_equal_error": cycles_seconds / equal_error_seconds,
        })
        print(json.dumps({k: v for k, v in rows[-1].items() if k not in ("ours", "cycles", "cycles_oidn", "denoised")}),
              flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"blender": bpy.app.version_string, "renderer": gl.renderer_info(), "rows": rows}, indent=2))
    print(table(rows))
    return 0


def denoised_at_mae(denoised, fit, mae: float) -> dict:
    """Our denoised bake's sample count and time at a peer's MAE. MAE falls as samples
    grow, like the noise variance: the same interpolation, but not below the fewest
    samples measured (the blur's bias flattens the curve there, so extrapolating it says
    nothing): there the count is an upper bound (``at_most``). Past the most samples
    measured it is extrapolated along the end segment (``extrapolated``)."""
    counts = [d["samples"] for d in denoised]
    n = equal_variance_samples(counts, [d["mae"] for d in denoised], mae)
    at_most = n < counts[0]
    n = max(n, counts[0])
    return {"samples": n, "at_most": bool(at_most), "extrapolated": bool(n > counts[-1]),
            "seconds": float(fit[1] + fit[0] * n)}


def _equal_mae_line(label: str, mae: float, at: dict) -> str:
    """A table row: our denoised bake's samples and time at a peer's MAE ("≤"/"≥" where
    even the fewest samples measured beat it, "~" where extrapolated past the most)."""
    mark = "≤ " if at["at_most"] else "~" if at["extrapolated"] else ""
    return (f"| | | {label} | {mark}{at['samples']:.1f} | {mae:.4f} | | | | {at['seconds']:.1f} | "
            f"{'≥ ' if at['at_most'] else '~' if at['extrapolated'] else ''}{at['speedup']:.1f}x |")


def table(rows) -> str:
    lines = ["| scene | texels | method | samples | MAE | bias | p99 | noise σ | seconds | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["cycles"]
        lines.append(f"| {r['scene']} | {r['texels']:,} | Cycles | {r['samples']} | {c['mae']:.4f} | {c['bias']:+.4f} | "
                     f"{c['p99']:.3f} | {np.sqrt(c['noise_variance']):.4f} | {c['seconds']:.1f} | 1 |")
        for o in r["ours"]:
            speed = f"{c['seconds'] / o['seconds']:.1f}x" if o["samples"] == r["samples"] else ""
            lines.append(f"| | | GI Layers | {o['samples']} | {o['mae']:.4f} | {o['bias']:+.4f} | {o['p99']:.3f} | "
                         f"{np.sqrt(o['noise_variance']):.4f} | {o['seconds']:.1f} | {speed} |")
        lines.append(f"| | | GI Layers, equal error | {r['ours_equal_error_samples']:.1f} | | | | "
                     f"{np.sqrt(c['noise_variance']):.4f} | {r['ours_equal_error_seconds']:.1f} | "
                     f"{r['speedup_equal_error']:.1f}x |")
        for d in r.get("denoised", ()):
            speed = f"{c['seconds'] / d['seconds']:.1f}x" if d["samples"] == r["samples"] else ""
            lines.append(f"| | | GI Layers + denoise | {d['samples']} | {d['mae']:.4f} | {d['bias']:+.4f} | {d['p99']:.3f} | "
                         f"| {d['seconds']:.1f} | {speed} |")
        if r.get("denoised"):
            lines.append(_equal_mae_line("GI Layers + denoise, equal MAE", c["mae"], r["denoised_equal"]))
        o = r.get("cycles_oidn")
        if o:
            lines.append(f"| | | Cycles + OIDN | {r['samples']} | {o['mae']:.4f} | {o['bias']:+.4f} | {o['p99']:.3f} | | "
                         f"{o['seconds']:.1f} | |")
            if r.get("denoised"):
                lines.append(_equal_mae_line("GI Layers + denoise, equal MAE to Cycles + OIDN", o["mae"], r["oidn_equal"]))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
