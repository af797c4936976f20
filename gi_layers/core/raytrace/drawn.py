"""Which of the grid's triangles the G-buffer drew at each pixel: camera hits without a walk.

The rasteriser has already found the nearest camera-visible triangle at every pixel
centre, and the G-buffer records it as (scene instance, index in its mesh). The grid
holds the same triangle under another number: a flattened copy at its place in the
world's list (after the reach box dropped what rays cannot reach), an instanced mesh's
triangle in that mesh's list, placed by a grid instance. These tables translate one
into the other, so ``raytrace/drawn.glsl`` intersects a camera ray with that one
triangle as the grid's walk would, and the walk runs only where that test misses (a
pixel centre on an edge, where the rasteriser's rule and the watertight test may
choose differently, or a triangle the reach box dropped).

Per scene instance one RG32UI texel:
  flattened:         (NO_INSTANCE, where its triangles' entries start in the second table)
  instanced:         (its grid instance, where its mesh's triangles start in the grid's list)
  not in the grid:   (NO_INSTANCE, NO_TRIANGLE)
and one R32UI texel per triangle of each flattened instance the grid holds any of, in
mesh order: its index in the grid's list, NO_TRIANGLE where the reach box dropped it.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..gl_objects import GLObjects
from ..gpu_layout import DRAWN_ROW_BITS, NO_INSTANCE, NO_TRIANGLE
from ..scene import SceneArrays
from .gpu import GridTextures, triangle_bases


def tables(scene: SceneArrays, grid: GridTextures) -> tuple[np.ndarray, np.ndarray]:
    """(I, 2) uint32 per scene instance and (E,) uint32 per flattened triangle, as the
    module's docstring lays them out."""
    count = scene.instance_mesh.size
    per_instance = np.empty((max(count, 1), 2), np.uint32)
    per_instance[:, 0], per_instance[:, 1] = NO_INSTANCE, NO_TRIANGLE
    flat = grid.grid.triangles
    entries = np.full(1, NO_TRIANGLE, np.uint32)
    if flat.count:
        per_mesh = np.array([m.triangle_count for m in scene.meshes], np.int64)
        held = np.bincount(flat.instance, minlength=count) > 0
        sizes = np.where(held, per_mesh[scene.instance_mesh], 0)
        first = np.cumsum(sizes) - sizes
        per_instance[:count, 1][held] = first[held]
        entries = np.full(max(int(sizes.sum()), 1), NO_TRIANGLE, np.uint32)
        entries[first[flat.instance] + flat.local] = np.arange(flat.count, dtype=np.uint32)
    instances = grid.instances
    if instances.count:
        mesh_first = triangle_bases(grid.grid, instances)[1:-1]
        per_instance[instances.scene_index, 0] = np.arange(instances.count, dtype=np.uint32)
        per_instance[instances.scene_index, 1] = mesh_first[instances.mesh]
    return per_instance, entries


def upload(owner: GLObjects, scene: SceneArrays, grid: GridTextures) -> tuple[dict, bool]:
    """The tables as the textures ``raytrace/drawn.glsl`` reads, ``owner``'s to release,
    and whether they name every drawn triangle: where the flattened copies' table is too
    large for this GPU's textures, they name the instanced ones only, and the camera
    rays of flattened copies walk the grid (slower, the same hits)."""
    per_instance, entries = tables(scene, grid)
    limit = gl.context().info["GL_MAX_TEXTURE_SIZE"]
    if gl.rows_for(per_instance.shape[0], DRAWN_ROW_BITS) > limit:
        raise GILayersError(f"{per_instance.shape[0]:,} instances are more than this GPU's textures hold")
    fits = gl.rows_for(entries.size, DRAWN_ROW_BITS) <= limit
    if not fits:
        per_instance[per_instance[:, 0] == NO_INSTANCE, 1] = NO_TRIANGLE
        entries = np.full(1, NO_TRIANGLE, np.uint32)
    textures = {"u_drawn_instances": owner.own(gl.row_texture(per_instance[:, None, :], DRAWN_ROW_BITS, "u4")),
                "u_drawn_triangles": owner.own(gl.row_texture(entries[:, None, None], DRAWN_ROW_BITS, "u4"))}
    return textures, fits
