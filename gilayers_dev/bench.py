"""``gilayers bench``: every AO method against Cycles, error against time.

Why it exists: a method, a preset or a change to a shader is only better if it buys
lower error for its time, measured the same way on the same scenes. For each scene
(built in code, ``scenes.AO_SCENES``, or any .blend) this renders a high-sample Cycles
reference once (two seeds, cached in ``build/reference/``), then every AO layer the
pass graph offers (``ao_*``, so a new method joins by existing) at every preset, or at
a sweep of rays per pixel for ray-traced methods (``*_rt``), and Cycles' own AO pass at
1 ... 1024 samples as the peer. It reports:

* time: the median of repeated runs, per pass and for the whole frame, each pass timed
  after ``glFinish`` (GL work done, read-back included); extraction from Blender is
  timed on its own; Cycles: its render time;
* error against the reference over covered pixels away from silhouettes: MAE, bias,
  RMSE, the RMSE against the truth (the reference's own noise variance, measured from
  the difference of its two halves, subtracted: what lets peers near the reference's
  sample count be judged at all), the 99th percentile and the share off by > 0.1;
* scaling (``--scaling``, its axes chosen by ``--scaling-axes``): time against pixels,
  samples and triangles (10k ... 4M), and against instances (a field of one rock as
  collection instances, instances x triangles per rock) with the grids' GPU memory and
  the process' resident set, each with the fitted exponent, so a change in complexity
  shows as a change of slope (instances should cost next to nothing: an exponent near 0).

Everything expensive is cached and the run resumes where it stopped: references in
``build/reference/``, Cycles peers and every measured row under
``build/bench/cache/``, each keyed by what can change its numbers (``cycles_key``,
``rows_key``): a new Blender or a changed scene re-renders Cycles, a changed shader
re-measures the rows but reuses Cycles' images. Output in ``--out-dir``: ``bench.json`` (everything; ``--tables-from``
re-renders its tables), ``bench.md``, ``error_time.png`` (error against time, log time
axis, each method's Pareto front) and ``contact_sheet.png`` (AO and signed error maps).
``--publish`` copies them to ``docs/measurements/`` and replaces the README's table.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import math
import os
import platform
import re
import resource
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from gi_layers.blender import oidn, reference, scenes
from gi_layers.blender.extract import extract
from gi_layers.core import gl, output_files
from gi_layers.core.errors import GILayersError
from gi_layers.core.params import PRESET_NAMES
from gi_layers.core.passes import GRAPH
from gi_layers.core.preview import write_png
from gi_layers.core.render import render_layers

from . import ROOT, rock_field
from .bench_report import PEERS, markdown, plot, publish
from .compare import COVERED_BELOW, ao_errors, silhouettes, split_noise_mae
from .figures import error_colors, labelled_grid

REFERENCE_DIR = ROOT / "build" / "reference"
CACHE_DIR = ROOT / "build" / "bench" / "cache"
DEFAULT_PEERS = (1, 4, 16, 64, 256, 1024)
SHEET_PEER = 16  # the Cycles sample count shown on the contact sheet


# -- what is measured -----------------------------------------------------------------


def ao_methods() -> list[str]:
    """The AO methods of the pass graph: a new ``ao_*`` layer is benchmarked unasked.
    A layer that picks one of them at run time (``ao``, whose producer has ``may_need``)
    is none: its numbers are its pick's, and its EXR pass is named as Cycles' AO pass,
    which the references are read by."""
    return [name for name in GRAPH.layer_specs if name.startswith("ao_") and not GRAPH.producer[name].may_need]


def is_ray_traced(layer: str) -> bool:
    return layer.endswith("_rt") and "samples" in GRAPH.producer[layer].parameters


DENOISED_RAYS = (1, 2, 4, 8, 16)  # rays per pixel measured with the fast denoiser


def sweep(layer: str, max_rays: int = 256) -> list[tuple[str, dict]]:
    """(label, settings) of the points measured for ``layer``: its presets, or for a
    ray-traced method rays per pixel in powers of two, raw (its convergence is the
    point) and, where it has a denoiser, 1-16 rays denoised (``fast``)."""
    if is_ray_traced(layer):
        params = GRAPH.producer[layer].parameters
        param = params["samples"]
        lo = max(1, int(param.minimum or 1))
        hi = min(int(param.maximum or max_rays), max_rays)
        counts = [n for n in (2 ** k for k in range(0, 21)) if lo <= n <= hi]
        raw = {f"{layer}.denoise": "off"} if "denoise" in params else {}
        points = [(f"{n} ray{'s' if n > 1 else ''}", {f"{layer}.samples": n, **raw}) for n in counts]
        if "denoise" in params:
            points += [(f"{n} ray{'s' if n > 1 else ''} + fast", {f"{layer}.samples": n, f"{layer}.denoise": "fast"})
                       for n in DENOISED_RAYS if lo <= n <= hi]
        return points
    return [(name, {f"{layer}.preset": name}) for name in PRESET_NAMES]


def default_point(layer: str, points: list[tuple[str, dict]]) -> str:
    """The point a user gets without asking: medium, or the sweep point nearest the
    medium preset's ray count (and denoiser)."""
    labels = [label for label, _ in points]
    if "medium" in labels:
        return "medium"
    medium = GRAPH.producer[layer].presets.get("medium", {})
    if "samples" not in medium:
        return labels[len(labels) // 2]
    same_denoiser = [p for p in points if p[1].get(f"{layer}.denoise", "off") == medium.get("denoise", "off")] or points
    return min(same_denoiser, key=lambda p: abs(math.log(p[1][f"{layer}.samples"] / medium["samples"])))[0]


@dataclass
class Source:
    """A scene to measure: a built-in builder or a .blend file."""

    name: str
    blend: Path | None = None

    def scene_digest(self, root: Path | None = None) -> str:
        """What the scene is made of: the builders' file (for a .blend too: it sets the
        resolution), and for a .blend the file's bytes (not its name or time)."""
        parts = [files_digest(SCENE_FILES, root)]
        if self.blend is not None:
            st = self.blend.stat()
            parts.append(_file_sha1(str(self.blend.resolve()), st.st_size, st.st_mtime_ns))
        return _digest("scene", self.name, *parts)

    def load(self, resolution: tuple[int, int]):
        if self.blend is None:
            scene = scenes.build(self.name)
        else:
            bpy.ops.wm.open_mainfile(filepath=str(self.blend.resolve()))
            scene = bpy.context.scene
        scenes.set_resolution(scene, *resolution)
        return scene


def sources(names: list[str], blends: list[Path]) -> list[Source]:
    out = [Source(n) for n in names]
    for path in blends:
        if not path.is_file():
            raise GILayersError(f".blend file {path} does not exist")
        out.append(Source(path.stem, path))
    return out


# -- caches -----------------------------------------------------------------------------


# The files (relative to the repository; a folder: every file in it) each cache key
# digests: see ``cycles_key`` and ``rows_key`` for why these.
SCENE_FILES = ("gi_layers/blender/scenes.py",)  # the scene builders
# Cycles' settings, the stored format.
REFERENCE_FILES = ("gi_layers/blender/reference.py", "gi_layers/core/output_files.py")
REFERENCE_CODE = ("gilayers_dev/bench.py", ("Source", "cached_reference", "cached_peer"))  # renders, stores them
# Our images (the core, shaders, extraction) and how their errors are measured.
PIPELINE_FILES = ("gi_layers/core", "gi_layers/shaders", "gi_layers/blender/extract.py", "gilayers_dev/bench.py",
                  "gilayers_dev/compare.py")


def _digest(*parts) -> str:
    h = hashlib.sha1()
    for part in parts:
        h.update(str(part).encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


@functools.lru_cache(maxsize=None)
def _file_sha1(path: str, size: int, mtime_ns: int) -> str:
    """A file's content hash (a .blend can be large: hashed once per size and time)."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def files_digest(paths, root: Path | None = None) -> str:
    """Digest of files and of every file under folders (paths relative to ``root``,
    by default the repository's)."""
    root = root or ROOT
    h = hashlib.sha1()
    for rel in paths:
        base = root / rel
        if not base.exists():
            raise GILayersError(f"the bench's cache key needs {base}, which does not exist")
        files = sorted(p for p in base.rglob("*") if p.is_file()) if base.is_dir() else [base]
        for path in files:
            if "__pycache__" in path.parts:
                continue
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def definitions_digest(path: Path, names) -> str:
    """Digest of the source of the named top-level functions and classes of a file."""
    source = path.read_text()
    found = {node.name: ast.get_source_segment(source, node) for node in ast.parse(source).body
             if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name in names}
    missing = [n for n in names if n not in found]
    if missing:
        raise GILayersError(f"the bench's cache key reads {', '.join(missing)} from {path}, which defines none such")
    return _digest(*(found[n] for n in names))


def blender_build() -> str:
    """The Blender that renders Cycles' images: version and build hash."""
    build = bpy.app.build_hash
    return f"{bpy.app.version_string} {build.decode() if isinstance(build, bytes) else build}"


def cycles_key(source: Source, root: Path | None = None, blender: str | None = None) -> str:
    """Key of Cycles' images of ``source``: its references (``build/reference/``) and
    peers (``build/bench/cache/<scene>/cycles_*``). Their pixels are Cycles', so the key
    holds what Cycles renders and how: the Blender build (``blender_build``: version
    and build hash, Cycles ships inside it), the scene (``Source.scene_digest``: the
    builders' file, a .blend's bytes), the Cycles settings and the stored format
    (``REFERENCE_FILES``) and the bench's code that renders and stores them
    (``REFERENCE_CODE``, read from bench.py by name). Not our core, shaders or
    extraction: changing those must not re-render Cycles. The resolution and sample
    count are in the file names."""
    root = root or ROOT
    code_file, names = REFERENCE_CODE
    return _digest("cycles", blender or blender_build(), source.scene_digest(root),
                   files_digest(REFERENCE_FILES, root), definitions_digest(root / code_file, names))


def rows_key(source: Source, reference_samples: int, repeat: int, renderer: str, root: Path | None = None,
             blender: str | None = None) -> str:
    """Key of the measured rows of ``source`` (``build/bench/cache/<scene>/<layer>_<point>_*``).
    Their errors are against the reference, so its key (``cycles_key``: Blender, scene,
    Cycles settings) and sample count; their images come from every file of our
    pipeline (``PIPELINE_FILES``: core and shaders, the extraction, this bench, the error
    measures of ``compare``); their times from the GL renderer (vendor, renderer,
    version) and ``repeat`` (the median of how many runs). Anything else (the README, the docs, another scene) reuses them."""
    return _digest("rows", cycles_key(source, root, blender), reference_samples, repeat, renderer,
                   files_digest(PIPELINE_FILES, root))


def code_hash(root: Path | None = None) -> str:
    """Digest of the pipeline's files, recorded in a run's report."""
    return files_digest(PIPELINE_FILES, root)


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label)


def cached_reference(source: Source, scene, samples: int) -> tuple[dict, dict]:
    """Cycles' depth and AO as the mean of two ``samples``-spp renders with different
    seeds, and half their difference, whose mean square is the mean's own noise
    variance; rendered once per scene, size and sample count."""
    w, h = scene.render.resolution_x, scene.render.resolution_y
    path = REFERENCE_DIR / f"{source.name}_{w}x{h}_2x{samples}spp_{cycles_key(source)}.exr"
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        channels = output_files.read_channels(path)
        layers = {"depth": channels["ViewLayer.Depth.Z"], "ao": channels["ViewLayer.AO.V"],
                  "noise": channels["ViewLayer.AONoise.V"]}
        # The noise measure is ours, not Cycles': computed again from the images, so a
        # change to compare.py needs no new render.
        info = {**json.loads(meta.read_text()), "noise_mae": split_noise_mae(
            layers["ao"] + layers["noise"], layers["ao"] - layers["noise"], layers["depth"])}
        return layers, info
    first, report_a = reference.render_reference(scene, scene.view_layers[0], samples, seed=1)
    second, report_b = reference.render_reference(scene, scene.view_layers[0], samples, seed=2)
    depth, a, b = first["depth"][..., 0], first["ao"][..., 0], second["ao"][..., 0]
    info = {"samples": 2 * samples, "render_seconds": report_a["render_seconds"] + report_b["render_seconds"],
            "noise_mae": split_noise_mae(a, b, depth)}
    layers = {"depth": depth, "ao": (a + b) / 2, "noise": (a - b) / 2}
    REFERENCE_DIR.mkdir(parents=True, exist_ok=True)
    with output_files.atomic_paths(path, meta) as (tmp_exr, tmp_json):
        output_files.write_multilayer(tmp_exr, {"ViewLayer.Depth.Z": layers["depth"], "ViewLayer.AO.V": layers["ao"],
                                                "ViewLayer.AONoise.V": layers["noise"]})
        output_files.write_json(tmp_json, info)
    return layers, info


def cached_peer(source: Source, scene, samples: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Cycles' AO at ``samples`` spp (a seed of its own), its Normal pass (the guide
    Blender's Denoise node is given) and its render time."""
    w, h = scene.render.resolution_x, scene.render.resolution_y
    folder = CACHE_DIR / f"{source.name}_{w}x{h}"
    path = folder / f"cycles_{samples}spp_{cycles_key(source)}.exr"
    meta = path.with_suffix(".json")
    normal_channels = [f"ViewLayer.Normal.{c}" for c in "XYZ"]
    if path.exists() and meta.exists():
        channels = output_files.read_channels(path)
        return (channels["ViewLayer.AO.V"], np.stack([channels[c] for c in normal_channels], axis=-1),
                json.loads(meta.read_text())["render_seconds"])
    layers, report = reference.render_reference(scene, scene.view_layers[0], samples, seed=100 + samples)
    folder.mkdir(parents=True, exist_ok=True)
    with output_files.atomic_paths(path, meta) as (tmp_exr, tmp_json):
        output_files.write_multilayer(tmp_exr, {"ViewLayer.AO.V": layers["ao"][..., 0],
                                                **{c: layers["normal"][..., i] for i, c in enumerate(normal_channels)}})
        output_files.write_json(tmp_json, {"render_seconds": report["render_seconds"], "seed": report["seed"]})
    return layers["ao"][..., 0], layers["normal"], report["render_seconds"]


def oidn_peer(ao: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, float]:
    """Cycles' AO through Blender's Denoise node as a user would wire it: HDR, the
    Normal pass as normal guide and so a white albedo where a surface is (AO has no
    colour); returns the denoised AO and the node's time (measured, never cached)."""
    if not oidn.available(oidn.NODE):  # its probe is a render of its own: not the node's time
        raise GILayersError("this Blender's Denoise node does not denoise: run with --no-oidn-peers")
    t0 = time.perf_counter()
    out = oidn.denoise(ao[..., None].astype(np.float32), normal.astype(np.float32), hdr=True, via=oidn.NODE)
    return out[..., 0], time.perf_counter() - t0


# -- measuring --------------------------------------------------------------------------


_warm: set[str] = set()


def time_layer(arrays, layer: str, settings: dict, repeat: int) -> tuple[np.ndarray, dict, list[dict]]:
    """Render ``layer`` ``repeat`` times (after one untimed run per layer and process,
    which compiles its shaders); returns the last image, the median timings and each
    timed run's render report (what the scaling axes read the grid's statistics from)."""
    if layer not in _warm:
        render_layers(arrays, [layer], settings)
        _warm.add(layer)
    runs = [render_layers(arrays, [layer], settings) for _ in range(max(1, repeat))]
    per_pass = {p["name"]: statistics.median(next(q["seconds"] for q in r.report["passes"] if q["name"] == p["name"])
                                             for r in runs) for p in runs[0].report["passes"]}
    frame = statistics.median(sum(p["seconds"] for p in r.report["passes"]) for r in runs)
    own = GRAPH.producer[layer].name
    return runs[-1].layers[layer][..., 0], {"frame_s": frame, "ao_s": per_pass[own], "passes_s": per_pass,
                                           "runs": len(runs)}, [r.report for r in runs]


def error_image(ao: np.ndarray, ref: dict) -> np.ndarray:
    """Signed error where compared (covered, off silhouettes), NaN elsewhere."""
    depth = ref["depth"]
    mask = (depth < COVERED_BELOW) & ~silhouettes(depth)
    return np.where(mask, ao - ref["ao"], np.nan).astype(np.float32)


class Progress:
    """One line per measurement on stderr: count, what, result, elapsed time."""

    def __init__(self, total: int):
        self.total, self.done, self.started = total, 0, time.perf_counter()

    def step(self, what: str, result: str = "") -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.started
        print(f"[{self.done}/{self.total} {elapsed / 60:5.1f} min] {what}{': ' + result if result else ''}",
              file=sys.stderr, flush=True)


def bench_source(source: Source, args, methods: list[str], progress: Progress, renderer: str):
    """All rows of one scene, the scene's facts, and the contact sheet's tiles."""
    scene = source.load(args.resolution)
    w, h = args.resolution
    extraction = []
    for _ in range(max(1, min(args.repeat, 3))):
        t0 = time.perf_counter()
        arrays = extract(scene)
        extraction.append(time.perf_counter() - t0)
    ref, ref_info = cached_reference(source, scene, args.reference_samples)
    if ao_errors(ref["ao"], ref["ao"], ref["depth"])["pixels"] == 0:
        raise GILayersError(f"{source.name}: at {w}x{h} no pixel is covered and off silhouettes, so nothing can be "
                            "compared; use a larger --resolution")
    progress.step(f"{source.name} reference", f"{ref_info['samples']} spp, noise MAE {ref_info['noise_mae']:.4f}")
    rows, tiles = [], [("reference", np.repeat(ref["ao"][..., None], 3, -1))]
    folder = CACHE_DIR / f"{source.name}_{w}x{h}"
    folder.mkdir(parents=True, exist_ok=True)
    row_key = rows_key(source, args.reference_samples, args.repeat, renderer)
    for layer in methods:
        points = sweep(layer, args.max_rays)
        shown = default_point(layer, points)
        for label, settings in points:
            cache = folder / f"{layer}_{_safe(label)}_{row_key}.json"
            image = folder / f"{layer}_{_safe(label)}_{row_key}.exr"
            needs_image = label == shown
            if cache.exists() and not args.fresh and (not needs_image or image.exists()):
                row = json.loads(cache.read_text())
                ao = output_files.read_channels(image)["ViewLayer.AO.V"] if needs_image else None
            else:
                ao, timing, _ = time_layer(arrays, layer, settings, args.repeat)
                row = {"scene": source.name, "method": layer, "point": label, "settings": settings, **timing,
                       **ao_errors(ao, ref["ao"], ref["depth"], ref["noise"])}
                with output_files.atomic_paths(cache, *([image] if needs_image else [])) as tmp:
                    output_files.write_json(tmp[0], row)
                    if needs_image:
                        output_files.write_multilayer(tmp[1], {"ViewLayer.AO.V": ao})
            rows.append(row)
            if needs_image:
                tiles += [(f"{layer} {label}", np.repeat(ao[..., None], 3, -1)),
                          (f"{layer} error", error_colors(error_image(ao, ref)))]
            progress.step(f"{source.name} {layer} {label}",
                          f"MAE {row['mae']:.4f} bias {row['bias']:+.4f} frame {row['frame_s'] * 1e3:.1f} ms")
    for spp in args.peer_samples:
        ao, normal, seconds = cached_peer(source, scene, spp)
        row = {"scene": source.name, "method": "cycles", "point": f"{spp} spp", "frame_s": seconds, "ao_s": seconds,
               "passes_s": {"cycles": seconds}, "samples": spp, **ao_errors(ao, ref["ao"], ref["depth"], ref["noise"])}
        rows.append(row)
        if spp == SHEET_PEER:
            tiles += [(f"Cycles {spp} spp", np.repeat(ao[..., None], 3, -1)),
                      ("Cycles error", error_colors(error_image(ao, ref)))]
        progress.step(f"{source.name} cycles {spp} spp", f"MAE {row['mae']:.4f} {seconds:.1f} s")
        if args.oidn_peers:
            denoised, node_seconds = oidn_peer(ao, normal)
            row = {"scene": source.name, "method": PEERS[1], "point": f"{spp} spp",
                   "frame_s": seconds + node_seconds, "ao_s": seconds + node_seconds,
                   "passes_s": {"cycles": seconds, "denoise": node_seconds}, "samples": spp,
                   **ao_errors(denoised, ref["ao"], ref["depth"], ref["noise"])}
            rows.append(row)
            if spp == min(args.peer_samples):
                tiles += [(f"Cycles {spp} spp + OIDN", np.repeat(denoised[..., None], 3, -1)),
                          ("Cycles + OIDN error", error_colors(error_image(denoised, ref)))]
            progress.step(f"{source.name} cycles {spp} spp + oidn",
                          f"MAE {row['mae']:.4f} {seconds:.1f} + {node_seconds:.1f} s")
    info = {"scene": source.name, "blend": str(source.blend) if source.blend else None,
            "triangles": arrays.triangle_count, "ao_distance": arrays.ao_distance,
            "extraction_s": statistics.median(extraction), "reference_samples": ref_info["samples"],
            "reference_seconds": ref_info["render_seconds"], "reference_noise_mae": ref_info["noise_mae"]}
    return rows, info, tiles


# -- scaling ----------------------------------------------------------------------------


def count_parameter(layer: str) -> str | None:
    """The parameter that sets how many samples a method takes per pixel."""
    params = GRAPH.producer[layer].parameters
    return next((n for n in ("samples", "slices", "directions") if n in params), None)


def triangle_scene(triangles: int, resolution):
    """A displaced grid of about ``triangles`` triangles filling the frame, for the
    triangle axis: the same image at every count, only the mesh gets finer."""
    scene = scenes.empty_file()
    scenes._ao_world(scene, 0.5)
    scenes.set_resolution(scene, *resolution)
    n = max(2, int(round(math.sqrt(triangles / 2))))
    terrain = scenes.grid_mesh("Terrain", n, n, (6.0, 6.0), triangles=True,
                               height=lambda x, y: 0.4 * np.sin(2.1 * x) * np.cos(1.7 * y) + 0.15 * np.sin(7 * x + 3 * y))
    scenes.link(scene, "Terrain", terrain)
    scenes.add_camera(scene, (0.0, -5.0, 3.5), (0.0, 0.0, 0.0), lens=30)
    return scene


SCALING_AXES = ("pixels", "samples", "triangles", "instances")
SCENE_AXES = ("pixels", "samples")  # the axes measured on the first scene
PIXEL_FACTORS = (0.25, 0.5, 1.0)  # of the bench's width and height
SAMPLE_COUNTS = (1, 2, 4, 8, 16, 32)


def default_settings(methods: list[str], max_rays: int) -> dict[str, dict]:
    """Each method's settings at its default point: what every axis but its own holds."""
    return {m: dict(sweep(m, max_rays))[default_point(m, sweep(m, max_rays))] for m in methods}


def sample_counts(layer: str) -> list[int]:
    """The samples axis' counts ``layer`` accepts (none where it has no count parameter)."""
    name = count_parameter(layer)
    if name is None:
        return []
    param = GRAPH.producer[layer].parameters[name]
    return [n for n in SAMPLE_COUNTS if (param.minimum is None or n >= param.minimum)
            and (param.maximum is None or n <= param.maximum)]


def scaling_steps(args, methods: list[str]) -> int:
    """How many measurements ``bench_scaling`` makes (for the progress count)."""
    per_axis = {"pixels": len(PIXEL_FACTORS) * len(methods), "samples": sum(len(sample_counts(m)) for m in methods),
                "triangles": len(args.scaling_triangles) * len(methods),
                "instances": len(args.scaling_instances) * len(args.scaling_instance_triangles) * len(methods)}
    return sum(per_axis[a] for a in args.scaling_axes)


def _timed_row(axis: str, method: str, x: int, timing: dict) -> dict:
    """A scaling row's times: the frame, the method's own pass, the G-buffer and every
    pass (where a frame's time went when its slope changes)."""
    return {"axis": axis, "method": method, "x": x, "frame_s": timing["frame_s"], "ao_s": timing["ao_s"],
            "gbuffer_s": timing["passes_s"].get("gbuffer", 0.0), "passes_s": timing["passes_s"]}


def scaling_pixels(args, methods, defaults, first: Source, progress: Progress) -> list[dict]:
    """The first scene at a quarter, half and the whole of the bench's size."""
    rows = []
    w, h = args.resolution
    scene = first.load(args.resolution)
    for factor in PIXEL_FACTORS:
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        scenes.set_resolution(scene, *size)
        arrays = extract(scene)
        for m in methods:
            _, t, _ = time_layer(arrays, m, defaults[m], args.repeat)
            rows.append(_timed_row("pixels", m, size[0] * size[1], t))
            progress.step(f"scaling pixels {size[0]}x{size[1]} {m}", f"{t['ao_s'] * 1e3:.1f} ms")
    return rows


def scaling_samples(args, methods, defaults, first: Source, progress: Progress) -> list[dict]:
    """The first scene at the bench's size, each method at 1 ... 32 of its samples."""
    rows = []
    arrays = extract(first.load(args.resolution))
    for m in methods:
        name = count_parameter(m)
        for n in sample_counts(m):
            _, t, _ = time_layer(arrays, m, {**defaults[m], f"{m}.{name}": n}, args.repeat)
            rows.append(_timed_row(f"samples ({name})", m, n, t))
            progress.step(f"scaling {name}={n} {m}", f"{t['ao_s'] * 1e3:.1f} ms")
    return rows


def scaling_triangles(args, methods, defaults, first: Source, progress: Progress) -> list[dict]:
    """A displaced grid (``triangle_scene``) of each of ``--scaling-triangles``."""
    rows = []
    for count in args.scaling_triangles:
        scene = triangle_scene(count, args.resolution)
        t0 = time.perf_counter()
        arrays = extract(scene)
        extraction = time.perf_counter() - t0
        for m in methods:
            _, t, _ = time_layer(arrays, m, defaults[m], args.repeat)
            rows.append({**_timed_row("triangles", m, arrays.triangle_count, t), "extraction_s": extraction})
            progress.step(f"scaling {arrays.triangle_count:,} triangles {m}",
                          f"G-buffer {t['passes_s'].get('gbuffer', 0) * 1e3:.1f} ms, extraction {extraction * 1e3:.0f} ms")
    return rows


def process_memory_mb() -> dict:
    """The process' resident set now and at its peak, in MB: ``VmRSS`` and ``VmHWM`` of
    /proc/self/status, read together so the peak is never below now; where there is no
    /proc, ``ru_maxrss`` for both. Now is what a configuration holds after its render
    (the bpy scene, its arrays, the cached mesh grids, and what the allocator kept of
    earlier ones); the peak only grows over a run, so with counts ascending it marks
    the largest configuration so far."""
    status = Path("/proc/self/status")
    fields = {}
    if status.exists():
        fields = {k: int(v.split()[0]) / 2**10 for k, _, v in (x.partition(":") for x in status.read_text().splitlines())
                  if k in ("VmRSS", "VmHWM")}  # KiB
    if len(fields) < 2:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        fields["VmRSS"] = fields["VmHWM"] = peak / 2**20 if sys.platform == "darwin" else peak / 2**10  # bytes / KiB
    return {"rss_mb": round(fields["VmRSS"], 1), "peak_rss_mb": round(fields["VmHWM"], 1)}


def grid_facts(reports: list[dict]) -> dict:
    """What the timed runs' reports say of the ray-tracing grids: their GPU bytes (the
    world grid's and the instanced meshes' grids and records; None where no grid was
    built, a screen-space method's rasterised G-buffer), the mesh grids built and
    reused over the runs (built once, then reused while the mesh is unchanged) and how
    the G-buffer was made (rasterised, or traced when instances would swamp the
    rasteriser)."""
    grids = [r["scene"]["grid"] for r in reports if "grid" in r["scene"]]
    last = reports[-1]["scene"]
    gpu = (last["grid"]["gpu_bytes"] + last["grid"].get("instanced_gpu_bytes", 0)) if "grid" in last else None
    return {"grid_gpu_mb": None if gpu is None else round(gpu / 2**20, 2),
            "mesh_grids_built": sum(g.get("mesh_grids_built", 0) for g in grids) if grids else None,
            "mesh_grids_reused": sum(g.get("mesh_grids_reused", 0) for g in grids) if grids else None,
            "gbuffer_method": last.get("gbuffer", {}).get("method", "rasterised")}


def scaling_instances(args, methods, defaults, first: Source, progress: Progress) -> list[dict]:
    """A field of one rock placed as collection instances (``rock_field.build_field``),
    instances x triangles per rock, at the bench's size: time, the grids' GPU memory and
    the process' resident set, which should follow unique triangles and pixels, not
    instances."""
    rows = []
    for triangles in args.scaling_instance_triangles:
        for count in args.scaling_instances:
            scene = rock_field.build_field(count, triangles, args.resolution)
            t0 = time.perf_counter()
            arrays = extract(scene)
            extraction = time.perf_counter() - t0
            unique = sum(mesh.triangle_count for mesh in arrays.meshes)
            for m in methods:
                _, t, reports = time_layer(arrays, m, defaults[m], args.repeat)
                row = {**_timed_row("instances", m, count, t), "instances": count,
                       "triangles_each": rock_field.rock_triangles(triangles), "unique_triangles": unique,
                       "total_triangles": arrays.triangle_count, "extraction_s": extraction,
                       **grid_facts(reports), **process_memory_mb()}
                rows.append(row)
                gpu = "no grid" if row["grid_gpu_mb"] is None else f"grids {row['grid_gpu_mb']:.1f} MB"
                progress.step(f"scaling {count:,} instances x {row['triangles_each']:,} triangles {m}",
                              f"frame {t['frame_s'] * 1e3:.1f} ms, {gpu}, RSS {row['rss_mb']:.0f} MB")
    return rows


SCALING = {"pixels": scaling_pixels, "samples": scaling_samples, "triangles": scaling_triangles,
           "instances": scaling_instances}


def bench_scaling(args, methods: list[str], first: Source | None, progress: Progress) -> list[dict]:
    """Time against each of ``--scaling-axes``: pixels and samples per pixel (the first
    scene), triangles (a grid) and instances (a field of one rock); each at the methods'
    default points unless that is the axis."""
    defaults = default_settings(methods, args.max_rays)
    return [row for axis in args.scaling_axes for row in SCALING[axis](args, methods, defaults, first, progress)]


# -- what the run ran on ------------------------------------------------------------


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "system": platform.platform(), "gl": gl.renderer_info(),
            "blender": bpy.app.version_string, "python": platform.python_version()}


# -- entry point ------------------------------------------------------------------------


def _ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise GILayersError(f"{what}: expected comma-separated whole numbers, got {text!r}") from None
    if any(v < 1 for v in values):
        raise GILayersError(f"{what}: every value must be at least 1, got {text!r}")
    return values


def _axes(text: str | None) -> list[str]:
    """``--scaling-axes``: every axis unless named."""
    axes = list(SCALING_AXES) if text is None else [a for a in text.split(",") if a]
    unknown = [a for a in axes if a not in SCALING_AXES]
    if unknown:
        raise GILayersError(f"--scaling-axes: unknown axis {', '.join(unknown)}; available: {', '.join(SCALING_AXES)}")
    return axes


def checked_arguments(args) -> tuple[list[str], list[Source]]:
    """The methods and scenes to measure, with the list options parsed in ``args``.
    Without scenes only a scaling run of axes that build their own (triangles,
    instances) has anything to measure, and nothing to publish."""
    methods = args.methods.split(",") if args.methods else ao_methods()
    unknown = [m for m in methods if m not in ao_methods()]
    if unknown:
        raise GILayersError(f"unknown AO method(s) {', '.join(unknown)}; available: {', '.join(ao_methods())}")
    args.peer_samples = _ints(args.peer_samples, "--peer-samples")
    args.scaling_triangles = _ints(args.scaling_triangles, "--scaling-triangles")
    args.scaling_instances = _ints(args.scaling_instances, "--scaling-instances")
    args.scaling_instance_triangles = _ints(args.scaling_instance_triangles, "--scaling-instance-triangles")
    args.scaling_axes = _axes(args.scaling_axes) if args.scaling else []
    if args.reference_samples < 1 or args.repeat < 1:
        raise GILayersError("--reference-samples and --repeat must be at least 1")
    names = list(scenes.AO_SCENES) if args.scenes is None else [n for n in args.scenes.split(",") if n]
    for name in names:
        if name not in scenes.SCENES:
            raise GILayersError(f"unknown scene {name!r}; available: {', '.join(scenes.SCENES)}")
    todo = sources(names, args.blend)
    if not todo and (not args.scaling_axes or set(args.scaling_axes) & set(SCENE_AXES)):
        raise GILayersError("no scenes to measure: give --scenes or --blend (or --scaling with --scaling-axes "
                            "triangles,instances alone)")
    if not todo and args.publish:
        raise GILayersError("--publish needs scenes: a scaling run alone would replace the published tables")
    return methods, todo


def write_outputs(out_dir: Path, report: dict, sheet: list) -> list[str]:
    """bench.json and bench.md, and where scenes were measured the error-time plot and
    the contact sheet; returns the names written."""
    names = ["bench.json", "bench.md"] + (["error_time.png", "contact_sheet.png"] if report["rows"] else [])
    with output_files.atomic_paths(*(out_dir / n for n in names)) as tmp:
        output_files.write_json(tmp[0], report)
        Path(tmp[1]).write_text(markdown(report) + "\n")
        if report["rows"]:
            write_png(tmp[2], plot(report))
            write_png(tmp[3], labelled_grid(sheet, tile_width=min(320, report["resolution"][0]), title=(
                f"AO at each method's default and Cycles {SHEET_PEER} spp; error = method - reference "
                f"(red: too light, blue: too dark, full at 0.25; grey: not compared)")))
    return names


def main(args) -> int:
    methods, todo = checked_arguments(args)
    w, h = args.resolution
    out_dir = args.out_dir or ROOT / "build" / "bench" / f"{w}x{h}"
    out_dir.mkdir(parents=True, exist_ok=True)
    per_scene = 1 + sum(len(sweep(m, args.max_rays)) for m in methods) + len(args.peer_samples) * (
        2 if args.oidn_peers else 1)
    progress = Progress(per_scene * len(todo) + scaling_steps(args, methods))
    print(f"gilayers bench: {len(todo)} scene(s) at {w}x{h}, methods {', '.join(methods)}, Cycles peers "
          f"{', '.join(map(str, args.peer_samples))} spp, reference 2x{args.reference_samples} spp"
          + (f", scaling {', '.join(args.scaling_axes)}" if args.scaling_axes else ""), file=sys.stderr)
    code = code_hash()
    renderer = json.dumps(gl.renderer_info(), sort_keys=True)
    rows, infos, sheet = [], [], []
    for source in todo:
        scene_rows, info, tiles = bench_source(source, args, methods, progress, renderer)
        rows += scene_rows
        infos.append(info)
        sheet.append((source.name, tiles))
    scaling = bench_scaling(args, methods, todo[0] if todo else None, progress)
    command = "gilayers bench " + " ".join(sys.argv[sys.argv.index("bench") + 1:] if "bench" in sys.argv else [])
    report = {"command": command.strip(), "date": time.strftime("%Y-%m-%d"), "machine": machine(), "resolution": [w, h],
              "code": code, "rows": rows, "scenes": infos, "scaling": scaling,
              "seconds": time.perf_counter() - progress.started}
    written = write_outputs(out_dir, report, sheet)
    print(markdown(report))
    if args.publish:
        publish(report, out_dir)
    print(f"wrote {', '.join(written)} in {out_dir} in {report['seconds'] / 60:.1f} min", file=sys.stderr)
    return 0
