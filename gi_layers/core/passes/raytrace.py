"""Ray-traced passes: the grid, the surfaces camera rays see, and ``ao_rt``.

``grid`` is built only when a requested layer traces rays (the pass graph sees to
that) and only over what those rays can reach: each ray layer registers a *reach*
(``RAY_REACH``) that turns the box of visible points into the box its rays can touch
(AO: the visible points grown by the AO distance), and the grid covers their union.
Geometry outside it is never flattened or uploaded.

``ao_rt`` is the project's ground truth: Cycles' AO pass, computed the way Cycles
computes it (see ``raytrace/ao.frag`` and ``common/terminator.glsl``), so at high sample
counts it agrees with a Cycles reference within their joint noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import denoise, gl
from ..graph import Frame, Pass
from ..params import Param, PassSettings
from ..raytrace import drawn
from ..raytrace import grid as grid_build
from ..raytrace.ao import SurfaceSamples, trace_ao
from ..raytrace.gpu import GridTextures
from ..raytrace.instances import INSTANCING_CHOICES, build_scene_grid
from ..readback import gbuffer_pixels, place_in_output, texture_rows
from .ao_common import ao_layer_spec, camera_uniforms

Box = tuple[np.ndarray, np.ndarray]
# layer name -> (frame, box of visible points) -> box its rays can reach, or None: anywhere
RAY_REACH: dict[str, Callable[[Frame, Box], Box | None]] = {}


def visible_box(frame: Frame) -> Box | None:
    """View-space bounds of the points the G-buffer sees (None: it sees nothing)."""
    depth = gbuffer_pixels(frame, "depth")[..., 0][::-1]  # GL row order, as view_position
    covered = depth > 0
    if not covered.any():
        return None
    camera = frame.scene.camera
    h, w = depth.shape
    left, right, bottom, top = camera.window_viewplane()
    x = left + (right - left) * (np.arange(w) + 0.5) / w
    y = bottom + (top - bottom) * (np.arange(h) + 0.5) / h
    z = depth[covered].astype(np.float64)
    rows, cols = np.nonzero(covered)
    if camera.projection == "ORTHO":
        px, py = x[cols], y[rows]
    else:
        px, py = x[cols] * z, y[rows] * z
    points = np.stack([px, py, -z], axis=1)
    lo, hi = points.min(axis=0), points.max(axis=0)
    # Pixel centres miss the last half pixel of an object: grow by a pixel's footprint.
    footprint = max((right - left) / w, (top - bottom) / h) * (1.0 if camera.projection == "ORTHO" else float(z.max()))
    return lo - footprint, hi + footprint


def reach_of_ao(frame: Frame, visible: Box) -> Box:
    r = frame.ao_distance
    return visible[0] - r, visible[1] + r


# Every ray pass's seed: its samples are scrambled per pixel and seed (common/sampling.glsl).
RAY_SEED = Param(0, 0, 2**31 - 1, "decorrelates renders: the same seed gives the same noise")


@dataclass(frozen=True)
class RaySettings(denoise.DenoiseSettings):
    """What a ray-traced layer is sampled and denoised with."""

    samples: int
    batch: int
    seed: int


def denoised(frame: Frame, name: str, settings: denoise.DenoiseSettings, image: np.ndarray,
             limits: tuple[float, float], luminance_stops: tuple[float, ...] = denoise.LUMINANCE_STOPS) -> np.ndarray:
    """A ray-traced layer's (H, W, C) estimate in GL row order, denoised as its
    ``denoise`` setting asks, guided by the surfaces the camera rays hit, and clipped to
    the layer's ``limits``; the report gets the mode (with the fast denoiser's levels, or
    the way the host ran the quality one: ``via``) and how far denoising moved the
    layer's mean (``denoise.mean_shift``, of the clipped layer)."""
    mode = settings.denoise
    notes = frame.notes.setdefault("denoise", {})
    if mode == "off":
        notes[name] = {"mode": "off"}
        return np.clip(image, *limits)
    surfaces: SurfaceSamples = frame.resources["surfaces"]
    covered = surfaces.covered()
    if mode == "fast":
        out = denoise.atrous(image, surfaces.textures, denoise.camera_footprint(frame.scene.camera, surfaces.size),
                             settings.denoise_iterations, luminance_stops)
        how = {"iterations": settings.denoise_iterations}
    else:
        normal = texture_rows(surfaces.textures["u_surface_normal"], 4)[..., :3]
        out, via = denoise.quality(image, np.where(covered[..., None], normal, 0.0).astype(np.float32))
        how = {"via": via}
    raw = np.clip(image, *limits)
    out = np.where(covered[..., None], np.clip(out, *limits), raw).astype(np.float32)
    notes[name] = {"mode": mode, **how, "mean_shift": round(denoise.mean_shift(raw, out, covered), 6)}
    return out


