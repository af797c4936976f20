"""Benchmark: the tracer's cost against the instance count (instances x triangles each).

    source scripts/lib/env.sh && ensure_venv 5.3
    $VENV/bin/python scripts/bench_instancing.py --instances 1,100,1000,10000 --triangles 2048,32768,131072

A field of one rock mesh (a sphere of about ``triangles`` triangles with a bumpy
surface) scattered over a ground plane, each copy rotated and scaled at random,
seen by a 1920x1080 camera looking down over the field at 30 degrees; the field's
side grows with the square root of the instance count, so the rocks' spacing (and
what a pixel sees) stays alike. Rays as ``ao_rt`` traces them: one camera ray per
pixel (nearest hit), then one cosine-distributed AO ray per hit (any hit within an
AO distance of one rock radius).

Per configuration, with instancing ``on`` (each mesh kept once in object space) and,
where it fits the memory cap, ``off`` (every copy flattened): build seconds, the grids'
GPU bytes, the process' resident memory after the build, and primary and AO rays per
second of process CPU time. Results: a Markdown table on stdout and ``--json``.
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

from gi_layers.core import gl  # noqa: E402
from gi_layers.core.camera import Camera  # noqa: E402
from gi_layers.core.raytrace.gpu import GridTextures, trace_rays  # noqa: E402
from gi_layers.core.raytrace.grid import GridMemoryError  # noqa: E402
from gi_layers.core.raytrace.instances import build_scene_grid  # noqa: E402
from gi_layers.core.scene import VISIBLE_CAMERA, VISIBLE_SHADOW, SceneArrays, build_mesh  # noqa: E402
from gilayers_dev.rock_field import field_side, rock  # noqa: E402

WIDTH, HEIGHT = 1920, 1080


def mesh_of(name: str, tris: np.ndarray, normals: np.ndarray | None = None):
    corners = tris.reshape(-1, 3)
    n = corners.shape[0]
    return build_mesh(name, corners, np.arange(n), corners if normals is None else normals,
                      np.arange(n).reshape(-1, 3))


def field(instances: int, triangles: int, seed: int = 0) -> SceneArrays:
    rng = np.random.default_rng(seed)
    side = field_side(instances)
    # Camera above the field's near edge, looking down 30 degrees towards its middle.
    pitch = np.radians(-30.0)
    rotation = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    camera_world = np.eye(4)
    camera_world[:3, :3] = rotation
    camera_world[:3, 3] = [0.0, 0.3 * side + 4.0, 0.5 * side + 6.0]
    to_camera = np.linalg.inv(camera_world)
    placements = np.zeros((instances, 4, 4))
    for k in range(instances):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        placements[k, :3, :3] = q * rng.uniform(0.6, 1.4)
        placements[k, :3, 3] = [rng.uniform(-side / 2, side / 2), 0.3, rng.uniform(-side / 2, side / 2)]
        placements[k, 3, 3] = 1.0
    if instances == 1:
        placements[0, :3, 3] = [0.0, 0.3, 0.0]
    w = side
    ground = np.array([[[-w, 0, -w], [w, 0, w], [w, 0, -w]], [[-w, 0, -w], [-w, 0, w], [w, 0, w]]], np.float64)
    meshes = [mesh_of("rock", rock(triangles)), mesh_of("ground", ground, np.tile([0.0, 1.0, 0.0], (6, 1)))]
    matrices = np.concatenate([to_camera @ placements, [to_camera]])
    camera = Camera(resolution=(WIDTH, HEIGHT), lens_mm=35.0, sensor_width=36.0, clip_start=0.1,
                    clip_end=10 * side, camera_to_world=camera_world)
    return SceneArrays(camera, meshes, np.array([0] * instances + [1]), matrices)


def camera_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    left, right, bottom, top = camera.window_viewplane()
    x = left + (right - left) * (np.arange(WIDTH) + 0.5) / WIDTH
    y = bottom + (top - bottom) * (np.arange(HEIGHT) + 0.5) / HEIGHT
    xx, yy = np.meshgrid(x, y)
    d = np.stack([xx, yy, -np.ones_like(xx)], axis=-1).reshape(-1, 3)
    return np.zeros_like(d, np.float32), d.astype(np.float32)


def ao_rays(origins, directions, hits, seed=1):
    """From each primary hit, stepped back along the camera ray off the surface, a ray
    in a uniformly random direction of the hemisphere facing the camera: the cost of an
    AO ray without needing each hit's normal."""
    rng = np.random.default_rng(seed)
    found = hits.hit
    p = origins[found] + directions[found] * (hits.t[found, None] * (1 - 1e-4))
    d = rng.normal(size=p.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    back = (d * directions[found]).sum(axis=1) > 0
    d[back] = -d[back]
    return p.astype(np.float32), d.astype(np.float32)


def cpu_seconds(work):
    wall, cpu = time.perf_counter(), time.process_time()
    value = work()
    gl.finish()
    return value, time.process_time() - cpu, time.perf_counter() - wall


def resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def run_one(scene: SceneArrays, instancing: str) -> dict:
    row = {"instancing": instancing}
    (world, instances), cpu, wall = cpu_seconds(lambda: build_scene_grid(scene, instancing=instancing))
    row.update(build_s=round(wall, 3), resident_mb=round(resident_mb(), 1),
               triangles_stored=world.triangles.count + instances.unique_triangles,
               gpu_mb=round((world.statistics()["gpu_bytes"]
                             + sum(g.statistics()["gpu_bytes"] for g in instances.meshes)) / 2**20, 1))
    with gl.current():
        textures = GridTextures.upload(world, instances=instances)
        try:
            o, d = camera_rays(scene.camera)
            hits, cpu, wall = cpu_seconds(lambda: trace_rays(textures, o, d, 0.1, np.inf, visibility=VISIBLE_CAMERA))
            row.update(primary_mrays_per_cpu_s=round(o.shape[0] / cpu / 1e6, 3), primary_s=round(wall, 2),
                       hit_share=round(float(hits.hit.mean()), 3))
            ao_o, ao_d = ao_rays(o, d, hits)
            _, cpu, wall = cpu_seconds(lambda: trace_rays(textures, ao_o, ao_d, 0.0, 1.0, any_hit=True,
                                                          visibility=VISIBLE_SHADOW))
            row.update(ao_mrays_per_cpu_s=round(ao_o.shape[0] / cpu / 1e6, 3), ao_s=round(wall, 2))
        finally:
            textures.release()
    return row


def markdown(rows) -> str:
    head = ("| instances | triangles each | instancing | stored triangles | build s | GPU MB | resident MB "
            "| primary Mrays/CPU-s | AO Mrays/CPU-s | primary s | AO s |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['instances']:,} | {r['triangles']:,} | {r['instancing']} | {r['error']} |||||||")
            continue
        lines.append(f"| {r['instances']:,} | {r['triangles']:,} | {r['instancing']} | {r['triangles_stored']:,} "
                     f"| {r['build_s']} | {r['gpu_mb']} | {r['resident_mb']} | {r['primary_mrays_per_cpu_s']} "
                     f"| {r['ao_mrays_per_cpu_s']} | {r['primary_s']} | {r['ao_s']} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--instances", default="1,100,1000,10000")
    parser.add_argument("--triangles", default="2048,32768,131072", help="triangles per instance (rounded up to 8 * 4^k)")
    parser.add_argument("--flatten-limit", type=int, default=4_000_000,
                        help="also trace the flattened scene when it has at most this many triangles")
    parser.add_argument("--json", type=Path, default=ROOT / "build" / "bench" / "instancing.json")
    args = parser.parse_args(argv)
    gl.probe()
    rows = []
    for triangles in (int(x) for x in args.triangles.split(",")):
        for instances in (int(x) for x in args.instances.split(",")):
            scene = field(instances, triangles)
            per = scene.meshes[0].triangle_count
            modes = ["on"] + (["off"] if instances * per <= args.flatten_limit else [])
            for mode in modes:
                try:
                    row = run_one(scene, mode)
                except GridMemoryError as exc:
                    row = {"instancing": mode, "error": str(exc).split(":")[0]}
                rows.append({"instances": instances, "triangles": per, **row})
                print(json.dumps(rows[-1]), flush=True)
    print(markdown(rows))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"renderer": gl.renderer_info(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
