"""Denoising of ray-traced layers and bakes: the same error from a tenth of the rays.

A ray-traced layer at 1-4 rays per texel is noise around an unbiased mean; most of
that noise can be averaged away over neighbours that lie on the same surface, because
AO, shadows and indirect light vary smoothly along a surface and jump only where the
geometry does (an edge, a crease, another object in front). The guides are the
surface samples the rays left from (``raytrace/surfaces.glsl``), so the filter sees
exactly the geometry the estimate was made on, on screen and in a UV layout alike.

``fast`` is an edge-avoiding a-trous wavelet filter (Dammertz et al. 2010) with SVGF's
edge stops (Schied et al. 2017): a spatial variance estimate, then ``iterations``
levels of a 5x5 kernel whose holes double per level (``shaders/denoise/``).
``quality`` hands the layer to Intel Open Image Denoise, where the host provides it
(Blender's own library, else its compositor's Denoise node: ``QUALITY_DENOISER``).

The filter is a weighted mean, so it is exact on constant signals (an unoccluded
floor stays exactly 1) and adds bias only where the true signal curves within its
support; ``mean_shift`` measures how far it moved the mean of a layer, which for an
unbiased input estimates the bias it added on average.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import gl
from .errors import GILayersError
from .gl_objects import GLObjects
from .params import Param, PassSettings, resolve
from .readback import texture_rows

MODES = ("off", "fast", "quality")
DENOISE_PARAMETERS = {
    "denoise": Param("off", doc="denoiser: off (the raw, unbiased estimate), fast (edge-aware a-trous, GLSL) "
                     "or quality (Open Image Denoise, in Blender)", choices=MODES),
    "denoise_iterations": Param(4, 1, 8, "fast denoiser: a-trous levels (the support doubles per level: 4 spans 61 texels)"),
}


@dataclass(frozen=True)
class DenoiseSettings(PassSettings):
    """``DENOISE_PARAMETERS``, which every ray-traced layer has."""

    denoise: str
    denoise_iterations: int


# The luminance stop's width per a-trous level, in standard deviations of the local
# noise (SVGF's sigma_l = 4); 0: none; the last entry repeats. None on the first two
# levels (atrous.frag says why). Tuned at 960x540 on corner_room, scanned, thin_plates
# and showcase (1-2 rays against 256): the stop from the third level halves the error
# on thin_plates, whose AO varies along flat plates, for +0.002 of mean shift elsewhere.
LUMINANCE_STOPS = (0.0, 0.0, 4.0)
# Signals with edges the guides do not hold (a shadow a light casts on a flat floor, a
# mirror image of other objects) stop at luminance on every level.
IMAGE_LUMINANCE_STOPS = (4.0,)

# (image (H, W, C) float32, normal (H, W, 3) guide or None) -> (denoised image, the way
# it ran, for the report); set by the host that can run Open Image Denoise (the Blender
# side), None where none can.
QUALITY_DENOISER: Callable[[np.ndarray, np.ndarray | None], tuple[np.ndarray, str]] | None = None


@dataclass(frozen=True)
class Footprint:
    """World size of one texel: ``constant + per_depth * planar depth``. A perspective
    camera has ``per_depth`` = the view plane's width per pixel; orthographic cameras
    and bakes a constant. ``stretch_limit`` > 0 rejects neighbours farther apart on
    the object than that many times their distance in texels (UV islands side by
    side in an image); 0 on screen."""

    constant: float
    per_depth: float = 0.0
    stretch_limit: float = 0.0

    def uniforms(self) -> dict:
        return {"u_footprint": (float(self.constant), float(self.per_depth)), "u_stretch_limit": float(self.stretch_limit)}


def reach(iterations: int, luminance_stops: tuple[float, ...] = LUMINANCE_STOPS) -> int:
    """How many texels away a texel's denoised value can draw from: each level's 5x5
    taps at twice its step (its 3x3 variance smoothing lies within them), plus the 7x7
    variance pass a schedule stopping on its first level runs first. Tiles filtered
    with an apron this wide join without seams."""
    return 2 * ((1 << int(iterations)) - 1) + (3 if luminance_stops[0] > 0 else 0)


def camera_footprint(camera, size: tuple[int, int]) -> Footprint:
    left, right, _, _ = camera.window_viewplane()
    per_pixel = (right - left) / size[0]
    if camera.projection == "ORTHO":
        return Footprint(per_pixel)
    return Footprint(0.0, per_pixel)


def atrous_texture(owner: GLObjects, signal, components: int, guides: dict, size: tuple[int, int],
                   footprint: Footprint, iterations: int, luminance_stops: tuple[float, ...] = LUMINANCE_STOPS):
    """The fast denoiser on the GPU: ``signal`` a texture holding the layer in r (one
    component) or rgb (three), ``guides`` the ``u_surface_position`` and
    ``u_surface_normal`` textures of the same size. Returns an RGBA32F texture: rgb the
    denoised signal, a its remaining variance; it and the levels before it are
    ``owner``'s. ``luminance_stops``: per level, as ``LUMINANCE_STOPS`` (the last repeats)."""
    targets = [owner.target(size, 4), owner.target(size, 4)]
    textures = {"u_surface_position": guides["u_surface_position"], "u_surface_normal": guides["u_surface_normal"]}
    uniforms = footprint.uniforms()
    # A schedule with no stop on its first level lets that level estimate the
    # variance itself; otherwise the variance pass comes first (atrous.frag).
    estimate = luminance_stops[0] == 0.0
    source, source_components, written = signal, int(components), 0
    if not estimate:
        gl.fullscreen("denoise/variance.frag", targets[0].fbo, {"u_signal": signal, **textures},
                      {**uniforms, "u_components": source_components})
        source, source_components, written = targets[0].texture, 3, 1
    for level in range(int(iterations)):
        target = targets[written % 2]
        gl.fullscreen("denoise/atrous.frag", target.fbo, {"u_signal": source, **textures},
                      {**uniforms, "u_step": 1 << level, "u_components": source_components,
                       "u_sigma_luminance": luminance_stops[min(level, len(luminance_stops) - 1)],
                       "u_estimate_variance": estimate and level == 0})
        source, source_components, written = target.texture, 3, written + 1
    return source


