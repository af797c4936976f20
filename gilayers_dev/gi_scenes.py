"""Scenes in Blender for comparing the path-traced diffuse passes with Cycles' (the
tests and ``scripts/bench_gi.py``): a Cornell-style box lit by lamps, the same box lit
only by a small bright emitting sphere, and an open court under a sun and a sky.

Diffuse BSDFs only, with constant colours or an image through a UV map, which the
diffuse passes read exactly, so any difference from Cycles is the estimators', not the
materials'.
"""

import numpy as np


def shader_material(name, shader: str, **inputs):
    """A material whose surface is one shader node (``ShaderNodeBsdfDiffuse``, ...) with
    the given input values (a colour as an RGB triple)."""
    import bpy

    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    node, out = nodes.new(shader), nodes.new("ShaderNodeOutputMaterial")
    for key, value in inputs.items():
        node.inputs[key].default_value = (*value, 1.0) if isinstance(value, tuple) else value
    mat.node_tree.links.new(node.outputs[0], out.inputs["Surface"])
    return mat


def diffuse_material(name, colour):
    return shader_material(name, "ShaderNodeBsdfDiffuse", Color=tuple(colour))


def emission_material(name, colour, strength):
    return shader_material(name, "ShaderNodeEmission", Color=tuple(colour), Strength=float(strength))


def cornell_scene(width=64, height=48, lit_by="lamps"):
    """Coloured walls, a cube and a smooth sphere, a black world (the box is open
    towards the camera), lit by an area light under the ceiling and a small point light
    (``lit_by="lamps"``) or only by a small bright emitting sphere (``"emitter"``)."""
    import bpy

    from gi_layers.blender import scenes

    scene = scenes.empty_file()
    scenes.set_resolution(scene, width, height)
    scene.world.color = (0.0, 0.0, 0.0)
    if scene.world.node_tree is not None:
        for node in scene.world.node_tree.nodes:
            if node.type == "BACKGROUND":
                node.inputs["Strength"].default_value = 0.0
    white, red, green = (diffuse_material(n, c) for n, c in
                         (("White", (0.73, 0.73, 0.73)), ("Red", (0.65, 0.05, 0.05)), ("Green", (0.12, 0.45, 0.15))))
    walls = [("Floor", (0, 0, 0), (0, 0, 0), white), ("Ceiling", (0, 0, 2), (np.pi, 0, 0), white),
             ("Back", (0, 1, 1), (np.pi / 2, 0, 0), white), ("Left", (-1, 0, 1), (0, np.pi / 2, 0), red),
             ("Right", (1, 0, 1), (0, -np.pi / 2, 0), green)]
    for name, location, rotation, material in walls:
        ob = scenes.link(scene, name, scenes.grid_mesh(name, 1, 1, (2, 2)), location=location, rotation=rotation)
        ob.data.materials.append(material)
    cube = scenes.primitive("cube", "Cube", size=0.6, location=(0.35, 0.3, 0.3), rotation=(0, 0, 0.35))
    cube.data.materials.append(white)
    ball = scenes.primitive("uv_sphere", "Ball", smooth=True, radius=0.3, location=(-0.4, -0.2, 0.3),
                            segments=24, ring_count=12)
    ball.data.materials.append(white)
    scenes.add_camera(scene, (0.0, -3.6, 1.0), (0.0, 0.0, 0.95), lens=35)
    if lit_by == "emitter":
        bulb = scenes.primitive("uv_sphere", "Bulb", smooth=True, radius=0.08, location=(0.2, -0.1, 1.6),
                                segments=16, ring_count=8)
        bulb.data.materials.append(emission_material("Glow", (1.0, 0.85, 0.6), 60.0))
        return scene
    area = bpy.data.lights.new("Lamp", "AREA")
    area.energy, area.shape, area.size, area.size_y = 60.0, "RECTANGLE", 0.6, 0.4
    lamp = bpy.data.objects.new("Lamp", area)
    scene.collection.objects.link(lamp)
    lamp.location = (0.0, 0.1, 1.98)
    point = bpy.data.lights.new("Spark", "POINT")
    point.energy, point.shadow_soft_size = 5.0, 0.05
    spark = bpy.data.objects.new("Spark", point)
    scene.collection.objects.link(spark)
    spark.location = (0.6, -0.5, 1.2)
    return scene


def court_scene(width=64, height=48):
    """Outdoors: a ground, a row of columns under a lintel and two boxes, lit by a sun
    low from the side (3 degrees wide) and a pale blue sky: the sky's light is direct
    where it reaches, and bounces between the columns and the ground."""
    import bpy

    from gi_layers.blender import scenes

    scene = scenes.empty_file()
    scenes.set_resolution(scene, width, height)
    world = scene.world
    world.use_nodes = True
    background = world.node_tree.nodes.get("Background")
    background.inputs["Color"].default_value = (0.45, 0.6, 0.9, 1.0)
    background.inputs["Strength"].default_value = 0.6
    sand, stone = diffuse_material("Sand", (0.6, 0.5, 0.35)), diffuse_material("Stone", (0.7, 0.7, 0.65))
    ground = scenes.link(scene, "Ground", scenes.grid_mesh("Ground", 1, 1, (40, 40)))
    ground.data.materials.append(sand)
    for i in range(5):
        column = scenes.primitive("cube", f"Column{i}", size=1.0, location=(-2.0 + i, 1.0, 1.0), scale=(0.3, 0.3, 2.0))
        column.data.materials.append(stone)
    lintel = scenes.primitive("cube", "Lintel", size=1.0, location=(0.0, 1.0, 2.15), scale=(4.6, 0.6, 0.3))
    lintel.data.materials.append(stone)
    for name, location, size in (("BoxA", (-1.2, -0.6, 0.35), 0.7), ("BoxB", (1.1, -0.2, 0.5), 1.0)):
        box = scenes.primitive("cube", name, size=size, location=location, rotation=(0, 0, 0.5))
        box.data.materials.append(stone)
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = 3.0, np.radians(3.0)
    ob = bpy.data.objects.new("Sun", sun)
    scene.collection.objects.link(ob)
    ob.rotation_euler = (np.radians(60.0), 0.0, np.radians(-50.0))
    scenes.add_camera(scene, (0.5, -6.0, 2.2), (0.0, 0.5, 0.9), lens=30)
    return scene


