"""Path-traced diffuse light against Cycles' Diffuse Indirect pass: error and time.

    source scripts/lib/env.sh && ensure_venv 5.3 && $VENV/bin/python scripts/bench_gi.py \
        [--resolution 480x270] [--reference-samples 1024] [--samples 1,2,4,8,16,32,64] [--ours-samples ...] \
        [--denoised-samples 1,2,4,8,16] [--quality-samples 1,2] [--screen-space low,medium,high,ultra]
        [--no-oidn-peers]
        [--scenes cornell,emitter_room,court] [--out build/bench/gi.json]

Per scene (``gilayers_dev/gi_scenes.py``): Cycles at ``--reference-samples``, as two
renders of half the samples with different seeds, is the reference (their mean); the
mean absolute difference of the halves, halved, is the reference's own noise in the
MAE it gives (reported, not subtracted). Then, at each of ``--samples``: Cycles' raw
passes and GI Layers' raw ``diffuse`` pass, and GI Layers with the fast denoiser at
``--denoised-samples`` (and the quality one at ``--quality-samples``), and the
screen-space bounce (``diffuse_indirect_ss``) at each preset of ``--screen-space``,
against the same reference: gathered from what the screen holds, so its error
includes what it leaves out by design. Each row is the MAE of Diffuse Indirect (mean
over the RGB channels and the pixels both renderers cover) and its bias against the
reference, and the frame's wall time: Cycles' render operator (plus Open Image
Denoise for the Cycles + OIDN peer, as the Denoise node runs it with the Normal and
Diffuse Color passes as guides, on Diffuse Indirect), GI Layers' ``render_layers``
after the extraction (both warm: shaders compiled, Cycles' kernels loaded, by a first render
that is not timed). The speed-up at equal MAE follows ``gilayers bench``: the peer's
time at our MAE, interpolated on log-log along its rows
(``bench_report.time_at_mae``).

The scenes are lit by lamps, a small bright emitter and a sun with a sky. Diffuse
Direct is measured too (the same rows) but the table is about the indirect light, which
is what a path tracer is for. The emitter room's clamp is off on both sides: clamping
cuts what each estimator's own samples weigh, so two correct renderers disagree there.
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

from gilayers_dev import bench_report  # noqa: E402
from gilayers_dev.gi_scenes import SCENES  # noqa: E402

PASSES = ("diffuse_direct", "diffuse_indirect")


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def errors(image: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    d = (image - reference)[mask]
    return float(np.abs(d).mean()), float(d.mean())


def ours(arrays, samples: int, denoise: str, seed: int) -> tuple[dict, float]:
    from gi_layers.core.render import render_layers

    started = time.perf_counter()
    result = render_layers(arrays, list(PASSES) + ["depth"], {"diffuse.samples": samples, "diffuse.seed": seed,
                                                               "diffuse.denoise": denoise})
    return result.layers, time.perf_counter() - started


def ours_screen_space(arrays, preset: str, seed: int) -> tuple[dict, float]:
    from gi_layers.core.render import render_layers

    started = time.perf_counter()
    result = render_layers(arrays, ["diffuse_indirect_ss", "depth"], {"diffuse_ss.preset": preset, "diffuse_ss.seed": seed})
    return {"diffuse_indirect": result.layers["diffuse_indirect_ss"]}, time.perf_counter() - started


def cycles(scene, samples: int, seed: int) -> tuple[dict, float]:
    from gi_layers.blender import reference

    layers, report = reference.render_diffuse_reference(scene, scene.view_layers[0], samples, seed=seed)
    return layers, report["render_seconds"]


def cycles_denoised(image: dict) -> tuple[dict, float]:
    """Cycles' Diffuse Indirect denoised by Open Image Denoise as Blender's Denoise node
    does it, HDR, with the Normal pass and Diffuse Color as guides: called in the
    library Blender loaded (bit for bit the node's result, without the node's scene and
    EXR round trip that a compositor set-up does not pay; the node where the library is
    not found). Returns the denoised pass and OIDN's time."""
    from gi_layers.blender import oidn

    via = oidn.LIBRARY if oidn.available(oidn.LIBRARY) else oidn.NODE
    started = time.perf_counter()
    out = oidn.denoise(image["diffuse_indirect"], image["normal"], image["diffuse_color"], hdr=True, via=via)
    return {"diffuse_indirect": out}, time.perf_counter() - started


