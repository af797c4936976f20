"""Cycles' own Depth, Normal and AO passes: the reference every layer is checked against.

Settings remove everything that would make Cycles' pixels differ from a point sample at
the pixel centre: CPU, fixed sample count (no adaptive sampling), no denoising, the
smallest pixel filter, no motion blur. Passes are read back from a multilayer EXR (the
Viewer node never runs in background mode) and renamed to GI Layers' layer names, so a
reference file and a render file compare channel for channel.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

from ..core import output_files
from ..core.errors import GILayersError
from ..core.graph import LayerSpec
from ..core.passes import GRAPH
from ..core.passes.diffuse import DIFFUSE_SPECS

AO_SPEC = LayerSpec("ao", "AO", ("V",), "Cycles' Ambient Occlusion pass (one channel)")
REFERENCE_SPECS = (GRAPH.layer_specs["depth"], GRAPH.layer_specs["normal"], AO_SPEC)
SMALLEST_FILTER_WIDTH = 0.01  # pixels; Cycles' minimum


def configure_cycles(scene, view_layer, samples: int, ao_distance: float | None, seed: int = 0) -> None:
    if samples < 1:
        raise GILayersError(f"--samples must be at least 1, got {samples}")
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples = samples
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.filter_width = SMALLEST_FILTER_WIDTH
    cycles.seed = seed  # a reference and a peer render compared with it need different seeds
    # The passes come from the first hit (AO traces its own rays there): no bounces
    # are needed, and none makes high sample counts affordable.
    cycles.max_bounces = 0
    cycles.caustics_reflective = cycles.caustics_refractive = False
    scene.render.use_motion_blur = False
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    view_layer.use_pass_z = True
    view_layer.use_pass_normal = True
    view_layer.use_pass_ambient_occlusion = True
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    if ao_distance is not None:
        if not ao_distance > 0:
            raise GILayersError(f"AO distance must be positive, got {ao_distance}")
        scene.world.light_settings.distance = ao_distance
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):  # Blender 5.x chooses formats per media type
        settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"


def _find(channels: dict, view_layer: str, pass_names: tuple[str, ...], suffix: str) -> np.ndarray:
    for pass_name in pass_names:
        name = f"{view_layer}.{pass_name}.{suffix}"
        if name in channels:
            return channels[name]
    raise GILayersError(f"Cycles' output lacks {pass_names[0]}.{suffix}; it has {sorted(channels)}")


def render_channels(scene, view_layer) -> tuple[dict, float]:
    """One Cycles render of the configured passes, read back from its multilayer EXR
    (the Viewer node never runs in the background): (channels, render seconds)."""
    with tempfile.TemporaryDirectory(prefix="gilayers-cycles-") as tmp:
        path = Path(tmp) / "cycles.exr"
        scene.render.filepath = str(path)
        started = time.perf_counter()
        bpy.ops.render.render(write_still=True, scene=scene.name, layer=view_layer.name)
        seconds = time.perf_counter() - started
        if not path.exists():
            raise GILayersError("Cycles wrote no image")
        return output_files.read_channels(path), seconds


def render_reference(scene, view_layer, samples: int, ao_distance: float | None = None, seed: int = 0) -> tuple[dict, dict]:
    """Render Cycles' passes; returns (layers by GI Layers name, report)."""
    configure_cycles(scene, view_layer, samples, ao_distance, seed)
    channels, seconds = render_channels(scene, view_layer)
    vl = view_layer.name
    layers = {
        "depth": _find(channels, vl, ("Depth",), "Z")[..., None],
        "normal": np.stack([_find(channels, vl, ("Normal",), c) for c in "XYZ"], axis=-1),
        "ao": _find(channels, vl, ("AO", "Ambient Occlusion"), "R")[..., None],
    }
    report = {
        "engine": "CYCLES",
        "samples": samples,
        "seed": seed,
        "ao_distance": scene.world.light_settings.distance,
        "render_seconds": seconds,
        "resolution": [layers["depth"].shape[1], layers["depth"].shape[0]],
        "blender": bpy.app.version_string,
    }
    return layers, report


# -- shadow_rt's reference: Cycles' Diffuse Direct with and without shadows -------------


