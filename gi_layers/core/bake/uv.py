"""The UV bake: ray-traced AO into a UV layout (an image), as a generator of progress
fractions, in steps over the tiles of the image (memory stays bounded at any size):

0. the layout (``uv_layout``): which triangles are drawn into which tile, and how far;
1. coverage (``coverage``), over all tiles: shared texels counted, a stacked or
   mirrored layout refused before any ray is traced;
2. and 3. per tile (``uv_tiles``): the locator, then the sub-texel passes' rays;
4. with ``denoise="fast"``, ``uv_denoise`` filters the whole image, then ``margin``
   fills the margin from the denoised texels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from ..denoise import mean_shift
from ..gl_objects import GLObjects
from ..raytrace import grid as grid_build
from ..scene import SceneArrays
from .coverage import measure_coverage
from .denoise_settings import check_denoise
from .errors import BakeError
from .guides import UVGuides
from .margin import fill_margin
from .mesh import BakeMesh
from .sampling import SubtexelPasses
from .steps import gl_steps, run
from .topology import uv_islands
from .upload import BakeTextures, scene_grid
from .uv_denoise import UVDenoiser
from .uv_layout import plan_layout
from .uv_tiles import UVTiles, locator_rules

MARGIN_TYPES = ("EXTEND", "ADJACENT_FACES")  # Blender's bake.margin_type values


@dataclass
class UVBakeResult:
    ao: np.ndarray  # (H, W) float32, row 0 at the *bottom* (v = 0, Blender's pixel order); 0 where nothing baked
    kind: np.ndarray  # (H, W) uint8: 0 nothing, 1 inside a UV triangle, 2 margin
    report: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # for the user: shared texels baked from one face

    def rgba(self) -> np.ndarray:
        """(H, W, 4) float32, row 0 at the bottom: AO in RGB, alpha 1 where baked."""
        alpha = (self.kind > 0).astype(np.float32)
        return np.stack([self.ao, self.ao, self.ao, alpha], axis=-1)


def _check_request(meshes: list[BakeMesh], size: tuple[int, int], samples: int, distance: float, margin: int,
                   margin_type: str, footprint: float, denoise: str, denoise_iterations: int) -> None:
    """One-line refusals of a UV bake's arguments, before anything is uploaded."""
    w, h = size
    if w < 1 or h < 1 or w > 16384 or h > 16384:
        raise BakeError(f"bake size must be 1..16384 texels per side, got {w}x{h}")
    if samples < 1:
        raise BakeError(f"samples must be at least 1, got {samples}")
    if margin < 0:
        raise BakeError(f"margin must be 0 or more texels, got {margin}")
    if not (0.0 <= footprint <= 1.0):
        raise BakeError(f"the sample footprint must be 0..1 texel wide, got {footprint}")
    if margin_type not in MARGIN_TYPES:
        raise BakeError(f"margin type must be one of {', '.join(MARGIN_TYPES)}, got {margin_type!r}")
    if not (np.isfinite(distance) and distance > 0):
        raise BakeError(f"AO distance must be positive, got {distance}")
    check_denoise(denoise, denoise_iterations)
    for m in meshes:
        if m.uv is None:
            raise BakeError(f"object {m.name!r} has no UV map: add one (UV > Unwrap) or bake to vertices")


def _denoised(tiles: UVTiles, textures: BakeTextures, meshes: list[BakeMesh], iterations: int,
              tile: int) -> Iterator[float]:
    """Step 4: the denoised AO (a generator of its progress fractions), its margin filled
    from the denoised texels; returns (AO, what the report's ``denoise`` adds to the mode)."""
    t0 = time.perf_counter()
    island, border_edges = uv_islands(textures.uv_texels, textures.adjacency, tiles.layout.area > 0)
    vertices = np.concatenate([m.triangles.vertices for m in meshes])
    denoiser = UVDenoiser(tiles.ao, tiles.kind, tiles.guides, textures, vertices, island, border_edges, iterations, tile)
    denoised = yield from denoiser.run()
    margin_counts = fill_margin(denoised, tiles.kind, tiles.guides, denoiser.texel_island, denoiser.triangle_island)
    return denoised, {"iterations": int(iterations),
                      "mean_shift": round(mean_shift(tiles.ao, denoised, tiles.kind == 1), 6),
                      **denoiser.report, **margin_counts, "seconds": time.perf_counter() - t0}


def _rescaled(steps: Iterator[float], done: float, total: float) -> Iterator[float]:
    """``steps``' fractions as the part of the progress bar after ``done`` of ``total``;
    returns what ``steps`` returns."""
    while True:
        try:
            fraction = next(steps)
        except StopIteration as finished:
            return finished.value
        yield (done + fraction * (total - done)) / total


