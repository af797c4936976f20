"""Scenes with UV-mapped objects for checking AO bakes against Cycles' AO bake.

Built in code like ``scenes.py`` (no .blend files); none needs a camera. Every builder
returns the scene and the name of the object to bake; ``offset`` moves everything
(the 1e5-unit world-offset case).
"""

from __future__ import annotations

import bpy
import numpy as np

from gi_layers.blender import scenes


def planar_uv(mesh, inset: float = 0.02, name: str = "UVMap"):
    """UVs from the mesh's XY extent, fitted into [inset, 1 - inset]^2 (no overlaps
    for a height field)."""
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", corner)
    xy = co[corner, :2].astype(np.float64)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    uv = inset + (xy - lo) / np.maximum(hi - lo, 1e-30) * (1 - 2 * inset)
    layer = mesh.uv_layers.new(name=name)
    layer.data.foreach_set("uv", uv.astype(np.float32).ravel())
    return layer


def _ground(scene, size=4.0, offset=(0, 0, 0)):
    ground = scenes.grid_mesh("Ground", 1, 1, (size, size))
    planar_uv(ground)
    return scenes.link(scene, "Ground", ground, location=offset)


def scan(offset=(0.0, 0.0, 0.0), n: int = 40):
    """A scanned-style mesh: a noisy, smooth-shaded triangulated rock sitting on a ground plane."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 0.5

    def rock(x, y):
        r2 = x * x + y * y
        return 0.5 * np.clip(1 - r2, 0, None) * (1 + 0.3 * scenes._fractal_noise(x, y, 5)) - 0.02

    mesh = scenes.grid_mesh("Scan", n, n, (2.2, 2.2), height=rock, triangles=True)
    mesh.shade_smooth()
    planar_uv(mesh)
    scenes.link(scene, "Scan", mesh, location=offset)
    _ground(scene, 4.0, offset)
    return scene, "Scan"


def lowpoly(offset=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0)):
    """A low-poly smooth UV sphere (12 x 6) resting on a ground plane: the terminator case."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 1.0
    ob = scenes.primitive("uv_sphere", "Sphere", smooth=True, segments=12, ring_count=6, radius=0.5,
                          location=(offset[0], offset[1], offset[2] + 0.5))
    ob.scale = scale
    _ground(scene, 4.0, offset)
    return scene, "Sphere"


def occluders(offset=(0.0, 0.0, 0.0)):
    """A cube between two others and over a ground plane: faces darkened by other objects."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 1.0
    scenes.primitive("cube", "Cube", size=1.0, location=(offset[0], offset[1], offset[2] + 0.55))
    scenes.primitive("cube", "Left", size=1.0, location=(offset[0] - 1.2, offset[1] + 0.3, offset[2] + 0.5))
    scenes.primitive("cube", "Top", size=0.6, location=(offset[0] + 0.2, offset[1], offset[2] + 1.4))
    _ground(scene, 4.0, offset)
    return scene, "Cube"


def small_islands(texels: int = 64, island: float = 3.0):
    """A 4 x 4-quad plane under a cube, each quad its own UV island ``island`` texels wide
    (at a ``texels``-wide image), islands 5 texels apart."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 1.0
    mesh = scenes.grid_mesh("Tiles", 4, 4, (2.0, 2.0))
    layer = mesh.uv_layers.new(name="UVMap")
    corner = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", corner)
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    xy = co.reshape(-1, 3)[corner, :2]
    face = np.repeat(np.arange(len(mesh.polygons)), 4)
    fx, fy = face % 4, face // 4
    local = (xy - (np.stack([fx, fy], 1) * 0.5 - 1.0)) / 0.5  # 0..1 inside each quad
    start = 4.0 + np.stack([fx, fy], 1) * (island + 5.0)
    layer.data.foreach_set("uv", ((start + local * island) / texels).astype(np.float32).ravel())
    scenes.link(scene, "Tiles", mesh)
    scenes.primitive("cube", "Block", size=0.8, location=(0.0, 0.0, 0.45))
    return scene, "Tiles"


def smart_uv(levels: int = 3, mirrored: bool = False):
    """Suzanne subdivided ``levels`` times (62,976 triangles at 3: dense and irregular, as
    scans are), smooth, unwrapped with Smart UV Project at its defaults (islands packed
    edge to edge, so some touch within a texel), tilted onto a ground plane.
    ``mirrored``: only the +X half is unwrapped and a Mirror modifier (applied) adds the
    other half on the same UVs, a stacked layout."""
    scene = scenes.empty_file()
    scene.world.light_settings.distance = 0.5
    ob = scenes.primitive("monkey", "Suzanne", size=1.0, location=(0.0, 0.0, 0.45), rotation=(0.6, 0.0, 0.0))
    if mirrored:
        import bmesh

        bm = bmesh.new()
        bm.from_mesh(ob.data)
        bmesh.ops.delete(bm, geom=[v for v in bm.verts if v.co.x < -1e-4], context="VERTS")
        bm.to_mesh(ob.data)
        bm.free()
    if levels:
        modifier = ob.modifiers.new("Subdivision", "SUBSURF")
        modifier.levels = modifier.render_levels = levels
        bpy.ops.object.modifier_apply(modifier=modifier.name)
    ob.data.shade_smooth()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project()
    bpy.ops.object.mode_set(mode="OBJECT")
    if mirrored:
        modifier = ob.modifiers.new("Mirror", "MIRROR")
        modifier.use_mirror_merge = False
        bpy.ops.object.modifier_apply(modifier=modifier.name)
    _ground(scene, 4.0)
    return scene, "Suzanne"


def dense_beside_wall(levels: int = 2):
    """A small dense model beside large occluders: Suzanne subdivided ``levels`` times
    (15,744 triangles at 2), unwrapped with Smart UV Project, standing on the floor of a
    20 m room between a 6 m wall and a crate, AO distance 0.5: a model of a few thousand
    triangles per square metre inside a box sized by its occluders."""
    scene, name = smart_uv(levels)
    bpy.data.objects["Ground"].scale = (5.0, 5.0, 1.0)  # the 4 m ground becomes a 20 m floor
    scenes.primitive("cube", "Wall", size=1.0, location=(0.0, 1.2, 3.0)).scale = (6.0, 0.3, 6.0)
    scenes.primitive("cube", "Crate", size=0.8, location=(1.1, 0.2, 0.4))
    return scene, name


def without_uv():
    scene, name = occluders()
    mesh = bpy.data.objects[name].data
    while mesh.uv_layers:
        mesh.uv_layers.remove(mesh.uv_layers[0])
    return scene, name


def overlapping_uv():
    """The occluders' cube with every face mapped onto the same UV square."""
    scene, name = occluders()
    mesh = bpy.data.objects[name].data
    square = np.array([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]], np.float32)
    uv = np.tile(square, (len(mesh.polygons), 1))
    mesh.uv_layers.active.data.foreach_set("uv", uv.ravel())
    return scene, name


SCENES = {"scan": scan, "lowpoly": lowpoly, "occluders": occluders, "dense_beside_wall": dense_beside_wall}
