"""``ao_gtao`` and ``bent_normal``: ground-truth AO (Jimenez, Wu, Pesce, Jarabo 2016).

Why this method: of the screen-space estimators it is the one whose limit is Cycles'
AO pass. Cycles integrates cosine-weighted visibility within the AO distance; GTAO
integrates exactly that quantity, analytically within each slice through the view
vector (the paper's Eq. 10) and by sampling only the slice angle and the horizons, so
as slices and steps grow it converges to Cycles' value wherever the depth buffer's
height-field assumption holds (SSAO converges to a volume-sampling definition of its
own). What it cannot converge to is what the depth buffer does not hold: occluders
hidden behind a foreground object or outside the frame (too light there), and the
backs of thin objects, which it takes as solid (too dark there; see ``thickness``).

The same slices give the bent normal (the paper's Algorithm 2): the cosine-weighted
mean open direction, in world space like the ``normal`` layer.

Choices, each argued in ``ao/gtao.frag``: slices uniform round the view vector (not
on screen); the search covers the slice disk of radius R exactly (camera tangents,
not R / depth); samples between texel centres interpolate 1 / depth (exact on planes,
no normals), so flat surfaces never occlude themselves; at reduced resolution fewer
pixels are evaluated but the search reads the full-resolution depth; the estimate is
a control variate, exactly 1 on open surfaces at any slice count.
The radius is Cycles' hard cut. A surface rising to R (a wall by a floor) has its
highest point within R on R itself, which steps straddle rather than hit, so a plain
cut is short by up to a step (0.036 AO at 8 steps next to a wall) and jumps as a step
crosses R. Where two steps straddle R, two more samples are taken where the surface
crosses it (regula falsi on the depth buffer; a last step on the rim of the search
guarantees a straddle): exact for planes, 0.001 at 8 steps. A falloff is offered but
off by default: it fades horizons instead, and at 8 steps a 2 % falloff leaves 0.04
too little AO next to a wall. The thickness heuristic is off by default (pure height
field, the conservative reading of the depth buffer).

The shader writes AO and the unnormalised view-space bent moment to two attachments.
AO is finished like every method's (``finish_ao``). The moment's three components go
through the same bilateral blur and depth-aware upsampling, one at a time through
texture swizzles, and are normalised after read-back, so the bent normal is as smooth
as the AO and needs no shader of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..readback import gbuffer_pixels, place_in_output, read_texture
from .ao_common import (SHARED_PARAMETERS, AOSettings, ao_layer_spec, camera_uniforms, denoise_to_full, finish_ao,
                        gbuffer_at, raw_target)

MAX_SLICES = 32
MAX_STEPS = 64


@dataclass(frozen=True)
class GTAOSettings(AOSettings):
    slices: int
    steps: int
    radius_scale: float
    falloff: float
    thickness: float


class GTAOPass(Pass):
    name = "ao_gtao"
    needs = ("gbuffer",)
    makes = ("ao_gtao", "bent_normal")
    layers = (
        ao_layer_spec("ao_gtao", "ground-truth AO (Jimenez et al. 2016), cosine-weighted like Cycles'; 0 for background"),
        LayerSpec("bent_normal", "BentNormal", ("X", "Y", "Z"),
                  "world-space bent normal: mean unoccluded direction, cosine-weighted (GTAO slices); 0 for background"),
    )
    parameters = {
        "slices": Param(3, 1, MAX_SLICES, "slices through the view vector per pixel (each searched both ways)"),
        "steps": Param(12, 1, MAX_STEPS, "depth samples per slice side (plus one on the rim)"),
        "radius_scale": Param(1.0, 1e-3, 100.0, "search radius as a multiple of the AO distance"),
        "falloff": Param(0.0, 0.0, 1.0, "occluders fade out over this last fraction of the radius (0: Cycles' hard cut, refined at R)"),
        "thickness": Param(0.0, 0.0, 1.0, "thin-occluder heuristic: horizon relaxation behind occluders per radius (0: height field)"),
        **SHARED_PARAMETERS,
    }
    Settings = GTAOSettings
    # Measured on the showcase at 480x270 against Cycles: the error is mostly
    # what a depth buffer cannot see, so presets differ less in MAE than in bias, which
    # steps remove (slices only lower noise, which the blur takes). Half resolution is
    # 3.5x cheaper for a 5 % larger MAE.
    # Tuned by scripts/tune_ao.py against Cycles (docs/measurements/tuning.md): each tier
    # is the cheapest measured setting within its tolerance of the best score.
    presets = {
        "low": {"blur_tolerance": 0.005, "steps": 8, "resolution": 0.5, "blur_radius": 0},
        "medium": {"blur_tolerance": 0.005, "slices": 4, "blur_radius": 1},
        "high": {"blur_tolerance": 0.005, "slices": 6, "steps": 16, "blur_radius": 1},
        "ultra": {"blur_tolerance": 0.005, "slices": 12, "steps": 24, "blur_radius": 1},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        source = gbuffer_at(frame, settings.resolution)
        raw = raw_target(frame, self.name, source.size)
        bent = frame.gpu.target(source.size, components=4)
        both = frame.gpu.framebuffer([raw.texture, bent.texture])
        full = frame.resources["gbuffer"]
        gl.fullscreen(
            "ao/gtao.frag", both,
            {"u_depth": full.depth, "u_low_normal": source.normal, "u_low_depth": source.depth},
            {**camera_uniforms(frame, full.size),
             "u_slices": settings.slices, "u_steps": settings.steps,
             "u_radius": settings.radius_scale * frame.ao_distance,
             "u_falloff": settings.falloff, "u_thickness": settings.thickness},
        )
        frame.resources["ao_gtao"] = finish_ao(frame, raw.texture, settings)
        if "bent_normal" in frame.requested:  # its denoising costs more than the AO's
            frame.resources["bent_normal"] = finish_bent_normal(frame, bent.texture, settings)


def finish_bent_normal(frame: Frame, moment, settings: AOSettings) -> np.ndarray:
    """Blur and upsample the encoded moment like AO, normalise it, rotate it to world.

    ``moment`` holds the view-space moment plus 1 in RGB. The one-channel blur and
    upsample shaders read their input's red channel; a swizzle makes that red channel
    each component in turn. Both are normalised weighted means, so they commute with
    the +1 offset; a covered pixel that ends with no direction (the upsampler found no
    surface texel near it) gets its shading normal, as its AO gets 1. Without blur and
    at full resolution the moment is read back as the shader wrote it.
    """
    if settings.blur_radius == 0 and settings.resolution == 1.0:
        encoded = read_texture(moment, 4)[..., :3]
    else:
        components = []
        for channel in "RGB":
            moment.swizzle = channel * 4
            texture = denoise_to_full(frame, moment, settings)
            components.append(read_texture(texture, 1)[..., 0])
        moment.swizzle = "RGBA"
        encoded = np.stack(components, axis=-1)
    vector = np.nan_to_num(encoded - np.float32(1.0), nan=0.0, posinf=0.0, neginf=0.0)
    view_normal = gbuffer_pixels(frame, "normal")[..., :3]
    covered = gbuffer_pixels(frame, "depth")[..., 0] > 0
    # Next to a convex edge the blur's tangent-plane test also passes taps of the other
    # face, whose moments can tip a mean below this surface: no open direction lies
    # there, so such a vector is brought up to the tangent plane.
    below = np.minimum(np.sum(vector * view_normal, axis=-1, keepdims=True), 0.0)
    vector = vector - below * view_normal
    length = np.linalg.norm(vector, axis=-1, keepdims=True)
    usable = length > 1e-6
    bent = np.where(usable, vector / np.where(usable, length, 1.0), view_normal)
    bent = np.where(covered[..., None], bent, np.float32(0.0))
    rotation = frame.scene.camera.rotation_to_world().astype(np.float32)
    world = bent @ rotation.T  # background: 0 in, 0 out
    return place_in_output(frame, world, 0.0)
