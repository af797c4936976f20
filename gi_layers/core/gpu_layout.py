"""The numbers Python and GLSL must agree on, written once.

Data textures are laid out by Python and read by shaders; ray states are written by one
pass and tested by the next; visibility bits and light kinds come from the scene. Each
such number is defined here (or, when it is scene meaning, in ``scene.py`` and named
here) and reaches the shaders as a ``#define`` that ``gl.shader_source`` puts after the
``#version`` line of every program, so a shader can neither miss a change nor carry its
own copy (``shader_source`` refuses a file that defines one of these names itself).
"""

from __future__ import annotations

from .scene import (IMAGE_EXTENSIONS, IMAGE_INTERPOLATIONS, LIGHT_TYPES, VISIBLE_CAMERA, VISIBLE_DIFFUSE, VISIBLE_GLOSSY,
                    VISIBLE_SHADOW, VISIBLE_TRANSMISSION)

# Row-packed data textures (gl.row_texture): 2^bits items to a row, so arrays of millions
# of items fit the texture size limit. The grid's references and leaf cells are one texel
# each (4096 to a row); triangles and bake triangles are 3 texels (1024 to a row).
REF_ROW_BITS = 12
LEAF_ROW_BITS = 12
TRI_ROW_BITS = 10
BAKE_ROW_BITS = 10

# A triangle index meaning "none": no hit in the tracer, no neighbour across a bake edge.
NO_TRIANGLE = 0xFFFFFFFF

# Instances (raytrace/instances.py): a reference with this bit set names an instance,
# not a triangle; a hit on no instance (a flattened triangle, or none) has NO_INSTANCE.
# Per instance INSTANCE_TEXELS RGBA32UI texels of float bits: the inverse of its linear
# part (3 rows), its translation split in two float32s (high, low), its object-to-view
# map (3 rows of 4), then mesh, visibility bits | INSTANCE_MIRRORED, terminator cutoff
# and the scene's instance index; per mesh MESH_TEXELS (its grid's corner and first top
# cell, cell size and packed dims - 1); per mesh top cell MESH_CELL_TEXELS (as the
# world's top cell, then its leaf grid's corner and cell size as float bits).
INSTANCE_REFERENCE = 1 << 31
NO_INSTANCE = 0xFFFFFFFF
INSTANCE_MIRRORED = 1 << 31
INSTANCE_TEXELS = 9
INSTANCE_ROW_BITS = 9
MESH_TEXELS = 2
MESH_CELL_TEXELS = 3
MESH_ROW_BITS = 10
# What rays shade a hit with: SHADING_TEXELS per scene instance (raytrace/shading.py),
# SHADING_ROW_BITS to a row; the base colour images sit in the rows after theirs.
SHADING_ROW_BITS = 10
SHADING_TEXELS = 4
# What the G-buffer drew (raytrace/drawn.py): per scene instance one texel, per triangle
# of a flattened instance one texel, DRAWN_ROW_BITS to a row.
DRAWN_ROW_BITS = 12
# Emitting triangles (raytrace/emitters.py), three texels each.
EMITTER_ROW_BITS = 10

# The staged traversal's ray states (the seed's): still traversing, waiting at a cell
# with triangles to test, missed the grid, hit something, left the grid without a hit.
RAY_ACTIVE, RAY_WAIT, RAY_DEAD, RAY_INACTIVE, RAY_OVERFLOW = range(5)

# One light is this many RGBA32F texels (raytrace/lights.py packs them, lights.glsl reads).
LIGHT_TEXELS = 6

# GTAO (passes/gtao.py): levels of its depth pyramid (passes/gtao_depth.py), and the side
# of the square tile of per-pixel slice rotations and step offsets, which its denoiser's
# kernel spans exactly (ao/gtao.frag, ao/gtao_denoise.frag).
GTAO_DEPTH_MIPS = 5
GTAO_NOISE_PERIOD = 4


def _uint(value: int) -> str:
    return f"{value:#x}u"


SHADER_DEFINES: dict[str, str] = {
    "GRID_REF_ROW_BITS": str(REF_ROW_BITS),
    "GRID_LEAF_ROW_BITS": str(LEAF_ROW_BITS),
    "GRID_TRI_ROW_BITS": str(TRI_ROW_BITS),
    "BAKE_ROW_BITS": str(BAKE_ROW_BITS),
    "NO_TRIANGLE": _uint(NO_TRIANGLE),
    "INSTANCE_REFERENCE": _uint(INSTANCE_REFERENCE),
    "NO_INSTANCE": _uint(NO_INSTANCE),
    "INSTANCE_MIRRORED": _uint(INSTANCE_MIRRORED),
    "INSTANCE_TEXELS": str(INSTANCE_TEXELS),
    "INSTANCE_ROW_BITS": str(INSTANCE_ROW_BITS),
    "MESH_TEXELS": str(MESH_TEXELS),
    "MESH_CELL_TEXELS": str(MESH_CELL_TEXELS),
    "MESH_ROW_BITS": str(MESH_ROW_BITS),
    "SHADING_ROW_BITS": str(SHADING_ROW_BITS),
    "SHADING_TEXELS": str(SHADING_TEXELS),
    **{f"IMAGE_{name.upper()}": str(index) for index, name in enumerate(IMAGE_INTERPOLATIONS)},
    **{f"IMAGE_{name}": str(index) for index, name in enumerate(IMAGE_EXTENSIONS)},
    "EMITTER_ROW_BITS": str(EMITTER_ROW_BITS),
    "DRAWN_ROW_BITS": str(DRAWN_ROW_BITS),
    **{f"RAY_{name}": str(value) for name, value in
       (("ACTIVE", RAY_ACTIVE), ("WAIT", RAY_WAIT), ("DEAD", RAY_DEAD), ("INACTIVE", RAY_INACTIVE),
        ("OVERFLOW", RAY_OVERFLOW))},
    # The visibility bits the shaders' rays test.
    **{f"RAY_VISIBLE_{name}": _uint(bit) for name, bit in
       (("CAMERA", VISIBLE_CAMERA), ("SHADOW", VISIBLE_SHADOW), ("DIFFUSE", VISIBLE_DIFFUSE), ("GLOSSY", VISIBLE_GLOSSY),
        ("TRANSMISSION", VISIBLE_TRANSMISSION))},
    "LIGHT_TEXELS": str(LIGHT_TEXELS),
    "GTAO_DEPTH_MIPS": str(GTAO_DEPTH_MIPS),
    "GTAO_NOISE_PERIOD": str(GTAO_NOISE_PERIOD),
    **{f"LIGHT_{kind}": str(index) for index, kind in enumerate(LIGHT_TYPES)},
}


def define_block() -> str:
    """The ``#define`` lines every program starts with (after its ``#version``)."""
    return "".join(f"#define {name} {value}\n" for name, value in SHADER_DEFINES.items())
