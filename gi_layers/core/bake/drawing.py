"""Drawing the bake shaders into a tile: a program's textures and uniforms bound by
name, and the instanced boxes, one per UV triangle, that the coverage and locator
passes draw (``bake/locate.vert``) so that a triangle costs the fragments of its box
only, not a pass over the whole tile.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..gl_objects import GLObjects


def bind(prog, textures: dict, uniforms: dict) -> None:
    """Textures to units 0, 1, ... and uniform values, by name; names the shader
    optimised away are skipped."""
    for unit, (name, tex) in enumerate(textures.items()):
        tex.use(location=unit)
        if name in prog:
            prog[name].value = unit
    for name, value in uniforms.items():
        if name in prog:
            prog[name].value = value


def draw_boxes(prog, fbo, tile: tuple[int, int, int, int], groups, textures: dict, uniforms: dict) -> None:
    """Each (triangle ids, reach) group as instanced boxes into one tile (x0, y0, w, h),
    in order (fragments of a draw arrive in triangle order)."""
    ctx = gl.context()
    x0, y0, tw, th = tile
    for ids, group_reach in groups:
        if ids.size == 0:
            continue
        with GLObjects() as scratch:
            buf = scratch.own(ctx.buffer(np.ascontiguousarray(ids, np.int32).tobytes()))
            vao = scratch.own(ctx.vertex_array(prog, [(buf, "1i /i", "in_triangle")]))
            fbo.use()
            ctx.viewport = (0, 0, tw, th)
            bind(prog, textures, {"u_tile_origin": (float(x0), float(y0)),
                                  "u_tile_size": (float(tw), float(th)), "u_reach": group_reach, **uniforms})
            vao.render(ctx.TRIANGLES, vertices=6, instances=int(ids.size))
