"""Emitting surfaces as lights: the triangles paths sample directly (next-event
estimation), so a small bright emitter is found by its light samples, not only by the
rare bounce ray that hits it.

A triangle is chosen with probability proportional to its power (the luminance of its
object's emitted radiance x its area: an emitter emits alike from every point), by a
binary search of a float32 cumulative table, then a point uniformly on it. A light
sample divides by the density it was drawn with: its triangle's probability as the
difference of two stored table entries over its area, exact to the table's last bit.
The multiple-importance weights need the density on both sides, and a bounce ray that
hits an emitter knows only the object: both sides weigh with the object's mean density
per unit area, p_A(i) = P(i) / A_i, P(i) summed from the same stored differences (the
weights still add to 1 for every point, so the estimate stays unbiased; an object too
dim to move the table is never chosen, P(i) = 0, and its light comes with the
bounces alone). p_A goes to the shaders in each object's shading row. Emission is
two-sided, as a Cycles mesh emitter's; objects that diffuse rays do not see are no
light to diffuse surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gpu_layout import EMITTER_ROW_BITS
from ..scene import VISIBLE_DIFFUSE, SceneArrays
from .triangles import flatten

# Rec. 709 / linear sRGB luminance (Cycles' default colour space), by which emitters and
# the world's pixels are chosen; the shaders' luminance() (raytrace/lights.glsl) is the same.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class Emitters:
    """The emitting triangles, camera-relative, and how they are chosen."""

    vertices: np.ndarray  # (E, 3, 3) float32 view space
    owner: np.ndarray  # (E,) int32 scene instance
    cdf: np.ndarray  # (E,) float32 cumulative choice probability, the last exactly 1
    area_density: np.ndarray  # (I,) float32 mean p_A on each scene instance (0: never chosen)
    objects: int  # emitting scene instances

    @property
    def count(self) -> int:
        return int(self.owner.shape[0])

    def packed(self) -> np.ndarray:
        """(E, 3, 4) float32 texels per emitter: corner k in xyz; w of texel 0 the
        cumulative probability, of texel 1 the owner (exact below 2^24)."""
        data = np.zeros((self.count, 3, 4), np.float32)
        data[:, :, :3] = self.vertices
        data[:, 0, 3] = self.cdf
        data[:, 1, 3] = self.owner.astype(np.float32)
        return data


def scene_emitters(scene: SceneArrays) -> Emitters:
    """The emitting triangles of ``scene`` (none: an empty ``Emitters``)."""
    instances = scene.instance_mesh.size
    none = Emitters(np.zeros((0, 3, 3), np.float32), np.zeros(0, np.int32), np.zeros(0, np.float32),
                    np.zeros(instances, np.float32), 0)
    if scene.instance_shading is None:
        return none
    radiance = scene.instance_shading.emission.astype(np.float64) @ LUMINANCE
    seen = np.ones(instances, bool) if scene.instance_visibility is None else \
        (scene.instance_visibility & VISIBLE_DIFFUSE) != 0
    emitting = np.flatnonzero((radiance > 0) & seen)
    if not emitting.size:
        return none
    triangles = flatten(scene, meshes=set(scene.instance_mesh[emitting].tolist()))
    keep = np.isin(triangles.instance, emitting)
    vertices, owner = triangles.vertices[keep], triangles.instance[keep]
    corners = vertices.astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    power = radiance[owner] * area
    total = power.sum()
    if not total > 0:
        return none
    cdf = (np.cumsum(power) / total).astype(np.float32)
    cdf[-1] = 1.0
    chosen = np.diff(cdf.astype(np.float64), prepend=0.0)  # what the shader's search picks each with
    probability = np.bincount(owner, chosen, minlength=instances)
    object_area = np.bincount(owner, area, minlength=instances)
    density = np.divide(probability, object_area, out=np.zeros(instances), where=object_area > 0)
    return Emitters(vertices, owner.astype(np.int32), cdf, density.astype(np.float32), int(np.unique(owner).size))


def emitter_texture(emitters: Emitters):
    """The packed emitters as a row texture, and the uniform that says how many."""
    rows, limit = gl.rows_for(max(1, emitters.count), EMITTER_ROW_BITS), gl.context().info["GL_MAX_TEXTURE_SIZE"]
    if rows > limit:
        raise GILayersError(f"{emitters.count:,} emitting triangles do not fit this GPU's textures (at most "
                            f"{limit << EMITTER_ROW_BITS:,}): give fewer or coarser objects an emission")
    data = emitters.packed() if emitters.count else np.zeros((1, 3, 4), np.float32)
    return gl.row_texture(data, EMITTER_ROW_BITS, "f4"), {"u_emitter_count": emitters.count}
