"""Scripting API: GI Layers for a frame range, from a script or a render farm.

``render_frames`` renders a view layer's layers for each frame into a folder: one
multilayer EXR (``ViewLayer.Pass.Channel``, what the compositor's Image node reads) and
one JSON report per frame, written together and atomically. It needs no UI::

    blender -b shot.blend --python-expr "import bpy; bpy.ops.gi_layers.render(frame_start=1, frame_end=48, directory='/farm/shot/gi')"

or, for the reports in Python::

    from gi_layers.blender import api          # the extension's package
    reports = api.render_frames(frames=range(1, 49), directory="/farm/shot/gi")

Layers and settings default to the view layer's panel settings (``view_layer.gi_layers``)
and can be given instead (``layers=["ao_gtao", "depth"]``, ``settings={"preset": "high"}``:
the CLI's ``--set`` keys). The scene is evaluated for rendering (``extract``), as
Cycles sees it.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import bpy

from ..core import output_files
from ..core.errors import GILayersError
from ..core.params import validate
from ..core.render import render_layers
from . import properties
from .extract import extract


class Cancelled(GILayersError):
    """The user (or ``should_cancel``) stopped a frame range; finished frames are kept."""


def output_directory(scene, view_layer, directory=None) -> Path:
    """The folder frames are written to: ``directory``, else the view layer's setting.

    ``//`` is the .blend's folder; an unsaved file has none, so its frames go to
    Blender's temporary folder rather than the working directory of whoever ran it.
    """
    raw = str(directory) if directory is not None else view_layer.gi_layers.output_directory
    if raw.startswith("//") and not bpy.data.filepath:
        path = Path(bpy.app.tempdir or "/tmp") / "gilayers" / raw[2:]
    else:
        path = Path(bpy.path.abspath(raw))
    return path


def frame_path(directory: Path, scene, view_layer, frame: int) -> Path:
    """``<folder>/<scene>_<view layer>_<frame>.exr``: one file per layer and frame, so
    view layers and scenes sharing a folder never overwrite each other."""
    stem = bpy.path.clean_name(f"{scene.name}_{view_layer.name}")
    return directory / f"{stem}_{frame:04d}.exr"


def resolve_request(view_layer, layers=None, settings=None) -> tuple[list[str], dict]:
    """The layers and core settings: the given ones (checked), else the panel's."""
    names, panel_settings = properties.request(view_layer.gi_layers, layers)
    if settings is None:
        return names, panel_settings
    from ..core.passes import GRAPH

    GRAPH.plan(names)  # unknown layers are refused before unknown settings, as in the CLI
    return names, validate(dict(settings), GRAPH.passes)


def write_frame(arrays, names, settings, path: Path, scene, view_layer, frame: int,
                extraction_seconds: float) -> dict:
    """Render ``names`` of ``arrays`` and write the frame's EXR and JSON report.

    The one place frames are written, for the API, the operators and the render
    integration alike. The arrays always come from a render-mode evaluation
    (``extract``), the geometry Cycles renders; the report says so
    (``"evaluation": "render"``).
    """
    result = render_layers(arrays, names, settings)
    report = {**result.report, "extraction_seconds": extraction_seconds, "frame": frame,
              "scene_name": scene.name, "view_layer": view_layer.name, "evaluation": "render",
              "exr": str(path)}
    channels = output_files.layer_channels(result.layers, result.specs, arrays.view_layer, arrays.blender_version)
    output_files.check_output_path(path)
    with output_files.atomic_paths(path, path.with_suffix(".json")) as (exr_tmp, json_tmp):
        output_files.write_multilayer(exr_tmp, channels,
                                      {"scene": scene.name, "view_layer": view_layer.name, "frame": frame})
        output_files.write_json(json_tmp, report)
    return report


def progress_line(done: int, total: int, frame: int, seconds: float) -> str:
    return f"GI Layers: frame {frame} ({done}/{total}) in {seconds:.2f} s"


@dataclass
class FrameJob:
    """A checked frame-range request: what ``render_frames`` and the modal operator
    step through, one ``render(frame)`` at a time."""

    scene: object
    view_layer: object
    frames: list[int]
    folder: Path
    names: list[str]
    settings: dict

    def render(self, frame: int) -> dict:
        """One frame, evaluated for rendering (outside a render), written to the folder."""
        self.scene.frame_set(frame)
        t0 = time.perf_counter()
        arrays = extract(self.scene, self.view_layer)
        path = frame_path(self.folder, self.scene, self.view_layer, frame)
        return write_frame(arrays, self.names, self.settings, path, self.scene, self.view_layer, frame,
                           time.perf_counter() - t0)


def prepare(scene=None, view_layer=None, frames: Iterable[int] | None = None, directory=None,
            layers=None, settings=None) -> FrameJob:
    """Check a request before any frame: layer names and settings, the folder
    (created if missing, refused if it cannot be). Defaults: the context's scene and
    view layer, the current frame, the view layer's folder and panel settings."""
    scene = scene or bpy.context.scene
    if view_layer is None:
        view_layer = bpy.context.view_layer if scene == bpy.context.scene else scene.view_layers[0]
    frames = [scene.frame_current] if frames is None else [int(f) for f in frames]
    if not frames:
        raise GILayersError("no frames to render")
    names, checked = resolve_request(view_layer, layers, settings)
    folder = output_directory(scene, view_layer, directory)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GILayersError(f"cannot create output folder {folder}: {exc}") from None
    output_files.check_output_path(frame_path(folder, scene, view_layer, frames[0]))  # writable, before any work
    return FrameJob(scene, view_layer, frames, folder, names, checked)


def render_frames(scene=None, view_layer=None, frames: Iterable[int] | None = None, directory=None,
                  layers=None, settings=None, progress: Callable[[int, int, int, dict], None] | None = None,
                  should_cancel: Callable[[], bool] | None = None) -> list[dict]:
    """Render the layers of each of ``frames`` (default: the current frame) into
    ``directory`` (default: the view layer's folder); returns the frames' reports.

    The request is checked first (``prepare``). ``progress(done, total, frame,
    report)`` is called after each frame (default: a console line), ``should_cancel()``
    before each; cancelling raises ``Cancelled``, keeping the frames already written.
    The scene is left at the frame it was at.
    """
    job = prepare(scene, view_layer, frames, directory, layers, settings)
    progress = progress or _print_progress
    original = (job.scene.frame_current, job.scene.frame_subframe)
    reports = []
    try:
        for done, frame in enumerate(job.frames, 1):
            if should_cancel is not None and should_cancel():
                raise Cancelled(f"cancelled after {done - 1} of {len(job.frames)} frames")
            reports.append(job.render(frame))
            progress(done, len(job.frames), frame, reports[-1])
    finally:
        job.scene.frame_set(original[0], subframe=original[1])
    return reports


def _print_progress(done: int, total: int, frame: int, report: dict) -> None:
    seconds = report["total_seconds"] + report["extraction_seconds"]
    print(progress_line(done, total, frame, seconds), file=sys.stdout, flush=True)
    for line in warning_lines(report):
        print(f"GI Layers: warning: {line}", file=sys.stderr, flush=True)


def warning_lines(report: dict) -> list[str]:
    """The frame's warnings (the report's ``warnings``: e.g. screen-space AO that cannot
    see most of its hemisphere), each naming the frame."""
    return [f"frame {report['frame']}: {line}" for line in report.get("warnings", ())]
