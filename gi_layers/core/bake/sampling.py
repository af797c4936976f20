"""Where a bake's rays start: the sub-texel passes of a UV bake, the neighbourhood points
of a vertex bake, and the seeds that keep every tile, pass and draw's rays distinct.

Why sub-texel passes: Cycles' bake moves each sample's barycentrics by a random offset
within the texel (a one-texel box filter; Blender 4.5-5.1 half a texel, measured), so its
texel value is the texel's mean AO, not the AO at its centre. Where AO varies inside a
texel (contact shadows) the two differ by more than the noise; ``subpixel`` passes on a
2D low-discrepancy pattern integrate the same box, splitting the rays between them.

Vertex bake: each vertex's value is the mean AO over its one-ring weighted by its
piecewise-linear hat function (the lumped-mass L2 projection of the AO field onto
vertex colours): points are drawn in the incident triangles with probability
proportional to area, and inside a triangle from Dirichlet(2, 1, 1) (density
proportional to the vertex's barycentric weight). A value at the vertex alone would
alias on coarse meshes: one point stands for a whole ring of faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import BakeMesh


def trace_seed(seed: int, *parts: int) -> int:
    """Distinct trace_ao seeds per tile and pass (rt_ao hashes them with the texel)."""
    value = seed & 0xFFFFFFFF
    for p in parts:
        value = (value * 0x9E3779B1 + p * 0x85EBCA77 + 0x165667B1) & 0xFFFFFFFF
    return value


def _radical_inverse(k: np.ndarray, base: int) -> np.ndarray:
    result, scale = np.zeros(k.shape), 1.0 / base
    k = k.copy()
    while np.any(k > 0):
        result += (k % base) * scale
        k //= base
        scale /= base
    return result


def subpixel_offsets(count: int) -> np.ndarray:
    """Sub-texel offsets in [-0.5, 0.5)^2 on the Halton (2, 3) sequence; the first is the
    centre (as Cycles' first bake sample). The ray directions of pass k are the Sobol
    points of the same sample indices, but with their index scrambled per texel
    (``common/sampling.glsl``), so offsets and directions do not move in step (offsets
    correlated with the directions would undo their stratification)."""
    k = np.arange(count)
    return np.mod(0.5 + np.stack([_radical_inverse(k, 2), _radical_inverse(k, 3)], axis=1), 1.0) - 0.5


def split_samples(total: int, parts: int) -> list[int]:
    """``total`` rays shared by ``parts`` passes as evenly as whole rays allow."""
    return [total // parts + (1 if i < total % parts else 0) for i in range(parts)]


@dataclass(frozen=True)
class SubtexelPasses:
    """A UV bake's rays per texel split into passes, each at its own offset in the texel
    (the footprint's share of ``subpixel_offsets``)."""

    rays: list[int]  # rays of each pass
    offsets: np.ndarray  # (passes, 2) in texels; pass 0 at the texel centre

    @classmethod
    def of(cls, samples: int, subpixel: int, footprint: float) -> "SubtexelPasses":
        passes = max(1, min(int(subpixel), samples))
        return cls(split_samples(samples, passes), subpixel_offsets(passes) * footprint)

    @property
    def count(self) -> int:
        return len(self.rays)

    @property
    def samples(self) -> int:
        return sum(self.rays)

    def first_sample(self, index: int) -> int:
        """The sample index pass ``index`` starts at: the sequence continues across passes."""
        return sum(self.rays[:index])


def neighbourhood_points(mesh: BakeMesh, domain: str, points: int,
                         seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray | None]:
    """Points over each group's one-ring: returns (triangle of each point, its weights
    (N, 3), its group, the group count, and for CORNER the group of each face corner).

    POINT: one group per vertex, all faces around it. CORNER: one group per vertex and
    corner normal, the faces of one smooth fan (split at sharp edges), so a corner's
    value does not mix the far side of a crease."""
    tri = np.arange(mesh.triangle_count)
    corner = mesh.corners  # (T, 3)
    vertex = mesh.corner_vertices[corner]
    if domain == "POINT":
        group_of_corner_slot = vertex.astype(np.int64)
        groups = mesh.vertex_count
    else:
        quantised = np.rint(mesh.corner_normals.astype(np.float64) * 1e4).astype(np.int64)
        keys = np.concatenate([mesh.corner_vertices[:, None].astype(np.int64), quantised], axis=1)
        _, corner_group = np.unique(keys, axis=0, return_inverse=True)
        corner_group = corner_group.reshape(-1)
        group_of_corner_slot = corner_group[corner]
        groups = int(corner_group.max()) + 1 if corner_group.size else 0
    v = mesh.triangles.vertices.astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    inc_group = group_of_corner_slot.ravel()
    inc_tri = np.repeat(tri, 3)
    inc_slot = np.tile(np.arange(3), tri.size)
    inc_area = np.repeat(area, 3)
    order = np.argsort(inc_group, kind="stable")
    inc_group, inc_tri, inc_slot, inc_area = inc_group[order], inc_tri[order], inc_slot[order], inc_area[order]
    cumulative = np.cumsum(inc_area)
    totals = np.bincount(inc_group, weights=inc_area, minlength=groups)
    ends = np.cumsum(totals)
    starts = ends - totals
    has = totals > 0
    group_ids = np.repeat(np.flatnonzero(has), points)
    rng = np.random.default_rng(seed)
    # Stratified in the area dimension: point k of a group falls in stratum k.
    u = (np.tile(np.arange(points), int(has.sum())) + rng.random(group_ids.size)) / points
    target = starts[group_ids] + u * totals[group_ids]
    pick = np.clip(np.searchsorted(cumulative, target, side="right"), 0, cumulative.size - 1)
    # A pick can land on a neighbouring group's incidence by rounding: clamp into the group.
    first = np.searchsorted(inc_group, group_ids, side="left")
    last = np.searchsorted(inc_group, group_ids, side="right") - 1
    pick = np.clip(pick, first, last)
    gam = rng.standard_gamma((2.0, 1.0, 1.0), size=(group_ids.size, 3))
    weights = np.zeros((group_ids.size, 3))
    slot = inc_slot[pick]
    rows = np.arange(group_ids.size)
    total = gam.sum(axis=1)
    weights[rows, slot] = gam[:, 0] / total
    weights[rows, (slot + 1) % 3] = gam[:, 1] / total
    weights[rows, (slot + 2) % 3] = gam[:, 2] / total
    return inc_tri[pick], weights, group_ids, groups, (None if domain == "POINT" else corner_group)
