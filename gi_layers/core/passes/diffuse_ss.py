"""``diffuse_indirect_ss``: indirect diffuse light gathered in screen space, the fast
tier beside the path-traced ``diffuse_indirect``.

What it is: Cycles' Diffuse Indirect (colour-free) with only the surfaces on screen as
senders. The light each visible surface reflects comes from the path tracer's first
hit with no bounces (its direct light, shadows included, times its colour: the same
estimator as ``diffuse_direct``, a few paths per pixel); one gather over the
hemisphere walks GTAO's slices through the depth pyramid with a visibility bitmask
(``gi/indirect_ss.frag``) and gives the first bounce. Each further bounce, up to the
scene's diffuse bounces (``bounces`` at most), gathers again what the screen's
surfaces send with the last gather's light added, so gather k holds k bounces, as a
path of k bounces would. The noise of both is removed by the fast denoiser.

Where it breaks, by construction (the report says so): light from surfaces off
screen, behind the camera or hidden behind others is missing at every bounce, so the
layer is darker than ``diffuse_indirect`` wherever those matter (a camera inside a
room sees almost nothing of what lights it); what lies behind a depth sample is taken
as a slab ``thickness`` deep. ``scripts/bench_gi.py`` puts it on the same error-vs-time
table as the path tracer.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import denoise, gl
from ..gl_objects import GLObjects
from ..graph import Frame, LayerSpec, Pass
from ..params import Param
from ..raytrace.gpu import trace_rays
from ..readback import gbuffer_pixels, place_in_output, texture_rows
from ..scene import VISIBLE_DIFFUSE
from . import offscreen
from .ao_common import RESOLUTIONS, SHARED_PARAMETERS, camera_uniforms, gbuffer_at
from .diffuse import RGB, sources_note, trace_paths
from .gtao_depth import depth_mips
from .raytrace import RAY_REACH, RAY_SEED, denoised, visible_box

LAYER = LayerSpec("diffuse_indirect_ss", "Diffuse Indirect SS", RGB,
                  "indirect diffuse light gathered from the surfaces on screen (screen space), colour-free like "
                  "Diffuse Indirect; misses what the screen does not hold; 0 for background")
# The depth-aware upsampler's plane tolerance (relative to depth): the AO methods' default.
UPSAMPLE_TOLERANCE = SHARED_PARAMETERS["blur_tolerance"].default
MISSES = "light from surfaces off screen, behind the camera or hidden behind others, at every bounce"


@dataclass(frozen=True)
class ScreenSpaceGISettings(denoise.DenoiseSettings):
    slices: int
    steps: int
    radius: float
    thickness: float
    resolution: float
    direct_samples: int
    bounces: int
    batch: int
    seed: int


def unseen_senders(frame: Frame, radius: float) -> float:
    """The share of the light-carrying directions the screen cannot gather from: for
    ``offscreen``'s sampled visible points and cosine-distributed directions, rays
    through the grid up to ``radius``; a ray that hits a surface the G-buffer does not
    show there (off screen, behind the camera, hidden behind another surface: its hit's
    depth outside the span of the depth buffer's 3x3 pixels round its projection, by
    more than 2 %) is one the gather misses. Rays that escape count as seen: what lies
    beyond them sends no indirect light, and the gather finds none either."""
    position, normal = offscreen.sampled_points(frame)
    if len(position) == 0:
        return 0.0
    camera = frame.scene.camera
    depth_at = position[:, 2:3] * -1.0
    ends = offscreen.endpoints(position, normal, 1.0)  # (P, D, 3): p + d
    directions = (ends - position[:, None]).reshape(-1, 3)
    origins = np.repeat(position + normal * (1e-4 * depth_at), ends.shape[1], axis=0)
    hits = trace_rays(frame.resources["grid"], origins, directions, 0.0, radius, visibility=VISIBLE_DIFFUSE)
    points = origins + hits.t[:, None] * directions
    x, y, in_depth = offscreen.project(camera, points)
    window = camera.window()  # the G-buffer covers the rendered window of the frame's pixels
    x, y = x - window.x0, y - window.y0
    image = gbuffer_pixels(frame, "depth")[::-1, :, 0]  # GL rows, y up, as project's
    h, w = image.shape
    col = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
    row = np.clip(np.floor(y).astype(np.int64), 0, h - 1)
    on_frame = in_depth & (x >= 0) & (x < w) & (y >= 0) & (y < h)
    padded = np.pad(np.where(image > 0, image, np.nan), 1, constant_values=np.nan)
    near = np.stack([padded[row + 1 + dy, col + 1 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=-1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-background neighbourhoods
        low, high = np.nanmin(near, axis=-1), np.nanmax(near, axis=-1)
    d = -points[:, 2]
    shown = on_frame & (d >= low * (1 - SHOWN_TOLERANCE)) & (d <= high * (1 + SHOWN_TOLERANCE))
    return float((hits.hit & ~shown).mean())


SHOWN_TOLERANCE = 0.02  # a hit within 2 % of the depth buffer's span round its pixel is on screen
# The warning's threshold is the screen-space AO layers' (offscreen.WARN_UNSEEN_FRACTION):
# on scripts/bench_gi.py's scenes at 160x90 the measure is 0.075 on both courts (the
# layer 0.03-0.05 low there at medium) and 0.215 in the Cornell box and the emitter room,
# seen through their open sides (0.07-0.27 low); inside a closed room, 0.92.


class DiffuseSSPass(Pass):
    name = "diffuse_ss"
    needs = ("grid", "surfaces", "gbuffer")
    makes = (LAYER.name,)
    layers = (LAYER,)
    parameters = {
        "slices": Param(4, 1, 32, "slices through the view vector per pixel (each searched both ways)"),
        "steps": Param(16, 1, 64, "depth samples per slice side"),
        "radius": Param(1.0, 1e-3, 100.0, "how far surfaces send light, as a fraction of the diagonal of the box "
                        "of visible points"),
        "thickness": Param(0.1, 1e-3, 100.0, "each depth sample hides what lies this far behind it, as a fraction "
                           "of the radius"),
        "resolution": Param(0.5, doc="gather at this fraction of the output size (the senders are read at full "
                            "size)", choices=RESOLUTIONS),
        "direct_samples": Param(1, 1, 65536, "paths per pixel of the direct light the surfaces send"),
        "bounces": Param(4, 1, 64, "at most this many bounces (the scene's diffuse bounces, if fewer), each one "
                         "more gather of the last one's light"),
        "batch": Param(4, 1, 256, "paths per pixel per draw (long draws can trip GPU watchdogs)"),
        "seed": RAY_SEED,
        **denoise.DENOISE_PARAMETERS,
    }
    Settings = ScreenSpaceGISettings
    presets = {
        "low": {"slices": 2, "steps": 8, "resolution": 0.25, "denoise": "fast"},
        "medium": {"slices": 4, "steps": 16, "resolution": 0.5, "denoise": "fast"},
        "high": {"slices": 8, "steps": 24, "resolution": 0.5, "direct_samples": 4, "denoise": "fast"},
        "ultra": {"slices": 16, "steps": 32, "resolution": 1.0, "direct_samples": 16, "denoise": "fast"},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        scene = frame.scene
        gbuffer = frame.resources["gbuffer"]
        visible = visible_box(frame)
        traced = trace_paths(frame, settings.direct_samples, settings.batch, settings.seed, 0)
        notes = frame.notes["diffuse_ss"] = {"misses": MISSES, **sources_note(scene, traced)}
        bounces = min(scene.light_paths.diffuse_vertices, settings.bounces)
        direct, colour = traced.direct(), traced.colour()
        gathered = np.zeros_like(direct)
        if visible is not None and traced.lit and bounces > 0:
            radius = settings.radius * float(np.linalg.norm(visible[1] - visible[0]))
            unseen = unseen_senders(frame, radius)
            notes.update(radius=radius, bounces=bounces, unseen_senders=round(unseen, 4),
                         warn_above=offscreen.WARN_UNSEEN_FRACTION)
            if unseen > offscreen.WARN_UNSEEN_FRACTION:
                frame.warnings["diffuse_ss"] = (
                    f"{LAYER.name}: {unseen:.0%} of the light-carrying directions within its radius ({radius:.3g}) "
                    "meet surfaces the screen does not show (off screen, behind the camera or hidden): it may miss "
                    "that share of the indirect light (diffuse_indirect traces everything)")
            mips = depth_mips(frame, gbuffer, radius)
            for _ in range(bounces):  # each gather carries the last one's light a bounce further
                gathered = self.gather(frame, settings, mips, radius, (direct + gathered) * colour)
        indirect = denoised(frame, LAYER.name, settings, gathered, (0.0, np.inf), denoise.LUMINANCE_STOPS)
        frame.resources[LAYER.name] = place_in_output(frame, indirect[::-1].astype(np.float32), 0.0)

    @staticmethod
    def gather(frame: Frame, settings: ScreenSpaceGISettings, mips, radius: float, sent: np.ndarray) -> np.ndarray:
        """One bounce (``gi/indirect_ss.frag``) of the light ``sent`` by each pixel's
        surface ((H, W, 3), GL row order), colour-free at the receiver, gathered at
        ``resolution`` and brought back to full size depth- and normal-aware
        (``gi/upsample_rgb.frag``)."""
        full = frame.resources["gbuffer"]
        low = gbuffer_at(frame, settings.resolution)
        rgba = np.concatenate([sent, np.ones((*sent.shape[:2], 1), np.float32)], axis=-1)
        with GLObjects() as scratch:
            light = scratch.own(gl.data_texture(full.size, 4, np.ascontiguousarray(rgba, np.float32).tobytes()))
            target = scratch.target(low.size, 4)
            gl.fullscreen("gi/indirect_ss.frag", target.fbo,
                          {"u_depth_mips": mips.texture, "u_low_depth": low.depth, "u_low_normal": low.normal,
                           "u_normal": full.normal, "u_radiance": light},
                          {**camera_uniforms(frame, full.size), **mips.uniforms(), "u_radius": radius,
                           "u_slices": settings.slices, "u_steps": settings.steps, "u_thickness": settings.thickness,
                           "u_seed": settings.seed & 0xFFFFFFFF})
            if settings.resolution == 1.0:
                return np.ascontiguousarray(texture_rows(target.texture, 4)[..., :3])
            up = scratch.target(full.size, 4)
            gl.fullscreen("gi/upsample_rgb.frag", up.fbo,
                          {"u_light": target.texture, "u_low_depth": low.depth, "u_low_normal": low.normal,
                           "u_normal": full.normal, "u_depth": full.depth},
                          {**camera_uniforms(frame, full.size), "u_plane_tolerance": UPSAMPLE_TOLERANCE})
            return np.ascontiguousarray(texture_rows(up.texture, 4)[..., :3])


RAY_REACH[LAYER.name] = RAY_REACH["diffuse_indirect"]
