"""``depth_darkening`` and ``color_darkened``: unsharp masking the depth buffer
(Luft, Colditz & Deussen 2006, "Image Enhancement by Unsharp Masking the Depth Buffer").

The difference between a Gaussian-blurred depth buffer and the depth buffer itself,
Delta D = G * D - D, is negative where a pixel lies behind nearby foreground: the far
side of every silhouette. Its negative part darkens, which gives the method's look,
soft dark halos behind objects, while flat and smoothly curving areas stay untouched.

* Depth is normalised to the frame's covered range, D_n = (D - D_min) / (D_max - D_min)
  over covered pixels, as the paper works on a normalised depth buffer: the layer does
  not change when the scene is scaled or moved. Background pixels take D_max for the
  blur (so the background behind a silhouette darkens too) and are part of the layer.
* ``depth_darkening`` = clamp(1 + strength * min(Delta D_n, 0), 1 - max_darkening, 1):
  1 = untouched, lower = darker. Differences are summed tap minus centre, so equal
  depths give exact zeros, and differences below float32 resolution of the normalised
  depth (``NOISE_ULPS`` steps of D_max / range) are shrunk away: rounding never darkens.
  A frame whose covered depths span less than float noise (a plane facing the camera)
  has nothing to unmask and is exactly 1.
* The blur is a separable Gaussian on the GPU (``ao/depth_blur.frag``): a horizontal draw
  into one target, then a vertical draw reading it into another, which also applies the
  darkening. ``sigma_px`` is in output pixels, like every other screen-space radius of
  the project (the AO blur): a halo is as many pixels wide whatever the scene, and the
  GPU work per pixel is fixed by the setting. A render at another resolution wants the
  sigma scaled with it.
* ``color_darkened`` applies the same term to the caller's colour image (``--color``)
  in the paper's additive form, C' = C + lambda * min(Delta D_n, 0) * (1 - K) * alpha,
  i.e. C' = C - (1 - depth_darkening) * (1 - K) * alpha. K is the darkening colour
  (black: every channel loses the same amount, the paper's plain depth darkening; a
  colour: the halos take its tint; white: no effect). Colour is linear and
  premultiplied, so the amount is scaled by alpha (it darkens the surface, not the
  coverage), alpha itself is unchanged, and no channel is pushed below 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import gl
from ..graph import Frame, LayerSpec, Pass
from ..params import Param, PassSettings
from ..readback import gbuffer_pixels, place_in_output, read_texture
from .gbuffer import GBuffer

MAX_RADIUS = 192  # taps each side; the shader's weight array holds MAX_RADIUS + 1
MAX_SIGMA = MAX_RADIUS / 3.0
FLAT_RANGE = 1e-5  # covered depth range, relative to the farthest depth, below float32 noise
NOISE_ULPS = 16  # depth differences below this many float32 steps of the farthest depth are noise


def gaussian_weights(sigma: float) -> np.ndarray:
    """Weights for offsets 0..r (r = ceil(3 sigma)), normalised over -r..r."""
    radius = min(MAX_RADIUS, max(1, math.ceil(3.0 * sigma)))
    offsets = np.arange(radius + 1, dtype=np.float64)
    w = np.exp(-0.5 * (offsets / sigma) ** 2)
    w /= w[0] + 2.0 * w[1:].sum()
    return w.astype(np.float32)


@dataclass(frozen=True)
class DepthDarkeningSettings(PassSettings):
    sigma_px: float
    strength: float
    max_darkening: float


class DepthDarkeningPass(Pass):
    name = "depth_darkening"
    needs = ("gbuffer",)
    makes = ("depth_darkening",)
    layers = (LayerSpec(
        "depth_darkening", "DEPTH_DARKENING", ("V",),
        "depth-buffer unsharp masking (Luft et al. 2006): 1 = untouched, darker behind silhouettes; background included",
    ),)
    parameters = {
        "sigma_px": Param(6.0, 0.5, MAX_SIGMA, "Gaussian blur of the depth buffer: standard deviation in output pixels"),
        "strength": Param(4.0, 0.0, 1000.0, "lambda: darkening per unit of depth difference, depth normalised to the frame's covered range"),
        "max_darkening": Param(0.6, 0.0, 1.0, "the most any pixel is darkened: the layer never goes below 1 - this"),
    }
    Settings = DepthDarkeningSettings

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        gbuffer = frame.resources["gbuffer"]
        size = gbuffer.size
        depth = gbuffer_pixels(frame, "depth")
        covered = depth[depth > 0]
        layer = np.ones((size[1], size[0], 1), dtype=np.float32)
        if covered.size:
            d_min, d_max = float(covered.min()), float(covered.max())
            if d_max - d_min > FLAT_RANGE * d_max:
                layer = self._unsharp_mask(frame, gbuffer, d_min, d_max, settings)
        frame.resources["depth_darkening"] = place_in_output(frame, layer, 1.0)

    @staticmethod
    def _unsharp_mask(frame: Frame, gbuffer: GBuffer, d_min: float, d_max: float,
                      settings: DepthDarkeningSettings) -> np.ndarray:
        weights = gaussian_weights(settings.sigma_px)
        padded = np.zeros(MAX_RADIUS + 1, dtype=np.float32)
        padded[: weights.size] = weights
        rows = frame.gpu.target(gbuffer.size, components=2)
        result = frame.gpu.target(gbuffer.size)
        uniforms = {
            "u_weights": padded,
            "u_radius": int(weights.size - 1),
            "u_depth_min": d_min,
            "u_depth_max": d_max,
            "u_inv_range": 1.0 / (d_max - d_min),
            # Normalised depth is exact only to float32 steps of D_max / range: smaller
            # differences (rasteriser and summation rounding) are shrunk away.
            "u_noise": NOISE_ULPS * 2.0 ** -24 * d_max / (d_max - d_min),
            "u_strength": settings.strength,
            "u_floor": 1.0 - settings.max_darkening,
        }
        # Two targets: the vertical draw reads what the horizontal one wrote.
        gl.fullscreen("ao/depth_blur.frag", rows.fbo, {"u_depth": gbuffer.depth},
                      {**uniforms, "u_vertical": False})
        gl.fullscreen("ao/depth_blur.frag", result.fbo, {"u_depth": gbuffer.depth, "u_rows": rows.texture},
                      {**uniforms, "u_vertical": True})
        layer = read_texture(result.texture, 1)
        return np.clip(np.nan_to_num(layer, nan=1.0), 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class ColorDarkenedSettings(PassSettings):
    color_r: float
    color_g: float
    color_b: float


class ColorDarkenedPass(Pass):
    name = "color_darkened"
    needs = ("depth_darkening", "input:color")
    makes = ("color_darkened",)
    layers = (LayerSpec(
        "color_darkened", "ColorDarkened", ("R", "G", "B", "A"),
        "the --color image with depth_darkening applied (additive, towards the darkening colour); alpha kept",
    ),)
    parameters = {
        "color_r": Param(0.0, 0.0, 1.0, "darkening colour K, red (K = 0, 0, 0: plain darkening; 1, 1, 1: none)"),
        "color_g": Param(0.0, 0.0, 1.0, "darkening colour K, green"),
        "color_b": Param(0.0, 0.0, 1.0, "darkening colour K, blue"),
    }
    Settings = ColorDarkenedSettings

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        frame.resources["color_darkened"] = darken_colour(
            frame.inputs["color"], frame.resources["depth_darkening"],
            (settings.color_r, settings.color_g, settings.color_b),
        )


def darken_colour(colour: np.ndarray, darkening: np.ndarray, tint=(0.0, 0.0, 0.0)) -> np.ndarray:
    """C' = C - (1 - darkening) * (1 - K) * alpha per RGB channel; RGBA out, alpha kept
    (1 for an RGB input). Unchanged where ``darkening`` is 1, darker (by at least one
    float step) where it is less and the colour is positive; never pushed below 0."""
    h, w, channels = colour.shape
    out = np.empty((h, w, 4), dtype=np.float32)
    out[..., :3] = colour[..., :3]
    out[..., 3] = colour[..., 3] if channels == 4 else 1.0
    where = np.nonzero(darkening[..., 0] < 1.0)  # usually a small part of the frame: only it is computed
    rgb = out[where][:, :3]
    alpha = out[where][:, 3:4] if channels == 4 else np.float32(1.0)
    amount = (1.0 - darkening[where]) * (1.0 - np.asarray(tint, dtype=np.float32)) * alpha
    darker = rgb - amount
    # However little a pixel darkens, it comes out darker (at least one float step).
    darker = np.where(amount > 0, np.minimum(darker, np.nextafter(rgb, np.float32(-np.inf))), rgb)
    out[where + (slice(0, 3),)] = np.maximum(darker, np.minimum(rgb, 0.0))
    return out
