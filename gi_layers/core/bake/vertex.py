"""The vertex bake: ray-traced AO per vertex (POINT) or per face corner (CORNER), for a
colour attribute, as a generator of progress fractions. Each value is the mean AO over
its neighbourhood's points (``sampling.neighbourhood_points``), traced in draws of up to
``POINTS_PER_DRAW`` points against the grid of the scene around the mesh.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from ..raytrace import grid as grid_build
from ..raytrace.ao import SurfaceSamples, trace_ao
from ..scene import SceneArrays
from .denoise_settings import check_denoise
from .errors import BakeError
from .mesh import BakeMesh
from .sampling import neighbourhood_points, trace_seed
from .steps import gl_steps, run
from .upload import BakeTextures, scene_grid
from .vertex_denoise import denoise_vertices

DOMAINS = ("POINT", "CORNER")  # colour attribute domains
POINT_TEXTURE_WIDTH = 1024
POINTS_PER_DRAW = 1 << 20


@dataclass
class VertexBakeResult:
    values: np.ndarray  # (V,) for POINT, (C,) for CORNER, float32
    domain: str
    report: dict = field(default_factory=dict)


def _check_request(domain: str, samples: int, points: int, distance: float, denoise: str,
                   denoise_iterations: int) -> None:
    """One-line refusals of a vertex bake's arguments, before anything is uploaded."""
    if domain not in DOMAINS:
        raise BakeError(f"domain must be one of {', '.join(DOMAINS)}, got {domain!r}")
    if samples < 1 or points < 1:
        raise BakeError(f"samples and points per vertex must be at least 1, got {samples} and {points}")
    if not (np.isfinite(distance) and distance > 0):
        raise BakeError(f"AO distance must be positive, got {distance}")
    check_denoise(denoise, denoise_iterations)


def _trace_points(textures: BakeTextures, grid, tri: np.ndarray, weights: np.ndarray, rays: int, distance: float,
                  seed: int, batch: int) -> Iterator[float]:
    """The AO at each point (triangle, barycentric weights), traced draw by draw: yields
    the share of the points done, returns their AO."""
    ao = np.zeros(tri.size, np.float64)
    for index, start in enumerate(range(0, tri.size, POINTS_PER_DRAW)):
        stop = min(tri.size, start + POINTS_PER_DRAW)
        n = stop - start
        width = min(POINT_TEXTURE_WIDTH, n)
        rows = -(-n // width)
        loc = np.zeros((rows * width, 4), np.float32)
        loc[:n, 0] = tri[start:stop].astype(np.uint32).view(np.float32)
        loc[:n, 1:3] = weights[start:stop, 1:3]
        loc[:n, 3] = 1.0
        with GLObjects() as scratch:
            loc_tex = scratch.texture((width, rows), 4, loc.tobytes())
            surfaces = SurfaceSamples.create(scratch, (width, rows))
            gl.fullscreen("bake/points.frag", surfaces.fbo, {"u_locator": loc_tex, "u_bake_vertices": textures.vertices,
                                                             "u_bake_normals": textures.normals})
            part = trace_ao(grid, surfaces.textures, (width, rows), rays, distance, trace_seed(seed, index), batch)
        ao[start:stop] = part.reshape(-1)[:n]
        yield stop / tri.size
    return ao


def _iter_bake_vertices(scene: SceneArrays, mesh: BakeMesh, samples: int, distance: float, domain: str = "POINT",
                        points: int = 16, seed: int = 0, density: float = grid_build.DEFAULT_DENSITY,
                        memory_mb: float = grid_build.DEFAULT_MEMORY_MB,
                        batch: int = 8, denoise: str = "off", denoise_iterations: int = 4) -> Iterator[float]:
    """Per-vertex (POINT) or per-corner (CORNER) AO as a generator of progress fractions;
    returns a ``VertexBakeResult``. ``samples`` rays per vertex in all, shared by its
    ``points`` neighbourhood points. ``denoise``: "fast" smooths the values along the
    mesh where its surface and the values agree (``vertex_denoise.smooth_vertices``)."""
    _check_request(domain, samples, points, distance, denoise, denoise_iterations)
    t0 = time.perf_counter()
    tri, weights, group, groups, corner_group = neighbourhood_points(mesh, domain, points, seed)
    rays = max(1, -(-samples // points))
    with GLObjects() as gpu:
        data = gpu.own(BakeTextures.upload([mesh]))
        t1 = time.perf_counter()
        grid, grid_stats = scene_grid(scene, [mesh], distance, density, memory_mb)
        gpu.own(grid)
        grid_seconds = time.perf_counter() - t1
        ao = yield from _trace_points(data, grid, tri, weights, rays, distance, seed, batch)
        sums = np.bincount(group, weights=ao, minlength=groups)
        counts = np.bincount(group, minlength=groups)
        per_group = np.divide(sums, counts, out=np.ones(groups), where=counts > 0)
        denoise_report = {"mode": denoise}
        if denoise != "off":
            t2 = time.perf_counter()
            per_group, denoise_report = denoise_vertices(mesh, domain, ao, group, groups, corner_group, per_group,
                                                         counts, denoise_iterations)
            denoise_report["seconds"] = time.perf_counter() - t2
        values = per_group if domain == "POINT" else per_group[corner_group]
        lonely = int(np.count_nonzero(counts == 0)) if domain == "POINT" else 0
        report = {
            "target": "vertex", "domain": domain, "object": mesh.name, "samples_per_vertex": rays * points,
            "points_per_vertex": points, "rays_per_point": rays, "distance": float(distance), "seed": seed,
            "values": int(values.size), "vertices_without_faces": lonely, "grid": grid_stats, "denoise": denoise_report,
            "grid_seconds": grid_seconds, "total_seconds": time.perf_counter() - t0,
        }
        return VertexBakeResult(values.astype(np.float32), domain, report)


def iter_bake_vertices(*args, **kwargs) -> Iterator[float]:
    """Vertex/corner bake as a generator of progress fractions; returns a
    ``VertexBakeResult`` (see ``_iter_bake_vertices`` for the arguments)."""
    return gl_steps(_iter_bake_vertices(*args, **kwargs))


def bake_vertices(scene: SceneArrays, mesh: BakeMesh, samples: int, distance: float,
                  progress: Callable[[float], object] | None = None, **options) -> VertexBakeResult:
    return run(iter_bake_vertices(scene, mesh, samples, distance, **options), progress)
