"""The scene as arrays: what extraction hands to the GL passes.

Geometry is split the way the GPU wants it: each unique mesh once, in its own object
space (small numbers, exact in float32), and a list of instances that place a mesh
relative to the camera. The camera-relative matrices are products of float64
matrices, so an object 100 km from the world origin is as exact as one at the origin;
nothing is ever flattened into float32 world space (Cycles does, and fails there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import Camera
from .errors import SceneError


@dataclass(frozen=True)
class MeshArrays:
    """One unique triangulated mesh, in object space, ready to upload.

    Kept in Blender's own indexed layout: vertex positions, each face corner's vertex
    and normal (so flat, smooth, sharp-edged and custom normals arrive as Blender
    computed them), and triangles of corners. The G-buffer looks positions up by
    corner on the GPU, so extraction never expands them per corner. Zero-area
    triangles are already removed (``zero_area_triangles`` counts them).
    """

    name: str
    vertex_positions: np.ndarray  # (V, 3) float32
    corner_vertices: np.ndarray  # (C,) int32 into vertex_positions
    corner_normals: np.ndarray  # (C, 3) float32, not necessarily unit length
    triangles: np.ndarray  # (T, 3) uint32 into the corner arrays
    zero_area_triangles: int = 0
    # (C, 2) float32: each corner's UV in the map its material's image texture reads
    # (``BaseColorImage``); None: no material of the mesh reads one.
    corner_uvs: np.ndarray | None = None

    @property
    def triangle_count(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays that define the mesh's geometry: what a cache of anything made from
        them keeps, to tell a later, equal mesh (``same_arrays``) from a changed one."""
        uvs = NO_UVS if self.corner_uvs is None else self.corner_uvs
        return (self.vertex_positions, self.corner_vertices, self.corner_normals, self.triangles, uvs)


NO_UVS = np.zeros((0, 2), np.float32)  # what ``MeshArrays.arrays`` holds for a mesh without UVs


def same_arrays(kept: tuple[np.ndarray, ...], mesh: MeshArrays) -> bool:
    """True when ``mesh``'s arrays equal those ``kept`` from an earlier mesh: each
    extraction makes new arrays, so equal content, not identity, is what matters."""
    return all(a is b or (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b))
               for a, b in zip(kept, mesh.arrays, strict=True))


ZERO_AREA_CHUNK = 1 << 15  # triangles per step: its temporaries stay in the CPU cache


