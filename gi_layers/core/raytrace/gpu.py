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
from ..scene import VISIBLE_ALL
from .grid import Grid

REF_ROW_BITS = 12  # GRID_REF_ROW_BITS in grid.glsl
LEAF_ROW_BITS = 12  # GRID_LEAF_ROW_BITS
TRI_ROW_BITS = 10  # GRID_TRI_ROW_BITS
RAY_TEXTURE_WIDTH = 1024
NO_HIT = 0xFFFFFFFF


@dataclass
class GridTextures:
    grid: Grid
    cells: object
    leaf_lo: object
    leaf_size: object
    leaves: object
    refs: object
    vertices: object
    normals: object | None  # corner normals, only for passes that shade hits

    @classmethod
    def upload(cls, grid: Grid, with_normals: bool = False) -> "GridTextures":
        with gl.current():  # current for this call (and restored after), also when called on its own
            return cls._upload(grid, with_normals)

    @classmethod
    def _upload(cls, grid: Grid, with_normals: bool) -> "GridTextures":
        ctx = gl.context()
        limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
        limit_3d = ctx.info["GL_MAX_3D_TEXTURE_SIZE"]
        tris = grid.triangles
        tri_rows = gl.rows_for(tris.count, TRI_ROW_BITS)
        ref_rows = gl.rows_for(grid.references.size, REF_ROW_BITS)
        leaf_rows = gl.rows_for(grid.ref_count.size, LEAF_ROW_BITS)
        if max(tri_rows, ref_rows, leaf_rows) > limit or max(grid.dims) > limit_3d:
            raise GILayersError(
                f"the scene is too large for this GPU's textures ({tris.count:,} triangles, "
                f"{grid.references.size:,} grid references, {grid.ref_count.size:,} leaf cells; limit {limit} rows "
                f"of {1 << TRI_ROW_BITS} triangles): lower grid.density or simplify the scene"
            )
        nz, ny, nx = grid.leaf_first.shape
        d = grid.leaf_dims.astype(np.uint32)
        packed_dims = d[..., 0] | (d[..., 1] << 10) | (d[..., 2] << 20)  # 0: no leaf grid
        top = np.stack([grid.leaf_first, packed_dims, grid.large_first, grid.large_count], axis=-1).astype(np.uint32)
        cells = ctx.texture3d((nx, ny, nz), 4, top.tobytes(), dtype="u4")

        def top_vectors(values: np.ndarray):
            data = np.zeros((nz, ny, nx, 4), np.float32)
            data[..., :3] = values
            return ctx.texture3d((nx, ny, nz), 4, data.tobytes(), dtype="f4")

        leaf_lo, leaf_size = top_vectors(grid.leaf_lo), top_vectors(grid.leaf_size)
        leaves = gl.row_texture(np.stack([grid.ref_first, grid.ref_count], axis=-1)[:, None, :], LEAF_ROW_BITS, "u4")
        refs = gl.row_texture(grid.references.astype(np.uint32)[:, None, None], REF_ROW_BITS, "u4")

        def per_corner_texture(values: np.ndarray, w0: np.ndarray | None = None, w1: np.ndarray | None = None):
            data = np.zeros((tris.count, 3, 4), np.float32)
            data[:, :, :3] = values
            if w0 is not None:
                data[:, 0, 3] = w0
            if w1 is not None:
                data[:, 1, 3] = w1
            return gl.row_texture(data, TRI_ROW_BITS, "f4")

        # v1.w: the VISIBLE_* bits as a float (small integers are exact; raw bits would be
        # denormals, which GPUs may flush to zero).
        visibility = np.full(tris.count, VISIBLE_ALL, np.float32) if tris.visibility is None else tris.visibility
        vertices = per_corner_texture(tris.vertices, tris.terminator_offset, visibility.astype(np.float32))
        normals = per_corner_texture(tris.normals) if with_normals else None
        for tex in (cells, leaf_lo, leaf_size):
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
        return cls(grid, cells, leaf_lo, leaf_size, leaves, refs, vertices, normals)

    def textures(self) -> dict:
        named = {"u_grid_cells": self.cells, "u_grid_leaf_lo": self.leaf_lo, "u_grid_leaf_size": self.leaf_size,
                 "u_grid_leaves": self.leaves, "u_grid_refs": self.refs, "u_tri_vertices": self.vertices}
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
        for tex in (self.cells, self.leaf_lo, self.leaf_size, self.leaves, self.refs, self.vertices, self.normals):
            if tex is not None:
                tex.release()


