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

The structure is XeGTAO's (Intel's implementation of the paper): a depth prefilter
(``gtao_depth.py``: a MIP pyramid of 1 / depth), the main pass, whose far steps read
coarser levels, and a denoiser matched to the main pass' noise.

Choices, each argued in ``ao/gtao.frag``: slices uniform round the view vector (not
on screen); the search covers the slice disk of radius R exactly (camera tangents,
not R / depth); samples between texel centres interpolate 1 / depth (exact on planes
at every pyramid level, no normals), so flat surfaces never occlude themselves; at
reduced resolution fewer pixels are evaluated but the search reads the
full-resolution pyramid; the estimate is a control variate, exactly 1 on open
surfaces at any slice count.
The radius is Cycles' hard cut. A surface rising to R (a wall by a floor) has its
highest point within R on R itself, which steps straddle rather than hit, so a plain
cut is short by up to a step (0.036 AO at 8 steps next to a wall) and jumps as a step
crosses R. Where two steps straddle R and the one beyond lies above the horizon so
far, up to two more samples are taken where the surface crosses R (regula falsi on
the depth buffer; a last step on the rim of the search guarantees a straddle): exact
for planes, 0.001 at 8 steps. A falloff is offered but off by default: it fades
horizons instead, and at 8 steps a 2 % falloff leaves 0.04 too little AO next to a
wall. The thickness heuristic is off by default (pure height field, the conservative
reading of the depth buffer).

Noise and denoising: each pixel of a 4 x 4 tile (``GTAO_NOISE_PERIOD``) takes its own
slice rotation and step offset, and the denoiser (``ao/gtao_denoise.frag``) is a
depth-aware box over exactly one tile, whose frequency response is zero at the tile's
frequencies: the raw estimate's periodic error cancels instead of showing as a dither
(a Gaussian of a few taps over interleaved gradient noise left one in contact
shadows), and each pixel gets the mean of 16 rotations of its slices.

The shader writes AO and the view-space moment the horizons take from the bent
normal's to two attachments. AO is denoised and finished like every method's
(``finish_ao``). The moment's three components go through the same denoiser,
bilateral blur and depth-aware upsampling, one at a time through texture swizzles,
and the open hemisphere's moment is added from each output pixel's normal after
read-back, so the bent normal is as smooth as the AO, keeps the normal's full
resolution and needs no shader of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .. import gl
from ..gpu_layout import GTAO_NOISE_PERIOD
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..readback import gbuffer_pixels, place_in_output, read_texture
from .ao_common import (SCREEN_SPACE_NEEDS, SHARED_PARAMETERS, AOSettings, ao_layer_spec, camera_uniforms, denoise_to_full,
                        evaluate, finish_ao, gbuffer_at)
from .gtao_depth import depth_mips

MAX_SLICES = 32
MAX_STEPS = 64
TILE_RADIUS = GTAO_NOISE_PERIOD // 2  # taps each side of the denoiser's box over one noise tile


@dataclass(frozen=True)
class GTAOSettings(AOSettings):
    slices: int
    steps: int
    radius_scale: float
    falloff: float
    thickness: float