def zero_area_triangles(positions: np.ndarray, corner_vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """True where a triangle's edge cross product is exactly zero (in float32).

    In chunks of ``ZERO_AREA_CHUNK`` triangles, components written out: on a 1M-triangle
    mesh 2.7x faster than the same arithmetic on whole arrays (measured 24 vs 67 ms),
    whose many temporaries each go through main memory.
    """
    out = np.empty(triangles.shape[0], bool)
    for start in range(0, triangles.shape[0], ZERO_AREA_CHUNK):
        rows = np.take(corner_vertices, triangles[start:start + ZERO_AREA_CHUNK].T)
        p0, p1, p2 = (np.take(positions, rows[k], axis=0) for k in range(3))
        e1, e2 = p1 - p0, p2 - p0
        x = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
        y = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
        z = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        out[start:start + ZERO_AREA_CHUNK] = (x == 0) & (y == 0) & (z == 0)
    return out


def build_mesh(
    name: str,
    vertex_positions: np.ndarray,
    corner_vertices: np.ndarray,
    corner_normals: np.ndarray,
    triangle_corners: np.ndarray,
    corner_uvs: np.ndarray | None = None,
) -> MeshArrays:
    """Assemble a ``MeshArrays`` from Blender-style flat arrays, checking them.

    Non-finite positions are an error naming the mesh (a render with NaN geometry
    would be silently wrong); zero-area triangles are dropped and counted; non-finite
    normals are zeroed, which the G-buffer replaces by the geometric normal.
    """
    positions = np.asarray(vertex_positions, dtype=np.float32).reshape(-1, 3)
    corner_vertices = np.asarray(corner_vertices, dtype=np.int32).reshape(-1)
    normals = np.asarray(corner_normals, dtype=np.float32).reshape(-1, 3)
    triangles = np.asarray(triangle_corners).reshape(-1, 3)
    if normals.shape[0] != corner_vertices.shape[0]:
        raise SceneError(f"mesh {name!r}: {normals.shape[0]} corner normals for {corner_vertices.shape[0]} corners")
    if not np.isfinite(positions).all():
        bad = int((~np.isfinite(positions).all(axis=1)).sum())
        raise SceneError(f"mesh {name!r} has {bad} vertices with NaN or infinite positions")
    if triangles.size and (triangles.max() >= corner_vertices.shape[0] or triangles.min() < 0):
        raise SceneError(f"mesh {name!r}: triangle corner index out of range")
    if corner_vertices.size and (corner_vertices.max() >= positions.shape[0] or corner_vertices.min() < 0):
        raise SceneError(f"mesh {name!r}: corner vertex index out of range")

    triangles = triangles.astype(np.uint32, copy=False)
    degenerate = zero_area_triangles(positions, corner_vertices, triangles)
    dropped = int(np.count_nonzero(degenerate))
    if dropped:
        triangles = triangles[~degenerate]
    if not np.isfinite(normals).all():  # the whole-array test is cheap; rows only if needed
        finite = np.isfinite(normals).all(axis=1)
        normals = np.where(finite[:, None], normals, np.float32(0))
    uvs = None
    if corner_uvs is not None:
        uvs = np.asarray(corner_uvs, dtype=np.float32)
        # (C, 2), or flat (C * 2,) as Blender's foreach_get gives them
        if not (uvs.ndim == 2 and uvs.shape[1] == 2 or uvs.ndim == 1 and uvs.size % 2 == 0):
            raise SceneError(f"mesh {name!r}: corner UVs of shape {uvs.shape}, not (corners, 2) or (corners * 2,)")
        uvs = uvs.reshape(-1, 2)
        if uvs.shape[0] != corner_vertices.shape[0]:
            raise SceneError(f"mesh {name!r}: {uvs.shape[0]} corner UVs for {corner_vertices.shape[0]} corners")
        if not np.isfinite(uvs).all():  # a non-finite UV reads as (0, 0)
            uvs = np.where(np.isfinite(uvs), uvs, np.float32(0))
    return MeshArrays(name, positions, corner_vertices, normals, np.ascontiguousarray(triangles), dropped, uvs)


LIGHT_TYPES = ("POINT", "SUN", "SPOT", "AREA")  # Lights.kind indexes these
AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")  # Lights.shape indexes these


@dataclass
class Lights:
    """The scene's lights, camera-relative like the instances (float64 arrays, one row a light).

    What Cycles reads of a Blender light and nothing more: ``color`` is colour x
    temperature colour x power x 2^exposure (W for point, spot and area lights, W/m^2
    for the sun), ``radius`` the point/spot ``shadow_soft_size``, ``angle`` the sun's
    angular diameter, ``size`` the area light's extents along ``axis_u`` / ``axis_v``
    with the object's scale applied (Cycles scales the axes with the transform).
    ``direction`` is where the light points: the object's -Z axis.
    """

    kind: np.ndarray  # (L,) int32 into LIGHT_TYPES
    position: np.ndarray  # (L, 3) view space
    direction: np.ndarray  # (L, 3) unit
    axis_u: np.ndarray  # (L, 3) unit: the light's X axis
    axis_v: np.ndarray  # (L, 3) unit: the light's Y axis
    color: np.ndarray  # (L, 3)
    radius: np.ndarray  # (L,)
    angle: np.ndarray  # (L,) radians
    spot_size: np.ndarray  # (L,) full cone angle, radians
    spot_blend: np.ndarray  # (L,) 0..1
    shape: np.ndarray  # (L,) int32 into AREA_SHAPES
    size: np.ndarray  # (L, 2)
    cast_shadow: np.ndarray  # (L,) bool
    soft_falloff: np.ndarray  # (L,) bool: point/spot sampled as a disk facing the point (Blender's default)
    normalize: np.ndarray  # (L,) bool: area power spread over the area (Blender's default)
    names: list[str] = field(default_factory=list)

    FIELDS = ("kind", "position", "direction", "axis_u", "axis_v", "color", "radius", "angle", "spot_size",
              "spot_blend", "shape", "size", "cast_shadow", "soft_falloff", "normalize")

    def __post_init__(self):
        n = np.asarray(self.kind).reshape(-1).shape[0]
        shapes = {"position": 3, "direction": 3, "axis_u": 3, "axis_v": 3, "color": 3, "size": 2}
        for name in self.FIELDS:
            kind = {"kind": np.int32, "shape": np.int32, "cast_shadow": bool, "soft_falloff": bool,
                    "normalize": bool}.get(name, np.float64)
            value = np.asarray(getattr(self, name), dtype=kind)
            value = value.reshape((n, shapes[name]) if name in shapes else (n,))
            if kind is np.float64 and not np.isfinite(value).all():
                raise SceneError(f"a light has a NaN or infinite {name}")
            setattr(self, name, value)
        if n and (self.kind.min() < 0 or self.kind.max() >= len(LIGHT_TYPES)):
            raise SceneError("a light has an unknown type")
        if n and (self.shape.min() < 0 or self.shape.max() >= len(AREA_SHAPES)):
            raise SceneError("an area light has an unknown shape")
        if (self.radius < 0).any() or (self.angle < 0).any() or (self.size < 0).any():
            raise SceneError("light radius, angle and size must not be negative")

    @property
    def count(self) -> int:
        return int(self.kind.shape[0])

    def subset(self, which: np.ndarray) -> "Lights":
        """The lights where ``which`` (a boolean row mask) is true."""
        names = self.names if len(self.names) == self.count else [f"light {i}" for i in range(self.count)]
        return Lights(**{name: getattr(self, name)[which] for name in self.FIELDS},
                      names=[n for n, keep in zip(names, which, strict=True) if keep])

    @classmethod
    def empty(cls) -> "Lights":
        return cls.of([])

    @classmethod
    def of(cls, lights: list["Light"]) -> "Lights":
        """Arrays from a list of ``Light`` (tests and scripts build scenes this way)."""
        rows = {name: [getattr(light, name) for light in lights] for name in cls.FIELDS if name != "kind"}
        kinds = [LIGHT_TYPES.index(light.type) for light in lights]
        rows["shape"] = [AREA_SHAPES.index(light.shape) for light in lights]
        return cls(kind=kinds, names=[light.name for light in lights], **rows)


@dataclass
class Light:
    """One light, for building ``Lights`` by hand (view space, Blender's units and defaults)."""

    type: str
    position: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, -1.0)
    axis_u: tuple = (1.0, 0.0, 0.0)
    axis_v: tuple = (0.0, 1.0, 0.0)
    color: tuple = (1000.0, 1000.0, 1000.0)
    radius: float = 0.1
    angle: float = float(np.radians(0.526))
    spot_size: float = float(np.radians(45.0))
    spot_blend: float = 0.15
    shape: str = "SQUARE"
    size: tuple = (1.0, 1.0)
    cast_shadow: bool = True
    soft_falloff: bool = True
    normalize: bool = True
    name: str = "Light"