def render_shadow_reference(scene, view_layer, samples: int, seed: int = 0) -> tuple[np.ndarray, dict]:
    """Cycles' shadow fraction per pixel, as ``shadow_rt`` defines it: the Diffuse Direct
    pass (every surface a white diffuse, no bounces, a black world) with the
    shadow-casting lights casting, divided by the same with their shadows off; lights
    that cast no shadow are left out of both, as the layer leaves them out. Light MIS is
    off so that, with no bounces, next-event estimation carries all the direct light.
    Returns ((H, W) float32 with 1 where no light reaches and 0 for background, report).
    The scene is changed (materials, lights, world): use a throwaway scene."""
    configure_cycles(scene, view_layer, samples, None, seed)
    view_layer.use_pass_diffuse_direct = True
    white = bpy.data.materials.new("GILayersWhiteDiffuse")
    white.use_nodes = True
    nodes = white.node_tree.nodes
    nodes.clear()
    diffuse, output = nodes.new("ShaderNodeBsdfDiffuse"), nodes.new("ShaderNodeOutputMaterial")
    diffuse.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    white.node_tree.links.new(diffuse.outputs[0], output.inputs["Surface"])
    view_layer.material_override = white
    scene.world.color = (0.0, 0.0, 0.0)
    if scene.world.node_tree is not None:
        for node in scene.world.node_tree.nodes:
            if node.type == "BACKGROUND":
                node.inputs["Strength"].default_value = 0.0
    lights = [ob.data for ob in scene.objects if ob.type == "LIGHT"]
    casting = [light for light in lights if light.use_shadow]
    for light in lights:
        light.cycles.use_multiple_importance_sampling = False
        if not light.use_shadow:
            light.energy = 0.0
    passes = []
    for shadows in (True, False):
        for light in casting:
            light.use_shadow = shadows
        scene.cycles.seed = seed + (0 if shadows else 7919)
        passes.append(_render_diffuse_direct(scene, view_layer))
    for light in casting:
        light.use_shadow = True
    (lit, depth), (unshadowed, _) = passes
    y = lambda rgb: rgb @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    num, den = y(lit), y(unshadowed)
    fraction = np.divide(num, den, out=np.ones_like(den), where=den > 0)
    fraction = np.where(depth < 1e9, fraction, 0.0).astype(np.float32)
    return fraction, {"engine": "CYCLES", "samples": samples, "seed": seed, "blender": bpy.app.version_string,
                      "lights": len(lights), "shadow_casting": len(casting)}


def _render_diffuse_direct(scene, view_layer) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) Diffuse Direct and (H, W) depth of one Cycles render."""
    channels, _ = render_channels(scene, view_layer)
    vl = view_layer.name
    rgb = np.stack([_find(channels, vl, ("DiffDir", "Diffuse Direct"), c) for c in "RGB"], axis=-1)
    return rgb, _find(channels, vl, ("Depth",), "Z")


def render_specular_reference(scene, view_layer, samples: int, seed: int = 0, bounces: int = 16) -> tuple[np.ndarray, dict]:
    """Cycles' specular radiance, Glossy Color x (Direct + Indirect) + Transmission Color x
    (Direct + Indirect): for a scene whose
    surfaces are perfect mirrors for camera rays and emission-only otherwise (and
    glass), this is what ``reflection_rt`` defines. (H, W, 3) float32 and a report."""
    configure_cycles(scene, view_layer, samples, None, seed)
    cycles = scene.cycles
    cycles.max_bounces = cycles.glossy_bounces = cycles.transmission_bounces = bounces
    cycles.diffuse_bounces = 0
    for name in ("glossy_direct", "glossy_indirect", "glossy_color",
                 "transmission_direct", "transmission_indirect", "transmission_color"):
        setattr(view_layer, f"use_pass_{name}", True)
    channels, _ = render_channels(scene, view_layer)
    vl = view_layer.name
    rgb = lambda names: np.stack([_find(channels, vl, names, c) for c in "RGB"], axis=-1)
    # Cycles' light passes are divided by their colour pass: the radiance is their product.
    total = (rgb(("GlossCol", "Glossy Color")) * (rgb(("GlossDir", "Glossy Direct")) + rgb(("GlossInd", "Glossy Indirect")))
             + rgb(("TransCol", "Transmission Color")) * (rgb(("TransDir", "Transmission Direct"))
                                                         + rgb(("TransInd", "Transmission Indirect"))))
    return np.asarray(total, np.float32), {"engine": "CYCLES", "samples": samples, "seed": seed,
                                           "bounces": bounces, "blender": bpy.app.version_string}


# Cycles' passes the diffuse layers mean, by layer: their names in Blender 4.x and 5.x.
DIFFUSE_PASSES = {spec.name: (spec.exr_pass_blender_4, spec.exr_pass) for spec in DIFFUSE_SPECS
                  if spec.exr_pass_blender_4}


def render_diffuse_reference(scene, view_layer, samples: int, seed: int = 0) -> tuple[dict, dict]:
    """Cycles' Diffuse Direct, Indirect and Color passes with the scene's bounces and
    clamps (caustics off, as ``configure_cycles`` sets: they are glossy paths, which
    diffuse-only scenes have none of), under the diffuse layers' names, and the Normal
    pass (``normal``, a denoiser's guide): ((H, W, 3) float32 by name, report)."""
    max_bounces = scene.cycles.max_bounces  # configure_cycles turns bounces off for the AO passes
    configure_cycles(scene, view_layer, samples, None, seed)
    scene.cycles.max_bounces = max_bounces
    for name in DIFFUSE_PASSES:
        setattr(view_layer, f"use_pass_{name}", True)
    channels, seconds = render_channels(scene, view_layer)
    vl = view_layer.name
    layers = {name: np.stack([_find(channels, vl, names, c) for c in "RGB"], axis=-1).astype(np.float32)
              for name, names in DIFFUSE_PASSES.items()}
    layers["normal"] = np.stack([_find(channels, vl, ("Normal",), c) for c in "XYZ"], axis=-1).astype(np.float32)
    cycles = scene.cycles
    return layers, {"engine": "CYCLES", "samples": samples, "seed": seed, "render_seconds": seconds,
                    "diffuse_bounces": cycles.diffuse_bounces, "max_bounces": cycles.max_bounces,
                    "clamp_direct": cycles.sample_clamp_direct, "clamp_indirect": cycles.sample_clamp_indirect,
                    "blender": bpy.app.version_string}