class GTAOPass(Pass):
    name = "ao_gtao"
    needs = SCREEN_SPACE_NEEDS
    makes = ("ao_gtao", "bent_normal")
    layers = (
        ao_layer_spec("ao_gtao", "ground-truth AO (Jimenez et al. 2016), cosine-weighted like Cycles'; 0 for background"),
        LayerSpec("bent_normal", "BentNormal", ("X", "Y", "Z"),
                  "world-space bent normal: mean unoccluded direction, cosine-weighted (GTAO slices); 0 for background"),
    )
    parameters = {
        "slices": Param(2, 1, MAX_SLICES, "slices through the view vector per pixel (each searched both ways)"),
        "steps": Param(6, 1, MAX_STEPS, "depth samples per slice side (plus one on the rim)"),
        "radius_scale": Param(1.0, 1e-3, 100.0, "search radius as a multiple of the AO distance"),
        "falloff": Param(0.0, 0.0, 1.0, "occluders fade out over this last fraction of the radius (0: Cycles' hard cut, refined at R)"),
        "thickness": Param(0.0, 0.0, 1.0, "thin-occluder heuristic: horizon relaxation behind occluders per radius (0: height field)"),
        **SHARED_PARAMETERS,
        "blur_radius": Param(TILE_RADIUS, 0, 32, f"denoise taps each side, at the AO resolution: {TILE_RADIUS} averages one "
                             f"{GTAO_NOISE_PERIOD}x{GTAO_NOISE_PERIOD} noise tile exactly; more adds a Gaussian (0: off, the raw estimate)"),
    }
    Settings = GTAOSettings
    # scripts/tune_ao.py's result at 960x540 (docs/measurements/tuning.json;
    # tests/test_tuning.py checks it): the cheapest settings within each tier's
    # tolerance of the best RMSE found against Cycles, with the denoise box over the
    # noise tile always on and at least two slices (scripts/tune_ao.py FLOORS says why).
    presets = {
        "low": {"blur_tolerance": 0.005, "resolution": 0.25},
        "medium": {"blur_tolerance": 0.005, "steps": 16, "resolution": 0.5, "blur_radius": 3},
        "high": {"blur_tolerance": 0.005, "steps": 16, "blur_radius": 3},
        "ultra": {"blur_tolerance": 0.005, "steps": 32, "blur_radius": 3},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)

        radius = settings.radius_scale * frame.ao_distance

        def inputs(full, source):
            mips = depth_mips(frame, full, radius)
            return ({"u_depth_mips": mips.texture, "u_low_normal": source.normal, "u_low_depth": source.depth},
                    {**camera_uniforms(frame, full.size, full.window), **mips.uniforms(),
                     "u_slices": settings.slices, "u_steps": settings.steps,
                     "u_radius": radius,
                     "u_falloff": settings.falloff, "u_thickness": settings.thickness})

        raw, bent = evaluate(frame, self.name, "ao/gtao.frag", settings.resolution, inputs, components=(1, 4))
        frame.resources["ao_gtao"] = finish_ao(frame, untile(frame, raw, settings), beyond_tile(settings))
        if "bent_normal" in frame.requested:  # its denoising costs more than the AO's
            frame.resources["bent_normal"] = finish_bent_normal(frame, bent, settings)


def untile(frame: Frame, texture, settings: AOSettings):
    """The raw estimate's red channel averaged over its noise tile (ao/gtao_denoise.frag),
    at the AO resolution; as it is with ``blur_radius`` 0 (the raw estimate)."""
    if settings.blur_radius == 0:
        return texture
    low = gbuffer_at(frame, settings.resolution)
    ping, pong = frame.gpu.target(low.size), frame.gpu.target(low.size)
    for direction, src, dst in (((1.0, 0.0), texture, ping), ((0.0, 1.0), ping.texture, pong)):
        gl.fullscreen("ao/gtao_denoise.frag", dst.fbo, {"u_ao": src, "u_normal": low.normal, "u_depth": low.depth},
                      {**camera_uniforms(frame, low.size), "u_direction": direction,
                       "u_plane_tolerance": settings.blur_tolerance})
    return pong.texture


def beyond_tile(settings: GTAOSettings) -> GTAOSettings:
    """The shared Gaussian blur's share of ``blur_radius``: the taps beyond the tile's box."""
    return replace(settings, blur_radius=max(settings.blur_radius - TILE_RADIUS, 0))


def finish_bent_normal(frame: Frame, moment, settings: GTAOSettings) -> np.ndarray:
    """Denoise and upsample the encoded moment like AO, add the open hemisphere's,
    normalise, rotate to world.

    ``moment`` holds, plus 1 in RGB, the view-space moment the horizons take from the
    open hemisphere's (2/3) n. The one-channel denoise, blur and upsample shaders read
    their input's red channel; a swizzle makes that red channel each component in turn.
    All are normalised weighted means, so they commute with the +1 offset. The open
    part is added at full resolution from each pixel's own normal, so only the
    occlusion is filtered and upsampled: an unoccluded pixel's bent normal is its
    normal at any resolution. Without blur and at full resolution the moment is read
    back as the shader wrote it.
    """
    if settings.blur_radius == 0 and settings.resolution == 1.0:
        encoded = read_texture(moment, 4)[..., :3]
    else:
        components = []
        for channel in "RGB":
            moment.swizzle = channel * 4
            texture = denoise_to_full(frame, untile(frame, moment, settings), beyond_tile(settings))
            components.append(read_texture(texture, 1)[..., 0])
        moment.swizzle = "RGBA"
        encoded = np.stack(components, axis=-1)
    lost = np.nan_to_num(encoded - np.float32(1.0), nan=0.0, posinf=0.0, neginf=0.0)
    view_normal = gbuffer_pixels(frame, "normal")[..., :3]
    vector = np.float32(2.0 / 3.0) * view_normal - lost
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
