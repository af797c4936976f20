"""The world's light on the GPU: a uniform colour, or an Environment Texture sampled by
importance (``raytrace/world.glsl`` reads both).

An equirectangular map is importance sampled as a piecewise-constant density over its
pixels (Pharr, Jakob & Humphreys, PBRT 3rd ed., 14.2.4): pixel (i, j) is chosen with
probability proportional to its luminance x sin(theta_j) (theta_j its row's polar
angle: the pixel's share of the sphere), then a uniform point inside it. One
cumulative table over all pixels in row order, in the map texture's alpha: the shader
picks a pixel by one binary search and takes its probability as the difference of two
stored entries, so the density it divides by is exactly the one it sampled with, to the
last bit of float32 (a pixel too dim to move the table is never picked, and its light
comes with the bounces alone). Maps wider than ``box_filter.SIDE_LIMIT`` are box-filtered
down first (the average keeps each block's light; a diffuse surface integrates far
wider than a block).
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from ..scene import SceneArrays, WorldMap
from . import box_filter
from .emitters import LUMINANCE


def reduction(world_map: WorldMap) -> int:
    """The side of the pixel blocks the map is box-filtered by (1: none): by its
    width, which an equirectangular map has twice its height of."""
    return box_filter.reduction(world_map.radiance.shape[1])


def reduced(world_map: WorldMap) -> np.ndarray:
    """The map's radiance, box-filtered to at most ``box_filter.SIDE_LIMIT`` wide."""
    return box_filter.box_filtered(world_map.radiance, reduction(world_map))


def sampling_table(radiance: np.ndarray) -> tuple[np.ndarray, float]:
    """(H, W) float32 cumulative choice probability of the pixels in row order (row 0
    first), the last exactly 1; and the total weight sum(lum x sin theta)."""
    h, w, _ = radiance.shape
    theta = np.pi * (1.0 - (np.arange(h) + 0.5) / h)  # row 0 at v = 0: the bottom, theta = pi
    weight = (radiance.astype(np.float64) @ LUMINANCE) * np.sin(theta)[:, None]
    total = float(weight.sum())
    if not total > 0:
        return np.ones((h, w), np.float32), 0.0
    table = (np.cumsum(weight.reshape(-1)) / total).reshape(h, w)
    table[-1, -1] = 1.0
    return table.astype(np.float32), total


def world_textures(scene: SceneArrays, owner: GLObjects) -> tuple[dict, dict]:
    """The sampler and uniforms of ``raytrace/world.glsl`` for ``scene``'s world, the
    texture ``owner``'s to release (a one-texel stand-in without a map: every sampler a
    shader declares is bound)."""
    view_to_world = scene.camera.camera_to_world[:3, :3]
    world_map = scene.world_map
    if world_map is None:
        return ({"u_world_map_texture": owner.texture((1, 1), 4)},
                {"u_world": tuple(float(c) for c in scene.world_color), "u_world_map": False})
    radiance = reduced(world_map)
    table, total = sampling_table(radiance)
    h, w, _ = radiance.shape
    texels = np.concatenate([radiance, table[..., None]], axis=-1)
    ctx = gl.context()
    image = owner.own(ctx.texture((w, h), 4, np.ascontiguousarray(texels, np.float32).tobytes(), dtype="f4"))
    image.filter = (ctx.LINEAR, ctx.LINEAR)  # rgb read bilinear; the table (alpha) by texelFetch
    image.repeat_x, image.repeat_y = True, False  # around in longitude, clamped at the poles
    view_to_map = world_map.world_to_map @ view_to_world
    return ({"u_world_map_texture": image},
            {"u_world": (0.0, 0.0, 0.0), "u_world_map": total > 0, "u_world_size": (w, h),
             "u_view_to_map": np.asarray(view_to_map, np.float32)})


def sampled_size(world_map: WorldMap) -> tuple[int, int]:
    """(width, height) of the map as it is sampled."""
    h, w = world_map.radiance.shape[:2]
    return box_filter.filtered_size(w, h, reduction(world_map))


def world_emits(scene: SceneArrays) -> bool:
    """Whether the world gives any light."""
    if scene.world_map is not None:
        return bool((scene.world_map.radiance > 0).any())
    return max(scene.world_color) > 0
