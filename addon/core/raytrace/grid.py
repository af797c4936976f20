"""The uniform grid: built on the CPU with numpy, traversed on the GPU (``grid.glsl``).

Why a uniform grid: it is built in linear time with array operations alone (no tree,
no Python loop over triangles) and traversed with a few registers per ray (a 3D DDA,
Amanatides & Woo 1987), which suits fragment shaders on GLSL 4.1 without compute or
storage buffers. Its weakness, "a teapot in a stadium", is bounded by the cell-count
heuristic and by building only over the region the requested rays can reach.

Build, all vectorised:
1. resolution: about ``density * N`` cells (Cleary & Wyvill 1988; Wald et al. 2006 use
   the same cube-root rule), near-cubic cells fitted to the bounds;
2. candidate (triangle, cell) pairs from each triangle's bounding box of cells,
   expanded with ``np.repeat``;
3. exact triangle/box overlap (the separating axis test of Akenine-Möller 2001: box
   axes, triangle normal, the nine edge cross products) on pairs whose box spans more
   than one cell, on coordinates centred on the cell, with the box grown by a few
   float32 steps (a false positive costs one intersection test, a false negative is
   a hole);
4. pairs grouped by cell with a two-pass LSD radix sort on 16-bit digits (numpy's
   stable sort of 16-bit keys is a radix sort: O(N)), then per-cell ranges by bincount.

Memory is estimated before anything large is allocated and refused above the cap,
with the numbers and the settings that change them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GILayersError
from .triangles import Triangles

MAX_CELLS_PER_AXIS = 1024
# Cells per triangle (lambda). 8: measured at 1M triangles (scripts/bench_raytrace.py,
# README): against 2, primary rays 1.5x and AO rays 1.7x faster for 1.5x the memory; 16
# adds ~15 % for 1.5x more. The bakes measured the same (512^2, 3 scenes: 10-20 %).
DEFAULT_DENSITY = 8.0
DEFAULT_MEMORY_MB = 2048.0
SAT_CHUNK = 1 << 20  # pairs tested at once: bounds the float64 temporaries (~0.4 GB)
BYTES_PER_PAIR_BUILD = 40  # cell id (int64), triangle (int64), sort keys and order while building
BYTES_PER_TRIANGLE_GPU = 72  # 3 vertices + 3 normals, float32
BYTES_PER_CELL_GPU = 8  # first reference, count


class GridMemoryError(GILayersError):
    pass


@dataclass(frozen=True)
class Grid:
    lo: np.ndarray  # (3,) float64 view-space corner of cell (0, 0, 0)
    cell_size: np.ndarray  # (3,) float64
    dims: tuple[int, int, int]
    cell_first: np.ndarray  # (nz, ny, nx) uint32 index into references
    cell_count: np.ndarray  # (nz, ny, nx) uint32
    references: np.ndarray  # (R,) uint32 triangle indices, grouped by cell
    triangles: Triangles
    candidate_pairs: int  # pairs the bounding boxes proposed, before the exact test

    @property
    def hi(self) -> np.ndarray:
        return self.lo + self.cell_size * np.array(self.dims)

    def statistics(self) -> dict:
        cells = int(np.prod(self.dims))
        occupied = int(np.count_nonzero(self.cell_count))
        return {
            "triangles": self.triangles.count,
            "cells": list(self.dims),
            "references": int(self.references.size),
            "references_per_triangle": round(self.references.size / max(1, self.triangles.count), 3),
            "occupied_cells": occupied,
            "empty_cell_share": round(1 - occupied / max(1, cells), 4),
            "largest_cell": int(self.cell_count.max()) if cells else 0,
            "gpu_bytes": gpu_bytes(self.triangles.count, cells, int(self.references.size)),
        }


def gpu_bytes(triangles: int, cells: int, references: int) -> int:
    return triangles * BYTES_PER_TRIANGLE_GPU + cells * BYTES_PER_CELL_GPU + references * 4


def resolution(lo: np.ndarray, hi: np.ndarray, triangles: int, density: float) -> tuple[np.ndarray, tuple[int, int, int]]:
    """Cell size and counts: about ``density * triangles`` near-cubic cells over [lo, hi].

    A flat or thin scene has a zero extent; it gets one layer of cells there, sized
    by the other extents, so the cube root never sees a zero volume.
    """
    extent = np.maximum(hi - lo, 0.0)
    largest = float(extent.max())
    if largest <= 0 or triangles == 0:
        return np.maximum(extent, 1.0), (1, 1, 1)
    floor = largest * 1e-3
    padded = np.maximum(extent, floor)
    target = max(1.0, density * triangles)
    side = (np.prod(padded) / target) ** (1.0 / 3.0)
    dims = np.clip(np.ceil(padded / side), 1, MAX_CELLS_PER_AXIS).astype(np.int64)
    dims[extent <= floor] = 1
    cell = np.maximum(extent, floor) / dims
    return cell, (int(dims[0]), int(dims[1]), int(dims[2]))


def build(triangles: Triangles, density: float = 2.0, memory_limit_mb: float = 2048,
          box: tuple[np.ndarray, np.ndarray] | None = None) -> Grid:
    """The grid over ``triangles`` (clipped to ``box`` when given)."""
    count = triangles.count
    lo, hi = triangles.bounds()
    if box is not None and count:
        lo, hi = np.maximum(lo, box[0]), np.minimum(hi, box[1])
        hi = np.maximum(hi, lo)
    # A hair of slack so vertices on the bounds fall inside the first/last cells.
    pad = np.maximum(np.abs(lo), np.abs(hi)) * 1e-6 + (hi - lo).max() * 1e-6 + 1e-30
    lo, hi = lo - pad, hi + pad
    cell, dims = resolution(lo, hi, count, density)
    nx, ny, nz = dims
    cells = nx * ny * nz
    limit = memory_limit_mb * 1024 * 1024
    if count == 0:
        zeros = np.zeros((nz, ny, nx), np.uint32)
        return Grid(lo, cell, dims, zeros, zeros.copy(), np.zeros(0, np.uint32), triangles, 0)

    # The GPU walks cells in float32: grow each cell by a few float32 steps of the
    # coordinates' magnitude (and a hair of the cell) so no boundary rounds past a
    # reference. A false positive costs one intersection test; a miss would be a hole.
    slack = 8 * np.finfo(np.float32).eps * float(np.abs(np.concatenate([lo, hi])).max()) + 1e-4 * cell
    half = cell * 0.5 + slack
    v = triangles.vertices.astype(np.float64)
    rel_lo = (v.min(axis=1) - slack - lo) / cell
    rel_hi = (v.max(axis=1) + slack - lo) / cell
    top = np.array(dims) - 1
    c0 = np.clip(np.floor(rel_lo), 0, top).astype(np.int64)
    c1 = np.clip(np.floor(rel_hi), 0, top).astype(np.int64)
    span = c1 - c0 + 1
    per_triangle = span.prod(axis=1)
    pairs = int(per_triangle.sum())
    estimate = gpu_bytes(count, cells, pairs) + pairs * BYTES_PER_PAIR_BUILD
    if estimate > limit:
        raise GridMemoryError(
            f"the ray-tracing grid for {count:,} triangles would need about {estimate / 2**20:,.0f} MB "
            f"({cells:,} cells, up to {pairs:,} triangle references), over the limit of {memory_limit_mb:g} MB: "
            f"lower grid.density (now {density:g}) or raise grid.memory_mb"
        )

    triangle_of_pair = np.repeat(np.arange(count, dtype=np.int64), per_triangle)
    first_pair = np.cumsum(per_triangle) - per_triangle
    local = np.arange(pairs, dtype=np.int64) - np.repeat(first_pair, per_triangle)
    sx = span[triangle_of_pair, 0]
    sy = span[triangle_of_pair, 1]
    cx = c0[triangle_of_pair, 0] + local % sx
    cy = c0[triangle_of_pair, 1] + (local // sx) % sy
    cz = c0[triangle_of_pair, 2] + local // (sx * sy)
    del local, sx, sy

    keep = per_triangle[triangle_of_pair] == 1  # one cell: the box test already decided
    multi = np.flatnonzero(~keep)
    # Centred on their cells, the coordinates are of the cell's size: float32 holds them
    # to 1e-7 of a cell, far inside the slack.
    v32 = v.astype(np.float32)
    lo32, cell32 = lo.astype(np.float32), cell.astype(np.float32)
    for start in range(0, multi.size, SAT_CHUNK):
        chosen = multi[start:start + SAT_CHUNK]
        centre = lo32 + (np.stack([cx[chosen], cy[chosen], cz[chosen]], axis=1).astype(np.float32) + 0.5) * cell32
        keep[chosen] = triangle_box_overlap(v32[triangle_of_pair[chosen]] - centre[:, None, :], half)
    cell_id = (cx + nx * (cy + ny * cz))[keep]
    references = triangle_of_pair[keep]
    order = radix_argsort(cell_id, cells)
    references = references[order].astype(np.uint32)
    counts = np.bincount(cell_id, minlength=cells).astype(np.uint32)
    first = (np.cumsum(counts, dtype=np.int64) - counts).astype(np.uint32)
    return Grid(lo, cell, dims, first.reshape(nz, ny, nx), counts.reshape(nz, ny, nx), references, triangles, pairs)


def radix_argsort(keys: np.ndarray, key_limit: int) -> np.ndarray:
    """Stable argsort of non-negative integer keys below ``key_limit`` in O(N):
    least-significant-digit radix sort, one stable 16-bit pass per digit."""
    order = np.arange(keys.size, dtype=np.int64)
    digits = max(1, -(-int(key_limit - 1).bit_length() // 16))
    for digit in range(digits):
        values = ((keys[order] >> (16 * digit)) & 0xFFFF).astype(np.uint16)
        order = order[np.argsort(values, kind="stable")]
    return order


def triangle_box_overlap(tri: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Separating-axis test of triangles (P, 3, 3), already centred on their boxes,
    against boxes of half-size ``half`` (3,) (Akenine-Möller 2001, "Fast 3D
    Triangle-Box Overlap Testing").

    The three box axes need no test here: the candidate cells came from the
    triangle's bounding box. What remains is the nine axes ``unit_axis x edge`` and
    the triangle's plane. Written per coordinate on 1-D arrays: numpy reductions
    over a length-3 axis are several times slower.
    """
    x = [tri[:, k, 0] for k in range(3)]
    y = [tri[:, k, 1] for k in range(3)]
    z = [tri[:, k, 2] for k in range(3)]
    hx, hy, hz = (float(h) for h in half)

    def separated(p0, p1, p2, radius):
        return (np.minimum(np.minimum(p0, p1), p2) > radius) | (np.maximum(np.maximum(p0, p1), p2) < -radius)

    # The plane first: it rejects most candidates of small triangles, and the nine
    # edge axes then run on the survivors only.
    ax, ay, az = x[1] - x[0], y[1] - y[0], z[1] - z[0]
    bx, by, bz = x[2] - x[0], y[2] - y[0], z[2] - z[0]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    distance = nx * x[0] + ny * y[0] + nz * z[0]
    overlap = np.abs(distance) <= np.abs(nx) * hx + np.abs(ny) * hy + np.abs(nz) * hz
    alive = np.flatnonzero(overlap)
    x, y, z = ([c[alive] for c in axis] for axis in (x, y, z))
    survives = np.ones(alive.size, dtype=bool)
    for i in range(3):
        j = (i + 1) % 3
        ex, ey, ez = x[j] - x[i], y[j] - y[i], z[j] - z[i]
        # axis X x e = (0, -ez, ey), Y x e = (ez, 0, -ex), Z x e = (-ey, ex, 0)
        survives &= ~separated(*(-ez * y[k] + ey * z[k] for k in range(3)), np.abs(ez) * hy + np.abs(ey) * hz)
        survives &= ~separated(*(ez * x[k] - ex * z[k] for k in range(3)), np.abs(ez) * hx + np.abs(ex) * hz)
        survives &= ~separated(*(-ey * x[k] + ex * y[k] for k in range(3)), np.abs(ey) * hx + np.abs(ex) * hy)
    overlap[alive] = survives
    return overlap
