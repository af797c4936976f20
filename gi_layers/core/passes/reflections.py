"""``reflection_rt``: the colour a perfect mirror would show at each pixel.

Definition, per pixel whose camera ray hits a surface: the radiance arriving along the
mirror direction of the view ray about the surface's shading normal, as this simple
light transport gives it:
  - where the reflected ray escapes: the world's uniform colour;
  - where it hits an opaque surface:  emission + albedo / pi * sum_l E_l V_l
    + albedo * world * V_world, i.e. the surface's emission plus its diffuse colour lit
    by every light (one shadowed sample of each light's shape per sample, as
    ``shadow_rt`` samples them) and by the world (the cosine-weighted unblocked
    fraction of its hemisphere, AO with no distance limit);
  - glass-like surfaces (``InstanceShading.glass_ior`` > 0: a Glass BSDF, or a
    Principled BSDF with transmission >= 0.5) are followed, reflecting or refracting
    by Fresnel and Snell's law with their IOR, up to ``max_depth`` interfaces.
A glass-like *first* hit is not a mirror: the pixel shows what the glass reflects and
transmits (its Fresnel-weighted mix). Background pixels are 0. RGB, linear, in the
scene's radiometric units (Cycles': a white diffuse plane facing a strength-1 sun
reflects 1 / pi).

Why this definition: it is what an artist composites for a mirror, chrome or wet
look, and it is exactly checkable: with every material emission-only, Cycles' Glossy
Direct + Indirect of surfaces that are perfect mirrors for camera rays alone (a Light
Path node) show the reflected emission, and Transmission Direct + Indirect add what
glass refracts (``tests/test_reflections.py``).

Where materials come from: ``SceneArrays.instance_shading`` (extraction reads each
object's first material); without it every surface is Cycles' default grey 0.8 diffuse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import denoise
from ..gl_objects import GLObjects
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..raytrace import lights as light_gpu
from ..raytrace.progressive import accumulate
from ..raytrace.shading import shading_atlas
from ..raytrace.world import world_textures
from ..readback import place_in_output
from .ao_common import camera_uniforms
from .raytrace import RAY_REACH, RAY_SEED, RaySettings, denoised

REFLECTION_SPEC = LayerSpec(
    "reflection_rt", "ReflectionRT", ("R", "G", "B"),
    "ray-traced colour a perfect mirror shows at each pixel (world colour where it escapes, "
    "emission + lit diffuse colour where it hits, refraction through glass-like materials); 0 for background",
)


@dataclass(frozen=True)
class ReflectionSettings(RaySettings):
    max_depth: int


class ReflectionRTPass(Pass):
    name = "reflection_rt"
    # surfaces: the camera rays' hits, and the denoiser's guides: the surfaces the mirror
    # rays leave from (not what they show, so reflected edges are kept by their contrast
    # alone: raw in the presets)
    needs = ("grid", "surfaces")
    makes = ("reflection_rt",)
    layers = (REFLECTION_SPEC,)
    parameters = {
        "samples": Param(16, 1, 65536, "paths per pixel (each with one sample of every light)"),
        "max_depth": Param(8, 1, 64, "specular interfaces followed (the mirror, glass surfaces) before a path is cut"),
        "batch": Param(4, 1, 256, "samples per pixel per draw (long draws can trip GPU watchdogs)"),
        "seed": RAY_SEED,
        **denoise.DENOISE_PARAMETERS,
    }
    Settings = ReflectionSettings
    presets = {
        "low": {"samples": 4, "max_depth": 4},
        "medium": {"samples": 16, "max_depth": 8},
        "high": {"samples": 64, "max_depth": 12},
        "ultra": {"samples": 256, "max_depth": 16},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        scene = frame.scene
        grid = frame.resources["grid"]
        size = frame.resources["gbuffer"].size
        with GLObjects() as scratch:
            shading = shading_atlas(frame).texture_for(scene)
            lights, light_uniforms = light_gpu.light_texture(scene.lights)
            scratch.own(lights)
            world, world_uniforms = world_textures(scene, scratch)
            sums = accumulate(
                "raytrace/reflection.frag", size, settings.samples, settings.batch,
                {**grid.textures(), "u_instance_shading": shading, "u_lights": lights, **world,
                 "u_camera_hits": frame.resources["surfaces"].hits},
                {**grid.uniforms(), **camera_uniforms(frame, size), **light_uniforms, **world_uniforms,
                 "u_max_depth": settings.max_depth, "u_seed": settings.seed & 0xFFFFFFFF},
            )
        counted = sums[..., 3:4]
        colour = np.divide(sums[..., :3], counted, out=np.zeros_like(sums[..., :3]), where=counted > 0)
        colour = denoised(frame, "reflection_rt", settings, colour.astype(np.float32), (0.0, np.inf),
                          denoise.IMAGE_LUMINANCE_STOPS)
        frame.resources["reflection_rt"] = place_in_output(frame, colour[::-1].astype(np.float32), 0.0)


def reach_of_reflections(frame: Frame, visible):
    """Mirror rays leave in any direction: the whole scene."""
    return None


RAY_REACH["reflection_rt"] = reach_of_reflections
