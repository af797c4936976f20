"""What the ray-traced colour layers shade a hit with, as one texture: per scene
instance ``SHADING_TEXELS`` texels, then the base colour images (``raytrace/shading.glsl``).

Per instance: (albedo, glass IOR), (emission, 0; the diffuse pass puts the emitter
density p_A there), the placement of its base colour image in the rows below, (x0, y0,
width, height; width 0: none), and (interpolation, extension, sRGB-encoded, weight),
codes into ``IMAGE_INTERPOLATIONS`` / ``IMAGE_EXTENSIONS``.

The images share the texture with the instances' rows (one sampler, where a program
may have no more than 16), laid on shelves across its width, each read texel by texel
(the shader filters and wraps by hand, as Cycles does). An image with a side above
``box_filter.SIDE_LIMIT`` is box-filtered down by a whole factor first, in linear
colour (its encoded sRGB values decoded): a diffuse bounce integrates over far more
than a block, and the report says so. A scene without images has no image rows: it
costs nothing more than the instances' texels.

The images are laid out and uploaded once (``ImageAtlas``) and the texture kept from
one frame to the next while the images are the same (compared exactly, as the
G-buffer's mesh uploads are): an animation re-extracts every frame, but its textures
rarely change. Each pass writes only its instance rows into it before it traces
(``ImageAtlas.texture_for``), as they differ between passes (the diffuse pass's p_A).
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gpu_layout import SHADING_ROW_BITS, SHADING_TEXELS
from ..scene import DEFAULT_ALBEDO, IMAGE_EXTENSIONS, IMAGE_INTERPOLATIONS, BaseColorImage, SceneArrays, srgb_to_linear
from . import box_filter

ATLAS_WIDTH = SHADING_TEXELS << SHADING_ROW_BITS  # the texture's width: a row of instances
RESOURCE = "shading_atlas"  # the frame's ImageAtlas (frame.resources), shared by the passes


def instance_shading(scene: SceneArrays) -> np.ndarray:
    """(I, SHADING_TEXELS, 4) float32 per scene instance, without image placements
    (``ImageAtlas.texture_for`` adds them): what the shader looks a hit's shading up by (a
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
    return box_filter.reduction(max(image.pixels.shape[:2]))


def sampled_pixels(image: BaseColorImage) -> tuple[np.ndarray, bool]:
    """An image's pixels as the GPU holds them, and whether they are sRGB-encoded."""
    factor = reduction(image)
    if factor == 1:
        return image.pixels, image.srgb
    linear = srgb_to_linear(image.pixels) if image.srgb else image.pixels
    return box_filter.box_filtered(linear, factor), False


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


def _same_images(kept: list[BaseColorImage], images: list[BaseColorImage]) -> bool:
    return len(kept) == len(images) and all(
        (a.srgb, a.interpolation, a.extension) == (b.srgb, b.interpolation, b.extension)
        and (a.pixels is b.pixels or np.array_equal(a.pixels, b.pixels)) for a, b in zip(kept, images, strict=True))


class ImageAtlas:
    """A scene's base colour images laid out in the shading texture below ``rows``
    rows of instances, uploaded once; ``texture_for`` fills the instance rows."""

    def __init__(self, images: list[BaseColorImage], instance_rows: int):
        self.images, self.instance_rows = list(images), instance_rows
        sampled = [sampled_pixels(image) for image in images]
        corners, atlas_rows = shelf_layout([(p.shape[1], p.shape[0]) for p, _ in sampled], ATLAS_WIDTH)
        height = instance_rows + atlas_rows
        limit = gl.context().info["GL_MAX_TEXTURE_SIZE"]
        if height > limit:
            raise GILayersError(f"the scene's {len(images)} base colour images need {atlas_rows} rows of "
                                f"{ATLAS_WIDTH} texels, over this GPU's texture limit of {limit}")
        sizes = np.array([p.shape[1::-1] for p, _ in sampled], np.float32).reshape(-1, 2)  # (w, h)
        # (x0, y0, width, height) and (interpolation, extension, sRGB-encoded): texels 2 and 3's
        self.placement = np.concatenate([corners + [0, instance_rows], sizes], axis=1).astype(np.float32)
        self.codes = np.array([[IMAGE_INTERPOLATIONS.index(image.interpolation),
                                IMAGE_EXTENSIONS.index(image.extension), float(srgb)]
                               for image, (_, srgb) in zip(images, sampled, strict=True)], np.float32).reshape(-1, 3)
        # Texels outside the instance rows and the images are never read: left unwritten.
        self.texture = gl.data_texture((ATLAS_WIDTH, height), 4, None, "f4")
        for (pixels, _), (x, y) in zip(sampled, corners, strict=True):
            h, w, _ = pixels.shape
            texels = np.ones((h, w, 4), np.float32)
            texels[..., :3] = pixels
            self.texture.write(texels, viewport=(int(x), int(instance_rows + y), w, h))

    def holds(self, images: list[BaseColorImage], instance_rows: int) -> bool:
        return instance_rows == self.instance_rows and _same_images(self.images, images)

    def texture_for(self, scene: SceneArrays, rows: np.ndarray | None = None):
        """The shading texture with ``rows`` (default ``instance_shading``) and each
        instance's image placement in its instance rows."""
        rows = instance_shading(scene) if rows is None else rows.copy()
        shading = scene.instance_shading
        if self.images and shading is not None:
            count = scene.instance_mesh.size
            which = shading.image
            textured = which >= 0
            rows[:count][textured, 2] = self.placement[which[textured]]
            rows[:count][textured, 3, :3] = self.codes[which[textured]]
            rows[:count][textured, 3, 3] = shading.image_weight[textured]
        padded = np.zeros((self.instance_rows << SHADING_ROW_BITS, SHADING_TEXELS, 4), np.float32)
        padded[:rows.shape[0]] = rows
        self.texture.write(padded, viewport=(0, 0, ATLAS_WIDTH, self.instance_rows))
        return self.texture

    def release(self) -> None:
        self.texture.release()


class AtlasCache:
    """The latest frame's ``ImageAtlas``, kept for the next frame while its images stay."""

    def __init__(self):
        self.atlas: ImageAtlas | None = None
        gl.on_release(self.clear)

    def get(self, scene: SceneArrays) -> ImageAtlas:
        instance_rows = gl.rows_for(max(1, scene.instance_mesh.size), SHADING_ROW_BITS)
        if self.atlas is None or not self.atlas.holds(scene.images, instance_rows):
            self.clear()
            self.atlas = ImageAtlas(scene.images, instance_rows)
        return self.atlas

    def clear(self) -> None:
        if self.atlas is not None:
            self.atlas.release()
            self.atlas = None


ATLASES = AtlasCache()


def shading_atlas(frame) -> ImageAtlas:
    """The frame's ``ImageAtlas``, looked up once and shared by its passes (it outlives
    the frame: ``ATLASES`` keeps it)."""
    if RESOURCE not in frame.resources:
        frame.resources[RESOURCE] = ATLASES.get(frame.scene)
    return frame.resources[RESOURCE]


def images_note(scene: SceneArrays) -> list[str]:
    """What the report says of the base colour images: each one's size as sampled."""
    notes = []
    for image in scene.images:
        h, w = image.pixels.shape[:2]
        factor = reduction(image)
        sw, sh = box_filter.filtered_size(w, h, factor)
        sampled = f", box-filtered to {sw}x{sh}" if factor > 1 else ""
        notes.append(f"{image.name!r} ({w}x{h}{sampled}, {image.interpolation}, {image.extension})")
    return notes
