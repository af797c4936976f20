"""``shadow_rt``: how much of the lights' direct light reaches each visible point.

Definition, per pixel whose camera ray hits a surface at p with shading normal n:

    shadow_rt = sum_l E_l V_l / sum_l E_l

over the scene's shadow-casting lights l (Blender's light "Cast Shadow"), where E_l is
the direct diffuse irradiance the light's whole shape (disk, sphere, sun disk, area)
would give p through n, weighting points of the shape by their irradiance, and
E_l V_l the part of it whose line to the light is unblocked. Irradiance is compared by
its Rec. 709 luminance. 1 where no shadow-casting light reaches the point (behind every
light, outside every spot cone), 0 for background pixels. Soft shadows come from
sampling each light's shape as Cycles does (``raytrace/lights.glsl``); origins are
offset as Cycles offsets shadow rays (terminator offset on smooth low-poly meshes).

Why a ratio of irradiances and not of light samples: it is what the renderer would
darken. Cycles' Diffuse Direct pass with shadows divided by the same pass with shadow
casting disabled is this quantity (``reference.render_shadow_reference``), which is
how the tests check it.

The estimate is a ratio of two sums over the same samples: consistent, with a bias of
order 1/samples where both vary (penumbrae of large lights) and none where a single
light's irradiance is the same for every sample point.
"""

from __future__ import annotations

import numpy as np

from .. import denoise
from ..gl_objects import GLObjects
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..raytrace import lights as light_gpu
from ..raytrace.progressive import accumulate
from ..readback import place_in_output
from .raytrace import RAY_REACH, RAY_SEED, RaySettings, denoised

SHADOW_SPEC = LayerSpec(
    "shadow_rt", "SHADOW_RT", ("V",),
    "ray-traced fraction of the shadow-casting lights' direct irradiance that arrives unblocked "
    "(soft shadows of point, spot, sun and area lights); 1 where no light reaches, 0 for background",
)


def shadow_fraction(sums: np.ndarray) -> np.ndarray:
    """(H, W) fraction from the accumulated (sum E V, sum E, -, samples) texels."""
    lit, total, counted = sums[..., 0], sums[..., 1], sums[..., 3]
    fraction = np.divide(lit, total, out=np.ones_like(total), where=total > 0)
    return np.where(counted > 0, np.clip(fraction, 0.0, 1.0), 0.0).astype(np.float32)


class ShadowRTPass(Pass):
    name = "shadow_rt"
    needs = ("surfaces", "grid")
    makes = ("shadow_rt",)
    layers = (SHADOW_SPEC,)
    parameters = {
        "samples": Param(16, 1, 65536, "points sampled on each light per pixel (shadow rays per light)"),
        "batch": Param(8, 1, 256, "samples per pixel per draw (long draws can trip GPU watchdogs)"),
        "seed": RAY_SEED,
        **denoise.DENOISE_PARAMETERS,
    }
    Settings = RaySettings
    # Raw in every preset: the edges of the shadows lights cast on flat surfaces are not
    # in the denoiser's guides, and a hard one (a point light's) would be softened.
    presets = {
        "low": {"samples": 4},
        "medium": {"samples": 16},
        "high": {"samples": 64},
        "ultra": {"samples": 256},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        lights = frame.scene.lights
        surfaces = frame.resources["surfaces"]
        if not lights.cast_shadow.any():
            # Nothing casts shadows: every lit or unlit surface is "unshadowed".
            result = surfaces.covered().astype(np.float32)
        else:
            grid = frame.resources["grid"]
            with GLObjects() as scratch:
                tex, uniforms = light_gpu.light_texture(lights)
                scratch.own(tex)
                sums = accumulate(
                    "raytrace/shadow.frag", surfaces.size, settings.samples, settings.batch,
                    {**surfaces.textures, **grid.textures(), "u_lights": tex},
                    {**grid.uniforms(), **uniforms, "u_seed": settings.seed & 0xFFFFFFFF},
                )
            result = denoised(frame, "shadow_rt", settings, shadow_fraction(sums)[..., None], (0.0, 1.0),
                              denoise.IMAGE_LUMINANCE_STOPS)[..., 0]
        frame.resources["shadow_rt"] = place_in_output(frame, result[::-1, :, None], 0.0)
        frame.notes["shadow_rt"] = {"lights": lights.count, "shadow_casting": int(lights.cast_shadow.sum())}


def reach_of_shadows(frame: Frame, visible):
    """Shadow rays run from visible points to the shadow-casting lights' shapes."""
    lights = frame.scene.lights
    return light_gpu.reach(lights, visible, lights.cast_shadow)


RAY_REACH["shadow_rt"] = reach_of_shadows
