"""What the ray-traced colour layers shade a hit with, as one texture: per scene
instance ``SHADING_TEXELS`` texels, then the base colour images (``raytrace/shading.glsl``).

Per instance: (albedo, glass IOR), (emission, 0; the diffuse pass puts the emitter
density p_A there), the placement of its base colour image in the rows below, (x0, y0,
width, height; width 0: none), and (interpolation, extension, sRGB-encoded, weight),
codes into ``IMAGE_INTERPOLATIONS`` / ``IMAGE_EXTENSIONS``.

The images share the texture with the instances' rows (one sampler, where a program
may have no more than 16), laid on shelves across its width, each read texel by texel
(the shader filters and wraps by hand, as Cycles does). An image with a side above
``IMAGE_SIDE_LIMIT`` is box-filtered down by a whole factor first, in linear colour
(its encoded sRGB values decoded): a diffuse bounce integrates over far more than a
block, and the report says so. A scene without images has no image rows: it costs
nothing more than the instances' texels.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gpu_layout import SHADING_ROW_BITS, SHADING_TEXELS
from ..scene import DEFAULT_ALBEDO, IMAGE_EXTENSIONS, IMAGE_INTERPOLATIONS, BaseColorImage, SceneArrays, srgb_to_linear
from .world import box_filtered

ATLAS_WIDTH = SHADING_TEXELS << SHADING_ROW_BITS  # the texture's width: a row of instances
IMAGE_SIDE_LIMIT = 2048


def instance_shading(scene: SceneArrays) -> np.ndarray:
    """(I, SHADING_TEXELS, 4) float32 per scene instance, without image placements
    (``shading_texture`` adds them): what the shader looks a hit's shading up by (a
    flattened triangle and an instanced mesh's instance both name their scene instance)."""
    data = np.zeros((max(1, scene.instance_mesh.size), SHADING_TEXELS, 4), np.float32)
    shading = scene.instance_shading
    if shading is None:
        data[:, 0, :3] = DEFAULT_ALBEDO
    else:
        count = scene.instance_mesh.size
        data[:count, 0, :3] = shading.albedo
        data[:count, 0, 3] = shading.glass_ior
        data[:count, 1, :3] = shading.emission
    return data


def reduction(image: BaseColorImage) -> int:
    """The side of the pixel blocks an image is box-filtered by (1: none)."""
    return max(1, int(np.ceil(max(image.pixels.shape[:2]) / IMAGE_SIDE_LIMIT)))


def sampled_pixels(image: BaseColorImage) -> tuple[np.ndarray, bool]:
    """An image's pixels as the GPU holds them, and whether they are sRGB-encoded."""
    factor = reduction(image)
    if factor == 1:
        return image.pixels, image.srgb
    linear = srgb_to_linear(image.pixels) if image.srgb else image.pixels
    return box_filtered(linear, factor), False


def shelf_layout(sizes: list[tuple[int, int]], width: int) -> tuple[np.ndarray, int]:
    """(N, 2) int corners (x, y) placing rectangles of ``sizes`` (w, h) side by side on
    shelves ``width`` wide, tallest first; and the height they take."""
    corners = np.zeros((len(sizes), 2), np.int64)
    x = y = shelf = 0
    for i in sorted(range(len(sizes)), key=lambda i: -sizes[i][1]):
        w, h = sizes[i]
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        corners[i] = (x, y)
        x, shelf = x + w, max(shelf, h)
    return corners, y + shelf


def shading_texture(scene: SceneArrays, rows: np.ndarray | None = None):
    """The shading texture of ``scene``: ``rows`` (default ``instance_shading``) with
    each instance's image placement, then the images."""
    rows = instance_shading(scene) if rows is None else rows.copy()
    instance_rows = gl.rows_for(rows.shape[0], SHADING_ROW_BITS)
    images = [sampled_pixels(image) for image in scene.images]
    corners, atlas_rows = shelf_layout([(p.shape[1], p.shape[0]) for p, _ in images], ATLAS_WIDTH)
    height = instance_rows + atlas_rows
    limit = gl.context().info["GL_MAX_TEXTURE_SIZE"]
    if height > limit:
        raise GILayersError(f"the scene's {len(images)} base colour images need {atlas_rows} rows of {ATLAS_WIDTH} "
                            f"texels, over this GPU's texture limit of {limit}")
    data = np.zeros((height, ATLAS_WIDTH, 4), np.float32)
    shading = scene.instance_shading
    if images and shading is not None:
        count = scene.instance_mesh.size
        which = shading.image
        textured = which >= 0
        sizes = np.array([p.shape[1::-1] for p, _ in images], np.float32)  # (w, h)
        codes = np.array([[IMAGE_INTERPOLATIONS.index(image.interpolation), IMAGE_EXTENSIONS.index(image.extension),
                           float(srgb)] for image, (_, srgb) in zip(scene.images, images, strict=True)], np.float32)
        placement = np.concatenate([corners + [0, instance_rows], sizes], axis=1).astype(np.float32)
        rows[:count][textured, 2] = placement[which[textured]]
        rows[:count][textured, 3, :3] = codes[which[textured]]
        rows[:count][textured, 3, 3] = shading.image_weight[textured]
    padded = np.zeros((instance_rows << SHADING_ROW_BITS, SHADING_TEXELS, 4), np.float32)
    padded[:rows.shape[0]] = rows
    data[:instance_rows] = padded.reshape(instance_rows, ATLAS_WIDTH, 4)
    for (pixels, _), (x, y) in zip(images, corners, strict=True):
        h, w, _ = pixels.shape
        data[instance_rows + y:instance_rows + y + h, x:x + w, :3] = pixels
    return gl.data_texture((ATLAS_WIDTH, height), 4, data.tobytes(), "f4")


def images_note(scene: SceneArrays) -> list[str]:
    """What the report says of the base colour images: each one's size as sampled."""
    notes = []
    for image in scene.images:
        h, w = image.pixels.shape[:2]
        factor = reduction(image)
        sampled = f", box-filtered to {-(-w // factor)}x{-(-h // factor)}" if factor > 1 else ""
        notes.append(f"{image.name!r} ({w}x{h}{sampled}, {image.interpolation}, {image.extension})")
    return notes
