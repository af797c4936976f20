"""Which triangles and vertices of the baked meshes neighbour which, found once per bake
on the CPU: the triangle across each edge (the locator unfolds margins into it, the
seam links cross it), the island borders in UV space (only they get margin-wide boxes),
the UV islands (the denoiser filters each on its own) and the graph a vertex bake is
smoothed on. Everything here is vectorised (sorts and bincounts, no Python loop per
triangle or vertex).
"""

from __future__ import annotations

import numpy as np

from ..gpu_layout import NO_TRIANGLE

# A triangle id meaning "none": no triangle across a mesh border, no owner of a texel.


def position_ids(positions: np.ndarray) -> np.ndarray:
    """One id per distinct position: vertices split at seams (as imported meshes often
    are) still find their neighbours across the seam."""
    _, inverse = np.unique(np.ascontiguousarray(positions), axis=0, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64)


def adjacency(vertex_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For triangles of vertex ids (T, 3): the triangle across each edge k (corners k,
    k+1), ``NO_TRIANGLE`` on borders, and, packed 4 bits per edge, the corners of that
    neighbour holding the edge's two vertices. Vectorised: edges sorted by key, the
    first two of each run paired (a non-manifold edge pairs two of its faces)."""
    t = vertex_ids.shape[0]
    a = vertex_ids
    b = np.roll(vertex_ids, -1, axis=1)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    key = lo * (int(vertex_ids.max()) + 1) + hi
    valid = lo != hi
    order = np.argsort(np.where(valid, key, -1), kind="stable")
    order = order[valid[order]]
    ks = key[order]
    same = ks[1:] == ks[:-1]
    start = same & np.r_[True, ~same[:-1]]
    i = np.flatnonzero(start)
    e1, e2 = order[i], order[i + 1]
    neighbour = np.full(3 * t, NO_TRIANGLE, np.uint32)
    neighbour[e1] = e2 // 3
    neighbour[e2] = e1 // 3
    pairs = np.zeros(3 * t, np.uint32)
    for mine, other in ((e1, e2), (e2, e1)):
        va, vb = a.ravel()[mine], b.ravel()[mine]
        ring = vertex_ids[other // 3]
        ca = (ring == va[:, None]).argmax(axis=1)
        cb = (ring == vb[:, None]).argmax(axis=1)
        pairs[mine] = (ca | (cb << 2)).astype(np.uint32)
    neighbour = neighbour.reshape(t, 3)
    packed = (pairs.reshape(t, 3) << (4 * np.arange(3, dtype=np.uint32))).sum(axis=1).astype(np.uint32)
    return neighbour, packed


def uv_border(uv_texels: np.ndarray) -> np.ndarray:
    """Which triangles (T, 3, 2 UVs) have an edge that no triangle on its other side
    shares in UV space (both endpoints bitwise equal): the island borders. A texel
    outside every island is nearest to one of these, so only they need margin-wide
    boxes. An edge counts as inside an island only where faces lie on both of its
    sides: stacked islands (overlaps allowed, mirrored halves sharing a layout) and
    folds keep their outlines. Erring towards "border" costs time only; the comparison
    is exact, so no true border is missed. Give it the triangles with UV area only."""
    t = uv_texels.shape[0]
    if t == 0:
        return np.zeros(0, bool)
    v = np.ascontiguousarray(uv_texels, np.float32) + np.float32(0.0)  # -0.0 -> 0.0
    bits = v.view(np.uint32)
    key = (bits[..., 0].astype(np.uint64) << np.uint64(32)) | bits[..., 1].astype(np.uint64)  # (T, 3)
    a, b = key.ravel(), np.roll(key, -1, axis=1).ravel()
    # Which side of the edge, walked from its lower to its higher key, the third corner lies on
    # (float32 products are exact in float64; only a degenerate triangle gives 0).
    p, q, r = (np.roll(v, -k, axis=1).reshape(-1, 2).astype(np.float64) for k in range(3))
    flip = a > b
    p, q = np.where(flip[:, None], q, p), np.where(flip[:, None], p, q)
    side = np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    lo, hi, side = lo[order], hi[order], side[order]
    group = np.cumsum(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])]) - 1
    both_sides = (np.bincount(group, weights=side > 0) > 0) & (np.bincount(group, weights=side < 0) > 0)
    shared = np.zeros(3 * t, bool)
    shared[order] = both_sides[group]
    return ~shared.reshape(t, 3).all(axis=1)


def uv_islands(uv_texels: np.ndarray, adjacency: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The UV islands of the baked triangles: (island of each triangle (T,) int64, -1
    where ``usable`` is False (no UV area); which edges (T, 3) lie on an island's border).
    Two faces are one island where they share a mesh edge (``adjacency``: the
    neighbour across each edge and the corners holding its vertices) whose UVs agree at
    both ends, bit for bit, as Blender's islands are made: faces that only meet in UV
    space (islands packed edge to edge, other objects of an atlas) are not."""
    t = uv_texels.shape[0]
    neighbour = adjacency[:, :3].astype(np.int64)
    corners = (adjacency[:, 3, None] >> (4 * np.arange(3, dtype=np.uint32))) & 15
    across = np.where(neighbour == NO_TRIANGLE, 0, neighbour)
    bits = (np.ascontiguousarray(uv_texels, np.float32) + np.float32(0.0)).view(np.uint32)  # -0.0 -> 0.0
    ends = np.stack([np.arange(3), (np.arange(3) + 1) % 3])  # edge k runs from corner k to k + 1
    rows = np.arange(t)[:, None]
    same = np.ones((t, 3), bool)
    for end, their in ((ends[0], corners & 3), (ends[1], corners >> 2)):
        same &= (bits[rows, end] == bits[across, their.astype(np.int64)]).all(axis=-1)
    inner = (neighbour != NO_TRIANGLE) & same & usable[:, None] & usable[across]
    a, b = np.nonzero(inner)
    component = connected_components(t, a, neighbour[a, b])
    island = np.full(t, -1, np.int64)
    island[usable] = np.unique(component[usable], return_inverse=True)[1].reshape(-1)
    return island, ~inner & usable[:, None]


def connected_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component of each of ``count`` nodes joined by the edges (a, b), numbered from 0
    in order of their smallest node. Vectorised union-find: every edge hooks the larger
    root under the smaller, then paths are jumped until every node points at its root;
    a few rounds suffice even for long chains (a finely divided strip)."""
    parent = np.arange(count)
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    while True:
        ra, rb = parent[a], parent[b]
        differ = ra != rb
        if not differ.any():
            break
        np.minimum.at(parent, np.maximum(ra, rb)[differ], np.minimum(ra, rb)[differ])
        while True:
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up
    return np.unique(parent, return_inverse=True)[1].reshape(-1)


def mesh_graph(slot_group: np.ndarray, group_vertex: np.ndarray, vertex_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges (a, b), a < b, between the groups (vertices or corner fans) of a vertex
    bake: along the triangles' edges (``slot_group`` (T, 3): the group of each triangle
    corner), and between groups whose vertices sit at the same position (a mesh split
    at a seam, as imported meshes often are, is one surface there)."""
    a = slot_group.ravel()
    b = np.roll(slot_group, -1, axis=1).ravel()
    position = position_ids(vertex_positions)[group_vertex]
    order = np.argsort(position, kind="stable")
    same = position[order][1:] == position[order][:-1]
    a = np.concatenate([a, order[:-1][same]])
    b = np.concatenate([b, order[1:][same]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi
    pairs = np.unique(np.stack([lo[keep], hi[keep]], axis=1), axis=0)
    return pairs[:, 0], pairs[:, 1]
