"""Path-traced diffuse light: Cycles' Diffuse Direct, Diffuse Indirect and Diffuse Color.

Definitions, per pixel whose camera ray hits a surface (background pixels are 0), with
Cycles' meaning so that a compositor set-up built for Cycles' passes takes these:
  - ``diffuse_color``: the diffuse colour of the surface the pixel sees (a Diffuse
    BSDF's Color, a Principled BSDF's Base Color x (1 - metallic) x (1 - transmission));
  - ``diffuse_direct``: the light its diffuse BSDF reflects that reaches it straight
    from a light, an emitting surface or the world, divided by its colour (colour-free);
  - ``diffuse_indirect``: the same for light that bounced off other surfaces first, up
    to the scene's diffuse bounces;
  - ``gi``: (direct + indirect) x colour, the diffuse part of Cycles' Combined.
The estimator and the conventions it shares with Cycles (clamps, Russian roulette,
bounce counting) are in ``raytrace/diffuse.frag``. The light paths settings are the
scene's (``SceneArrays.light_paths``), so defaults compare with defaults.

Read approximately, and listed by object in the report (``scene.approximate_materials``,
from extraction): paths end at glass-like surfaces, the specular layer of a Principled
BSDF is not carried by the bounces (only its diffuse colour is), inputs driven by
textures or other nodes read as their unlinked values, except a base colour straight
from an Image Texture on a UV map, which is sampled at every hit
(``raytrace/shading.py``, ``raytrace/shading.glsl``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import denoise
from ..gl_objects import GLObjects
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..raytrace import lights as light_gpu
from ..raytrace.emitters import emitter_texture, scene_emitters
from ..raytrace.progressive import accumulate
from ..raytrace.shading import images_note, instance_shading, shading_atlas
from ..raytrace.triangles import placed_corners
from ..raytrace.world import sampled_size, world_emits, world_textures
from ..readback import place_in_output
from ..scene import LIGHT_TYPES
from .ao_common import camera_uniforms
from .raytrace import RAY_REACH, RAY_SEED, RaySettings, denoised

RGB = ("R", "G", "B")
DIFFUSE_SPECS = (
    LayerSpec("diffuse_direct", "Diffuse Direct", RGB,
              "path-traced direct diffuse light, colour-free, as Cycles' Diffuse Direct pass; 0 for background",
              exr_pass_blender_4="DiffDir"),
    LayerSpec("diffuse_indirect", "Diffuse Indirect", RGB,
              "path-traced indirect diffuse light (the scene's diffuse bounces), colour-free, as Cycles' "
              "Diffuse Indirect pass; 0 for background", exr_pass_blender_4="DiffInd"),
    LayerSpec("diffuse_color", "Diffuse Color", RGB,
              "diffuse colour of the surface each pixel sees, as Cycles' Diffuse Color pass; 0 for background",
              exr_pass_blender_4="DiffCol"),
    LayerSpec("gi", "GI", RGB, "diffuse light x diffuse colour: (direct + indirect) x colour, the diffuse part "
              "of Cycles' Combined; 0 for background"),
)


def instance_corners(scene) -> np.ndarray:
    """(I, 8, 3): the corners of every instance's mesh box, placed in view space (all
    that a path's bounces can reach lies in their hulls); meshes without vertices have
    no surface and are left out."""
    parts = [placed_corners(mesh, scene.instance_to_camera[scene.instance_mesh == index])
             for index, mesh in enumerate(scene.meshes) if len(mesh.vertex_positions)]
    return np.concatenate(parts) if parts else np.zeros((0, 8, 3))


# Why each light the diffuse passes leave out gives no light to any surface.
NO_POWER = "no power"
SPOT_MISSES = "its cone misses every surface"
AREA_FACES_AWAY = "every surface lies behind it"


def reaching(lights, boxes: np.ndarray) -> tuple[object, dict]:
    """The lights that can light some surface of the scene, and, by reason, the names of
    those that cannot (``boxes``: ``instance_corners``): no power or colour; a spot
    whose cone (at most a half-space) misses every instance, its box behind the plane
    the spot points out of or its bounding sphere (grown by the spot's radius) outside
    the cone, since a point outside the cone gets nothing (``lights.glsl``'s
    ``spot_factor``); an area light with every box behind its plane, since it emits on
    one side. Each costs a shadow ray per vertex for nothing, and none changes the
    light of any pixel."""
    keep = (lights.color > 0).any(axis=1)
    reasons = {NO_POWER: ~keep}
    if boxes.size and lights.count:
        centres = boxes.mean(axis=1)  # (I, 3)
        radii = np.linalg.norm(boxes - centres[:, None], axis=2).max(axis=1)
        to = centres[None] - lights.position[:, None]  # (L, I, 3)
        dist = np.linalg.norm(to, axis=2)
        reach = radii[None] + lights.radius[:, None]
        length = np.linalg.norm(lights.direction, axis=1)
        has_axis = (length > 0)[:, None]  # a zero axis: no test passes
        axis = lights.direction / np.where(length > 0, length, 1.0)[:, None]
        cos_axis = np.einsum("lij,lj->li", to, axis) / np.maximum(dist, 1e-300)
        apart = np.arccos(np.clip(cos_axis, -1.0, 1.0)) - np.arcsin(np.clip(reach / np.maximum(dist, 1e-300), 0.0, 1.0))
        ahead = np.einsum("likj,lj->lik", boxes[None] - lights.position[:, None, None], axis)  # (L, I, 8)
        behind = (ahead <= 0).all(axis=2) & has_axis  # the box lies behind the light's plane
        outside = ((dist > reach) & (apart >= lights.spot_size[:, None] / 2) & has_axis) | behind
        spot = (lights.kind == LIGHT_TYPES.index("SPOT")) & outside.all(axis=1)
        # An area light's points lie off the plane through its centre where its axes are
        # not square to its direction (a sheared parent): behind by that much at most.
        tilt = (lights.size[:, 0] / 2 * np.abs(np.einsum("lj,lj->l", lights.axis_u, axis))
                + lights.size[:, 1] / 2 * np.abs(np.einsum("lj,lj->l", lights.axis_v, axis)))
        behind_area = (ahead <= -tilt[:, None, None]).all(axis=2) & has_axis
        area = (lights.kind == LIGHT_TYPES.index("AREA")) & behind_area.all(axis=1)
        reasons[SPOT_MISSES], reasons[AREA_FACES_AWAY] = spot & keep, area & keep
        keep = keep & ~spot & ~area
    names = lights.names if len(lights.names) == lights.count else [f"light {i}" for i in range(lights.count)]
    skipped = {why: sorted(n for n, out in zip(names, which, strict=True) if out) for why, which in reasons.items()}
    return lights.subset(keep), {why: n for why, n in skipped.items() if n}


class DiffusePass(Pass):
    """Unbiased with ``denoise=off`` against Cycles' passes (``tests/test_diffuse.py``)."""

    name = "diffuse"
    # surfaces: the camera rays' hits, and the denoiser's guides
    needs = ("grid", "surfaces")
    makes = tuple(spec.name for spec in DIFFUSE_SPECS)
    layers = DIFFUSE_SPECS
    parameters = {
        "samples": Param(16, 1, 65536, "paths per pixel (each with one sample of every light at every vertex)"),
        "batch": Param(4, 1, 256, "paths per pixel per draw (long draws can trip GPU watchdogs)"),
        "seed": RAY_SEED,
        **denoise.DENOISE_PARAMETERS,
    }
    Settings = RaySettings
    presets = {
        "low": {"samples": 2, "denoise": "fast"},
        "medium": {"samples": 8, "denoise": "fast"},
        "high": {"samples": 64, "denoise": "off"},
        "ultra": {"samples": 256, "denoise": "off"},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        scene = frame.scene
        paths = scene.light_paths
        traced = trace_paths(frame, settings.samples, settings.batch, settings.seed, paths.diffuse_vertices)
        colour = traced.colour()
        # Direct light has edges the guides do not hold (a light's cast shadow on a flat
        # floor): it stops at luminance on every level. Indirect light is smooth, and its
        # samples heavy-tailed: a luminance stop on the first levels would reject the
        # rare bright paths and darken it (measured at 1 path: -0.068 of a 0.51 mean with
        # a stop on every level, -0.008 without one on the first two).
        direct = denoised(frame, "diffuse_direct", settings, traced.direct(), (0.0, np.inf),
                          denoise.IMAGE_LUMINANCE_STOPS)
        indirect = denoised(frame, "diffuse_indirect", settings, traced.indirect(), (0.0, np.inf),
                            denoise.LUMINANCE_STOPS)
        layers = {"diffuse_direct": direct, "diffuse_indirect": indirect, "diffuse_color": colour,
                  "gi": (direct + indirect) * colour}
        for name, image in layers.items():
            frame.resources[name] = place_in_output(frame, image[::-1].astype(np.float32), 0.0)
        frame.notes["diffuse"] = {
            "diffuse_bounces": paths.diffuse_vertices, "clamp_direct": paths.clamp_direct,
            "clamp_indirect": paths.clamp_indirect, **sources_note(scene, traced)}


@dataclass(frozen=True)
class TracedPaths:
    """One run of ``raytrace/diffuse.frag``: per-pixel sums in GL row order (direct.rgb
    and the paths counted, indirect.rgb, the first hit's colour), and what lit them."""

    sums: np.ndarray
    lights: object
    lights_skipped: dict  # reason -> names of the lights left out
    emitters: object
    world_lit: bool
    lit: bool

    def _mean(self, rgb: np.ndarray) -> np.ndarray:
        counted = self.sums[..., 3:4]
        return np.divide(rgb, counted, out=np.zeros_like(rgb), where=counted > 0).astype(np.float32)

    def direct(self) -> np.ndarray:
        return self._mean(self.sums[..., 0:3])

    def indirect(self) -> np.ndarray:
        return self._mean(self.sums[..., 4:7])

    def colour(self) -> np.ndarray:
        return self.sums[..., 8:11]


def trace_paths(frame: Frame, samples: int, batch: int, seed: int, bounces: int) -> TracedPaths:
    """``samples`` paths per pixel of the frame's G-buffer with ``bounces`` diffuse
    vertices after the first hit (0: direct light only), with the scene's clamps and
    roulette. When nothing emits (no light, no emitter diffuse rays see, a black world)
    every light pass is 0: only the camera hits are shaded, for the colour."""
    scene = frame.scene
    grid = frame.resources["grid"]
    size = frame.resources["gbuffer"].size
    paths = scene.light_paths
    (used, skipped), emitters, world_lit = reaching(scene.lights, instance_corners(scene)), scene_emitters(scene), world_emits(scene)
    lit = used.count > 0 or emitters.count > 0 or world_lit
    with GLObjects() as scratch:
        shading_rows = instance_shading(scene)
        shading_rows[:emitters.area_density.size, 1, 3] = emitters.area_density  # emitters.glsl's p_A
        shading = shading_atlas(frame).texture_for(scene, shading_rows)
        lights, light_uniforms = light_gpu.light_texture(used)
        scratch.own(lights)
        emitter_rows, emitter_uniforms = emitter_texture(emitters)
        scratch.own(emitter_rows)
        world, world_uniforms = world_textures(scene, scratch)
        sums = accumulate(
            "raytrace/diffuse.frag", size, samples if lit else 1, batch,
            {**grid.textures(), "u_instance_shading": shading, "u_lights": lights, "u_emitters": emitter_rows,
             **world, "u_camera_hits": frame.resources["surfaces"].hits},
            {**grid.uniforms(), **camera_uniforms(frame, size), **light_uniforms, **emitter_uniforms,
             **world_uniforms, "u_bounces": bounces if lit else -1,
             "u_clamp_direct": float(paths.clamp_direct), "u_clamp_indirect": float(paths.clamp_indirect),
             "u_roulette_from": paths.roulette_from,
             "u_seed": seed & 0xFFFFFFFF},
            outputs=3,
        )
    return TracedPaths(sums, used, skipped, emitters, world_lit, lit)


def sources_note(scene, traced: TracedPaths) -> dict:
    """What the report says of the light the paths found: lights used and left out,
    emitters, the world, image-textured colours, and whether anything emits at all."""
    used, emitters = traced.lights, traced.emitters
    return {
        "lights": used.count,
        **({"lights_skipped": traced.lights_skipped} if traced.lights_skipped else {}),
        "emitters": {"objects": emitters.objects, "triangles": emitters.count},
        "world": world_note(scene, traced.world_lit),
        **({"base_color_images": images_note(scene)} if scene.images else {}),
        **({} if traced.lit else {"skipped": "nothing emits light (no lights, a black world, no emitters): "
                                  "direct and indirect are 0, no paths traced"}),
    }


def world_note(scene, world_lit: bool) -> str | list:
    """What the report says of the world's light (``world_lit``: whether it gives any)."""
    if scene.world_map is not None:
        h, w, _ = scene.world_map.radiance.shape
        sw, sh = sampled_size(scene.world_map)
        return f"environment texture {scene.world_map.name!r} ({w}x{h}, sampled at {sw}x{sh}), importance sampled"
    return list(scene.world_color) if world_lit else "black: no light from it"


def reach_of_paths(frame: Frame, visible):
    """Bounces go anywhere: the whole scene."""
    return None


for _spec in DIFFUSE_SPECS:
    RAY_REACH[_spec.name] = reach_of_paths
