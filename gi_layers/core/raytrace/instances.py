"""Instanced meshes in the ray tracer: each stored and gridded once, in object space.

Flattening copies a mesh per instance, so memory and build time grow with the instance
count: a scattered field (vegetation, crowds) of thousands of instances of a detailed
mesh does not fit. Here such a mesh keeps one grid in its own object space, and the
world grid lists the instances whose boxes meet each of its top cells (``grid.py``). A
ray that reaches an instance is moved into its object space by the inverse of the
instance's camera-relative matrix (a product of float64 matrices, rounded once), walks
that mesh's grid there, and keeps its distance t: the map is affine, so t means the same
in both spaces. Memory is O(unique triangles + instances).

An instanced mesh's grid depends on nothing but the mesh and the grid's density, so
it is kept between builds (``MeshGridCache``): the next frame of an animation, or a
bake after a render, reuses it while the mesh's arrays are unchanged, and the report
says how many grids were built and how many reused.

A large mesh placed once (``OBJECT_SPACE_MIN_TRIANGLES``) is kept in object space
at once where flattening would crowd it into a few cells of the world grid (a dense
model in a big room: ``CROWDED_TOP_CELL``), and otherwise once a build sees it again
unchanged: a moving camera changes every view-space vertex, so a grid over flattened
triangles is built again every frame, while the object-space grid is built once for
the rest of an animation, or for every later render of a scene being tweaked. Its
rays pay an instance's entry (``grid.glsl`` makes it once per ray for a top cell's
only instance; README, "Frames of an animation": up to 15 % more ``ao_rt`` time on a
720k-triangle rock at 1080p, while dense models in big rooms trace 1.3-1.6x faster in
their own grids), so a frame rendered once, as a farm's one-frame task is, stays
flattened and pays nothing. A render's grids then depend on what rendered before in
the process (a second view layer of the same frame sees the mesh again), which the
layers show only at float32 edges, as instanced and flattened copies differ there.

Flattening stays where it is cheaper: a small mesh placed once, a large one mostly
beyond what rays can reach (flattening keeps only the triangles there), or a mesh
whose instances add fewer than ``INSTANCING_MIN_TRIANGLES`` triangles in all, is
traced as world-space triangles (no matrix per ray, and one grid over everything).
``instancing`` picks: ``auto`` (those rules), ``on`` (also every mesh placed more than
once kept in object space) or ``off`` (everything flattened).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gpu_layout import INSTANCE_TEXELS
from ..scene import VISIBLE_ALL, SceneArrays, same_arrays
from . import grid as grid_build
from .triangles import (DEFAULT_TERMINATOR_OFFSET, Triangles, determinants, flatten, instance_boxes,
                        placed_instances, triangle_uvs)

INSTANCING_CHOICES = ("auto", "on", "off")
# Below this many triangles over all of a mesh's copies, flattening costs less than
# walking a second grid per ray: measured with scripts/bench_instancing.py (the README's
# instancing table), a 1080p frame of 16 AO rays per pixel breaks even near 2M flattened
# triangles, where the flattened build takes about 10 s and 250 MB of GPU memory.
INSTANCING_MIN_TRIANGLES = 1 << 20
# A mesh placed once with this many triangles keeps its grid in object space when seen
# again: each later frame saves its build (about 4 us a triangle here, 3 s for the
# 720k-triangle rock) against rays that pay an instance's entry (0.7-1.1 s for that
# rock's 1080p frame of ao_rt at medium, scripts/bench_frames.py; README, "Frames of an
# animation"). The entry grows with the pixels the mesh covers, the build with its
# triangles: at 1080p a mesh filling the frame gains from about 250k triangles on (and
# at this size loses at most half a second a frame), at 320x240 from far fewer.
OBJECT_SPACE_MIN_TRIANGLES = 1 << 17
# ... and when this share of it lies where rays can reach: the rest of its grid is built
# for nothing, where flattening would have left it out.
OBJECT_SPACE_MIN_REACHABLE = 0.5
REACH_SAMPLE = 4096  # vertices sampled to judge that share
# ... and at once, on the first frame too, when flattened it would put this many times
# the triangles a world top cell is sized for into each top cell it spans. Measured
# (README, "Frames of an animation"; ao_rt at 1080p, its own grid against flattened):
# a 1M-triangle Suzanne in a room corner at 29 times traces 1.4x faster, a 1M-triangle
# bust in a hall at 42 times 1.3-1.6x faster (two runs), a scanned rock filling its
# scene at 14 times up to 15 % slower. Chosen between those three; no other was measured.
CROWDED_TOP_CELL = 20
INSTANCE_BYTES_GPU = 4 * 4 * INSTANCE_TEXELS + 4  # its record and a reference or more


@dataclass(frozen=True)
class Instances:
    """The instanced meshes' object-space grids and the instances that place them."""

    meshes: list[grid_build.Grid]  # one object-space grid per instanced mesh
    mesh: np.ndarray  # (K,) int32 into meshes
    to_view: np.ndarray  # (K, 4, 4) float64 object space -> view space
    scene_index: np.ndarray  # (K,) int32: the scene's instance
    visibility: np.ndarray  # (K,) uint32 VISIBLE_* bits
    terminator_offset: np.ndarray  # (K,) float32 the object's terminator cutoff
    boxes: np.ndarray  # (K, 2, 3) float64 view-space bounding boxes
    reused: int = 0  # mesh grids taken from MESH_GRIDS rather than built

    @property
    def count(self) -> int:
        return int(self.mesh.size)

    @property
    def unique_triangles(self) -> int:
        return int(sum(g.triangles.count for g in self.meshes))

    @property
    def mirrored(self) -> np.ndarray:
        return np.linalg.det(self.to_view[:, :3, :3]) < 0

    def statistics(self) -> dict:
        placed = np.array([g.triangles.count for g in self.meshes], np.int64)[self.mesh] if self.count else []
        return {"instanced_meshes": len(self.meshes), "mesh_grids_built": len(self.meshes) - self.reused,
                "mesh_grids_reused": self.reused, "instances": self.count,
                "instanced_triangles": self.unique_triangles, "triangles_placed": int(np.sum(placed)),
                "instanced_gpu_bytes": self.gpu_bytes}

    @property
    def gpu_bytes(self) -> int:
        """The mesh grids' and instance records' GPU bytes, as the budget counts them:
        the world grid's own ``gpu_bytes`` leaves them out."""
        return int(sum(g.statistics()["gpu_bytes"] for g in self.meshes)) + self.count * INSTANCE_BYTES_GPU

    @classmethod
    def none(cls) -> "Instances":
        return cls([], np.zeros(0, np.int32), np.zeros((0, 4, 4)), np.zeros(0, np.int32), np.zeros(0, np.uint32),
                   np.zeros(0, np.float32), np.zeros((0, 2, 3)))


