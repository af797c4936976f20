"""The scene as one list of camera-relative triangles: what the ray tracer intersects.

The G-buffer draws each mesh once per instance; a ray tracer cannot, so instances are
flattened here. Flattening is done in float64 from the camera-relative instance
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

import numpy as np

from ..scene import SceneArrays


@dataclass(frozen=True)
class Triangles:
    vertices: np.ndarray  # (T, 3, 3) float32, view space
    normals: np.ndarray  # (T, 3, 3) float32 corner normals, view space, unit or 0
    terminator_offset: np.ndarray  # (T,) float32: the object's terminator geometry offset cutoff
    instance: np.ndarray | None = None  # (T,) int32: the instance each came from (for shading hits)

    @property
    def count(self) -> int:
        return int(self.vertices.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.count == 0:
            return np.zeros(3), np.zeros(3)
        flat = self.vertices.reshape(-1, 3)
        return flat.min(axis=0).astype(np.float64), flat.max(axis=0).astype(np.float64)


DEFAULT_TERMINATOR_OFFSET = 0.1  # Blender's default Object.shadow_terminator_geometry_offset


def flatten(scene: SceneArrays, box: tuple[np.ndarray, np.ndarray] | None = None) -> Triangles:
    """Every instance's triangles in view space; only those whose bounding box meets
    ``box`` (lo, hi) when it is given (the region the requested rays can reach)."""
    offsets = scene.instance_terminator_offset
    vertex_chunks, normal_chunks, offset_chunks, instance_chunks = [], [], [], []
    for mesh_index, mesh in enumerate(scene.meshes):
        if mesh.triangle_count == 0:
            continue
        corner_positions = mesh.vertex_positions[mesh.corner_vertices].astype(np.float64)
        corners = mesh.triangles.astype(np.int64)
        for instance in np.flatnonzero(scene.instance_mesh == mesh_index):
            m = scene.instance_to_camera[instance]
            linear = m[:3, :3]
            det = np.linalg.det(linear)
            if not np.isfinite(det) or det == 0:
                continue  # a zero-scale instance has no area to hit (the G-buffer skips it too)
            order = corners if det > 0 else corners[:, [0, 2, 1]]
            positions = corner_positions @ linear.T + m[:3, 3]
            tri_vertices = positions[order]  # (T, 3, 3) float64
            if box is not None:
                lo, hi = box
                keep = (tri_vertices.max(axis=1) >= lo).all(axis=1) & (tri_vertices.min(axis=1) <= hi).all(axis=1)
                if not keep.any():
                    continue
                tri_vertices = tri_vertices[keep]
                order = order[keep]
            normal_matrix = np.linalg.inv(linear).T
            n = mesh.corner_normals.astype(np.float64) @ normal_matrix.T
            length = np.linalg.norm(n, axis=1, keepdims=True)
            n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
            vertex_chunks.append(tri_vertices.astype(np.float32))
            normal_chunks.append(n[order].astype(np.float32))
            value = DEFAULT_TERMINATOR_OFFSET if offsets is None else float(offsets[instance])
            offset_chunks.append(np.full(order.shape[0], value, dtype=np.float32))
            instance_chunks.append(np.full(order.shape[0], instance, dtype=np.int32))
    if not vertex_chunks:
        empty = np.zeros((0, 3, 3), np.float32)
        return Triangles(empty, empty.copy(), np.zeros(0, np.float32), np.zeros(0, np.int32))
    return Triangles(np.concatenate(vertex_chunks), np.concatenate(normal_chunks), np.concatenate(offset_chunks),
                     np.concatenate(instance_chunks))
