"""What a bake puts on the GPU: the baked meshes' triangles (positions, normals and, for
UV bakes, UVs and the triangles across their edges) as row-packed data textures
(``gl.row_texture``) in the layout of ``bake/uv_triangle.glsl`` and ``bake/points.frag``,
and the grid of the scene around them that the AO rays are traced against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..gpu_layout import BAKE_ROW_BITS, NO_TRIANGLE
from ..raytrace.gpu import GridTextures
from ..raytrace.instances import build_scene_grid
from ..scene import SceneArrays
from .mesh import BakeMesh
from .topology import adjacency, position_ids



def _row_texture(data: np.ndarray, per_triangle: int, components: int, dtype: str):
    """Triangle data (T, per_triangle, components) in the layout of
    ``bake/uv_triangle.glsl`` and ``bake/points.frag``."""
    return gl.row_texture(data.reshape(-1, per_triangle, components), BAKE_ROW_BITS, dtype)


@dataclass
class BakeTextures:
    """The baked meshes' triangles on the GPU, concatenated (triangle ids are global)."""

    vertices: object
    normals: object
    uvs: object | None
    adjacent: object | None
    uv_texels: np.ndarray | None  # (T, 3, 2) float32 UVs in texel units
    count: int
    adjacency: np.ndarray | None = None  # (T, 4) uint32, UV bakes: ``adjacency``'s neighbours, then their packed corners

    @classmethod
    def upload(cls, meshes: list[BakeMesh], size: tuple[int, int] | None = None) -> "BakeTextures":
        verts = np.concatenate([m.triangles.vertices for m in meshes]).astype(np.float32)
        norms = np.concatenate([m.triangles.normals for m in meshes]).astype(np.float32)
        offsets = np.concatenate([m.triangles.terminator_offset for m in meshes]).astype(np.float32)
        count = verts.shape[0]
        v4 = np.zeros((count, 3, 4), np.float32)
        v4[:, :, :3] = verts
        v4[:, 0, 3] = offsets
        n4 = np.zeros((count, 3, 4), np.float32)
        n4[:, :, :3] = norms
        uvs = adjacent = uv_texels = None
        if size is not None:
            scale = np.array(size, np.float64)
            uv_texels = np.concatenate([m.uv[m.corners] * scale for m in meshes]).astype(np.float32)
            uv4 = np.zeros((count, 2, 4), np.float32)
            uv4[:, 0, :2], uv4[:, 0, 2:], uv4[:, 1, :2] = uv_texels[:, 0], uv_texels[:, 1], uv_texels[:, 2]
            neighbours, packs, first = [], [], 0
            for m in meshes:
                ids = position_ids(m.vertex_positions)[m.corner_vertices[m.corners]]
                nb, pk = adjacency(ids)
                neighbours.append(np.where(nb == NO_TRIANGLE, NO_TRIANGLE, nb + first).astype(np.uint32))
                packs.append(pk)
                first += m.triangle_count
            adj = np.zeros((count, 1, 4), np.uint32)
            adj[:, 0, :3] = np.concatenate(neighbours)
            adj[:, 0, 3] = np.concatenate(packs)
            uvs = _row_texture(uv4, 2, 4, "f4")
            adjacent = _row_texture(adj, 1, 4, "u4")
        return cls(_row_texture(v4, 3, 4, "f4"), _row_texture(n4, 3, 4, "f4"), uvs, adjacent, uv_texels, count,
                   None if adjacent is None else adj[:, 0])

    def release(self) -> None:
        for tex in (self.vertices, self.normals, self.uvs, self.adjacent):
            if tex is not None:
                tex.release()


def scene_grid(scene: SceneArrays, meshes: list[BakeMesh], distance: float, density: float, memory_mb: float):
    """The grid over everything within ``distance`` of the baked meshes (what their AO
    rays can reach); nothing farther is flattened or uploaded."""
    lo = np.min([m.triangles.bounds()[0] for m in meshes], axis=0) - distance
    hi = np.max([m.triangles.bounds()[1] for m in meshes], axis=0) + distance
    box = (lo, hi)
    grid, instances = build_scene_grid(scene, box, density, memory_mb)
    return GridTextures.upload(grid, instances=instances), {**grid.statistics(), **instances.statistics()}
