"""The grid on the GPU, and tracing arbitrary rays through it.

``GridTextures`` holds the textures ``raytrace/grid.glsl`` reads (layout described
there); ``uniforms()`` and ``textures()`` are what a fragment shader including it
needs. ``trace_rays`` traces caller-given rays (origins, directions, ranges) and
returns hits as arrays: the entry point for tests against exact answers and for the
benchmark against Embree on the same rays. ``mode`` picks the single-pass loop
(``raytrace/rays.frag``) or the staged traversal (``trace_staged``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gpu_layout import (INSTANCE_MIRRORED, INSTANCE_ROW_BITS, INSTANCE_TEXELS, LEAF_ROW_BITS, MESH_CELL_TEXELS,
                          MESH_ROW_BITS, MESH_TEXELS, REF_ROW_BITS, TRI_ROW_BITS)
from ..scene import VISIBLE_ALL
from .grid import Grid
from .instances import Instances
from .rays import RAY_TEXTURE_WIDTH, Hits, ray_arrays, ray_textures
from .staged import trace_staged


@dataclass
class GridTextures:
    grid: Grid
    cells: object
    leaf_boxes: object
    leaves: object
    refs: object
    vertices: object
    normals: object | None  # corner normals, only for passes that shade hits
    instance_records: object
    mesh_headers: object
    mesh_cells: object
    instances: Instances  # the instanced meshes and their instances, as uploaded

    @classmethod
    def upload(cls, grid: Grid, with_normals: bool = False, instances: Instances | None = None) -> "GridTextures":
        """The world grid and, when given, the instanced meshes' grids and their
        instances, packed into one set of textures (the meshes' leaves, references and
        triangles after the world's, their indices offset to match)."""
        with gl.current():  # current for this call (and restored after), also when called on its own
            return cls._upload(grid, with_normals, instances or Instances.none())

    @classmethod
    def _upload(cls, grid: Grid, with_normals: bool, instances: Instances) -> "GridTextures":
        packed = _Packed(grid, instances)
        ctx = gl.context()
        limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
        limit_3d = ctx.info["GL_MAX_3D_TEXTURE_SIZE"]
        triangles = packed.triangle_count
        tri_rows = gl.rows_for(triangles, TRI_ROW_BITS)
        ref_rows = gl.rows_for(packed.references.size, REF_ROW_BITS)
        leaf_rows = gl.rows_for(packed.leaves.shape[0], LEAF_ROW_BITS)
        nz, ny, nx = grid.leaf_first.shape
        if max(tri_rows, ref_rows, leaf_rows) > limit or max(2 * nx, ny, nz) > limit_3d:
            raise GILayersError(
                f"the scene is too large for this GPU's textures ({triangles:,} triangles, "
                f"{packed.references.size:,} grid references, {packed.leaves.shape[0]:,} leaf cells; limit {limit} "
                f"rows of {1 << TRI_ROW_BITS} triangles): lower grid.density or simplify the scene"
            )
        cells = gl.data_texture((nx, ny, nz), 4, top_cells(grid).tobytes(), "u4")
        # Per top cell two texels side by side in x: its leaf grid's corner, its leaf cell size.
        boxes = np.zeros((nz, ny, nx, 2, 4), np.float32)
        boxes[..., 0, :3], boxes[..., 1, :3] = grid.leaf_lo, grid.leaf_size
        leaf_boxes = gl.data_texture((2 * nx, ny, nz), 4, boxes.tobytes())
        leaves = gl.row_texture(packed.leaves[:, None, :], LEAF_ROW_BITS, "u4")
        refs = gl.row_texture(packed.references[:, None, None], REF_ROW_BITS, "u4")
        vertices = gl.row_texture(packed.vertex_texels(), TRI_ROW_BITS, "f4")
        normals = gl.row_texture(packed.normal_texels(), TRI_ROW_BITS, "f4") if with_normals else None
        records = gl.row_texture(instance_records(instances), INSTANCE_ROW_BITS, "u4")
        headers = gl.row_texture(packed.mesh_headers, MESH_ROW_BITS, "u4")
        mesh_cells = gl.row_texture(packed.mesh_cells, MESH_ROW_BITS, "u4")
        return cls(grid, cells, leaf_boxes, leaves, refs, vertices, normals, records, headers, mesh_cells, instances)

    def textures(self) -> dict:
        named = {"u_grid_cells": self.cells, "u_grid_leaf_boxes": self.leaf_boxes,
                 "u_grid_leaves": self.leaves, "u_grid_refs": self.refs, "u_tri_vertices": self.vertices,
                 "u_instances": self.instance_records, "u_meshes": self.mesh_headers,
                 "u_mesh_cells": self.mesh_cells}
        if self.normals is not None:
            named["u_tri_normals"] = self.normals
        return named

    def uniforms(self) -> dict:
        g = self.grid
        return {
            "u_grid_lo": tuple(float(x) for x in np.float32(g.lo)),
            "u_grid_cell": tuple(float(x) for x in np.float32(g.cell_size)),
            "u_grid_dims": tuple(int(x) for x in g.dims),
        }

    def release(self) -> None:
        for tex in (self.cells, self.leaf_boxes, self.leaves, self.refs, self.vertices, self.normals,
                    self.instance_records, self.mesh_headers, self.mesh_cells):
            if tex is not None:
                tex.release()


def _bits(values: np.ndarray) -> np.ndarray:
    """float32 values as the uint32 bits the shaders turn back with uintBitsToFloat."""
    return np.ascontiguousarray(values, np.float32).view(np.uint32)


def _packed_dims(dims: np.ndarray) -> np.ndarray:
    """Three counts below 1024 in one uint32, as the shaders' unpack_10_10_10 reads them."""
    d = np.asarray(dims).astype(np.uint32)
    if d.size and d.max() >= 1024:
        raise ValueError(f"grid dimensions {d.max()} do not fit 10 bits")
    return d[..., 0] | (d[..., 1] << 10) | (d[..., 2] << 20)


def top_cells(grid: Grid, leaf_base: int = 0, ref_base: int = 0) -> np.ndarray:
    """(nz, ny, nx, 4) uint32 per top cell: first leaf, packed leaf dims, first and
    count of its large list (``grid.glsl``), leaf and reference indices offset."""
    return np.stack([grid.leaf_first + np.uint32(leaf_base), _packed_dims(grid.leaf_dims),
                     grid.large_first + np.uint32(ref_base), grid.large_count], axis=-1).astype(np.uint32)


def instance_records(instances: Instances) -> np.ndarray:
    """(K, INSTANCE_TEXELS, 4) uint32 (``grid.glsl``'s Instance; float bits): the
    inverse of the linear part (rows), the translation as a float32 and the float32 of
    what that leaves out, the object-to-view rows, then mesh, visibility |
    INSTANCE_MIRRORED, terminator cutoff bits and the scene's instance index.

    A ray is brought into object space as R^-1 ((o - t_high) - t_low): o and t are both
    far from the camera when the instance is, and o - t keeps its digits only when taken
    before the rotation (R^-1 o - R^-1 t would cancel them away)."""
    out = np.zeros((max(1, instances.count), INSTANCE_TEXELS, 4), np.uint32)
    k = instances.count
    if k:
        m = instances.to_view
        out[:k, 0:3, :3] = _bits(np.linalg.inv(m[:, :3, :3]))
        high = m[:, :3, 3].astype(np.float32)
        out[:k, 3, :3] = _bits(high)
        out[:k, 4, :3] = _bits(m[:, :3, 3] - high.astype(np.float64))
        out[:k, 5:8] = _bits(m[:, :3, :])
        flags = np.where(instances.mirrored, np.uint32(INSTANCE_MIRRORED), np.uint32(0))
        out[:k, 8] = np.stack([instances.mesh.astype(np.uint32), (instances.visibility & np.uint32(VISIBLE_ALL)) | flags,
                               _bits(instances.terminator_offset), instances.scene_index.astype(np.uint32)], axis=1)
    return out


def triangle_bases(grid: Grid, instances: Instances) -> np.ndarray:
    """Where the world's triangles (0) and each instanced mesh's start in the triangle
    textures, and (last) how many there are in all."""
    return np.cumsum([0] + [g.triangles.count for g in (grid, *instances.meshes)])


class _Packed:
    """The world's and the instanced meshes' leaves, references and triangles laid end
    to end, each mesh's indices offset by what comes before it."""

    def __init__(self, grid: Grid, instances: Instances):
        grids = [grid, *instances.meshes]
        tri_base = triangle_bases(grid, instances)
        leaf_base = np.cumsum([0] + [g.ref_count.size for g in grids])
        ref_base = np.cumsum([0] + [g.references.size for g in grids])
        self.triangle_count = int(tri_base[-1])
        self.triangles = [g.triangles for g in grids]
        self.leaves = np.concatenate([np.stack([g.ref_first + np.uint32(ref_base[k]), g.ref_count], axis=-1)
                                      for k, g in enumerate(grids)]).astype(np.uint32).reshape(-1, 2)
        # Mesh references are triangles only: offset every one. The world's large lists
        # also name instances, which keep their indices.
        self.references = np.concatenate([grid.references] + [g.references + np.uint32(tri_base[k + 1])
                                                               for k, g in enumerate(instances.meshes)])
        self.references = self.references.astype(np.uint32)
        cell_base = np.cumsum([0] + [int(np.prod(g.dims)) for g in instances.meshes])
        headers = np.zeros((max(1, len(instances.meshes)), MESH_TEXELS, 4), np.uint32)
        cells = []
        for k, g in enumerate(instances.meshes):
            headers[k, 0] = [*_bits(g.lo), cell_base[k]]
            headers[k, 1] = [*_bits(g.cell_size), _packed_dims(np.array(g.dims) - 1)]  # up to 1024 per axis
            per_cell = np.zeros((int(np.prod(g.dims)), MESH_CELL_TEXELS, 4), np.uint32)
            per_cell[:, 0] = top_cells(g, leaf_base[k + 1], ref_base[k + 1]).reshape(-1, 4)
            per_cell[:, 1, :3] = _bits(g.leaf_lo.reshape(-1, 3))
            per_cell[:, 2, :3] = _bits(g.leaf_size.reshape(-1, 3))
            cells.append(per_cell)
        self.mesh_headers = headers
        self.mesh_cells = np.concatenate(cells) if cells else np.zeros((1, MESH_CELL_TEXELS, 4), np.uint32)

    def vertex_texels(self) -> np.ndarray:
        """(T, 3, 4) float32: corners; v0.w the terminator cutoff, v1.w the VISIBLE_*
        bits and v2.w the scene's instance, as floats (integers below 2^24 are exact; raw
        bits would be denormals, which GPUs may flush to zero). An instanced mesh's
        triangles carry none of these: its instances do."""
        parts = []
        for tris in self.triangles:
            data = np.zeros((tris.count, 3, 4), np.float32)
            data[:, :, :3] = tris.vertices
            data[:, 0, 3] = tris.terminator_offset
            data[:, 1, 3] = VISIBLE_ALL if tris.visibility is None else tris.visibility
            if tris.instance is not None:
                data[:, 2, 3] = tris.instance
            parts.append(data)
        return np.concatenate(parts)

    def normal_texels(self) -> np.ndarray:
        """(T, 3, 4) float32 corner normals; (T, 4, 4) where any mesh has UVs: each
        corner's u in its normal's w and a fourth texel of the three v (``hit.glsl``)."""
        with_uvs = any(tris.uvs is not None for tris in self.triangles)
        parts = []
        for tris in self.triangles:
            data = np.zeros((tris.count, 4 if with_uvs else 3, 4), np.float32)
            data[:, :3, :3] = tris.normals
            if tris.uvs is not None:
                data[:, :3, 3] = tris.uvs[..., 0]
                data[:, 3, :3] = tris.uvs[..., 1]
            parts.append(data)
        return np.concatenate(parts)


def trace_rays(grid: GridTextures, origins, directions, tmin=0.0, tmax=np.inf,
               any_hit: bool = False, mode: str = "single", visibility: int = VISIBLE_ALL,
               width: int = RAY_TEXTURE_WIDTH) -> Hits:
    """Trace rays ``origins + t * directions``, t in (tmin, tmax]; nearest hits (or any
    hit) among the objects with any of the ``visibility`` bits. Directions need not be
    unit length: t is in their units. ``width`` rays go to a row of the ray textures
    (default ``rays.RAY_TEXTURE_WIDTH``): rays of an image's pixels, row by row, trace as
    a render's do when it is the image's width."""
    with gl.current():  # current for this call (and restored after), also when called on its own
        return _trace_rays(grid, origins, directions, tmin, tmax, any_hit, mode, visibility, width)


def _trace_rays(grid, origins, directions, tmin, tmax, any_hit, mode, visibility, width) -> Hits:
    origins, directions, tmin, tmax = ray_arrays(origins, directions, tmin, tmax)
    tmax = np.minimum(tmax, np.float32(3.0e38))
    n = origins.shape[0]
    if mode == "staged":
        return trace_staged(grid, origins, directions, tmin, tmax, any_hit, visibility=visibility, width=width)
    if mode != "single":
        raise ValueError(f"unknown trace mode {mode!r}")
    ctx = gl.context()
    size, (o_tex, d_tex) = ray_textures(origins, directions, tmin, tmax, width)
    out = ctx.texture(size, 4, dtype="f4")
    out_tri = ctx.texture(size, 2, dtype="u4")
    fbo = ctx.framebuffer(color_attachments=[out, out_tri])
    try:
        gl.fullscreen("raytrace/rays.frag", fbo, {"u_ray_origin": o_tex, "u_ray_direction": d_tex, **grid.textures()},
                      {**grid.uniforms(), "u_any_hit": any_hit, "u_ray_mask": int(visibility)})
        data = np.frombuffer(out.read(), np.float32).reshape(-1, 4)[:n]
        tri = np.frombuffer(out_tri.read(), np.uint32).reshape(-1, 2)[:n]
    finally:
        for obj in (fbo, out, out_tri, o_tex, d_tex):
            obj.release()
    return Hits(data[:, 0].copy(), tri[:, 0].copy(), data[:, 1:3].copy(), tri[:, 1].copy())