def upload_guides(owner: GLObjects, position: np.ndarray, normal: np.ndarray) -> dict:
    """Guide textures for ``atrous`` from arrays, ``owner``'s to release: ``position``
    (H, W, 4) xyz + 1 where there is a surface, ``normal`` (H, W, 3 or 4) unit normals,
    in the image's row order."""
    h, w = position.shape[:2]
    textures = {}
    for name, data in (("u_surface_position", position), ("u_surface_normal", normal)):
        data = np.ascontiguousarray(data, dtype=np.float32)
        if data.shape[2] == 3:
            data = np.concatenate([data, np.zeros((h, w, 1), np.float32)], axis=2)
        textures[name] = owner.texture((w, h), 4, data.tobytes())
    return textures


def atrous(image: np.ndarray, guides: dict, footprint: Footprint, iterations: int,
           luminance_stops: tuple[float, ...] = LUMINANCE_STOPS) -> np.ndarray:
    """The fast denoiser on an (H, W, C) float32 array (C 1 or 3) in the guides' row
    order; returns the same shape."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    h, w, components = image.shape
    if components not in (1, 3):
        raise ValueError(f"denoise: expected 1 or 3 channels, got {components}")
    with GLObjects() as scratch:
        upload = scratch.texture((w, h), components, image.tobytes())
        texture = atrous_texture(scratch, upload, components, guides, (w, h), footprint, iterations, luminance_stops)
        return texture_rows(texture, 4)[..., :components].copy()


def require_quality(key: str) -> None:
    """One clear error, before any work, where ``quality`` was asked and no host gives OIDN."""
    if QUALITY_DENOISER is None:
        raise GILayersError(f"{key}=quality needs Open Image Denoise, which only Blender provides here; "
                            "run inside Blender (or the bpy module), or use fast")


def check_settings(passes, settings) -> None:
    """Refuse, before any work, a ``quality`` denoiser this process cannot run."""
    for p in passes:
        if "denoise" in p.parameters and resolve(p.name, p.parameters, p.presets, settings)["denoise"] == "quality":
            require_quality(f"{p.name}.denoise")


def quality(image: np.ndarray, normal: np.ndarray | None) -> tuple[np.ndarray, str]:
    """Open Image Denoise through the host (any row order, the same for both arrays):
    the denoised image and the way the host ran it."""
    require_quality("denoise")
    return QUALITY_DENOISER(image, normal)


def mean_shift(raw: np.ndarray, denoised: np.ndarray, covered: np.ndarray) -> float:
    """How far denoising moved the layer's mean over the covered texels."""
    if not covered.any():
        return 0.0
    return float(np.mean(denoised[covered], dtype=np.float64) - np.mean(raw[covered], dtype=np.float64))
