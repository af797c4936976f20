"""Run a request: scene arrays + layer names -> layer arrays and a timing report."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from . import denoise, gl
from .errors import GILayersError
from .graph import INPUTS, Frame, LayerSpec
from .params import validate
from .passes import GRAPH
from .scene import SceneArrays


@dataclass
class RenderResult:
    layers: dict[str, np.ndarray]  # name -> (H, W, C) float32, row 0 at the top
    specs: tuple[LayerSpec, ...]
    report: dict


def available_layers() -> dict[str, LayerSpec]:
    return dict(GRAPH.layer_specs)


def check_inputs(scene: SceneArrays, inputs: Mapping[str, np.ndarray], names: Sequence[str]) -> dict:
    """The caller's input images ``names`` as float32 (H, W, C), checked against the
    camera's output size and the channel counts of ``graph.INPUTS``."""
    w, h = scene.camera.output_size()
    checked = {}
    for name in names:
        spec = INPUTS[name]
        try:
            image = np.asarray(inputs[name], dtype=np.float32)
        except (TypeError, ValueError) as exc:
            raise GILayersError(f"input {name!r}: expected an image array, got {type(inputs[name]).__name__} ({exc})") from None
        channels = " or ".join(map(str, spec.channels))
        if image.ndim != 3 or image.shape[2] not in spec.channels:
            raise GILayersError(f"input {name!r}: expected (height, width, {channels}) values, got shape {image.shape}")
        if image.shape[:2] != (h, w):
            raise GILayersError(
                f"input {name!r} is {image.shape[1]}x{image.shape[0]} pixels but the camera renders "
                f"{w}x{h}: give an image of the output size (or set the resolution to match)"
            )
        checked[name] = np.ascontiguousarray(image)
    return checked


def render_layers(scene: SceneArrays, layers: Sequence[str], settings: dict | None = None,
                  inputs: Mapping[str, np.ndarray] | None = None) -> RenderResult:
    """Render ``layers`` of ``scene``, running only the passes they depend on.

    ``inputs`` are images the caller provides to passes that need them (``"color"``:
    (H, W, 3 or 4) float32 at the output size, row 0 at the top, for ``color_darkened``).
    Each pass is timed after ``glFinish``, so its seconds are GPU work done, not queued.
    """
    inputs = dict(inputs or {})
    plan = GRAPH.plan(list(layers), inputs)
    settings = validate(settings or {}, GRAPH.passes)
    denoise.check_settings(plan.passes + plan.optional, settings)
    scene.require_geometry()
    scene.require_images()
    used_inputs = check_inputs(scene, inputs, plan.inputs)
    started = time.perf_counter()
    frame = Frame(scene=scene, settings=settings, inputs=used_inputs,
                  requested=frozenset(spec.name for spec in plan.layers))
    runner = _Runner(frame)
    # Made current for this request and the previous context restored after: Blender
    # (its UI, its compositor) makes contexts of its own current on this thread too.
    with gl.current():
        try:
            for pass_class in plan.passes:
                runner.run(pass_class)
            outputs = {spec.name: frame.resources[spec.name] for spec in plan.layers}
        finally:
            frame.release()
        gl_info = gl.renderer_info()
    ran = {entry["name"] for entry in runner.timings}
    skipped = [*plan.skipped, *((p.name, "a pass that picks at run time did not pick it") for p in plan.optional
                                if p.name not in ran)]
    w, h = scene.camera.output_size()
    report = {
        "layers": {
            spec.name: {
                "channels": [f"{scene.view_layer}.{spec.exr_pass_in(scene.blender_version)}.{c}" for c in spec.channels],
                "description": spec.description,
            }
            for spec in plan.layers
        },
        "passes": runner.timings,
        "skipped": [{"name": name, "why": why} for name, why in skipped],
        "total_seconds": time.perf_counter() - started,
        "resolution": [w, h],
        "scene": {**scene.statistics(), **frame.notes},
        "gl": gl_info,
        "settings": {p.name: p.values(frame) for p in (*plan.passes, *plan.optional) if p.parameters and p.name in ran},
        "ao_distance": frame.ao_distance,
    }
    if frame.choices:
        report["choices"] = frame.choices
    if frame.warnings:
        report["warnings"] = list(frame.warnings.values())
    if used_inputs:
        report["inputs"] = {name: {"shape": list(image.shape)} for name, image in used_inputs.items()}
    return RenderResult(outputs, plan.layers, report)


class _Runner:
    """Runs passes for one frame, each at most once, and times them.

    A pass may ask for a resource while it runs (``frame.need``, for its ``may_need``):
    its producers run then, inside it, and each pass' ``seconds`` is its own work, the
    passes it ran that way excluded (they have their own entries), so the entries add
    up to the frame. Each is timed after ``glFinish``: GPU work done, not queued.
    """

    def __init__(self, frame: Frame):
        self.frame = frame
        self.timings: list[dict] = []
        self._ran: set = set()
        self._inner = [0.0]  # seconds of passes run inside the one running, per nesting level
        frame.need = self.need

    def run(self, pass_class) -> None:
        if pass_class in self._ran:
            return
        self._ran.add(pass_class)
        self._inner.append(0.0)
        t0 = time.perf_counter()
        try:
            pass_class().run(self.frame)
            gl.finish()
        finally:
            elapsed = time.perf_counter() - t0
            inner = self._inner.pop()
            self._inner[-1] += elapsed
        self.timings.append({"name": pass_class.name, "seconds": elapsed - inner})

    def need(self, resource: str):
        # What the asking pass queued so far is its own work: finished here, it is
        # timed in that pass, not in the first producer run below.
        gl.finish()
        for pass_class in GRAPH.producers(resource):
            self.run(pass_class)
        return self.frame.resources[resource]
