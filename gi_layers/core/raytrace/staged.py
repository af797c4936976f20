"""Staged traversal: the grid walk split into one pass per stage, ray state in textures.

The seed's design (a GPU ray tracer in stages, each a fragment-shader pass over a
texture of rays): ray generation (here the caller's ray arrays, uploaded as two
textures), voxel precalculation (``raytrace/stage_enter.frag``: entry cell, or dead when
the ray misses the grid), then, looped, the intersector (``raytrace/stage_intersect.frag``:
waiting rays walk their top cell's leaf grid and test its triangles) and the
traverser (``raytrace/stage_traverse.frag``: active rays walk the DDA to the next top cell
holding triangles). States are those of ``grid.glsl``: active, wait, dead, inactive (hit
found), overflow (left the grid). The loop stops when an occlusion query counts no
ray left active or waiting (``raytrace/stage_count.frag``).

Finished rays are not shaded again: the count pass also writes them into a depth
buffer all passes share, as depth 0, and the stage passes, drawn at depth 0.5, fail
the early depth test there. (So the query counts each ray once, in the round it is
first seen finished; the unfinished are the rest.) Otherwise every round would copy
every finished ray's 48 bytes of state from one set to the other: on llvmpipe the mask
saves about 30 % of the CPU time of 2M primary rays. A masked ray's state stays in
whichever of the two state sets it was last written to, so the read-back takes, per
ray, the set that holds a final state.

Why it exists next to the single-pass shader (``raytrace/rays.frag``, ``grid_trace``): the
issue asks for both, measured (``scripts/bench_raytrace.py``, README "Ray tracing:
grid vs Embree"). Short passes suit GPUs that reset long draws or lose lanes to
divergent loops. On llvmpipe the single pass is faster and stays the default of
``gpu.trace_rays``. Both run the same ``grid.glsl`` functions in the same order, so
they return the same hits, bit for bit (``tests/test_raytrace.py``).

State is ping-ponged between two framebuffers of three render targets
(``raytrace/stages.glsl``): a pass never samples a texture it renders to, and, on
Mesa llvmpipe, two consecutive draws into one framebuffer can lose the first.
"""

from __future__ import annotations

import numpy as np

from typing import TYPE_CHECKING

from .. import gl
from ..gpu_layout import NO_INSTANCE, NO_TRIANGLE, RAY_ACTIVE, RAY_WAIT
from ..scene import VISIBLE_ALL
from .rays import RAY_TEXTURE_WIDTH, Hits, ray_textures

if TYPE_CHECKING:
    from .gpu import GridTextures

# Cells the traverser walks per pass before it hands the ray back still active: bounds
# a pass's length (GPU watchdogs) while keeping the number of passes small.
MAX_STEPS_PER_PASS = 64
# Rounds after which the loop is given up as a bug: a ray crosses at most nx + ny + nz
# cells, and every round moves each unfinished ray on by at least one.
PASS_SAFETY_FACTOR = 4

# moderngl (5.x) cannot delete a query object: one per context is made and kept.
_queries: dict[int, object] = {}


def _query(ctx):
    query = _queries.get(id(ctx))
    if query is None:
        _queries.clear()  # a query of a released context is gone with it
        query = _queries[id(ctx)] = ctx.query(samples=True)
    return query


def _state_set(ctx, size, depth):
    """Three state textures (see ``stages.glsl``) and one framebuffer over them and the
    shared mask ``depth`` (tested, never written, by the stage passes)."""
    textures = [gl.data_texture(size, 4), gl.data_texture(size, 4), gl.data_texture(size, 4, dtype="u4")]
    fbo = ctx.framebuffer(color_attachments=textures, depth_attachment=depth)
    fbo.depth_mask = False
    return textures, fbo


def trace_staged(grid: GridTextures, origins: np.ndarray, directions: np.ndarray, tmin: np.ndarray,
                 tmax: np.ndarray, any_hit: bool = False, stats: dict | None = None,
                 visibility: int = VISIBLE_ALL, width: int = RAY_TEXTURE_WIDTH) -> Hits:
    """The same contract as ``gpu.trace_rays`` (arrays already float32 and broadcast).

    ``stats``, when given, receives ``iterations`` (intersector + traverser rounds)
    and ``unfinished`` (the query's count after each round): what the benchmark reports.
    """
    with gl.current():  # current for this call (and restored after), also when called on its own
        return _trace_staged(grid, origins, directions, tmin, tmax, any_hit, stats, visibility, width)