def object_space_triangles(mesh) -> Triangles:
    """A mesh's triangles as stored: object-space corners and raw corner normals (the
    shader transforms and normalises them per hit, as ``flatten`` does per copy)."""
    corners = mesh.triangles.reshape(-1)
    vertices = np.take(mesh.vertex_positions, np.take(mesh.corner_vertices, corners), axis=0).reshape(-1, 3, 3)
    normals = np.take(mesh.corner_normals, corners, axis=0).reshape(-1, 3, 3)
    count = mesh.triangle_count
    uvs = None if mesh.corner_uvs is None else triangle_uvs(mesh)
    return Triangles(vertices.astype(np.float32), normals.astype(np.float32), np.zeros(count, np.float32),
                     np.zeros(count, np.int32), None, uvs)


class MeshGridCache:
    """Object-space grids of the meshes the last build instanced, by mesh name, each
    kept with the arrays and density it was built from: a later build reuses a grid only
    when those are equal (compared in full: a cheap pass next to the build), and keeps
    only the grids it used, so the cache never holds more than one scene's meshes.

    It also remembers the arrays of the large meshes placed once that the last build
    flattened (``seen``), so the next build can tell one it sees again unchanged: they
    stay alive until a build without them (about 90 bytes a triangle), as the kept
    grids' arrays do."""

    def __init__(self):
        self._grids: dict[str, tuple] = {}
        self._seen: dict[str, tuple] = {}

    def seen_unchanged(self, mesh) -> bool:
        """Whether the last build had this mesh, with equal arrays, flattened or kept."""
        kept = self._grids.get(mesh.name)
        arrays = kept[0] if kept is not None else self._seen.get(mesh.name)
        return arrays is not None and same_arrays(arrays, mesh)

    def remember(self, meshes) -> None:
        self._seen = {mesh.name: mesh.arrays for mesh in meshes}

    def get(self, mesh, density: float, memory_limit_mb: float) -> tuple[grid_build.Grid, bool]:
        """The mesh's grid and whether it was reused."""
        kept = self._grids.get(mesh.name)
        if kept is not None:
            arrays, kept_density, grid = kept
            if kept_density == density and same_arrays(arrays, mesh):
                return grid, True
        grid = grid_build.build(object_space_triangles(mesh), density, memory_limit_mb)
        self._grids[mesh.name] = (mesh.arrays, density, grid)
        return grid, False

    def keep_only(self, names) -> None:
        for name in set(self._grids) - set(names):
            del self._grids[name]