@dataclass
class Hits:
    t: np.ndarray  # (N,) float32; tmax where nothing was hit
    triangle: np.ndarray  # (N,) uint32; NO_HIT where nothing was hit
    uv: np.ndarray  # (N, 2) float32 barycentric weights of v1 and v2

    @property
    def hit(self) -> np.ndarray:
        return self.triangle != NO_HIT


def _ray_textures(origins, directions, tmin, tmax):
    ctx = gl.context()
    n = origins.shape[0]
    rows = max(1, -(-n // RAY_TEXTURE_WIDTH))
    size = (min(max(n, 1), RAY_TEXTURE_WIDTH), rows)
    padded = size[0] * size[1]
    o = np.zeros((padded, 4), np.float32)
    d = np.zeros((padded, 4), np.float32)
    d[:, 2] = -1.0  # padding rays: harmless, never read back
    o[:n, :3], o[:n, 3] = origins, tmin
    d[:n, :3], d[:n, 3] = directions, tmax
    textures = []
    for data in (o, d):
        tex = ctx.texture(size, 4, data.tobytes(), dtype="f4")
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        textures.append(tex)
    return size, textures


def _rays(origins, directions, tmin, tmax):
    origins = np.ascontiguousarray(origins, np.float32).reshape(-1, 3)
    directions = np.ascontiguousarray(directions, np.float32).reshape(-1, 3)
    n = origins.shape[0]
    tmin = np.broadcast_to(np.asarray(tmin, np.float32), (n,))
    tmax = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
    return origins, directions, tmin, tmax


def trace_rays(grid: GridTextures, origins, directions, tmin=0.0, tmax=np.inf,
               any_hit: bool = False, mode: str = "single") -> Hits:
    """Trace rays ``origins + t * directions``, t in (tmin, tmax]; nearest hits (or any
    hit). Directions need not be unit length: t is in their units."""
    with gl.current():  # current for this call (and restored after), also when called on its own
        return _trace_rays(grid, origins, directions, tmin, tmax, any_hit, mode)


def _trace_rays(grid, origins, directions, tmin, tmax, any_hit, mode) -> Hits:
    origins, directions, tmin, tmax = _rays(origins, directions, tmin, tmax)
    tmax = np.minimum(tmax, np.float32(3.0e38))
    n = origins.shape[0]
    if mode == "staged":
        from .staged import trace_staged

        return trace_staged(grid, origins, directions, tmin, tmax, any_hit)
    if mode != "single":
        raise ValueError(f"unknown trace mode {mode!r}")
    ctx = gl.context()
    size, (o_tex, d_tex) = _ray_textures(origins, directions, tmin, tmax)
    out = ctx.texture(size, 4, dtype="f4")
    out_tri = ctx.texture(size, 1, dtype="u4")
    fbo = ctx.framebuffer(color_attachments=[out, out_tri])
    try:
        gl.fullscreen("raytrace/rays.frag", fbo, {"u_ray_origin": o_tex, "u_ray_direction": d_tex, **grid.textures()},
                      {**grid.uniforms(), "u_any_hit": any_hit})
        data = np.frombuffer(out.read(), np.float32).reshape(-1, 4)[:n]
        tri = np.frombuffer(out_tri.read(), np.uint32)[:n]
    finally:
        for obj in (fbo, out, out_tri, o_tex, d_tex):
            obj.release()
    return Hits(data[:, 0].copy(), tri.copy(), data[:, 1:3].copy())
