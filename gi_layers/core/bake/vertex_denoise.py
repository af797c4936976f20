"""Denoising a vertex bake (``denoise="fast"``): the values are smoothed along the mesh
graph (``topology.mesh_graph``), with the image denoiser's normal stop and a stop at
value differences beyond their own noise, so a contact shadow's edge stays sharp while
the noise of few rays per vertex is averaged away.
"""

from __future__ import annotations

import numpy as np

from ..denoise import mean_shift
from .mesh import BakeMesh
from .topology import mesh_graph

# The value stop: neighbours whose values differ by more than this many standard errors
# of the two estimates are kept apart (a contact shadow's edge), smaller differences are
# noise and averaged; the normal stop is the image denoiser's (edge_stops.glsl).
VALUE_STOP = 4.0
NORMAL_POWER = 128.0


def smooth_vertices(values: np.ndarray, variance: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                    a: np.ndarray, b: np.ndarray, iterations: int) -> np.ndarray:
    """Edge-aware smoothing of per-group values on the mesh graph, ``iterations`` rounds
    of one ring each (the support grows by a ring per round, as the a-trous levels
    double theirs). A neighbour's weight: its distance relative to the mesh's typical
    edge (long edges reach farther than the neighbourhood a value stands for), the
    normal stop, and the value stop against the estimates' own noise (``variance``: each
    value's, from the spread of its points), which is filtered alongside with the
    squared weights as in the a-trous levels, so later rounds stop at smaller steps.
    A weighted mean: an unoccluded region stays exactly 1."""
    v = values.astype(np.float64)
    var = np.maximum(variance.astype(np.float64), 0.0)
    if a.size == 0:
        return v
    d = positions[b].astype(np.float64) - positions[a]
    length2 = np.einsum("ij,ij->i", d, d)
    # The typical edge: over real edges only (vertices split at seams are joined by
    # zero-length edges, which on split or flat-shaded meshes can be most of them).
    real = length2 > 0
    scale2 = max(float(np.median(length2[real])), 1e-30) if real.any() else 1e-30
    n = normals.astype(np.float64)
    facing = np.clip(np.einsum("ij,ij->i", n[a], n[b]), 0.0, 1.0)
    geometric = np.exp(-0.5 * length2 / scale2) * facing ** NORMAL_POWER
    for _ in range(int(iterations)):
        noise = VALUE_STOP * np.sqrt(var[a] + var[b]) + 1e-6
        w = geometric * np.exp(-np.abs(v[a] - v[b]) / noise)
        total = v + np.bincount(a, weights=w * v[b], minlength=v.size) + np.bincount(b, weights=w * v[a], minlength=v.size)
        weight = 1.0 + np.bincount(a, weights=w, minlength=v.size) + np.bincount(b, weights=w, minlength=v.size)
        w2 = w * w
        var = (var + np.bincount(a, weights=w2 * var[b], minlength=v.size)
               + np.bincount(b, weights=w2 * var[a], minlength=v.size)) / (weight * weight)
        v = total / weight
    return v


def denoise_vertices(mesh: BakeMesh, domain: str, ao: np.ndarray, group: np.ndarray, groups: int,
                     corner_group: np.ndarray | None, per_group: np.ndarray, counts: np.ndarray, iterations: int):
    """The groups' values smoothed on the mesh graph, and the report's ``denoise``. Each
    value's noise is measured from the spread of its points (their sample variance over
    their count: the variance of the mean, whatever the sampler)."""
    slot_group = (mesh.corner_vertices[mesh.corners] if domain == "POINT" else corner_group[mesh.corners]).astype(np.int64)
    group_vertex = np.zeros(groups, np.int64)
    group_vertex[slot_group.ravel()] = mesh.corner_vertices[mesh.corners].ravel()
    slots = np.bincount(slot_group.ravel(), minlength=groups)[:, None]
    positions = np.stack([np.bincount(slot_group.ravel(), weights=mesh.triangles.vertices[..., k].ravel(), minlength=groups)
                          for k in range(3)], axis=1) / np.maximum(slots, 1)
    normals = np.stack([np.bincount(slot_group.ravel(), weights=mesh.triangles.normals[..., k].ravel(), minlength=groups)
                        for k in range(3)], axis=1)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    squares = np.bincount(group, weights=ao * ao, minlength=groups)
    spread = np.maximum(np.divide(squares, counts, out=np.zeros(groups), where=counts > 0) - per_group ** 2, 0.0)
    variance = np.divide(spread, counts - 1, out=np.full(groups, 0.25), where=counts > 1)
    a, b = mesh_graph(slot_group, group_vertex, mesh.vertex_positions)
    smoothed = smooth_vertices(per_group, variance, positions, normals, a, b, iterations)
    smoothed = np.where(counts > 0, smoothed, per_group)
    baked = counts > 0
    return smoothed, {"mode": "fast", "iterations": int(iterations), "edges": int(a.size),
                      "mean_shift": round(mean_shift(per_group, smoothed, baked), 6)}
