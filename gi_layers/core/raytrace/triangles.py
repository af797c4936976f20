"""The scene as one list of camera-relative triangles: what the ray tracer intersects.

The G-buffer draws each mesh once per instance; the ray tracer either flattens an
instanced mesh here, one copy per instance, or keeps it once in object space
(``instances.py``), which pays where a mesh has many instances. Flattening is done in float64 from the camera-relative instance
matrices and only then rounded to float32, so a scene 1e5 units from the world origin
is traced with the precision of one at the origin (Cycles flattens into float32 world
space and loses it).

Each triangle keeps its three corner normals (for the shading normal at a hit and for
Cycles' shadow-terminator offset, ``common/terminator.glsl``) and is stored with its
*front* winding: for a mirrored instance (negative determinant) two corners are
swapped, so ``cross(v1 - v0, v2 - v0)`` is always the true front normal, as Cycles'
geometric normal is after its negative-scale flip.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Collection

import numpy as np

from ..scene import SceneArrays


@dataclass(frozen=True)
class Triangles:
    vertices: np.ndarray  # (T, 3, 3) float32, view space
    normals: np.ndarray  # (T, 3, 3) float32 corner normals, view space, unit or 0
    terminator_offset: np.ndarray  # (T,) float32: the object's terminator geometry offset cutoff
    instance: np.ndarray | None = None  # (T,) int32: the instance each came from (for shading hits)
    visibility: np.ndarray | None = None  # (T,) uint32 VISIBLE_* bits of its instance; None: all rays
    uvs: np.ndarray | None = None  # (T, 3, 2) float32 corner UVs (0 for a mesh without); None: no mesh has any
    local: np.ndarray | None = None  # (T,) int32: its index among its mesh's triangles (flattened copies)

    @property
    def count(self) -> int:
        return int(self.vertices.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.count == 0:
            return np.zeros(3), np.zeros(3)
        flat = self.vertices.reshape(-1, 3)
        return flat.min(axis=0).astype(np.float64), flat.max(axis=0).astype(np.float64)


DEFAULT_TERMINATOR_OFFSET = 0.1  # Blender's default Object.shadow_terminator_geometry_offset


FLATTEN_CHUNK = 1 << 20  # triangles transformed at once: bounds the float64 temporaries


def flatten(scene: SceneArrays, box: tuple[np.ndarray, np.ndarray] | None = None,
            meshes: Collection[int] | None = None) -> Triangles:
    """Every instance's triangles in view space (of the meshes indexed by ``meshes``,
    when given); only those whose bounding box meets ``box`` (lo, hi) when it is given
    (the region the requested rays can reach).

    Vectorised over the instances of each mesh (in chunks): a field of 100k
    instances costs array operations, not 100k Python iterations. Instances whose
    transformed bounding box misses ``box`` are dropped before any triangle is touched.
    """
    offsets = scene.instance_terminator_offset
    vertex_chunks, normal_chunks, offset_chunks, instance_chunks, uv_chunks, local_chunks = [], [], [], [], [], []
    with_uvs = any(mesh.corner_uvs is not None for mesh in scene.meshes)
    matrices = scene.instance_to_camera
    dets = determinants(scene)
    for mesh_index, mesh in enumerate(scene.meshes):
        if meshes is not None and mesh_index not in meshes:
            continue
        chosen = placed_instances(scene, mesh_index, dets, box)
        if not chosen.size:
            continue
        # np.take on flat indices: several times faster than fancy indexing with (T, 3).
        corners = mesh.triangles.reshape(-1)
        vertex_of_corner = np.take(mesh.corner_vertices, corners)
        tri_positions = np.take(mesh.vertex_positions, vertex_of_corner, axis=0).astype(np.float64).reshape(-1, 3, 3)
        tri_normals = np.take(mesh.corner_normals, corners, axis=0).astype(np.float64).reshape(-1, 3, 3)
        tri_uvs = triangle_uvs(mesh) if with_uvs else None
        per_chunk = max(1, FLATTEN_CHUNK // mesh.triangle_count)
        for start in range(0, chosen.size, per_chunk):
            instances = chosen[start:start + per_chunk]
            m = matrices[instances]
            linear, offset = m[:, :3, :3], m[:, :3, 3]
            vertices = np.einsum("kij,tcj->ktci", linear, tri_positions) + offset[:, None, None, :]
            normal_matrix = np.transpose(np.linalg.inv(linear), (0, 2, 1))
            normals = np.einsum("kij,tcj->ktci", normal_matrix, tri_normals)
            length = np.sqrt(np.einsum("...i,...i->...", normals, normals))[..., None]
            normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
            mirrored = dets[instances] < 0  # keep front winding: swap two corners
            uvs = None if tri_uvs is None else np.repeat(tri_uvs[None], instances.size, axis=0)
            if mirrored.any():
                vertices[mirrored] = vertices[mirrored][:, :, [0, 2, 1]]
                normals[mirrored] = normals[mirrored][:, :, [0, 2, 1]]
                if uvs is not None:
                    uvs[mirrored] = uvs[mirrored][:, :, [0, 2, 1]]
            owner = np.repeat(instances.astype(np.int32), mesh.triangle_count)
            local = np.tile(np.arange(mesh.triangle_count, dtype=np.int32), instances.size)
            vertices = vertices.reshape(-1, 3, 3)
            normals = normals.reshape(-1, 3, 3)
            uvs = None if uvs is None else uvs.reshape(-1, 3, 2)
            if box is not None:
                lo, hi = box
                v0, v1, v2 = vertices[:, 0], vertices[:, 1], vertices[:, 2]
                keep = ((np.maximum(np.maximum(v0, v1), v2) >= lo).all(axis=1)
                        & (np.minimum(np.minimum(v0, v1), v2) <= hi).all(axis=1))
                vertices, normals, owner, local = vertices[keep], normals[keep], owner[keep], local[keep]
                uvs = None if uvs is None else uvs[keep]
            vertex_chunks.append(vertices.astype(np.float32))
            normal_chunks.append(normals.astype(np.float32))
            instance_chunks.append(owner)
            local_chunks.append(local)
            if uvs is not None:
                uv_chunks.append(uvs)
            offset_chunks.append(np.full(owner.shape[0], DEFAULT_TERMINATOR_OFFSET, np.float32) if offsets is None
                                 else offsets[owner].astype(np.float32))
    if not vertex_chunks:
        empty = np.zeros((0, 3, 3), np.float32)
        return Triangles(empty, empty.copy(), np.zeros(0, np.float32), np.zeros(0, np.int32), np.zeros(0, np.uint32),
                         local=np.zeros(0, np.int32))
    instance = np.concatenate(instance_chunks)
    visibility = None if scene.instance_visibility is None else scene.instance_visibility[instance]
    return Triangles(np.concatenate(vertex_chunks), np.concatenate(normal_chunks), np.concatenate(offset_chunks),
                     instance, visibility, np.concatenate(uv_chunks) if uv_chunks else None,
                     np.concatenate(local_chunks))


def triangle_uvs(mesh) -> np.ndarray:
    """(T, 3, 2) float32: the UVs at each of a mesh's triangles' three corners, from its
    per-corner ``MeshArrays.corner_uvs`` (zeros for a mesh without)."""
    if mesh.corner_uvs is None:
        return np.zeros((mesh.triangle_count, 3, 2), np.float32)
    return np.take(mesh.corner_uvs, mesh.triangles.reshape(-1), axis=0).reshape(-1, 3, 2)


def determinants(scene: SceneArrays) -> np.ndarray:
    """(I,) determinants of the instances' linear parts: negative for a mirrored one."""
    matrices = scene.instance_to_camera
    return np.linalg.det(matrices[:, :3, :3]) if matrices.size else np.zeros(0)


