"""Benchmark: the two-level-grid GPU tracer against Embree on the same rays.

    source scripts/lib/env.sh && ensure_venv 5.3
    $VENV/bin/python -m pip install -r requirements/bench.txt   # embreex, for this script only
    $VENV/bin/python scripts/bench_raytrace.py --sizes 100000,1000000,4000000

Scenes are built in numpy (no Blender): a displaced height-field terrain (three
quarters of the triangles) with ellipsoidal rocks instanced over it (the rest),
seen by a 1920x1080 perspective camera pitched down over it. Two ray sets, the same
arrays through both tracers:

- primary: one camera ray per pixel centre, nearest hit, t in (0, inf);
- AO: one cosine-distributed ray per primary hit about its geometric normal (facing
  the camera), from the hit point stepped off the surface, any hit within a short
  AO distance: the rays ``ao_rt`` traces.

Rays are laid out as the image's rows (``trace_rays``' ``width``), as a render's
fragments are: llvmpipe shades 4x4 blocks of neighbouring rays together, and rays laid
1,024 to a row would put rays from distant pixels side by side (in both scenes every
camera ray hits, so the AO rays keep their pixels' places too).

Reported per scene: grid statistics (cells, references per triangle, empty share),
build seconds and ns per triangle, GPU bytes, rays per second of the grid tracer in
both modes (``single`` one shader, ``staged`` one pass per stage; times include the
ray upload and hit read-back; per second of wall time and per second of process CPU
time, the steadier number on a shared machine) and of Embree (``embreex``, its BVH build timed
apart, the rays split over two Python threads: the ray loop releases the GIL), and
how often the two agree (hit or miss; nearest triangle). ``--densities`` sweeps the
grid's cells-per-triangle heuristic (lambda). Results go to stdout as a Markdown table
and to ``--json``.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gi_layers.core import gl  # noqa: E402
from gi_layers.core.raytrace import grid as grid_build  # noqa: E402
from gi_layers.core.raytrace.gpu import GridTextures, trace_rays  # noqa: E402
from gi_layers.core.raytrace.staged import trace_staged  # noqa: E402
from gi_layers.core.raytrace.triangles import Triangles  # noqa: E402
from gilayers_dev.rock_field import sphere  # noqa: E402

WIDTH, HEIGHT = 1920, 1080
AO_DISTANCE = 1.0  # terrain is 200 units across: a short, AO-like range
ROCK_SUBDIVISIONS = 3  # an octahedron subdivided 3 times: 512 triangles per rock


def height(x, z):
    return 3.0 * np.sin(0.05 * x) * np.cos(0.07 * z) + 0.8 * np.sin(0.31 * x + 0.2 * z) + 0.2 * np.cos(1.3 * x - 0.9 * z)


def scene(triangles: int, seed: int = 0) -> np.ndarray:
    """About ``triangles`` triangles in view space (camera at the origin looking down -Z,
    pitched 20 degrees down over the terrain)."""
    rng = np.random.default_rng(seed)
    n = max(2, int(np.sqrt(0.75 * triangles / 2)))
    s = np.linspace(-100, 100, n + 1)
    xx, zz = np.meshgrid(s, s)
    p = np.stack([xx, height(xx, zz), zz], -1)
    a, b, c, e = p[:-1, :-1], p[:-1, 1:], p[1:, 1:], p[1:, :-1]
    terrain = np.concatenate([np.stack([a, c, b], -2).reshape(-1, 3, 3), np.stack([a, e, c], -2).reshape(-1, 3, 3)])
    rock = sphere(ROCK_SUBDIVISIONS)
    rocks = max(1, (triangles - terrain.shape[0]) // rock.shape[0])
    centre = np.stack([rng.uniform(-95, 95, rocks), np.zeros(rocks), rng.uniform(-95, 95, rocks)], 1)
    centre[:, 1] = height(centre[:, 0], centre[:, 2])
    radii = rng.uniform(0.2, 1.5, (rocks, 1)) * rng.uniform(0.5, 1.5, (rocks, 3))
    angle = rng.uniform(0, 2 * np.pi, rocks)
    cos, sin = np.cos(angle), np.sin(angle)
    rotation = np.zeros((rocks, 3, 3))
    rotation[:, 0, 0], rotation[:, 0, 2], rotation[:, 1, 1] = cos, sin, 1
    rotation[:, 2, 0], rotation[:, 2, 2] = -sin, cos
    placed = np.einsum("kij,ktcj->ktci", rotation, rock[None] * radii[:, None, None, :]) + centre[:, None, None, :]
    world = np.concatenate([terrain, placed.reshape(-1, 3, 3)])
    # Camera at (0, 12, 110) in world space, pitched down 20 degrees: view = R^T (p - eye).
    eye = np.array([0.0, 12.0, 110.0])
    pitch = np.radians(-20.0)
    camera = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    return ((world - eye) @ camera).astype(np.float32)  # row vectors: (R^T v^T)^T = v R


def stadium(triangles: int) -> np.ndarray:
    """A dense model in a big room ("a teapot in a stadium"): a bumpy sphere of radius 1
    with about ``triangles`` triangles standing on the floor of a 400 x 100 x 400 room
    of 12 triangles, seen from 5 units away (view space, looking down -Z)."""
    subdivisions = max(1, int(round(np.log(max(triangles, 8) / 8) / np.log(4))))
    model = sphere(subdivisions)
    bumps = 1.0 + 0.12 * np.sin(7 * model[..., :1]) * np.sin(5 * model[..., 1:2]) * np.sin(6 * model[..., 2:])
    model = model * bumps + [0.0, 1.0, 0.0]
    lo, hi = np.array([-200.0, 0.0, -200.0]), np.array([200.0, 100.0, 200.0])
    corner = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    room = np.array([[corner[a], corner[b], corner[c]] for q in quads for a, b, c in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    world = np.concatenate([model, room])
    eye = np.array([0.0, 1.5, 5.0])
    return (world - eye).astype(np.float32)


SCENES = {"terrain": scene, "stadium": stadium}


def primary_rays():
    """Pixel-centre camera rays, 50 mm lens on a 36 mm sensor."""
    half_w = 18.0 / 50.0
    half_h = half_w * HEIGHT / WIDTH
    x = (np.arange(WIDTH) + 0.5) / WIDTH * 2 * half_w - half_w
    y = (np.arange(HEIGHT) + 0.5) / HEIGHT * 2 * half_h - half_h
    xx, yy = np.meshgrid(x, y)
    d = np.stack([xx, yy, -np.ones_like(xx)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.zeros_like(d, np.float32), d.astype(np.float32)


def ao_rays(vertices, origins, directions, t, triangle, hit, seed=1):
    """From each primary hit: a cosine-distributed direction about the geometric normal
    (turned to face the camera), origin stepped off the surface by a float32 margin."""
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(hit)
    tri = vertices[triangle[idx]].astype(np.float64)
    ng = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    d = directions[idx].astype(np.float64)
    ng[(ng * d).sum(1) > 0] *= -1
    p = origins[idx] + d * t[idx, None]
    # Malley: a uniform disk point lifted to the hemisphere (cosine-weighted).
    r, phi = np.sqrt(rng.uniform(size=idx.size)), rng.uniform(0, 2 * np.pi, idx.size)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0, 1 - r * r))], 1)
    helper = np.where(np.abs(ng[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    tu = np.cross(helper, ng)
    tu /= np.linalg.norm(tu, axis=1, keepdims=True)
    tv = np.cross(ng, tu)
    dirs = local[:, :1] * tu + local[:, 1:2] * tv + local[:, 2:] * ng
    offset = 1e-5 * (1.0 + np.abs(p).max(1, keepdims=True))  # well above float32 noise at |p| ~ 100
    return (p + ng * offset).astype(np.float32), dirs.astype(np.float32)


def embree_trace(scene, origins, directions, dists, occluded: bool, threads: int = 2):
    """Embree on the same rays, split over threads (embreex' loop releases the GIL)."""
    parts = np.array_split(np.arange(origins.shape[0]), threads)
    out = [None] * threads

    def work(k):
        sel = parts[k]
        o, d = np.ascontiguousarray(origins[sel]), np.ascontiguousarray(directions[sel])
        dist = np.ascontiguousarray(dists[sel]) if dists is not None else None
        if occluded:
            out[k] = {"occluded": scene.run(o, d, dists=dist, query="OCCLUDED") != -1}
        else:
            out[k] = scene.run(o, d, dists=dist, output=1)

    start, cpu = time.perf_counter(), time.process_time()
    workers = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    merged = {key: np.concatenate([part[key] for part in out]) for key in out[0]}
    return merged, seconds, cpu


def gpu_trace(textures, mode, origins, directions, tmin, tmax, any_hit, width=WIDTH):
    stats = {}
    o = np.ascontiguousarray(origins, np.float32)
    d = np.ascontiguousarray(directions, np.float32)
    n = o.shape[0]
    lo = np.broadcast_to(np.float32(tmin), (n,))
    hi = np.minimum(np.broadcast_to(np.float32(tmax), (n,)), np.float32(3.0e38))
    gl.finish()
    start, cpu = time.perf_counter(), time.process_time()
    if mode == "staged":
        hits = trace_staged(textures, o, d, lo, hi, any_hit, stats, width=width)
    else:
        hits = trace_rays(textures, o, d, lo, hi, any_hit, mode=mode, width=width)
    return hits, time.perf_counter() - start, time.process_time() - cpu, stats


def run_size(target, densities, modes, repeat, with_embree, embree_threads, scene_name="terrain", ray_width=WIDTH):
    rows = []
    vertices = SCENES[scene_name](target)
    tris = Triangles(vertices, np.zeros_like(vertices), np.zeros(vertices.shape[0], np.float32))
    print(f"\n== {scene_name}: {tris.count:,} triangles ==", flush=True)
    origins, directions = primary_rays()
    embree = None
    ao = None  # AO rays: made once per scene, from the first grid's primary hits
    embree_ao = None
    if with_embree:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        start = time.perf_counter()
        embree = rtcore_scene.EmbreeScene()
        TriangleMesh(embree, vertices)
        embree.run(origins[:1], directions[:1])  # Embree builds its BVH lazily on first use
        embree_build = time.perf_counter() - start
        reference, seconds, cpu = embree_trace(embree, origins, directions, None, False, embree_threads)
        e_primary = origins.shape[0] / seconds
        e_primary_cpu = origins.shape[0] / cpu
        print(f"embree: build {embree_build:.2f} s, primary {e_primary / 1e6:.2f} Mrays/s", flush=True)
    for density in densities:
        start = time.perf_counter()
        g = grid_build.build(tris, density, memory_limit_mb=16384)
        build_s = time.perf_counter() - start
        stats = g.statistics()
        textures = GridTextures.upload(g)
        print(f"grid lambda={density:g}: {stats['cells']} cells, {stats['references_per_triangle']} refs/tri, "
              f"build {build_s:.2f} s ({build_s / tris.count * 1e9:.0f} ns/tri), {stats['gpu_bytes'] / 2**20:.0f} MB",
              flush=True)
        row = {"scene": scene_name, "triangles": tris.count, "density": density, "grid": stats, "build_s": build_s,
               "build_ns_per_triangle": build_s / tris.count * 1e9, "modes": {}}
        primary_hits = None
        for mode in modes:
            result = {}
            for kind in ("primary", "ao"):
                if kind == "ao" and ao is None:
                    ao = ao_rays(vertices, origins, directions, primary_hits.t, primary_hits.triangle, primary_hits.hit)
                    if not primary_hits.hit.all():
                        print("  (not every camera ray hits: the AO rays lose their pixels' places in the layout)")
                o, d = (origins, directions) if kind == "primary" else ao
                times, cpus = [], []
                for _ in range(repeat):
                    hits, seconds, cpu, extra = gpu_trace(textures, mode, o, d, 0.0,
                                                          np.inf if kind == "primary" else AO_DISTANCE, kind == "ao",
                                                          ray_width)
                    times.append(seconds)
                    cpus.append(cpu)
                seconds, cpu = float(np.median(times)), float(np.median(cpus))
                if kind == "primary" and primary_hits is None:
                    primary_hits = hits
                result[kind] = {"rays": int(o.shape[0]), "seconds": seconds, "rays_per_s": o.shape[0] / seconds,
                                "cpu_seconds": cpu, "rays_per_cpu_s": o.shape[0] / cpu,
                                "hit_share": float(hits.hit.mean()), **extra}
                if kind == "ao":
                    result[kind].pop("unfinished", None)
                print(f"  {mode:7s} {kind:7s} {o.shape[0]:,} rays: {o.shape[0] / seconds / 1e6:.3f} Mrays/s "
                      f"({seconds:.2f} s, {cpu:.2f} CPU s){' ' + str(extra.get('iterations')) + ' rounds' if extra else ''}",
                      flush=True)
                result[kind].pop("unfinished", None)
                result[kind]["hits"] = hits
            row["modes"][mode] = result
        if embree is not None:
            if embree_ao is None:
                o, d = ao
                occ, seconds, cpu = embree_trace(embree, o, d, np.full(o.shape[0], AO_DISTANCE, np.float32), True,
                                                 embree_threads)
                embree_ao = (occ, o.shape[0] / seconds, o.shape[0] / cpu)
                print(f"embree: ao {o.shape[0] / seconds / 1e6:.2f} Mrays/s", flush=True)
            occ = embree_ao[0]
            row["embree"] = {"build_s": embree_build, "primary_rays_per_s": e_primary, "ao_rays_per_s": embree_ao[1],
                             "primary_rays_per_cpu_s": e_primary_cpu, "ao_rays_per_cpu_s": embree_ao[2]}
            mine = row["modes"][modes[0]]
            p = mine["primary"]["hits"]
            e_hit = reference["geomID"] != -1
            both = p.hit & e_hit
            same_tri = (p.triangle[both] == reference["primID"][both].astype(np.uint32)).mean() if both.any() else 1.0
            rel = np.abs(p.t[both] - reference["tfar"][both]) / np.maximum(reference["tfar"][both], 1e-30)
            row["agreement"] = {
                "primary_hit_or_miss": float((p.hit == e_hit).mean()),
                "primary_same_triangle": float(same_tri),
                "primary_t_rel_median": float(np.median(rel)) if rel.size else 0.0,
                "ao_occluded_or_not": float((mine["ao"]["hits"].hit == occ["occluded"]).mean()),
            }
            print(f"  agreement: {row['agreement']}", flush=True)
        for mode in modes:
            for kind in ("primary", "ao"):
                row["modes"][mode][kind].pop("hits")
        rows.append(row)
        textures.release()
    return rows


def markdown(rows) -> str:
    """One row per scene, λ and mode. Rays per second of wall time, and in brackets per
    second of this process' CPU time (all threads): on a shared machine the second is
    the steadier number."""
    lines = ["| scene | triangles | λ | cells | refs/tri | empty | build s | ns/tri | GPU MB | mode | primary Mrays/s | "
             "AO Mrays/s | rounds (primary / AO) | Embree build s | Embree primary | Embree AO | agree hit / tri / AO |",
             "|---|---:|---:|---|---:|---:|---:|---:|---:|---|---:|---:|---|---:|---:|---:|---|"]

    def rate(wall, cpu):
        return f"{wall / 1e6:.3f} ({cpu / 1e6:.3f})"

    for row in rows:
        g = row["grid"]
        e = row.get("embree")
        a = row.get("agreement")
        for mode, result in row["modes"].items():
            p, ao = result["primary"], result["ao"]
            rounds = f"{p['iterations']} / {ao['iterations']}" if "iterations" in p else "–"
            lines.append(
                f"| {row.get('scene', 'terrain')} | {row['triangles']:,} | {row['density']:g} | {'x'.join(map(str, g['cells']))} | "
                f"{g['references_per_triangle']:.2f} | {g['empty_leaf_share']:.0%} | {row['build_s']:.2f} | "
                f"{row['build_ns_per_triangle']:.0f} | {g['gpu_bytes'] / 2**20:.0f} | {mode} | "
                f"{rate(p['rays_per_s'], p['rays_per_cpu_s'])} | {rate(ao['rays_per_s'], ao['rays_per_cpu_s'])} | {rounds} | "
                + (f"{e['build_s']:.2f} | {rate(e['primary_rays_per_s'], e['primary_rays_per_cpu_s'])} | "
                   f"{rate(e['ao_rays_per_s'], e['ao_rays_per_cpu_s'])} | " if e else "– | – | – | ")
                + (f"{a['primary_hit_or_miss']:.5f} / {a['primary_same_triangle']:.5f} / {a['ao_occluded_or_not']:.5f} |"
                   if a else "– |"))
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="100000,1000000", help="triangle counts, comma-separated")
    parser.add_argument("--scenes", default="terrain", help=f"comma-separated, of: {', '.join(SCENES)}")
    parser.add_argument("--densities", default="2", help="grid cells per triangle (lambda), comma-separated")
    parser.add_argument("--modes", default="single,staged")
    parser.add_argument("--repeat", type=int, default=1, help="timed runs per measurement (median)")
    parser.add_argument("--no-embree", action="store_true")
    parser.add_argument("--embree-threads", type=int, default=2)
    parser.add_argument("--json", type=Path, default=ROOT / "build" / "bench" / "raytrace.json")
    parser.add_argument("--ray-width", type=int, default=WIDTH,
                        help="rays to a row of the ray textures (the image's width keeps its rows)")
    args = parser.parse_args(argv)
    modes = args.modes.split(",")
    with gl.current():  # GI Layers leaves no context current between calls: hold it for the run
        run(args, modes)


def run(args, modes):
    print(json.dumps(gl.renderer_info()), flush=True)
    rows = []
    for name in args.scenes.split(","):
        if name not in SCENES:
            raise SystemExit(f"bench_raytrace: unknown scene {name!r} (known: {', '.join(SCENES)})")
    for name in args.scenes.split(","):
        for size in (int(s) for s in args.sizes.split(",")):
            rows += run_size(size, [float(d) for d in args.densities.split(",")], modes, args.repeat,
                             not args.no_embree, args.embree_threads, name, args.ray_width)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    table = markdown(rows)
    renderer = gl.renderer_info()
    print("\n" + table + f"\n\npeak process memory: {peak_mb:,.0f} MB")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"renderer": renderer, "rows": rows, "peak_rss_mb": peak_mb,
                                     "argv": sys.argv[1:]}, indent=1, default=float))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
