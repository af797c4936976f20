"""Frames of an animation: what each frame costs once the first has built the grids.

A camera moving through a still scene changes every view-space vertex, so a grid over
flattened view-space triangles is built again for every frame; a mesh kept in object
space keeps its grid (``raytrace/instances.py``), and later frames only place it. This
script renders ``--frames`` frames of each scene with the camera stepping sideways,
all in one process as Blender's animation render does, and reports per frame the wall
seconds of the grid pass, of the layer's own pass and of the whole render, the
process' CPU seconds, and how many mesh grids were built and reused.

``--instancing`` lists the grid settings to compare, one animation each (``off``
flattens every mesh: the grids are built every frame; a render with it also empties
the kept grids, so the settings cannot take turns frame by frame). Run it from another checkout's root with ``PYTHONPATH`` pointing
there to measure that commit with the same script.

    source scripts/lib/env.sh && ensure_venv 5.3 && \\
        $VENV/bin/python scripts/bench_frames.py [--scenes scanned,dense_in_hall] \\
        [--resolution 320x240] [--frames 4] [--layers ao_rt] [--preset medium] [--instancing auto,off] \\
        [--subdivide N]
"""

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.append(ROOT)  # after PYTHONPATH, so another checkout's package can be measured

from gi_layers.blender import scenes  # noqa: E402
from gi_layers.blender.extract import extract  # noqa: E402
from gi_layers.core.raytrace import instances  # noqa: E402
from gi_layers.core.render import render_layers  # noqa: E402

CAMERA_STEP = 0.05  # scene units the camera moves sideways between frames


def subdivide(scene, levels: int) -> None:
    for ob in scene.objects:
        for modifier in ob.modifiers:
            if modifier.type == "SUBSURF":
                modifier.levels = modifier.render_levels = levels


def frame_row(arrays, layers, settings) -> dict:
    start, cpu = time.perf_counter(), time.process_time()
    result = render_layers(arrays, layers, settings)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    passes = {p["name"]: p["seconds"] for p in result.report["passes"]}
    grid = result.report["scene"].get("grid", {})
    return {"wall_s": wall, "cpu_s": cpu, "grid_s": passes.get("grid", 0.0),
            "layer_s": sum(passes.get(name, 0.0) for name in layers), "built": grid.get("mesh_grids_built", 0),
            "reused": grid.get("mesh_grids_reused", 0), "instances": grid.get("instances", 0),
            "triangles": grid.get("triangles", 0)}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", default="scanned,dense_in_hall")
    p.add_argument("--resolution", default="320x240")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--layers", default="ao_rt")
    p.add_argument("--preset", default="medium")
    p.add_argument("--instancing", default="auto,off", help="grid.instancing values to compare, comma-separated")
    p.add_argument("--subdivide", type=int, help="set every Subdivision modifier to this many levels (a denser model)")
    p.add_argument("--json", help="also write the rows here")
    args = p.parse_args(argv)
    width, height = (int(v) for v in args.resolution.split("x"))
    layers = args.layers.split(",")
    modes = args.instancing.split(",")
    import gi_layers
    print(f"{os.path.dirname(gi_layers.__file__)}: {args.resolution}, {','.join(layers)} at {args.preset}, "
          f"{args.frames} frames; seconds")
    rows = []
    for name in args.scenes.split(","):
        scene = scenes.build(name)
        scenes.set_resolution(scene, width, height)
        if args.subdivide is not None:
            subdivide(scene, args.subdivide)
        start = scene.camera.location.x
        for mode in modes:
            scene.camera.location.x = start
            instances.MESH_GRIDS = instances.MeshGridCache()  # a first frame is a first frame
            for frame in range(args.frames):
                row = {"scene": name, "frame": frame, "instancing": mode,
                       **frame_row(extract(scene), layers, {"preset": args.preset, "grid.instancing": mode})}
                rows.append(row)
                print(f"{name} frame {frame} {mode:4s}: grid {row['grid_s']:.3f}  {'+'.join(layers)} "
                      f"{row['layer_s']:.3f}  frame {row['wall_s']:.3f} (CPU {row['cpu_s']:.2f})  "
                      f"mesh grids built {row['built']} reused {row['reused']}", flush=True)
                scene.camera.location.x += CAMERA_STEP
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