def placed_instances(scene: SceneArrays, mesh_index: int, dets: np.ndarray,
                     box: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """The instances of a mesh the tracer needs: not of zero scale (no area to hit; the
    G-buffer skips them too), and with a bounding box meeting ``box`` when given."""
    if scene.meshes[mesh_index].triangle_count == 0:
        return np.zeros(0, np.int64)
    chosen = np.flatnonzero((scene.instance_mesh == mesh_index) & np.isfinite(dets) & (dets != 0))
    if box is not None and chosen.size:
        boxes = instance_boxes(scene.meshes[mesh_index], scene.instance_to_camera[chosen])
        chosen = chosen[(boxes[:, 1] >= box[0]).all(axis=1) & (boxes[:, 0] <= box[1]).all(axis=1)]
    return chosen


def placed_corners(mesh, matrices: np.ndarray) -> np.ndarray:
    """(K, 8, 3) view-space corners of a mesh's object-space bounding box placed by
    ``matrices``: the mesh lies in their hull."""
    lo, hi = mesh.vertex_positions.min(axis=0).astype(np.float64), mesh.vertex_positions.max(axis=0).astype(np.float64)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return np.einsum("kij,cj->kci", matrices[:, :3, :3], corners) + matrices[:, None, :3, 3]


def instance_boxes(mesh, matrices: np.ndarray) -> np.ndarray:
    """(K, 2, 3) view-space bounding boxes (low, high) of a mesh placed by ``matrices``."""
    placed = placed_corners(mesh, matrices)
    return np.stack([placed.min(axis=1), placed.max(axis=1)], axis=1)