def bench_scene(name: str, args, rows: list) -> dict:
    from gi_layers.blender.extract import extract

    width, height = args.resolution
    scene = SCENES[name](width, height)
    if name == "emitter_room":
        scene.cycles.sample_clamp_indirect = 0.0
    arrays = extract(scene)
    half = max(1, args.reference_samples // 2)
    print(f"{name}: reference, 2 x {half} samples", flush=True)
    a, _ = cycles(scene, half, 101)
    b, seconds = cycles(scene, half, 202)
    reference = {p: (a[p] + b[p]) / 2 for p in PASSES}
    warm, _ = ours(arrays, 1, "off", 0)
    ours(arrays, 1, "fast", 0)
    if args.quality_samples:
        ours(arrays, 1, "quality", 0)
    if args.screen_space:
        ours_screen_space(arrays, args.screen_space[0], 0)
    mask = (warm["depth"][..., 0] < 1e9)[..., None].repeat(3, axis=-1)
    noise = {p: float(np.abs(a[p] - b[p])[mask].mean() / 2) for p in PASSES}
    info = {"scene": name, "reference_samples": 2 * half, "reference_seconds": 2 * seconds,
            "reference_noise_mae": noise, "pixels": int(mask[..., 0].sum())}
    raw_cycles = {}
    points = [("cycles", n) for n in args.samples] \
        + [("cycles + oidn", n) for n in (args.samples if args.oidn_peers else [])] + [("ours", n) for n in args.ours_samples] \
        + [("ours + fast", n) for n in args.denoised_samples] + [("ours + quality", n) for n in args.quality_samples] + [("ours SS", preset) for preset in args.screen_space]
    for method, point in points:
        if method == "cycles":
            image, seconds = cycles(scene, point, 7)
            raw_cycles[point] = image, seconds
        elif method == "cycles + oidn":
            image, seconds = raw_cycles[point]
            image, node_seconds = cycles_denoised(image)
            seconds += node_seconds
        elif method == "ours SS":
            image, seconds = ours_screen_space(arrays, point, 7)
        else:
            image, seconds = ours(arrays, point, {"ours": "off", "ours + fast": "fast", "ours + quality": "quality"}[method], 7)
        row = {"scene": name, "method": method, "point": point if method == "ours SS" else f"{point} spp",
               "frame_s": seconds, **({} if method == "ours SS" else {"samples": point})}
        for p in PASSES:
            if p in image:
                mae, bias = errors(image[p], reference[p], mask)
                row[f"{p}_mae"], row[f"{p}_bias"] = mae, bias
        row["mae"] = row["diffuse_indirect_mae"]
        rows.append(row)
        print(f"  {method:12s} {row['point']:>8s}  indirect MAE {row['mae']:.4f} bias {row['diffuse_indirect_bias']:+.4f}"
              f"  {seconds:7.2f} s", flush=True)
    return info


def equal_error(rows: list) -> list[dict]:
    """Each of our rows against each peer (``bench_report.PEERS``): the peer's time at our MAE."""
    out = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        for peer_name in bench_report.PEERS:
            peer = [r for r in rows if r["scene"] == scene and r["method"] == peer_name]
            if not peer:
                continue
            for r in rows:
                if r["scene"] != scene or r["method"] in bench_report.PEERS:
                    continue
                at = bench_report.time_at_mae(peer, r["mae"])
                out.append({"scene": scene, "peer": peer_name, "method": r["method"], "point": r["point"],
                            "mae": r["mae"], "frame_s": r["frame_s"], "cycles_s": None if at is None else at[0],
                            "extrapolated": None if at is None else at[1],
                            "speedup": None if at is None else at[0] / r["frame_s"]})
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--resolution", default="480x270")
    parser.add_argument("--reference-samples", type=int, default=1024)
    parser.add_argument("--samples", default="1,2,4,8,16,32,64")
    parser.add_argument("--ours-samples", help="raw sample counts of ours (default: --samples)")
    parser.add_argument("--denoised-samples", default="1,2,4,8,16")
    parser.add_argument("--quality-samples", default="",
                        help="sample counts of ours with the quality denoiser (Open Image Denoise; empty: none)")
    parser.add_argument("--screen-space", default="low,medium,high,ultra",
                        help="presets of the screen-space bounce to measure (empty: none)")
    parser.add_argument("--no-oidn-peers", dest="oidn_peers", action="store_false",
                        help="leave out Cycles + Open Image Denoise (Blender's Denoise node) at each Cycles sample count")
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--out", default=str(ROOT / "build" / "bench" / "gi.json"))
    args = parser.parse_args()
    try:
        args.resolution = tuple(int(v) for v in args.resolution.lower().split("x"))
        args.samples, args.denoised_samples = _ints(args.samples), _ints(args.denoised_samples)
        args.quality_samples = _ints(args.quality_samples)
        args.ours_samples = args.samples if args.ours_samples is None else _ints(args.ours_samples)
        args.screen_space = [p for p in args.screen_space.split(",") if p]
    except ValueError:
        parser.error("--resolution is WxH and sample lists are comma-separated integers")
    unknown = [s for s in args.scenes.split(",") if s not in SCENES]
    if unknown:
        parser.error(f"unknown scenes {unknown}; known: {', '.join(SCENES)}")
    from gi_layers.core import gl

    gl.probe()
    if args.oidn_peers:
        from gi_layers.blender import oidn

        if not (oidn.available(oidn.LIBRARY) or oidn.available(oidn.NODE)):  # probes kept out of the timed rows
            parser.error("this Blender has no Open Image Denoise: run with --no-oidn-peers")
    rows, scenes = [], []
    for name in args.scenes.split(","):
        scenes.append(bench_scene(name, args, rows))
    table = equal_error(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": bench_report_machine(), "resolution": list(args.resolution),
                               "scenes": scenes, "rows": rows, "equal_error": table}, indent=2) + "\n")
    print("\nequal MAE of Diffuse Indirect: our time, the peer's time, speed-up")
    for r in table:
        speed = "n/a (beyond the peer's measured range)" if r["speedup"] is None else \
            f"{r['cycles_s']:.2f} s, {r['speedup']:.2f}x{' (extrapolated)' if r['extrapolated'] else ''}"
        print(f"  {r['scene']:13s} vs {r['peer']:13s} {r['method']:12s} {r['point']:8s} MAE {r['mae']:.4f}  "
              f"{r['frame_s']:.2f} s  {speed}")
    print(f"wrote {out}")
    return 0


def bench_report_machine() -> dict:
    from gilayers_dev.bench import machine

    return machine()


if __name__ == "__main__":
    sys.exit(main())