MESH_GRIDS = MeshGridCache()


def instanced_meshes(scene: SceneArrays, box, instancing: str) -> dict[int, np.ndarray]:
    """The meshes to keep in object space, each with the instances the tracer needs."""
    return _choose(scene, box, instancing)[0]


def _choose(scene: SceneArrays, box, instancing: str) -> tuple[dict[int, np.ndarray], list[int]]:
    """``instanced_meshes``, and the large meshes placed once it weighed (``large_single``),
    kept or not: those a build flattens it remembers for the next."""
    if instancing not in INSTANCING_CHOICES:
        raise ValueError(f"instancing must be one of {', '.join(INSTANCING_CHOICES)}, got {instancing!r}")
    if instancing == "off":
        return {}, []
    dets = determinants(scene)
    placements = [placed_instances(scene, index, dets, box) for index in range(len(scene.meshes))]
    world = None  # the flattened world grid's top cells, estimated once a mesh may need them
    chosen, singles = {}, []
    for index, mesh in enumerate(scene.meshes):
        placed = placements[index]
        if placed.size == 1:
            if not large_single(scene, index, placed, box):
                continue
            singles.append(index)
            if world is None:
                world = _world_top_cells(scene, placements, box)
            if MESH_GRIDS.seen_unchanged(mesh) or _crowds_top_cells(scene, index, placed, box, world):
                chosen[index] = placed
        elif placed.size and (instancing == "on" or placed.size * mesh.triangle_count >= INSTANCING_MIN_TRIANGLES):
            chosen[index] = placed
    return chosen, singles


def _clipped_boxes(scene: SceneArrays, mesh_index: int, placed: np.ndarray, box) -> np.ndarray:
    boxes = instance_boxes(scene.meshes[mesh_index], scene.instance_to_camera[placed])
    if box is not None:
        boxes = np.stack([np.maximum(boxes[:, 0], box[0]), np.minimum(boxes[:, 1], box[1])], axis=1)
    return boxes


def _world_top_cells(scene: SceneArrays, placements: list[np.ndarray], box) -> tuple[np.ndarray, np.ndarray] | None:
    """The world grid's top cell size and counts per axis were every mesh flattened, as
    ``grid.build`` sizes them over the scene's box (within ``box``); None for no mesh.
    Counting each instanced copy's triangles overstates what the world grid holds, so
    its cells come out smaller and a mesh seems less crowded than it will be."""
    boxes = [_clipped_boxes(scene, i, p, box) for i, p in enumerate(placements) if p.size]
    if not boxes:
        return None
    every = np.concatenate(boxes)
    extent = np.maximum(every[:, 1].max(axis=0) - every[:, 0].min(axis=0), 0.0)
    triangles = sum(scene.meshes[i].triangle_count * p.size for i, p in enumerate(placements))
    cell, dims = grid_build.resolutions(extent[None], [triangles], grid_build.TOP_DENSITY,
                                        grid_build.MAX_CELLS_PER_AXIS)
    return cell[0], dims[0]


def _crowds_top_cells(scene: SceneArrays, mesh_index: int, placed: np.ndarray, box, world) -> bool:
    """Whether the mesh, flattened, would pack more than ``CROWDED_TOP_CELL`` times the
    triangles a top cell is sized for into each top cell its box spans (a flat or thin
    mesh spans one layer of them): a dense model in a big room, whose few top cells then
    hold leaf grids capped at ``grid.MAX_LEAF_CELLS_PER_AXIS`` with hundreds of triangles
    a leaf. Its own grid spreads them over top cells of their own size."""
    if world is None:
        return False
    cell, dims = world
    extent = np.maximum(np.diff(_clipped_boxes(scene, mesh_index, placed, box), axis=1)[0, 0], 0.0)
    cells = float(np.prod(np.clip(np.ceil(extent / cell), 1, dims)))
    return scene.meshes[mesh_index].triangle_count / cells > CROWDED_TOP_CELL / grid_build.TOP_DENSITY


