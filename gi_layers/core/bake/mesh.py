"""The baked objects as the core sees them: one ``BakeMesh`` per object, its triangles
placed in the bake frame exactly as the grid holds them, with the face corners behind
them for UVs, vertices and per-corner results.

A bake of several objects (an atlas) concatenates their triangles, so triangle ids are
global; ``owner_of`` turns one back into the object and face a report can name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..raytrace.triangles import Triangles, flatten
from ..scene import MeshArrays, SceneArrays
from .errors import BakeError


@dataclass(frozen=True)
class BakeMesh:
    """One baked object in the bake frame.

    ``triangles`` are exactly what ``flatten`` gives the grid for this instance (same
    float64 products, same float32 rounding, the front winding), so a ray leaving a
    texel meets the grid's copy of its own triangle the way a camera ray's hit does.
    ``corners[t, k]``: the mesh's face corner behind corner k of triangle t (after the
    winding swap), for UVs, vertices and per-corner results.
    """

    name: str
    triangles: Triangles
    corners: np.ndarray  # (T, 3) int64
    corner_vertices: np.ndarray  # (C,) int32
    vertex_positions: np.ndarray  # (V, 3) float32, object space
    corner_normals: np.ndarray  # (C, 3) float32, object space
    uv: np.ndarray | None  # (C, 2) float64, or None: the mesh has no UV map
    vertex_count: int = 0
    triangle_faces: np.ndarray | None = None  # (T,) the mesh face of each triangle (None: reports name triangles)

    @property
    def triangle_count(self) -> int:
        return self.triangles.count


def bake_mesh(name: str, mesh: MeshArrays, object_to_frame: np.ndarray, uv: np.ndarray | None,
              terminator_offset: float | None = None, corner_faces: np.ndarray | None = None) -> BakeMesh:
    """A ``BakeMesh`` from extraction's arrays, placed by ``object_to_frame`` (float64).
    ``corner_faces``: the face each corner belongs to, so reports can name faces."""
    if uv is not None:
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if uv.shape[0] != mesh.corner_vertices.shape[0]:
            raise BakeError(f"object {name!r}: {uv.shape[0]} UVs for {mesh.corner_vertices.shape[0]} face corners")
        if not np.isfinite(uv).all():
            raise BakeError(f"object {name!r}: its UV map has NaN or infinite coordinates")
    offsets = None if terminator_offset is None else np.array([terminator_offset], np.float32)
    single = SceneArrays(camera=None, meshes=[mesh], instance_mesh=np.zeros(1, np.int32),
                         instance_to_camera=np.asarray(object_to_frame, np.float64)[None],
                         instance_terminator_offset=offsets)
    triangles = flatten(single)
    det = np.linalg.det(np.asarray(object_to_frame, np.float64)[:3, :3])
    if triangles.count == 0 or not np.isfinite(det) or det == 0:
        raise BakeError(f"object {name!r} has no faces to bake (no triangles, or zero scale)")
    corners = mesh.triangles.astype(np.int64)
    if det < 0:  # flatten swapped corners 1 and 2 to keep the front winding
        corners = corners[:, [0, 2, 1]]
    faces = None if corner_faces is None else np.asarray(corner_faces, np.int64)[corners[:, 0]]
    return BakeMesh(name, triangles, corners, mesh.corner_vertices, mesh.vertex_positions, mesh.corner_normals, uv,
                    int(mesh.vertex_positions.shape[0]), faces)


def owner_of(meshes: list[BakeMesh], triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global triangle ids -> (object index, its face: ``triangle_faces``, else the triangle)."""
    first = np.cumsum([0] + [m.triangle_count for m in meshes])
    obj = np.searchsorted(first, triangles, side="right") - 1
    local = triangles - first[obj]
    face = local.copy()
    for i, m in enumerate(meshes):
        if m.triangle_faces is not None:
            mine = obj == i
            face[mine] = m.triangle_faces[local[mine]]
    return obj, face