@dataclass(frozen=True)
class GridSettings(PassSettings):
    density: float
    memory_mb: float
    instancing: str


class GridPass(Pass):
    name = "grid"
    needs = ("gbuffer",)
    makes = ("grid",)
    parameters = {
        "density": Param(grid_build.DEFAULT_DENSITY, 0.01, 64.0, "leaf cells per triangle in each top cell (the resolution heuristic's lambda)"),
        "memory_mb": Param(grid_build.DEFAULT_MEMORY_MB, 16.0, 1.0e6, "refuse to build a grid needing more memory than this (MB)"),
        "instancing": Param("auto", doc="meshes kept once in object space, their grids reused across frames (auto: "
                            "meshes placed many times where that saves enough triangles, and large meshes placed "
                            "once; on: also every mesh placed more than once; off: all copies flattened)",
                            choices=INSTANCING_CHOICES),
    }
    Settings = GridSettings

    def run(self, frame: Frame) -> None:
        if "scene_grid" in frame.resources:  # the traced G-buffer's, over the whole scene
            frame.resources["grid"] = frame.resources["scene_grid"]
            return
        settings = self.settings(frame)
        visible = visible_box(frame)
        box = None
        if visible is not None:
            reaches = [RAY_REACH[name](frame, visible) for name in frame.requested if name in RAY_REACH]
            if reaches and all(r is not None for r in reaches):
                box = (np.min([r[0] for r in reaches], axis=0), np.max([r[1] for r in reaches], axis=0))
        grid, instances = build_scene_grid(frame.scene, box, settings.density, settings.memory_mb, settings.instancing)
        frame.notes["grid"] = {**grid.statistics(), **instances.statistics()}
        frame.resources["grid"] = frame.gpu.own(GridTextures.upload(grid, with_normals=True, instances=instances))


class SurfacesPass(Pass):
    """What each pixel's camera ray hits, as surface samples (``raytrace/surfaces.glsl``)."""

    name = "surfaces"
    needs = ("grid", "gbuffer")
    makes = ("surfaces",)

    def run(self, frame: Frame) -> None:
        if "traced_surfaces" in frame.resources:  # the traced G-buffer hit them already
            frame.resources["surfaces"] = frame.resources["traced_surfaces"]
            frame.notes["surfaces"] = "from the traced G-buffer"
            return
        camera = frame.scene.camera
        size = frame.resources["gbuffer"].size
        grid = frame.resources["grid"]
        surfaces = frame.resources["surfaces"] = SurfaceSamples.create(frame.gpu, size, camera_hits=True)
        gbuffer = frame.resources["gbuffer"]
        drawn_tables, all_named = drawn.upload(frame.gpu, frame.scene, grid)
        if not all_named:
            frame.notes["surfaces"] = "flattened copies' camera rays walk the grid (their drawn-triangle table is too large)"
        gl.fullscreen(
            "raytrace/surfaces.frag", surfaces.fbo,
            {**grid.textures(), "u_raster_depth": gbuffer.depth, "u_drawn": gbuffer.drawn, **drawn_tables},
            {**grid.uniforms(), **camera_uniforms(frame, size),
             "u_clip": (float(camera.clip_start), float(camera.clip_end))},
        )


class AORTPass(Pass):
    """Unbiased with ``denoise=off``: the reference the other methods are measured
    against. The denoised presets trade a small, reported bias at creases and contact
    shadows for far less noise per ray (``core/denoise.py``)."""

    name = "ao_rt"
    needs = ("surfaces", "grid")
    makes = ("ao_rt",)
    layers = (ao_layer_spec("ao_rt", "ray-traced AO through the two-level grid, as Cycles' AO pass computes it; 0 for background"),)
    parameters = {
        "samples": Param(16, 1, 65536, "rays per pixel"),
        "batch": Param(8, 1, 256, "rays per pixel per draw (long draws can trip GPU watchdogs)"),
        "seed": RAY_SEED,
        **denoise.DENOISE_PARAMETERS,
    }
    Settings = RaySettings
    presets = {
        "low": {"samples": 2, "denoise": "fast"},
        "medium": {"samples": 4, "denoise": "fast"},
        "high": {"samples": 64, "denoise": "off"},
        "ultra": {"samples": 256, "denoise": "off"},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        surfaces = frame.resources["surfaces"]
        raw = trace_ao(frame.resources["grid"], surfaces.textures, surfaces.size, settings.samples,
                       frame.ao_distance, settings.seed, settings.batch)
        ao = denoised(frame, "ao_rt", settings, raw[..., None], (0.0, 1.0))
        frame.resources["ao_rt"] = place_in_output(frame, ao[::-1], 0.0)


RAY_REACH["ao_rt"] = reach_of_ao