def _iter_bake_uv(scene: SceneArrays, meshes: list[BakeMesh], size: tuple[int, int], samples: int, distance: float,
                 margin: int = 16, margin_type: str = "EXTEND", seed: int = 0, subpixel: int = 32, tile: int = 1024,
                 density: float = grid_build.DEFAULT_DENSITY, memory_mb: float = grid_build.DEFAULT_MEMORY_MB,
                 allow_overlap: bool = False, batch: int = 8, conservative: bool = True,
                 footprint: float = 1.0, denoise: str = "off", denoise_iterations: int = 4) -> Iterator[float]:
    """UV bake as a generator of progress fractions (for modal operators: one step per
    tile and pass); its return value (``StopIteration.value``) is the ``UVBakeResult``.
    ``scene`` and ``meshes`` are in the same bake frame. ``conservative``: bake every
    texel whose square meets a face, as Blender 5.3 does (False: texels whose centre a
    face covers, as Blender 4.5-5.2). ``footprint``: the width in texels of the square a
    texel's samples are spread over (1 as Blender 5.2+'s bake, 0.5 as 4.5-5.1's).
    ``denoise``: "fast" filters the island texels across seams and never across islands,
    then fills the margin from them (``uv_denoise``); "off" keeps the raw estimate."""
    w, h = (int(size[0]), int(size[1]))
    _check_request(meshes, (w, h), samples, distance, margin, margin_type, footprint, denoise, denoise_iterations)
    denoising = denoise != "off"
    tile_size = max(16, int(tile))
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    with GLObjects() as gpu:
        data = gpu.own(BakeTextures.upload(meshes, (w, h)))
        layout = plan_layout(data, meshes, (w, h), margin, tile_size)
        coverage = measure_coverage(layout, data)
        warnings = coverage.check(meshes, (w, h), allow_overlap)
        timings["coverage_seconds"] = time.perf_counter() - t0

        t1 = time.perf_counter()
        grid, grid_stats = scene_grid(scene, meshes, distance, density, memory_mb)
        gpu.own(grid)
        timings["grid_seconds"] = time.perf_counter() - t1

        passes = SubtexelPasses.of(samples, subpixel, footprint)
        tiles = UVTiles(layout, data, coverage, grid, passes, locator_rules(margin, margin_type, conservative),
                        distance, seed, batch, UVGuides.empty((w, h)) if denoising else None)
        # The denoiser's share of the progress bar, about its share of the time at few samples.
        total_work = tiles.steps * (1.0 + (4.0 / samples if denoising else 0.0))
        for done, _ in enumerate(tiles.bake(), 1):
            yield done / total_work
        ao, kind = tiles.ao, tiles.kind
        denoise_report = {"mode": denoise}
        if denoising:
            ao, details = yield from _rescaled(_denoised(tiles, data, meshes, denoise_iterations, tile_size),
                                               tiles.steps, total_work)
            denoise_report.update(details)
        ao[kind == 0] = 0.0
        timings["locate_seconds"] = tiles.locate_seconds
        timings["trace_seconds"] = tiles.trace_seconds
        timings["total_seconds"] = time.perf_counter() - t0
        report = {
            "target": "uv", "size": [w, h], "samples": samples, "subpixel_passes": passes.count,
            "distance": float(distance), "margin": margin, "margin_type": margin_type, "seed": seed, "tile": int(tile),
            "conservative": bool(conservative), "footprint": float(footprint),
            "objects": [m.name for m in meshes], "triangles": int(data.count),
            "zero_area_uv_triangles": layout.zero_area, "triangles_outside_uv_square": layout.outside,
            "border_triangles": int(np.count_nonzero(layout.border)),
            "texels_inside": int(np.count_nonzero(kind == 1)), "texels_margin": int(np.count_nonzero(kind == 2)),
            "overlapping_texels": coverage.overlapping, "shared_texels": coverage.report(meshes), "warnings": warnings,
            "grid": grid_stats, "denoise": denoise_report, **timings,
        }
        return UVBakeResult(ao, kind, report, warnings)


def iter_bake_uv(*args, **kwargs) -> Iterator[float]:
    """UV bake as a generator of progress fractions, one step per tile and sub-texel pass;
    returns a ``UVBakeResult`` (see ``_iter_bake_uv`` for the arguments)."""
    return gl_steps(_iter_bake_uv(*args, **kwargs))


def bake_uv(scene: SceneArrays, meshes: list[BakeMesh], size, samples: int, distance: float,
            progress: Callable[[float], object] | None = None, **options) -> UVBakeResult:
    return run(iter_bake_uv(scene, meshes, size, samples, distance, **options), progress)
