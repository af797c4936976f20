"""What screen space cannot see, per scene: the unseen fraction with and without the
guard band, the guard band's margins, what the measure and the guard band cost, and
(``--bias``) each screen-space method's bias against ray-traced AO with and without it.

The tests check the measure against worked-out answers and the warning's threshold on
a closed box and an open ground; this script reports the numbers behind the threshold
and the guard band's default (README, Measured). The truth for ``--bias`` is ``ao_rt``
at its ultra preset (256 rays, raw), which agrees with Cycles' AO pass within noise.

    source scripts/lib/env.sh && ensure_venv 5.3 && \\
        $VENV/bin/python scripts/bench_screen_visibility.py [--resolution 960x540] [--scenes a,b] \\
        [--layers ao_ssao] [--preset low] [--repeat 3] [--bias]
"""

import argparse
import os
import statistics
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from gi_layers.blender import scenes  # noqa: E402
from gi_layers.blender.extract import extract  # noqa: E402
from gi_layers.core.render import render_layers  # noqa: E402

SCREEN_SPACE = ("ao_ssao", "ao_hbao", "ao_gtao")
GUARD_BANDS = (0.25, 0.0)  # the default, and off


def timed(arrays, layers, settings, repeat):
    """(per-pass median milliseconds with "frame" their sum, the last report)."""
    runs = [render_layers(arrays, layers, settings) for _ in range(repeat)]
    passes = [{p["name"]: p["seconds"] * 1000 for p in r.report["passes"]} for r in runs]
    median = {name: statistics.median(p[name] for p in passes) for name in passes[0]}
    median["frame"] = statistics.median(sum(p.values()) for p in passes)
    return median, runs[-1]


def bias_line(arrays, truth, guard_band) -> str:
    """Each screen-space method's mean signed error against ``truth`` (ao_rt and depth
    layers) over the covered pixels, at the medium presets."""
    covered = truth.layers["depth"][..., 0] < 1e9
    result = render_layers(arrays, list(SCREEN_SPACE), {"gbuffer.guard_band": guard_band})
    return ", ".join(f"{layer} {float((result.layers[layer] - truth.layers['ao_rt'])[..., 0][covered].mean()):+.3f}"
                     for layer in SCREEN_SPACE)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", default="960x540")
    p.add_argument("--scenes", default=",".join(scenes.SCENES))
    p.add_argument("--layers", default="ao_ssao", help="screen-space layers to time (comma-separated)")
    p.add_argument("--preset", default="low")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--bias", action="store_true", help="also each method's bias against ao_rt (slow)")
    args = p.parse_args(argv)
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    layers = args.layers.split(",")
    print(f"{args.resolution}, {','.join(layers)} at {args.preset}, medians of {args.repeat}; times in ms")
    for name in args.scenes.split(","):
        scene = scenes.build(name)
        scenes.set_resolution(scene, *resolution)
        arrays = extract(scene)
        render_layers(arrays, layers, {"preset": args.preset})  # warm-up: shaders, uploads
        rows = {guard: timed(arrays, layers, {"preset": args.preset, "gbuffer.guard_band": guard}, args.repeat)
                for guard in GUARD_BANDS}
        (on, result), (off, _) = rows[0.25], rows[0.0]
        visibility = result.report["scene"]["screen_visibility"]
        print(f"{name}: AO distance {arrays.ao_distance:g}, unseen {visibility['unseen_fraction']:.4f} "
              f"(without guard band {visibility['unseen_without_guard_band']:.4f}), "
              f"margins {visibility['guard_band']}, warns {bool(result.report.get('warnings'))}")
        print("  guard band on:  " + ", ".join(f"{k} {v:.1f}" for k, v in on.items()))
        print("  guard band off: " + ", ".join(f"{k} {v:.1f}" for k, v in off.items()))
        if args.bias:
            truth = render_layers(arrays, ["ao_rt", "depth"], {"ao_rt.preset": "ultra"})
            for guard in GUARD_BANDS:
                print(f"  bias against ao_rt, guard band {guard}: {bias_line(arrays, truth, guard)}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
