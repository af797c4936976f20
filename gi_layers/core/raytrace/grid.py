"""The two-level grid: built on the CPU with numpy, traversed on the GPU (``grid.glsl``).

Why grids: they are built in linear time with array operations alone (no tree, no
Python loop over triangles) and traversed with a few registers per ray (a 3D DDA,
Amanatides & Woo 1987), which suits fragment shaders on GLSL 4.1 without compute or
storage buffers.

Why two levels (Kalojanov, Billeter & Slusallek 2011, "Two-Level Grids for Ray Tracing
on GPUs"): one uniform grid sizes its cells by the volume of the scene's box, not by
its surfaces. A tilted terrain leaves 98 % of such cells empty and 30-60 triangles in
each occupied one; a dense model in a big room ("a teapot in a stadium") lands in a
handful of cells of hundreds of triangles. Here a coarse top grid covers the box, and
every occupied top cell holds its own leaf grid, fitted to the bounding box of what it
holds and resolved by its triangle count: cells follow the surfaces, the empty top
cells cost one fetch each, and a dense model gets cells of a few triangles. A
triangle wider than a top cell (a floor, a wall) would stretch every leaf grid it
crosses to the whole cell; such triangles go instead into a short per-top-cell list
that a ray tests once on entering the cell, and the leaf grid fits the rest.

Instances (``instances.py``) enter the same lists: a top cell's large list may name an
instance (``INSTANCE_REFERENCE`` | its index) whose box meets the cell, and a ray that
tests it walks that mesh's own grid in object space. Each instanced mesh is stored and
built once, whatever its instance count; the top level gives each instance
``INSTANCE_TOP_CELLS`` cells, so a field of instances gets cells of about their size.

Build, all vectorised, the same steps at both levels:
1. resolution: about ``density * N`` near-cubic cells over a box (Cleary & Wyvill
   1988; Wald et al. 2006 use the same cube-root rule); ``TOP_DENSITY`` cells per
   triangle at the top, ``density`` cells per referenced triangle in each leaf grid;
2. candidate (triangle, cell) pairs from each triangle's bounding box of cells,
   expanded with ``np.repeat``;
3. exact triangle/box overlap (the separating axis test of Akenine-Möller 2001) on
   pairs whose box spans more than one cell, on coordinates centred on the cell, with
   the box grown by a few float32 steps (a false positive costs one intersection
   test, a false negative is a hole);
4. pairs grouped by cell with a two-pass LSD radix sort on 16-bit digits (numpy's
   stable sort of 16-bit keys is a radix sort: O(N)), then per-cell ranges by bincount.

Memory is estimated before anything large is allocated and refused above the cap,
with the numbers and the settings that change them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GILayersError
from ..gpu_layout import INSTANCE_REFERENCE
from .triangles import Triangles

MAX_CELLS_PER_AXIS = 1024  # top cells per axis (stages.glsl packs a cell in 3 x 10 bits)
MAX_LEAF_CELLS_PER_AXIS = 128  # leaf cells per axis of one top cell (packed in 3 x 10 bits too)
# Top cells per triangle. A top cell costs one fetch when empty and a leaf-grid entry
# when not; leaf grids refine wherever triangles are, so the top level stays coarse.
TOP_DENSITY = 1 / 16
# A triangle whose box is wider than this share of a top cell on some axis is listed
# per top cell rather than put in its leaf grid.
LARGE_TRIANGLE_SHARE = 1.0
# Top cells per instance: an instance a ray meets costs a matrix, a box test and a walk
# of its mesh's grid, so cells about an instance's size keep the lists a ray tests short.
INSTANCE_TOP_CELLS = 32
LEAF_SIDE_PER_TRIANGLE = 1.25  # smallest leaf side, in mean triangle extents of its top cell
# Leaf cells per triangle (lambda) in each occupied top cell's leaf grid.
DEFAULT_DENSITY = 8.0
DEFAULT_MEMORY_MB = 2048.0
# Pairs tested at once: the test's few dozen float32 temporaries then stay in cache
# (measured at 1M triangles: 2^17 builds 1.2x faster than 2^20, as fast as 2^15).
SAT_CHUNK = 1 << 17
BYTES_PER_PAIR_BUILD = 56  # cell ids, triangle, cell coordinates and sort order while building
BYTES_PER_TOP_PAIR_BUILD = 200  # a (triangle, top cell) pair's leaf-grid corner, cell, size and bounds
BYTES_PER_TRIANGLE_GPU = 72  # 3 vertices + 3 normals, float32
BYTES_PER_TOP_CELL_GPU = 48  # first leaf, leaf resolution, first and count of large triangles; leaf box, leaf cell
BYTES_PER_LEAF_GPU = 8  # first reference, count
BYTES_PER_INSTANCE_PAIR_BUILD = 64  # an (instance, top cell) pair's cell coordinates, ids and sort order


class GridMemoryError(GILayersError):
    pass


@dataclass(frozen=True)
class Grid:
    lo: np.ndarray  # (3,) float64 view-space corner of top cell (0, 0, 0)
    cell_size: np.ndarray  # (3,) float64 top cell size
    dims: tuple[int, int, int]  # top cells per axis (x, y, z)
    leaf_first: np.ndarray  # (nz, ny, nx) uint32 index of the top cell's first leaf
    leaf_dims: np.ndarray  # (nz, ny, nx, 3) int32 leaf cells per axis (x, y, z); 0 where empty
    leaf_lo: np.ndarray  # (nz, ny, nx, 3) float64 corner of the top cell's leaf grid
    leaf_size: np.ndarray  # (nz, ny, nx, 3) float64 leaf cell size
    large_first: np.ndarray  # (nz, ny, nx) uint32 index into references of the top cell's large list
    large_count: np.ndarray  # (nz, ny, nx) uint32 how many: large triangles, then instances
    ref_first: np.ndarray  # (L,) uint32 per leaf (x fastest, then y, z): first reference
    ref_count: np.ndarray  # (L,) uint32 per leaf: reference count
    # (R,) uint32 triangle indices grouped by leaf, then each top cell's large list: its
    # large triangles and its instances (INSTANCE_REFERENCE | instance index)
    references: np.ndarray
    triangles: Triangles
    candidate_pairs: int  # leaf pairs the bounding boxes proposed, before the exact test

    @property
    def hi(self) -> np.ndarray:
        return self.lo + self.cell_size * np.array(self.dims)

    @property
    def instance_references(self) -> int:
        return int(np.count_nonzero(self.references >= INSTANCE_REFERENCE))

    @property
    def largest_instance_list(self) -> int:
        """The most instances one top cell lists: what a ray may walk in a single cell (a
        dense cluster of instances in a large scene shares a few top cells)."""
        lists = self.references[self.references.size - int(self.large_count.sum()):]
        owner = np.repeat(np.arange(self.large_count.size), self.large_count.reshape(-1))
        instanced = owner[lists >= INSTANCE_REFERENCE]
        return int(np.bincount(instanced).max()) if instanced.size else 0

    @property
    def occupied(self) -> np.ndarray:
        """(nz, ny, nx) bool: top cells with something to test."""
        return (self.leaf_dims[..., 0] > 0) | (self.large_count > 0)

    def leaf_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per leaf: (lo (L, 3), size (L, 3), top cell (L,) flat index)."""
        top = np.flatnonzero(self.leaf_dims[..., 0].reshape(-1) > 0)
        dims = self.leaf_dims.reshape(-1, 3)[top]
        which, local = expand_ranges(dims.prod(axis=1))
        owner = top[which]
        size = self.leaf_size.reshape(-1, 3)[owner]
        return self.leaf_lo.reshape(-1, 3)[owner] + cell_of(local, dims[which]) * size, size, owner

    def statistics(self) -> dict:
        top_cells = int(np.prod(self.dims))
        leaves = int(self.ref_count.size)
        occupied_leaves = int(np.count_nonzero(self.ref_count))
        return {
            "triangles": self.triangles.count,
            "cells": list(self.dims),
            "occupied_top_cells": int(np.count_nonzero(self.occupied)),
            "leaves": leaves,
            "references": int(self.references.size),
            "large_triangle_references": int(self.large_count.sum()) - self.instance_references,
            "instance_references": self.instance_references,
            "largest_instance_list": self.largest_instance_list,
            "references_per_triangle": round(self.references.size / max(1, self.triangles.count), 3),
            "empty_leaf_share": round(1 - occupied_leaves / max(1, leaves), 4),
            "largest_leaf": int(self.ref_count.max()) if leaves else 0,
            "gpu_bytes": gpu_bytes(self.triangles.count, top_cells, leaves, int(self.references.size)),
        }


