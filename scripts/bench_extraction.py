"""Scene-extraction throughput against the floor of bare ``foreach_get``.

Extraction is the only step that reads Blender geometry, and it runs before every
render. This script says how close it comes to the fastest thing it could possibly
do: copy the four raw arrays it reads (positions, corner vertices, corner normals,
triangle corners) out of Blender with ``foreach_get`` into preallocated buffers.
For each size it times, as the median of ``--repeat`` runs after one warm-up:

* ``floor``: the four ``foreach_get`` calls alone, on the evaluated mesh;
* ``mesh_arrays``: ``extract.mesh_arrays`` (the same reads plus building the upload
  arrays: gathers, checks, zero-area culling);
* ``extract``: ``extract.extract(scene)``, which adds Blender's render-mode depsgraph
  evaluation through a throwaway render engine.

The scene is one smooth-shaded grid (nx * ny quads = 2 * nx * ny triangles) and a
camera. A markdown table goes to stdout, the same data as JSON to ``--json``.

    source scripts/lib/env.sh && ensure_venv 5.3 && \\
        $VENV/bin/python scripts/bench_extraction.py [--sizes 10000,100000] [--repeat 5]
"""

import argparse
import gc
import json
import math
import os
import platform
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from gi_layers.blender import extract, scenes  # noqa: E402


def median_ms(fn, repeat: int) -> float:
    fn()  # warm-up: first touch of lazily computed caches, page faults of new buffers
    times = []
    for _ in range(repeat):
        gc.collect()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def grid_scene(triangles: int, triangle_faces: bool = False):
    """An empty file with one smooth grid of about ``triangles`` triangles and a camera
    (quad faces, or triangle faces, which extraction reads without ``loop_triangles``)."""
    quads = max(1, triangles // 2)
    nx = max(1, round(math.sqrt(quads)))
    ny = max(1, round(quads / nx))
    scene = scenes.empty_file()
    mesh = scenes.grid_mesh("Grid", nx, ny, (4.0, 4.0), triangles=triangle_faces)
    mesh.shade_smooth()
    obj = scenes.link(scene, "Grid", mesh)
    scenes.add_camera(scene, (0.0, -5.0, 4.0), (0.0, 0.0, 0.0))
    return scene, obj


def floor_reader(mesh):
    """The four raw reads of ``mesh_arrays`` into buffers allocated once, up front."""
    n_vert, n_corner, n_tri = len(mesh.vertices), len(mesh.loops), len(mesh.loop_triangles)
    positions = np.empty(n_vert * 3, dtype=np.float32)
    corner_vertices = np.empty(n_corner, dtype=np.int32)
    corner_normals = np.empty(n_corner * 3, dtype=np.float32)
    triangles = np.empty(n_tri * 3, dtype=np.int32)

    def read():
        mesh.attributes["position"].data.foreach_get("vector", positions)
        mesh.attributes[".corner_vert"].data.foreach_get("value", corner_vertices)  # fastest path
        mesh.corner_normals.foreach_get("vector", corner_normals)
        mesh.loop_triangles.foreach_get("loops", triangles)

    return read


def bench_size(size: int, repeat: int, triangle_faces: bool) -> dict:
    scene, obj = grid_scene(size, triangle_faces)
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    tris = len(mesh.loop_triangles)
    floor = median_ms(floor_reader(mesh), repeat)
    arrays = median_ms(lambda: extract.mesh_arrays("Grid", mesh), repeat)
    full = median_ms(lambda: extract.extract(scene), repeat)
    row = {"requested": size, "triangles": tris, "vertices": len(mesh.vertices), "corners": len(mesh.loops)}
    for key, ms in (("floor", floor), ("mesh_arrays", arrays), ("extract", full)):
        row[f"{key}_ms"] = ms
        row[f"{key}_mtris_per_s"] = tris / 1e6 / (ms / 1e3)
        row[f"{key}_ms_per_mtri"] = ms / (tris / 1e6)
    row["mesh_arrays_over_floor"] = arrays / floor
    row["extract_over_floor"] = full / floor
    return row


def markdown(rows: list[dict]) -> str:
    steps = ("floor", "mesh_arrays", "extract")
    head = (
        ["triangles"]
        + [f"{s} ms" for s in steps]
        + [f"{s} Mtris/s" for s in steps]
        + ["mesh_arrays/floor", "extract/floor"]
        + [f"{s} ms/Mtri" for s in steps]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for r in rows:
        cells = (
            [f"{r['triangles']:,}"]
            + [f"{r[f'{s}_ms']:.2f}" for s in steps]
            + [f"{r[f'{s}_mtris_per_s']:.1f}" for s in steps]
            + [f"{r['mesh_arrays_over_floor']:.2f}x", f"{r['extract_over_floor']:.2f}x"]
            + [f"{r[f'{s}_ms_per_mtri']:.1f}" for s in steps]
        )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000,4000000", help="triangle counts, comma-separated")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per measurement (median reported)")
    parser.add_argument("--json", default=os.path.join(ROOT, "build", "bench", "extraction.json"))
    parser.add_argument("--triangle-faces", action="store_true",
                        help="a mesh of triangle faces (scans, game meshes) instead of quads")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    rows = []
    for size in sizes:
        start = time.perf_counter()
        rows.append(bench_size(size, args.repeat, args.triangle_faces))
        r = rows[-1]
        print(
            f"{r['triangles']:>10,} triangles: floor {r['floor_ms']:.1f} ms, mesh_arrays {r['mesh_arrays_ms']:.1f} ms, "
            f"extract {r['extract_ms']:.1f} ms ({time.perf_counter() - start:.0f} s)",
            file=sys.stderr, flush=True,
        )

    print(markdown(rows))
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    report = {
        "blender": bpy.app.version_string,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "repeat": args.repeat,
        "faces": "triangles" if args.triangle_faces else "quads",
        "statistic": "median",
        "rows": rows,
    }
    with open(args.json, "w") as f:
        json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
