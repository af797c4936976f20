"""``ao_hbao``: horizon-based ambient occlusion (Bavoil, Sainz & Dimitrov 2008; HBAO+).

Why this method: instead of counting point samples inside a volume (``ao_ssao``), it
walks a few lines across the depth buffer from each pixel and keeps only the highest
point seen on each, the *horizon*. Everything between the surface's tangent plane
and that horizon is occluded, so one line integrates a whole slice of the hemisphere
in closed form (sin h - sin t): far fewer samples give a smooth, well-defined answer,
and a flat surface is exactly unoccluded rather than half-occluded by its own samples.

What it approximates: the depth buffer is read as a heightfield seen from the camera,
so nothing hidden behind a visible surface occludes, the hemisphere's zenith is the
view vector (not the normal) and the integrand is the solid angle in that frame
rather than Cycles' cosine-weighted visibility about the normal. Its angle bias (30
degrees by default) and its distance attenuation trade darkness for freedom from
tessellation artifacts and popping, so by default it is lighter than Cycles in
creases; both can be turned off to get the plain horizon integral.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..graph import Frame, Pass
from ..params import Param
from .ao_common import SCREEN_SPACE_NEEDS, SHARED_PARAMETERS, AOSettings, ao_layer_spec, camera_uniforms, evaluate, finish_ao

MAX_DIRECTIONS = 32
MAX_STEPS = 32


@dataclass(frozen=True)
class HBAOSettings(AOSettings):
    directions: int
    steps: int
    radius_scale: float
    angle_bias_deg: float
    attenuation: bool


class HBAOPass(Pass):
    name = "ao_hbao"
    needs = SCREEN_SPACE_NEEDS
    makes = ("ao_hbao",)
    layers = (ao_layer_spec("ao_hbao", "horizon-based AO (Bavoil & Sainz 2008, HBAO+); 0 for background"),)
    parameters = {
        "directions": Param(8, 1, MAX_DIRECTIONS, "screen-space directions (slices) per pixel"),
        "steps": Param(6, 1, MAX_STEPS, "depth-buffer samples along each direction"),
        "radius_scale": Param(1.0, 1e-3, 100.0, "radius of influence as a multiple of the AO distance"),
        "angle_bias_deg": Param(30.0, 0.0, 80.0, "degrees added to the tangent angle (hides low-tessellation facets)"),
        "attenuation": Param(True, doc="weight occlusion by 1 - r^2/R^2 (off: full weight inside the radius)"),
        **SHARED_PARAMETERS,
    }
    Settings = HBAOSettings
    # Tuned by scripts/tune_ao.py against Cycles (docs/measurements/tuning.md): each tier
    # is the cheapest measured setting within its tolerance of the best score.
    presets = {
        "low": {"radius_scale": 2.0, "angle_bias_deg": 7.5, "blur_tolerance": 0.005, "directions": 3, "resolution": 0.5, "blur_radius": 0},
        "medium": {"radius_scale": 2.0, "angle_bias_deg": 7.5, "blur_tolerance": 0.005, "steps": 12, "directions": 6, "resolution": 0.5, "blur_radius": 1},
        "high": {"radius_scale": 2.0, "angle_bias_deg": 7.5, "blur_tolerance": 0.005, "steps": 12, "directions": 12, "blur_radius": 1},
        "ultra": {"radius_scale": 2.0, "angle_bias_deg": 7.5, "blur_tolerance": 0.005, "steps": 16, "directions": 12, "blur_radius": 1},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)

        def inputs(full, source):
            return ({"u_normal": source.normal, "u_depth": source.depth},
                    {**camera_uniforms(frame, source.size, source.window),
                     "u_directions": settings.directions, "u_steps": settings.steps,
                     "u_radius": settings.radius_scale * frame.ao_distance,
                     "u_angle_bias": math.radians(settings.angle_bias_deg),
                     "u_attenuation": settings.attenuation})

        (raw,) = evaluate(frame, self.name, "ao/hbao.frag", settings.resolution, inputs)
        frame.resources["ao_hbao"] = finish_ao(frame, raw, settings)