def sky_image(name="Sky", width=128, height=64, sun=(0.25, 0.8)):
    """A float equirectangular sky: a blue gradient brighter towards the horizon, a dim
    warm ground below it, and a small sun 60x the sky near (u, v) = ``sun`` (half the
    sky's light), so a map turned or flipped the wrong way lights the scene from
    elsewhere. Bright enough that importance sampling matters, not so bright that
    Cycles' default indirect clamp (10) cuts its paths."""
    import bpy

    v = (np.arange(height) + 0.5) / height  # row 0 at the bottom, v = 0
    u = (np.arange(width) + 0.5) / width
    uu, vv = np.meshgrid(u, v)
    sky = np.where(vv[..., None] > 0.5, np.array([0.35, 0.5, 0.9]) * (1.2 - vv[..., None]),
                   np.array([0.25, 0.2, 0.15]))
    du = np.minimum(np.abs(uu - sun[0]), 1 - np.abs(uu - sun[0]))
    sky = sky + 60.0 * np.array([1.0, 0.9, 0.75]) * (((du * width) ** 2 + ((vv - sun[1]) * height) ** 2) < 2.0)[..., None]
    rgba = np.concatenate([sky, np.ones((height, width, 1))], axis=-1).astype(np.float32)
    image = bpy.data.images.new(name, width, height, float_buffer=True, alpha=False)
    image.pixels.foreach_set(rgba.reshape(-1))
    image.pack()
    return image


def checker_image(name="Checker", size=32, cells=4, colours=((0.75, 0.62, 0.42), (0.35, 0.3, 0.22))):
    """An 8-bit sRGB checker of ``cells`` x ``cells`` squares of two sand colours (the
    first in the bottom-left corner, linear values encoded), packed into the file; its
    top row and right column a third colour, so a V or U flip moves colours."""
    import bpy

    from gi_layers.core.scene import srgb_to_linear

    j, i = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    first = ((i * cells // size + j * cells // size) % 2 == 0)[..., None]
    linear = np.where(first, np.array(colours[0]), np.array(colours[1]))
    linear[-1, :], linear[:, -1] = (0.2, 0.45, 0.3), (0.2, 0.45, 0.3)
    # Encode by inverting the decoding on a fine table: bytes are what Blender stores.
    table = srgb_to_linear(np.arange(256) / 255.0)
    encoded = np.abs(table[None, :] - linear.reshape(-1, 1)).argmin(axis=1).reshape(size, size, 3) / 255.0
    rgba = np.concatenate([encoded, np.ones((size, size, 1))], axis=-1).astype(np.float32)
    image = bpy.data.images.new(name, size, size, alpha=False)
    image.colorspace_settings.name = "sRGB"
    image.pixels.foreach_set(rgba.reshape(-1))
    image.pack()
    return image


def textured_ground(ground, uv_scale=1 / 8):
    """Give the court's ground a checker image through a UV map made for it (UV = the
    corner's x, y times ``uv_scale``: the checker repeats, and UVs go negative)."""
    import bpy

    mesh = ground.data
    uv_layer = mesh.uv_layers.new(name="Ground UV")
    corners = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    positions = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", positions)
    uv_layer.uv.foreach_set("vector", (positions.reshape(-1, 3)[corners, :2] * uv_scale).reshape(-1))
    material = bpy.data.materials.new("Checker")
    material.use_nodes = True
    nodes = material.node_tree.nodes
    nodes.clear()
    bsdf, out = nodes.new("ShaderNodeBsdfDiffuse"), nodes.new("ShaderNodeOutputMaterial")
    texture, uv_map = nodes.new("ShaderNodeTexImage"), nodes.new("ShaderNodeUVMap")
    texture.image, uv_map.uv_map = checker_image(), uv_layer.name
    links = material.node_tree.links
    links.new(uv_map.outputs["UV"], texture.inputs["Vector"])
    links.new(texture.outputs["Color"], bsdf.inputs["Color"])
    links.new(bsdf.outputs[0], out.inputs["Surface"])
    mesh.materials.clear()
    mesh.materials.append(material)


def hdri_court_scene(width=64, height=48, rotation_z=0.6):
    """The court under an Environment Texture sky (``sky_image``) turned by a Mapping
    node, with its sun lamp too, on a checker-textured ground (``textured_ground``)."""
    import bpy

    scene = court_scene(width, height)
    textured_ground(bpy.data.objects["Ground"])
    tree = scene.world.node_tree
    background = tree.nodes.get("Background")
    environment = tree.nodes.new("ShaderNodeTexEnvironment")
    environment.image = sky_image()
    mapping, coordinates = tree.nodes.new("ShaderNodeMapping"), tree.nodes.new("ShaderNodeTexCoord")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, rotation_z)
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], environment.inputs["Vector"])
    tree.links.new(environment.outputs["Color"], background.inputs["Color"])
    background.inputs["Strength"].default_value = 0.8
    return scene


SCENES = {"cornell": cornell_scene, "emitter_room": lambda w, h: cornell_scene(w, h, lit_by="emitter"),
          "court": court_scene, "hdri_court": hdri_court_scene}