def large_single(scene: SceneArrays, mesh_index: int, placed: np.ndarray, box) -> bool:
    """A mesh placed once, large enough and enough of it within reach to keep in object
    space when seen again."""
    return (placed.size == 1 and scene.meshes[mesh_index].triangle_count >= OBJECT_SPACE_MIN_TRIANGLES
            and _mostly_reachable(scene, mesh_index, int(placed[0]), box))


def _mostly_reachable(scene: SceneArrays, mesh_index: int, instance: int, box) -> bool:
    """Whether at least ``OBJECT_SPACE_MIN_REACHABLE`` of a placed mesh's vertices lie
    inside ``box`` (None: the whole scene), judged on an even sample of at most
    ``REACH_SAMPLE`` of them, so an object-space grid holds little that rays cannot
    reach (a flattened copy keeps only what they can)."""
    if box is None:
        return True
    positions = scene.meshes[mesh_index].vertex_positions
    sample = positions[::max(1, positions.shape[0] // REACH_SAMPLE)].astype(np.float64)
    m = scene.instance_to_camera[instance]
    placed = sample @ m[:3, :3].T + m[:3, 3]
    inside = ((placed >= box[0]) & (placed <= box[1])).all(axis=1)
    return bool(inside.mean() >= OBJECT_SPACE_MIN_REACHABLE)


def build_scene_grid(scene: SceneArrays, box=None, density: float = grid_build.DEFAULT_DENSITY,
                     memory_limit_mb: float = grid_build.DEFAULT_MEMORY_MB,
                     instancing: str = "auto") -> tuple[grid_build.Grid, Instances]:
    """The world grid (flattened triangles and instance references) over what rays can
    reach (``box``), and the instanced meshes' object-space grids."""
    kept, singles = _choose(scene, box, instancing)
    flat = [i for i in range(len(scene.meshes)) if i not in kept]
    triangles = flatten(scene, box, flat)
    instances = Instances.none()
    reused = 0
    used = 0  # bytes of the GPU budget the mesh grids and instance records take
    if kept:
        mesh_grids, parts = [], []
        for slot, (index, placed) in enumerate(kept.items()):
            grid, was_kept = MESH_GRIDS.get(scene.meshes[index], density, memory_limit_mb - used / 2**20)
            used += grid.statistics()["gpu_bytes"] + placed.size * INSTANCE_BYTES_GPU
            _check_budget(used, memory_limit_mb, triangles.count)
            mesh_grids.append(grid)
            reused += was_kept
            parts.append((np.full(placed.size, slot, np.int32), placed))
        mesh = np.concatenate([p[0] for p in parts])
        placed = np.concatenate([p[1] for p in parts])
        to_view = scene.instance_to_camera[placed]
        boxes = np.concatenate([instance_boxes(scene.meshes[i], scene.instance_to_camera[p]) for i, p in kept.items()])
        visibility = (np.full(placed.size, VISIBLE_ALL, np.uint32) if scene.instance_visibility is None
                      else scene.instance_visibility[placed])
        offsets = (np.full(placed.size, DEFAULT_TERMINATOR_OFFSET, np.float32)
                   if scene.instance_terminator_offset is None else scene.instance_terminator_offset[placed])
        instances = Instances(mesh_grids, mesh, to_view, placed.astype(np.int32), visibility.astype(np.uint32),
                              offsets.astype(np.float32), boxes, reused)
    MESH_GRIDS.keep_only(scene.meshes[i].name for i in kept)
    MESH_GRIDS.remember(scene.meshes[i] for i in singles if i not in kept)
    world = grid_build.build(triangles, density, memory_limit_mb - used / 2**20, box, instances.boxes)
    _check_budget(used + world.statistics()["gpu_bytes"], memory_limit_mb, triangles.count + instances.unique_triangles)
    return world, instances


def _check_budget(used: int, memory_limit_mb: float, triangles: int) -> None:
    """One budget for the world grid, every mesh grid and the instance records."""
    if used > memory_limit_mb * 2**20:
        raise grid_build.GridMemoryError(
            f"the ray-tracing grids for {triangles:,} triangles would need about {used / 2**20:,.0f} MB on the "
            f"GPU, over the limit of {memory_limit_mb:g} MB: lower grid.density or raise grid.memory_mb")
