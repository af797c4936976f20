"""The scene's lights on the GPU (``shaders/raytrace/lights.glsl``), in Cycles' units.

Blender gives a light's power (W; the sun: W/m^2); what a renderer integrates is the
radiance of the light's shape. Cycles' conversions, measured against Blender 5.3 renders
of a white diffuse plane (Diffuse Direct = E / pi):
  point and spot: intensity P / (4 pi); with radius r the disk or sphere seen from the
                  shading point has radiance P / (4 pi * pi r^2)
  sun:            irradiance S at normal incidence
  area:           radiance P / (pi A) (A the light's area), P / pi when not normalised
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gpu_layout import LIGHT_TEXELS
from ..scene import AREA_SHAPES, LIGHT_TYPES, Lights

POINT, SUN, SPOT, AREA = (LIGHT_TYPES.index(k) for k in ("POINT", "SUN", "SPOT", "AREA"))


def half_extents(lights: Lights) -> np.ndarray:
    """(L, 2) half sizes of area lights along axis_u, axis_v (a square repeats size_x)."""
    shape = np.asarray(AREA_SHAPES)[lights.shape]
    square = (shape == "SQUARE") | (shape == "DISK")
    sy = np.where(square, lights.size[:, 0], lights.size[:, 1])
    return np.stack([lights.size[:, 0], sy], axis=1) * 0.5


def radiance(lights: Lights) -> np.ndarray:
    """(L, 3) what ``lights.glsl`` multiplies its geometric terms by (see the module doc)."""
    kind = lights.kind
    out = lights.color.copy()
    local = (kind == POINT) | (kind == SPOT)
    out[local] /= 4.0 * np.pi
    with_radius = local & (lights.radius > 0)
    out[with_radius] /= (np.pi * lights.radius[with_radius] ** 2)[:, None]
    area = kind == AREA
    h = half_extents(lights)
    ellipse = np.isin(np.asarray(AREA_SHAPES)[lights.shape], ("DISK", "ELLIPSE"))
    extent = np.where(ellipse, np.pi, 4.0) * h[:, 0] * h[:, 1]
    normalised = area & lights.normalize & (extent > 0)
    out[area] /= np.pi
    out[normalised] /= extent[normalised][:, None]
    out[area & (extent <= 0)] = 0.0  # a zero-size area light emits nothing
    return out


def pack(lights: Lights) -> np.ndarray:
    """(1, LIGHT_TEXELS * L, 4) float32 texels, layout in ``lights.glsl``."""
    n = lights.count
    data = np.zeros((max(1, n), LIGHT_TEXELS, 4), np.float64)
    if n:
        h = half_extents(lights)
        ellipse = np.isin(np.asarray(AREA_SHAPES)[lights.shape], ("DISK", "ELLIPSE"))
        data[:n, 0, :3], data[:n, 0, 3] = lights.position, lights.kind
        data[:n, 1, :3], data[:n, 1, 3] = _unit(lights.direction), lights.cast_shadow
        data[:n, 2, :3], data[:n, 2, 3] = _unit(lights.axis_u), h[:, 0]
        data[:n, 3, :3], data[:n, 3, 3] = _unit(lights.axis_v), h[:, 1]
        data[:n, 4, :3] = radiance(lights)
        data[:n, 4, 3] = ellipse * 1 + (~lights.soft_falloff) * 2
        tan_half = np.tan(np.minimum(lights.angle, np.pi - 1e-6) * 0.5)
        cos_half = np.cos(np.clip(lights.spot_size, 0.0, np.pi) * 0.5)
        data[:n, 5, 0] = np.where(lights.kind == SUN, tan_half, lights.radius)
        data[:n, 5, 1] = cos_half
        data[:n, 5, 2] = (1.0 - cos_half) * np.clip(lights.spot_blend, 0.0, 1.0)
    return data.reshape(1, -1, 4).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    if (length <= 0).any():
        raise GILayersError("a light has a zero-length direction or axis")
    return v / length


def light_texture(lights: Lights):
    """The packed lights as a texture, and the uniforms ``lights.glsl`` reads."""
    ctx = gl.context()
    data = pack(lights)
    if data.shape[1] > ctx.info["GL_MAX_TEXTURE_SIZE"]:
        raise GILayersError(
            f"{lights.count} lights do not fit in one row of this GPU's textures "
            f"(at most {ctx.info['GL_MAX_TEXTURE_SIZE'] // LIGHT_TEXELS})"
        )
    tex = gl.data_texture((data.shape[1], 1), 4, data.tobytes())
    return tex, {"u_light_count": lights.count}


def reach(lights: Lights, visible: tuple[np.ndarray, np.ndarray], which: np.ndarray | None = None):
    """The box shadow rays from ``visible`` towards ``lights`` (rows ``which``) can touch:
    the visible box grown over each light's shape; None (anywhere) with a sun."""
    which = np.ones(lights.count, bool) if which is None else which
    if (lights.kind[which] == SUN).any():
        return None
    lo, hi = visible[0].copy(), visible[1].copy()
    h = half_extents(lights)
    for i in np.flatnonzero(which):
        if lights.kind[i] == AREA:
            extent = np.abs(lights.axis_u[i]) * h[i, 0] + np.abs(lights.axis_v[i]) * h[i, 1]
        else:
            extent = np.full(3, lights.radius[i])
        lo = np.minimum(lo, lights.position[i] - extent)
        hi = np.maximum(hi, lights.position[i] + extent)
    return lo, hi