def _trace_staged(grid, origins, directions, tmin, tmax, any_hit, stats, visibility, width) -> Hits:
    ctx = gl.context()
    n = origins.shape[0]
    size, (o_tex, d_tex) = ray_textures(origins, directions, tmin, tmax, width)
    depth = ctx.depth_texture(size)
    sets = [_state_set(ctx, size, depth), _state_set(ctx, size, depth)]
    mark = ctx.texture(size, 1, dtype="f1")
    mark_fbo = ctx.framebuffer(color_attachments=[mark], depth_attachment=depth)
    total = size[0] * size[1]  # padding texels are rays too (harmless ones) and finish
    query = _query(ctx)
    rays = {"u_ray_origin": o_tex, "u_ray_direction": d_tex}
    common_uniforms = grid.uniforms()
    unfinished_history = []

    def state_of(index):
        dda, hit, info = sets[index][0]
        return {"u_state_dda": dda, "u_state_hit": hit, "u_state_info": info}

    try:
        mark_fbo.clear(depth=1.0)
        sets[1][1].clear()  # state 0 (active) everywhere: never mistaken for a final state
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = "<="
        gl.fullscreen("raytrace/stage_enter.frag", sets[0][1], {**rays, **grid.textures()}, common_uniforms)
        current = 0
        dims = grid.grid.dims
        limit = PASS_SAFETY_FACTOR * (sum(dims) + 3) + 8
        iterations = 0
        unfinished = total
        while True:
            ctx.depth_func = "<"
            with query:
                gl.fullscreen("raytrace/stage_count.frag", mark_fbo, {"u_state_info": sets[current][0][2]})
            ctx.depth_func = "<="
            unfinished -= int(query.samples)
            unfinished_history.append(unfinished)
            if unfinished == 0:
                break
            if iterations >= limit:
                raise RuntimeError(f"staged traversal did not finish in {limit} rounds ({unfinished} rays left)")
            gl.fullscreen("raytrace/stage_intersect.frag", sets[1 - current][1],
                          {**rays, **state_of(current), **grid.textures()},
                          {**common_uniforms, "u_any_hit": bool(any_hit), "u_ray_mask": int(visibility)})
            current = 1 - current
            gl.fullscreen("raytrace/stage_traverse.frag", sets[1 - current][1],
                          {**rays, **state_of(current), **grid.textures()},
                          {**common_uniforms, "u_max_steps": MAX_STEPS_PER_PASS})
            current = 1 - current
            iterations += 1
        hit, info = [], []
        for textures, _ in sets:
            hit.append(np.frombuffer(textures[1].read(), np.float32).reshape(-1, 4)[:n])
            info.append(np.frombuffer(textures[2].read(), np.uint32).reshape(-1, 4)[:n])
    finally:
        ctx.disable(ctx.DEPTH_TEST)
        ctx.depth_func = "<"
        for textures, fbo in sets:
            fbo.release()
            for tex in textures:
                tex.release()
        for obj in (mark_fbo, mark, depth, o_tex, d_tex):
            obj.release()
    if stats is not None:
        stats["iterations"] = iterations
        stats["unfinished"] = unfinished_history
    # Per ray, the set whose state is final (both, and then equal, when the ray was
    # copied once more before its mask was written).
    final = (info[current][:, 1] != RAY_ACTIVE) & (info[current][:, 1] != RAY_WAIT)
    hit = np.where(final[:, None], hit[current], hit[1 - current])
    info = np.where(final[:, None], info[current], info[1 - current])
    triangle = info[:, 2].copy()
    found = triangle != NO_TRIANGLE
    t = np.where(found, hit[:, 0], tmax).astype(np.float32)
    uv = np.where(found[:, None], hit[:, 1:3], 0.0).astype(np.float32)
    return Hits(t, triangle, uv, np.where(found, info[:, 3], NO_INSTANCE).astype(np.uint32))