@dataclass
class InstanceShading:
    """What the ray-traced colour layers shade a hit with, per instance (its first material).

    ``albedo`` is the diffuse colour (a Principled BSDF's Base Color, a Diffuse BSDF's
    Color, else the material's viewport colour), ``emission`` the emitted radiance
    (colour x strength), ``glass_ior`` the index of refraction of a glass-like surface
    (Glass BSDF, Principled transmission >= 0.5) and 0 for an opaque one.
    ``image``: the ``SceneArrays.images`` entry whose colour at the hit's UV, times
    ``image_weight`` (a Principled BSDF's (1 - metallic) x (1 - transmission), 1 for a
    Diffuse BSDF), replaces ``albedo`` (-1: none; ``albedo`` then is the node's unlinked
    colour, what layers that do not read images take).
    """

    albedo: np.ndarray  # (I, 3)
    emission: np.ndarray  # (I, 3)
    glass_ior: np.ndarray  # (I,)
    image: np.ndarray | None = None  # (I,) int32 into SceneArrays.images, -1: none; None: none anywhere
    image_weight: np.ndarray | None = None  # (I,) float32; None: 1

    def __post_init__(self):
        self.albedo = np.asarray(self.albedo, np.float32).reshape(-1, 3)
        self.emission = np.asarray(self.emission, np.float32).reshape(-1, 3)
        self.glass_ior = np.asarray(self.glass_ior, np.float32).reshape(-1)
        count = self.albedo.shape[0]
        self.image = np.full(count, -1, np.int32) if self.image is None else np.asarray(self.image, np.int32).reshape(-1)
        self.image_weight = (np.ones(count, np.float32) if self.image_weight is None
                             else np.asarray(self.image_weight, np.float32).reshape(-1))
        if not (count == self.emission.shape[0] == self.glass_ior.shape[0] == self.image.shape[0]
                == self.image_weight.shape[0]):
            raise SceneError("instance shading arrays differ in length")
        for name in ("albedo", "emission", "glass_ior", "image_weight"):
            if not np.isfinite(getattr(self, name)).all():
                raise SceneError(f"an instance has a NaN or infinite {name}")


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in linear colour (IEC 61966-2-1's decoding, as Cycles'
    color_srgb_to_linear), float32."""
    x = np.asarray(encoded, np.float32)
    return np.where(x <= 0.04045, x / np.float32(12.92), ((x + np.float32(0.055)) / np.float32(1.055)) ** np.float32(2.4)
                    ).astype(np.float32)


IMAGE_INTERPOLATIONS = ("Linear", "Closest")  # BaseColorImage.interpolation: Blender's names, in the shaders' order
IMAGE_EXTENSIONS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")  # BaseColorImage.extension: Blender's names, in the shaders' order


@dataclass
class BaseColorImage:
    """An Image Texture node's image as Cycles samples it for a base colour at a UV.

    ``pixels``: (H, W, 3) float32, row 0 at v = 0 (the bottom, as Blender stores
    images), in scene-linear colour, or sRGB-encoded where ``srgb`` (an 8-bit sRGB
    image: Cycles keeps those encoded, filters the encoded values and decodes the
    result, IEC 61966-2-1). ``interpolation`` and ``extension`` are the node's
    (``IMAGE_INTERPOLATIONS``, ``IMAGE_EXTENSIONS``).
    """

    pixels: np.ndarray
    srgb: bool = False
    interpolation: str = "Linear"
    extension: str = "REPEAT"
    name: str = ""

    def __post_init__(self):
        pixels = np.asarray(self.pixels, np.float32)
        if pixels.ndim != 3 or pixels.shape[2] != 3:
            raise SceneError(f"image {self.name!r}: pixels of shape {pixels.shape}, not (height, width, 3) RGB")
        self.pixels = np.ascontiguousarray(pixels)
        if min(self.pixels.shape[:2]) < 1:
            raise SceneError(f"image {self.name!r} is empty")
        if not np.isfinite(self.pixels).all():
            raise SceneError(f"image {self.name!r} has NaN or infinite pixels")
        if self.interpolation not in IMAGE_INTERPOLATIONS:
            raise SceneError(f"image {self.name!r}: interpolation {self.interpolation!r} is not one of "
                             f"{', '.join(IMAGE_INTERPOLATIONS)}")
        if self.extension not in IMAGE_EXTENSIONS:
            raise SceneError(f"image {self.name!r}: extension {self.extension!r} is not one of "
                             f"{', '.join(IMAGE_EXTENSIONS)}")


@dataclass
class WorldMap:
    """An equirectangular Environment Texture world, as Cycles maps it: a world
    direction d (Z up), turned by ``world_to_map`` (a Mapping node's rotation), is at
    u = 1/2 - atan2(d_y, d_x) / 2 pi, v = 1 - acos(d_z) / pi; ``radiance`` is colour x
    strength, row 0 at v = 0 (the bottom, as Blender stores images), read with
    bilinear interpolation (the node's Linear)."""

    radiance: np.ndarray  # (H, W, 3) float32
    world_to_map: np.ndarray = field(default_factory=lambda: np.eye(3))  # (3, 3) float64
    name: str = ""

    def __post_init__(self):
        self.radiance = np.ascontiguousarray(np.asarray(self.radiance, np.float32).reshape(
            np.shape(self.radiance)[0], np.shape(self.radiance)[1], 3))
        self.world_to_map = np.asarray(self.world_to_map, np.float64).reshape(3, 3)
        if not np.isfinite(self.radiance).all():
            raise SceneError(f"the world's image {self.name!r} has NaN or infinite pixels")
        if (self.radiance < 0).any():
            raise SceneError(f"the world's image {self.name!r} has negative pixels")
        if min(self.radiance.shape[:2]) < 1:
            raise SceneError(f"the world's image {self.name!r} is empty")


@dataclass(frozen=True)
class LightPaths:
    """The Cycles Light Paths settings the path-traced layers follow (Blender's defaults).

    ``clamp_direct`` / ``clamp_indirect``: Cycles' sample clamps (0: none) on the sum of
    a contribution's components, for light found at the first hit and after it.
    ``min_light_bounces``: Cycles' Min Light Bounces, the hits after the first that
    Russian roulette leaves alone.
    """

    diffuse_bounces: int = 4
    max_bounces: int = 12
    clamp_direct: float = 0.0
    clamp_indirect: float = 10.0
    min_light_bounces: int = 0

    def __post_init__(self):
        for name in ("diffuse_bounces", "max_bounces", "min_light_bounces"):
            if int(getattr(self, name)) < 0:
                raise SceneError(f"light paths: {name} must not be negative")
        for name in ("clamp_direct", "clamp_indirect"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0):
                raise SceneError(f"light paths: {name} must be finite and not negative, got {value}")

    @property
    def roulette_from(self) -> int:
        """The first hit (0: the camera's) at which a path may end by Russian roulette:
        Cycles plays it once a path's bounce count exceeds Min Light Bounces + 1."""
        return int(self.min_light_bounces) + 2

    @property
    def diffuse_vertices(self) -> int:
        """Surfaces after the first that a diffuse path samples lights at: Cycles ends a
        path at whichever of the diffuse and the total bounce limits comes first."""
        return int(min(self.diffuse_bounces, self.max_bounces))


DEFAULT_ALBEDO = 0.8  # Cycles shades an object without a material as a grey 0.8 diffuse surface


# Ray visibility bits (Blender's Object.visible_camera, _shadow, _diffuse, _glossy,
# _transmission); gpu_layout.py hands them to the shaders as RAY_VISIBLE_*.
VISIBLE_CAMERA, VISIBLE_SHADOW, VISIBLE_DIFFUSE, VISIBLE_GLOSSY, VISIBLE_TRANSMISSION = 1, 2, 4, 8, 16
VISIBLE_ALL = 31


@dataclass
class SceneArrays:
    """Meshes, their instances relative to the camera, and the camera.

    ``instance_to_camera[i]`` maps mesh ``instance_mesh[i]``'s object space to view
    space (camera at the origin looking down -Z, as in OpenGL and Blender).
    """

    camera: Camera
    meshes: list[MeshArrays]
    instance_mesh: np.ndarray  # (I,) int32
    instance_to_camera: np.ndarray  # (I, 4, 4) float64
    instance_names: list[str] = field(default_factory=list)
    view_layer: str = "ViewLayer"
    ao_distance: float = 10.0  # the world's AO distance (Blender's default world: 10)
    notes: dict = field(default_factory=dict)
    # Per instance: the object's shadow terminator geometry offset (Cycles' cutoff for
    # lifting ray origins off smooth low-poly surfaces); None: Blender's default 0.1.
    instance_terminator_offset: np.ndarray | None = None
    # Per instance: which rays see it, VISIBLE_* bits (Blender's Object ray visibility:
    # Cycles' AO rays are shadow rays, so an object hidden from the camera still
    # occludes AO unless its shadow visibility is off). None: every ray.
    instance_visibility: np.ndarray | None = None
    # Lights, and what hits are shaded with (None: every instance a grey 0.8 diffuse
    # surface, as Cycles renders objects without material); the world's uniform colour.
    lights: Lights = field(default_factory=Lights.empty)
    instance_shading: InstanceShading | None = None
    world_color: tuple = (0.0, 0.0, 0.0)
    # An Environment Texture world replaces the uniform colour where it is given.
    world_map: WorldMap | None = None
    # Base colour images (InstanceShading.image indexes them), read at the meshes' corner_uvs.
    images: list[BaseColorImage] = field(default_factory=list)
    light_paths: LightPaths = field(default_factory=LightPaths)
    # The Blender the scene came from (None: the newest): layers with a Cycles pass's
    # meaning take that version's pass names (LayerSpec.exr_pass_in).
    blender_version: tuple | None = None

    def __post_init__(self):
        self.instance_mesh = np.asarray(self.instance_mesh, dtype=np.int32).reshape(-1)
        self.instance_to_camera = np.asarray(self.instance_to_camera, dtype=np.float64).reshape(-1, 4, 4)
        if self.instance_mesh.shape[0] != self.instance_to_camera.shape[0]:
            raise SceneError("instance_mesh and instance_to_camera differ in length")
        if self.instance_mesh.size and (
            self.instance_mesh.min() < 0 or self.instance_mesh.max() >= len(self.meshes)
        ):
            raise SceneError("an instance refers to a mesh that does not exist")
        if not np.isfinite(self.instance_to_camera).all():
            raise SceneError("an instance has a NaN or infinite transform")
        if self.instance_visibility is not None:
            self.instance_visibility = np.asarray(self.instance_visibility, dtype=np.uint32).reshape(-1)
            if self.instance_visibility.shape != self.instance_mesh.shape:
                raise SceneError("instance_visibility and instance_mesh differ in length")
        if self.instance_terminator_offset is not None:
            self.instance_terminator_offset = np.asarray(self.instance_terminator_offset, dtype=np.float32).reshape(-1)
            if self.instance_terminator_offset.shape != self.instance_mesh.shape:
                raise SceneError("instance_terminator_offset and instance_mesh differ in length")
        if self.instance_shading is not None and self.instance_shading.albedo.shape[0] != self.instance_mesh.shape[0]:
            raise SceneError("instance_shading and instance_mesh differ in length")
        self.world_color = tuple(float(c) for c in np.asarray(self.world_color, np.float64).reshape(3))
        if not np.isfinite(self.world_color).all():
            raise SceneError("the world colour is NaN or infinite")
        if not (np.isfinite(self.ao_distance) and self.ao_distance > 0):
            raise SceneError(f"AO distance must be positive and finite, got {self.ao_distance}")

    @property
    def triangle_count(self) -> int:
        """Triangles drawn, counting every instance."""
        per_mesh = np.array([m.triangle_count for m in self.meshes], dtype=np.int64)
        return int(per_mesh[self.instance_mesh].sum()) if self.instance_mesh.size else 0

    def require_geometry(self) -> None:
        """Refuse a scene with nothing to render: every layer would be background."""
        if self.triangle_count == 0:
            raise SceneError(
                "the scene has no renderable geometry: no visible mesh, curve, text or "
                "metaball object with faces"
            )

    def require_images(self) -> None:
        """Refuse instances whose base colour image cannot be read as asked: an index
        outside ``images``, or a mesh without corner UVs to read it at (the shader
        would read every hit at UV (0, 0)). Checked at render time: extraction fills
        ``instance_shading`` and ``images`` after the arrays are made."""
        shading = self.instance_shading
        if shading is None:
            return
        image = shading.image
        if image.shape != self.instance_mesh.shape:
            raise SceneError("instance_shading and instance_mesh differ in length")
        bad = (image < -1) | (image >= len(self.images))
        if bad.any():
            raise SceneError(f"instance {self._instance_name(int(np.argmax(bad)))} refers to image "
                             f"{int(image[bad][0])}, but the scene has {len(self.images)} (-1: none)")
        without_uvs = np.array([m.corner_uvs is None for m in self.meshes], bool)
        blind = (image >= 0) & without_uvs[self.instance_mesh]
        if blind.any():
            i = int(np.argmax(blind))
            raise SceneError(f"instance {self._instance_name(i)} reads image {int(image[i])} but its mesh "
                             f"{self.meshes[self.instance_mesh[i]].name!r} has no corner UVs")

    def _instance_name(self, i: int) -> str:
        return repr(self.instance_names[i]) if i < len(self.instance_names) else str(i)

    def statistics(self) -> dict:
        return {
            "meshes": len(self.meshes),
            "instances": int(self.instance_mesh.size),
            "triangles": self.triangle_count,
            "unique_triangles": int(sum(m.triangle_count for m in self.meshes)),
            "zero_area_triangles_skipped": int(sum(m.zero_area_triangles for m in self.meshes)),
            **self.notes,
        }
