"""What every screen-space AO method shares: the G-buffer at the AO resolution, the
depth-aware blur and upsampling after it, and the uniforms that describe the camera.

An AO method pass renders raw AO into a one-channel texture at ``resolution`` times
the output size; ``finish_ao`` blurs it there (separable, bilateral), upsamples it
depth-aware to full resolution, and reads it back as a layer: 1 = unoccluded, 0 for
background pixels (as Cycles' AO pass).
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..graph import Frame, LayerSpec
from ..params import Param
from .gbuffer import gbuffer_pixels, place_in_output, read_texture

RESOLUTIONS = (1.0, 0.5, 0.25)

SHARED_PARAMETERS = {
    "resolution": Param(1.0, doc="evaluate AO at this fraction of the output size", choices=RESOLUTIONS),
    "blur_radius": Param(7, 0, 32, "bilateral blur taps each side, at the AO resolution (7: the classic 15x15; 0: off)"),
    "blur_tolerance": Param(0.02, 1e-5, 1.0, "blur/upsample: largest distance from the tangent plane, relative to depth"),
}


def ao_layer_spec(name: str, description: str) -> LayerSpec:
    return LayerSpec(name, name.upper(), ("V",), description)


def camera_uniforms(frame: Frame, size: tuple[int, int]) -> dict:
    camera = frame.scene.camera
    return {
        "u_viewplane": tuple(float(v) for v in camera.window_viewplane()),
        "u_orthographic": camera.projection == "ORTHO",
        "u_size": (float(size[0]), float(size[1])),
    }


def gbuffer_at(frame: Frame, resolution: float) -> dict:
    """The G-buffer (``normal``, ``depth`` textures, ``size``) at ``resolution``.

    Half and quarter resolutions are made once per frame by checkerboard min/max
    downsampling and shared by every method that asks for them.
    """
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution must be one of {RESOLUTIONS}, got {resolution}")
    key = f"gbuffer@{resolution}"
    if resolution == 1.0:
        return frame.resources["gbuffer"]
    if key not in frame.resources:
        source = gbuffer_at(frame, resolution * 2)
        ctx = gl.context()
        size = tuple(max(1, (s + 1) // 2) for s in source["size"])
        normal = ctx.texture(size, 4, dtype="f4")
        depth = ctx.texture(size, 1, dtype="f4")
        for tex in (normal, depth):
            tex.filter = (ctx.NEAREST, ctx.NEAREST)  # a texel is a surface sample: never blend two
        fbo = ctx.framebuffer(color_attachments=[normal, depth])
        gl.fullscreen("ao/downsample.frag", fbo, {"u_normal": source["normal"], "u_depth": source["depth"]},
                      {**camera_uniforms(frame, source["size"]), "u_low_size": (float(size[0]), float(size[1]))})
        frame.resources[key] = {"normal": normal, "depth": depth, "fbo": fbo, "size": size}
    return frame.resources[key]


def ao_target(frame: Frame, size: tuple[int, int], key: str, components: int = 1) -> dict:
    """A float render target (one channel unless asked), released with the frame."""
    ctx = gl.context()
    tex = ctx.texture(size, components, dtype="f4")
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    fbo = ctx.framebuffer(color_attachments=[tex])
    frame.resources[key] = {"texture": tex, "fbo": fbo}
    return frame.resources[key]


def denoise_to_full(frame: Frame, name: str, texture, resolution: float, values: dict):
    """The texture's red channel blurred (at the AO resolution) and upsampled to the
    output size, depth-aware both times; returns the resulting texture.

    Targets are keyed by ``name`` so that several signals of one frame (AO, each
    bent-normal component) keep their own.
    """
    low = gbuffer_at(frame, resolution)
    radius = int(values["blur_radius"])
    tolerance = float(values["blur_tolerance"])
    if radius > 0:
        ping = ao_target(frame, low["size"], f"{name}:blur_h")
        pong = ao_target(frame, low["size"], f"{name}:blur_v")
        for direction, src, dst in (((1.0, 0.0), texture, ping), ((0.0, 1.0), ping["texture"], pong)):
            gl.fullscreen(
                "ao/blur.frag", dst["fbo"],
                {"u_ao": src, "u_normal": low["normal"], "u_depth": low["depth"]},
                {**camera_uniforms(frame, low["size"]), "u_direction": direction, "u_radius": radius,
                 "u_plane_tolerance": tolerance},
            )
        texture = pong["texture"]
    if resolution != 1.0:
        full = frame.resources["gbuffer"]
        up = ao_target(frame, full["size"], f"{name}:upsampled")
        gl.fullscreen(
            "ao/upsample.frag", up["fbo"],
            {"u_ao": texture, "u_low_depth": low["depth"], "u_normal": full["normal"], "u_depth": full["depth"]},
            {**camera_uniforms(frame, full["size"]), "u_plane_tolerance": tolerance},
        )
        texture = up["texture"]
    return texture


def finish_ao(frame: Frame, name: str, raw: dict, resolution: float, values: dict) -> np.ndarray:
    """Blur (at the AO resolution), upsample to full size, read back as a layer."""
    ao = read_texture(denoise_to_full(frame, name, raw["texture"], resolution, values), 1)
    covered = gbuffer_pixels(frame, "depth") > 0
    ao = np.where(covered, np.clip(np.nan_to_num(ao, nan=1.0), 0.0, 1.0), np.float32(0.0))
    return place_in_output(frame, ao.astype(np.float32), 0.0)