def gpu_bytes(triangles: int, top_cells: int, leaves: int, references: int) -> int:
    return (triangles * BYTES_PER_TRIANGLE_GPU + top_cells * BYTES_PER_TOP_CELL_GPU
            + leaves * BYTES_PER_LEAF_GPU + references * 4)


def resolutions(extent: np.ndarray, triangles: np.ndarray, density: float, max_cells: int,
                min_side: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Cell sizes (K, 3) and counts (K, 3) for K boxes of ``extent`` (K, 3): about
    ``density * triangles`` near-cubic cells each, at most ``max_cells`` per axis.

    A flat or thin box has a zero extent; it gets one layer of cells there, padded to
    1e-3 of its largest extent (from the box's low corner up), so the cube root never
    sees a zero volume.
    """
    extent = np.maximum(np.asarray(extent, np.float64), 0.0)
    largest = extent.max(axis=1, keepdims=True)
    floor = np.where(largest > 0, largest * 1e-3, 1.0)
    padded = np.maximum(extent, floor)
    target = np.maximum(1.0, density * np.asarray(triangles, np.float64))[:, None]
    side = np.maximum(np.cbrt(np.prod(padded, axis=1, keepdims=True) / target), np.reshape(min_side, (-1, 1)))
    dims = np.clip(np.ceil(padded / side), 1, max_cells).astype(np.int64)
    dims[(extent <= floor) | (target <= 1.0)] = 1
    return padded / dims, dims


def build(triangles: Triangles, density: float = DEFAULT_DENSITY, memory_limit_mb: float = DEFAULT_MEMORY_MB,
          box: tuple[np.ndarray, np.ndarray] | None = None, instance_boxes: np.ndarray | None = None) -> Grid:
    """The grid over ``triangles`` and the instances whose boxes are ``instance_boxes``
    ((K, 2, 3) low and high corners), clipped to ``box`` when given."""
    count = triangles.count
    instance_boxes = np.zeros((0, 2, 3)) if instance_boxes is None else np.asarray(instance_boxes, np.float64)
    lo, hi = _bounds(triangles, instance_boxes)
    if box is not None and (count or instance_boxes.size):
        lo, hi = np.maximum(lo, box[0]), np.minimum(hi, box[1])
        hi = np.maximum(hi, lo)
    # A hair of slack so vertices on the bounds fall inside the first/last cells.
    pad = np.maximum(np.abs(lo), np.abs(hi)) * 1e-6 + (hi - lo).max() * 1e-6 + 1e-30
    lo, hi = lo - pad, hi + pad
    top_items = count + len(instance_boxes) * INSTANCE_TOP_CELLS / TOP_DENSITY
    cell, top_dims = resolutions((hi - lo)[None], [top_items], TOP_DENSITY, MAX_CELLS_PER_AXIS)
    cell, top_dims = cell[0], top_dims[0]
    nx, ny, nz = (int(x) for x in top_dims)
    top_cells = nx * ny * nz
    limit = memory_limit_mb * 1024 * 1024

    # The GPU walks cells in float32, with rounding of about float32's epsilon times the
    # distance from the ray's origin: the camera (the view-space origin) or a surface
    # inside the grid's box (in an instance's object space, the point where the ray
    # enters the mesh's box: grid.glsl moves it there). Every cell, top and leaf, grows
    # by a few such steps of the larger of the two (and a hair of the cell) so no
    # boundary rounds past a reference. A false positive costs one intersection test; a
    # miss would be a hole.
    reach = max(float(np.abs(np.concatenate([lo, hi])).max()), float(np.linalg.norm(hi - lo)))
    magnitude_slack = 16 * np.finfo(np.float32).eps * reach
    top_slack = magnitude_slack + 1e-4 * cell
    def instance_memory_check(pairs: int) -> None:
        if pairs * (BYTES_PER_INSTANCE_PAIR_BUILD + 4) > limit:
            raise GridMemoryError(
                f"listing {len(instance_boxes):,} instances in the ray-tracing grid's cells would need about "
                f"{pairs * (BYTES_PER_INSTANCE_PAIR_BUILD + 4) / 2**20:,.0f} MB ({pairs:,} instance references), "
                f"over the limit of {memory_limit_mb:g} MB: raise grid.memory_mb or set grid.instancing=off")

    instance_top, instance_refs = _instance_cells(instance_boxes, lo, cell, top_dims, top_slack, instance_memory_check)
    if count == 0:
        none = np.zeros((nz, ny, nx), np.uint32)
        large_count = np.bincount(instance_top, minlength=top_cells)
        large_first = np.cumsum(large_count) - large_count
        return Grid(lo, cell, (nx, ny, nz), none, np.zeros((nz, ny, nx, 3), np.int32), np.zeros((nz, ny, nx, 3)),
                    np.zeros((nz, ny, nx, 3)), large_first.astype(np.uint32).reshape(nz, ny, nx),
                    large_count.astype(np.uint32).reshape(nz, ny, nx), np.zeros(0, np.uint32),
                    np.zeros(0, np.uint32), instance_refs, triangles, 0)
    v32 = triangles.vertices
    # Per coordinate: numpy reductions over a length-3 axis are several times slower.
    v_min = np.minimum(np.minimum(v32[:, 0], v32[:, 1]), v32[:, 2]).astype(np.float64)
    v_max = np.maximum(np.maximum(v32[:, 0], v32[:, 1]), v32[:, 2]).astype(np.float64)

    def memory_check(pairs: int, leaves: int, stage: str, top_pairs: int = 0) -> None:
        estimate = (gpu_bytes(count, top_cells, leaves, pairs) + pairs * BYTES_PER_PAIR_BUILD
                    + top_pairs * BYTES_PER_TOP_PAIR_BUILD)
        if estimate > limit:
            raise GridMemoryError(
                f"the ray-tracing grid for {count:,} triangles would need about {estimate / 2**20:,.0f} MB "
                f"({leaves:,} {stage} cells, up to {pairs:,} triangle references), over the limit of "
                f"{memory_limit_mb:g} MB: lower grid.density (now {density:g}) or raise grid.memory_mb"
            )

    # Top level: every triangle against the top cells.
    everyone = np.arange(count, dtype=np.int64)
    tri_of_top, top_xyz, _ = overlapping_cells(v32, v_min, v_max, everyone, lo, cell, top_dims, top_slack,
                                               lambda pairs: memory_check(pairs, top_cells, "top"))
    top_id = top_xyz[:, 0] + nx * (top_xyz[:, 1] + ny * top_xyz[:, 2])
    order = radix_argsort(top_id, top_cells)
    tri_of_top, top_id, top_xyz = tri_of_top[order], top_id[order], top_xyz[order]
    del order
    wide = (v_max - v_min) > LARGE_TRIANGLE_SHARE * cell
    large = (wide[:, 0] | wide[:, 1] | wide[:, 2])[tri_of_top]
    large_tri, large_top = tri_of_top[large], top_id[large]  # still grouped by top cell
    # Each top cell's instances after its large triangles (a stable sort keeps both orders).
    large_top = np.concatenate([large_top, instance_top])
    grouped = radix_argsort(large_top, top_cells)
    large_tri = np.concatenate([large_tri.astype(np.uint32), instance_refs])[grouped]
    large_top = large_top[grouped]
    del grouped
    tri_of_top, top_id, top_xyz = tri_of_top[~large], top_id[~large], top_xyz[~large]
    del large
    held = np.bincount(top_id, minlength=top_cells)
    with_leaves = np.flatnonzero(held)  # top cells holding small triangles: those get leaf grids

    # Each top cell's leaf grid fits the box of what it holds (each triangle's box
    # clipped to the top cell), so a small dense model gets cells of its own size.
    starts = np.cumsum(held)[with_leaves] - held[with_leaves]
    box_lo, box_hi = np.zeros((0, 3)), np.zeros((0, 3))
    if with_leaves.size:
        box_lo = np.minimum.reduceat(np.maximum(v_min[tri_of_top], lo + top_xyz * cell), starts, axis=0)
        box_hi = np.maximum.reduceat(np.minimum(v_max[tri_of_top], lo + (top_xyz + 1) * cell), starts, axis=0)
    box_lo, box_hi = box_lo - top_slack, box_hi + top_slack
    # Leaves no smaller than the triangles they hold: on a surface, cells below the
    # triangles' size multiply references without shortening the lists a ray tests.
    size = v_max - v_min
    extent = np.maximum(np.maximum(size[:, 0], size[:, 1]), size[:, 2])[tri_of_top]
    typical = np.add.reduceat(extent, starts) / held[with_leaves] if with_leaves.size else np.zeros(0)
    leaf_size, leaf_res = resolutions(box_hi - box_lo, held[with_leaves], density, MAX_LEAF_CELLS_PER_AXIS,
                                      LEAF_SIDE_PER_TRIANGLE * typical)
    per_top = leaf_res.prod(axis=1)
    first_leaf = np.cumsum(per_top) - per_top
    leaves = int(per_top.sum())

    # Leaf level: each (triangle, top cell) pair against that cell's leaves.
    slot = np.repeat(np.arange(with_leaves.size), held[with_leaves])  # the leaf-grid top cell of each top pair
    top_pairs = slot.size
    leaf_slack = (magnitude_slack + 1e-4 * leaf_size)[slot]
    pair_of_leaf, leaf_xyz, candidates = overlapping_cells(
        v32, v_min, v_max, tri_of_top, box_lo[slot], leaf_size[slot], leaf_res[slot], leaf_slack,
        lambda pairs: memory_check(pairs, leaves, "leaf", top_pairs))
    s = slot[pair_of_leaf]
    r = leaf_res[s]
    leaf_id = first_leaf[s] + leaf_xyz[:, 0] + r[:, 0] * (leaf_xyz[:, 1] + r[:, 1] * leaf_xyz[:, 2])
    references = tri_of_top[pair_of_leaf]
    del s, r, leaf_xyz, pair_of_leaf, slot
    order = radix_argsort(leaf_id, leaves)
    references = np.concatenate([references[order], large_tri]).astype(np.uint32)
    ref_count = np.bincount(leaf_id, minlength=leaves).astype(np.uint32)
    ref_first = (np.cumsum(ref_count, dtype=np.int64) - ref_count).astype(np.uint32)
    large_count = np.bincount(large_top, minlength=top_cells)
    large_first = leaf_id.size + np.cumsum(large_count) - large_count

    def per_top_cell(values, width, dtype):
        out = np.zeros((top_cells, width), dtype)
        out[with_leaves] = values.reshape(with_leaves.size, width)
        return out.reshape(nz, ny, nx, width)

    shape = (nz, ny, nx)
    return Grid(lo, cell, (nx, ny, nz), per_top_cell(first_leaf, 1, np.uint32)[..., 0],
                per_top_cell(leaf_res, 3, np.int32), per_top_cell(box_lo, 3, np.float64),
                per_top_cell(leaf_size, 3, np.float64), large_first.astype(np.uint32).reshape(shape),
                large_count.astype(np.uint32).reshape(shape), ref_first, ref_count, references, triangles, candidates)


def _bounds(triangles: Triangles, instance_boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = triangles.bounds()
    if not instance_boxes.size:
        return lo, hi
    boxes_lo, boxes_hi = instance_boxes[:, 0].min(axis=0), instance_boxes[:, 1].max(axis=0)
    if not triangles.count:
        return boxes_lo, boxes_hi
    return np.minimum(lo, boxes_lo), np.maximum(hi, boxes_hi)


def _instance_cells(boxes: np.ndarray, lo: np.ndarray, cell: np.ndarray, dims: np.ndarray,
                    slack: np.ndarray, check_memory) -> tuple[np.ndarray, np.ndarray]:
    """(top cell, reference) pairs of the instances whose (grown) boxes meet each top
    cell, grouped by top cell: a box meets exactly the cells of its range of cells.
    ``check_memory(pairs)`` runs before they are made."""
    if not boxes.size:
        return np.zeros(0, np.int64), np.zeros(0, np.uint32)
    top = np.asarray(dims) - 1
    c0 = np.clip(np.floor((boxes[:, 0] - slack - lo) / cell), 0, top).astype(np.int64)
    c1 = np.clip(np.floor((boxes[:, 1] + slack - lo) / cell), 0, top).astype(np.int64)
    span = c1 - c0 + 1
    counts = span.prod(axis=1)
    check_memory(int(counts.sum()))
    which, local = expand_ranges(counts)
    xyz = c0[which] + cell_of(local, span[which])
    top_id = xyz[:, 0] + dims[0] * (xyz[:, 1] + dims[1] * xyz[:, 2])
    order = radix_argsort(top_id, int(np.prod(dims)))
    return top_id[order], (INSTANCE_REFERENCE | which[order]).astype(np.uint32)


def expand_ranges(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges of ``counts`` laid end to end: each element's range, and its index
    within that range."""
    owner = np.repeat(np.arange(counts.size, dtype=np.int64), counts)
    local = np.arange(owner.size, dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, local


def cell_of(local: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Cell coordinates (P, 3) of flat indices ``local`` in grids of ``dims`` (P, 3),
    x fastest, then y, then z (the shaders' order)."""
    sx, sy = dims[:, 0], dims[:, 1]
    return np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], axis=1)


def overlapping_cells(v32, v_min, v_max, tri, origin, cell, dims, slack, check_memory):
    """The cells each item overlaps: item k is triangle ``tri[k]`` against a grid with
    corner ``origin``, cell size ``cell`` and ``dims`` cells per axis, each given once
    (3,) for all items or per item (K, 3).

    Returns (item of each pair, the pair's cell coordinates (P, 3) int32, candidate
    pairs before the exact test). Cells are grown by ``slack`` ((3,) or (K, 3)).
    """

    def of(values, index):
        return values[index] if np.ndim(values) == 2 else values

    top = np.asarray(dims) - 1
    f0 = np.floor((v_min[tri] - slack - origin) / cell)
    f1 = np.floor((v_max[tri] + slack - origin) / cell)
    # Axes on which the triangle's whole box lies within one cell (also where the grid
    # ends before the triangle does): the exact test below needs fewer axes there.
    within_one = f0 == f1
    c0 = np.clip(f0, 0, top).astype(np.int32)
    c1 = np.clip(f1, 0, top).astype(np.int32)
    del f0, f1
    span = c1 - c0 + 1
    count = span.prod(axis=1, dtype=np.int64)
    pairs = int(count.sum())
    check_memory(pairs)
    item, local = expand_ranges(count)
    xyz = c0[item] + cell_of(local.astype(np.int32), span[item])
    del local
    # A triangle whose box lies within one cell on two axes lies in that column:
    # connected and reaching both ends, it crosses every cell of the column. Within one
    # cell on one axis, it lies in that slab, and only its outline in the other two axes
    # can miss a cell. Only the others need the full test.
    spread_axes = 3 - within_one.sum(axis=1)
    spanning_axes = spread_axes[item]
    keep = (count[item] == 1) | (spanning_axes <= 1)
    # Centred on their cells, the coordinates are of the cell's size: float32 holds them
    # to 1e-7 of a cell, far inside the slack.
    origin32, cell32, slack32 = (np.asarray(x, np.float32) for x in (origin, cell, slack))
    for flat in (None, 0, 1, 2):
        if flat is None:
            tested = np.flatnonzero(~keep & (spanning_axes == 3))
        else:
            tested = np.flatnonzero(~keep & (spanning_axes == 2) & within_one[item, flat])
        for start in range(0, tested.size, SAT_CHUNK):
            chosen = tested[start:start + SAT_CHUNK]
            owner = item[chosen]
            size = of(cell32, owner)
            centre = of(origin32, owner) + (xyz[chosen] + np.float32(0.5)) * size
            keep[chosen] = triangle_box_overlap(v32[tri[owner]] - centre[:, None, :], size * 0.5 + of(slack32, owner),
                                                flat)
    return item[keep], xyz[keep], pairs


def radix_argsort(keys: np.ndarray, key_limit: int) -> np.ndarray:
    """Stable argsort of non-negative integer keys below ``key_limit`` in O(N):
    least-significant-digit radix sort, one stable 16-bit pass per digit."""
    order = np.arange(keys.size, dtype=np.int64)
    digits = max(1, -(-int(key_limit - 1).bit_length() // 16))
    for digit in range(digits):
        values = ((keys[order] >> (16 * digit)) & 0xFFFF).astype(np.uint16)
        order = order[np.argsort(values, kind="stable")]
    return order


def triangle_box_overlap(tri: np.ndarray, half: np.ndarray, flat: int | None = None) -> np.ndarray:
    """Separating-axis test of triangles (P, 3, 3), already centred on their boxes,
    against boxes of half-size ``half`` ((P, 3), or (3,) for all) (Akenine-Möller 2001,
    "Fast 3D Triangle-Box Overlap Testing").

    The three box axes need no test here: the candidate cells came from the
    triangle's bounding box. What remains is the nine axes ``unit_axis x edge`` and
    the triangle's plane. Written per coordinate on 1-D arrays: numpy reductions
    over a length-3 axis are several times slower.

    ``flat``: the triangle is known to lie within the box's extent on that axis, so
    only its outline in the other two matters: the three axes ``flat x edge``.
    """
    x, y, z = np.ascontiguousarray(tri.transpose(2, 1, 0))  # [axis][corner] -> (P,)
    hx, hy, hz = np.ascontiguousarray(np.broadcast_to(half, (tri.shape[0], 3)).T)

    def separated(p0, p1, p2, radius):
        return (np.minimum(np.minimum(p0, p1), p2) > radius) | (np.maximum(np.maximum(p0, p1), p2) < -radius)

    if flat is not None:
        u, w = [(y, z), (z, x), (x, y)][flat]
        hu, hw = [(hy, hz), (hz, hx), (hx, hy)][flat]
        overlap = np.ones(tri.shape[0], dtype=bool)
        for i in range(3):
            j = (i + 1) % 3
            eu, ew = u[j] - u[i], w[j] - w[i]
            overlap &= ~separated(*(-ew * u[k] + eu * w[k] for k in range(3)), np.abs(ew) * hu + np.abs(eu) * hw)
        return overlap

    # The plane first: it rejects most candidates of small triangles, and the nine
    # edge axes then run on the survivors only.
    ax, ay, az = x[1] - x[0], y[1] - y[0], z[1] - z[0]
    bx, by, bz = x[2] - x[0], y[2] - y[0], z[2] - z[0]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    distance = nx * x[0] + ny * y[0] + nz * z[0]
    overlap = np.abs(distance) <= np.abs(nx) * hx + np.abs(ny) * hy + np.abs(nz) * hz
    alive = np.flatnonzero(overlap)
    x, y, z = ([c[alive] for c in axis] for axis in (x, y, z))
    hx, hy, hz = hx[alive], hy[alive], hz[alive]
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
