"""What every screen-space AO method shares: the G-buffer at the AO resolution, the
depth-aware blur and upsampling after it, and the uniforms that describe the camera.

An AO method pass renders raw AO into a one-channel texture at ``resolution`` times
the output size (``evaluate``: searching the guard band's larger G-buffer when the
frame has one, ``guard_band.py``, cropped back to the frame's texels); ``finish_ao``
blurs it there (separable, bilateral), upsamples it depth-aware to full resolution,
and reads it back as a layer: 1 = unoccluded, 0 for background pixels (as Cycles' AO
pass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..camera import PixelWindow
from ..gl_objects import RenderTarget
from ..graph import Frame, LayerSpec
from ..params import Param, PassSettings
from ..readback import gbuffer_pixels, place_in_output, read_texture
from . import offscreen
from .gbuffer import GBuffer

RESOLUTIONS = (1.0, 0.5, 0.25)
# The resource holding the guard band's full-resolution G-buffer (None without one).
GUARD_GBUFFER = "gbuffer:guard"
# What every screen-space AO pass reads: the frame's G-buffer, and the guard band's,
# which the frame's measure of what screen space cannot see sizes (offscreen.py).
SCREEN_SPACE_NEEDS = ("gbuffer", GUARD_GBUFFER)

SHARED_PARAMETERS = {
    "resolution": Param(1.0, doc="evaluate AO at this fraction of the output size", choices=RESOLUTIONS),
    "blur_radius": Param(7, 0, 32, "bilateral blur taps each side, at the AO resolution (7: the classic 15x15; 0: off)"),
    "blur_tolerance": Param(0.02, 1e-5, 1.0, "blur/upsample: largest distance from the tangent plane, relative to depth"),
}


@dataclass(frozen=True)
class AOSettings(PassSettings):
    """``SHARED_PARAMETERS``: where AO is evaluated and how it is denoised there."""

    resolution: float
    blur_radius: int
    blur_tolerance: float


def ao_layer_spec(name: str, description: str) -> LayerSpec:
    return LayerSpec(name, name.upper(), ("V",), description)


def camera_uniforms(frame: Frame, size: tuple[int, int], window: PixelWindow | None = None) -> dict:
    """``common/view.glsl``'s camera for a texture of ``size`` texels covering ``window``
    of the frame's pixels (None: the camera's rendered window)."""
    camera = frame.scene.camera
    return {
        "u_viewplane": tuple(float(v) for v in camera.window_viewplane(window)),
        "u_orthographic": camera.projection == "ORTHO",
        "u_size": (float(size[0]), float(size[1])),
    }


def gbuffer_at(frame: Frame, resolution: float, full: str = "gbuffer") -> GBuffer:
    """The G-buffer at ``resolution``: the frame's, or with ``full=GUARD_GBUFFER`` the
    guard band's.

    Half and quarter resolutions are made once per frame by checkerboard min/max
    downsampling and shared by every method that asks for them.
    """
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution must be one of {RESOLUTIONS}, got {resolution}")
    key = f"{full}@{resolution}"
    if resolution == 1.0:
        return frame.resources[full]
    if key not in frame.resources:
        source = gbuffer_at(frame, resolution * 2, full)
        size = tuple(max(1, (s + 1) // 2) for s in source.size)
        low = GBuffer.create(frame.gpu, size, window=source.window)
        gl.fullscreen("ao/downsample.frag", low.fbo, {"u_normal": source.normal, "u_depth": source.depth},
                      {**camera_uniforms(frame, source.size, source.window),
                       "u_low_size": (float(size[0]), float(size[1]))})
        frame.resources[key] = low
    return frame.resources[key]


def evaluate(frame: Frame, name: str, fragment: str, resolution: float, inputs, components: tuple[int, ...] = (1,)):
    """Run AO method ``name``'s ``fragment`` once per texel of the frame's G-buffer at
    ``resolution``; returns its outputs' textures (``components`` channels each) at that
    G-buffer's size, the first kept as the resource ``<name>:raw``: the estimate before
    denoising, which the tests compare with the integral it approximates.

    ``inputs(full, low)`` gives the shader's samplers and uniforms for the full-resolution
    G-buffer it searches and the one it evaluates. With a guard band these are the guard
    band's G-buffers, the shader runs only on the frame's texels among theirs (a scissor:
    its pixel coordinates, noise included, are the guard band's) and the outputs are
    cropped to the frame. The guard band's margins are multiples of
    ``offscreen.MARGIN_ALIGNMENT`` full-resolution pixels, so each reduced texel of the
    frame is one texel of the guard band's, drawn from the same pixels. The frame's
    measure of what screen space cannot see is reported for ``name``
    (``offscreen.note_layer``).
    """
    offscreen.note_layer(frame, name)
    low = gbuffer_at(frame, resolution)
    guard = frame.resources.get(GUARD_GBUFFER)
    if guard is None:
        outputs = [frame.gpu.target(low.size, c) for c in components]
        textures, uniforms = inputs(frame.resources["gbuffer"], low)
        gl.fullscreen(fragment, _framebuffer(frame, outputs), textures, uniforms)
    else:
        guard_low = gbuffer_at(frame, resolution, GUARD_GBUFFER)
        camera_window = frame.scene.camera.window()
        offset = (int((camera_window.x0 - guard.window.x0) * resolution),
                  int((camera_window.y0 - guard.window.y0) * resolution))
        wide = [frame.gpu.target(guard_low.size, c) for c in components]
        textures, uniforms = inputs(guard, guard_low)
        gl.fullscreen(fragment, _framebuffer(frame, wide), textures, uniforms, region=(*offset, *low.size))
        outputs = []
        for target, c in zip(wide, components, strict=True):
            outputs.append(frame.gpu.target(low.size, c))
            gl.fullscreen("ao/crop.frag", outputs[-1].fbo, {"u_source": target.texture}, {"u_offset": offset})
    frame.resources[f"{name}:raw"] = outputs[0]
    return [target.texture for target in outputs]


def _framebuffer(frame: Frame, targets: list[RenderTarget]):
    return targets[0].fbo if len(targets) == 1 else frame.gpu.framebuffer([t.texture for t in targets])


def denoise_to_full(frame: Frame, texture, settings: AOSettings):
    """The texture's red channel blurred (at the AO resolution) and upsampled to the
    output size, depth-aware both times; returns the resulting texture."""
    low = gbuffer_at(frame, settings.resolution)
    radius, tolerance = settings.blur_radius, settings.blur_tolerance
    if radius > 0:
        ping, pong = frame.gpu.target(low.size), frame.gpu.target(low.size)
        for direction, src, dst in (((1.0, 0.0), texture, ping), ((0.0, 1.0), ping.texture, pong)):
            gl.fullscreen(
                "ao/blur.frag", dst.fbo,
                {"u_ao": src, "u_normal": low.normal, "u_depth": low.depth},
                {**camera_uniforms(frame, low.size), "u_direction": direction, "u_radius": radius,
                 "u_plane_tolerance": tolerance},
            )
        texture = pong.texture
    if settings.resolution != 1.0:
        full = frame.resources["gbuffer"]
        up = frame.gpu.target(full.size)
        gl.fullscreen(
            "ao/upsample.frag", up.fbo,
            {"u_ao": texture, "u_low_depth": low.depth, "u_normal": full.normal, "u_depth": full.depth},
            {**camera_uniforms(frame, full.size), "u_plane_tolerance": tolerance},
        )
        texture = up.texture
    return texture


def finish_ao(frame: Frame, raw, settings: AOSettings) -> np.ndarray:
    """The raw AO texture blurred (at the AO resolution), upsampled to full size, read
    back as a layer."""
    ao = read_texture(denoise_to_full(frame, raw, settings), 1)
    covered = gbuffer_pixels(frame, "depth") > 0
    ao = np.where(covered, np.clip(np.nan_to_num(ao, nan=1.0), 0.0, 1.0), np.float32(0.0))
    return place_in_output(frame, ao.astype(np.float32), 0.0)
