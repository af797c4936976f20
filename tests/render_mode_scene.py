"""A scene whose rendered geometry differs from its viewport geometry in every way
Blender offers, for checking that a render's layers are of what Blender renders.

Plain bpy, no GI Layers imports: the bpy tests import it, and inside a real Blender
``tests/real_blender/render_mode_check.py`` runs it.

- ``Subdivided``: a cube with a Subdivision Surface modifier, viewport level 0, render
  level 3 (12 triangles in the viewport, 768 rendered);
- ``ViewportDisabled``: a cube disabled in viewports, rendered;
- ``RenderHidden``: a cube shown in viewports, hidden from rendering;
- ``IsViewport``: geometry nodes that scale a cube up 1.6x only when not in the viewport;
- ``Emitter``: a particle system of small cubes displayed at 0 % in the viewport and
  rendered in full;
- a floor under them, a camera looking down at all of it.
"""

import bpy

RESOLUTION = (120, 80)
PARTICLES = 24


def _cube(name, location, size=1.0):
    mesh = bpy.data.meshes.new(name)
    h = size / 2
    verts = [(x * h, y * h, z * h) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh.from_pydata(verts, [], faces)
    ob = bpy.data.objects.new(name, mesh)
    ob.location = location
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _plane(name, location, size):
    mesh = bpy.data.meshes.new(name)
    h = size / 2
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new(name, mesh)
    ob.location = location
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _is_viewport_modifier(ob):
    """Geometry nodes: Switch(Is Viewport, scaled 1.6x, unchanged)."""
    tree = bpy.data.node_groups.new("RenderOnlyScale", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes = tree.nodes
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    is_viewport = nodes.new("GeometryNodeIsViewport")
    scale = nodes.new("GeometryNodeTransform")
    scale.inputs["Scale"].default_value = (1.6, 1.6, 1.6)
    switch = nodes.new("GeometryNodeSwitch")
    switch.input_type = "GEOMETRY"
    tree.links.new(group_in.outputs[0], scale.inputs["Geometry"])
    tree.links.new(is_viewport.outputs[0], switch.inputs["Switch"])
    tree.links.new(scale.outputs["Geometry"], switch.inputs["False"])
    tree.links.new(group_in.outputs[0], switch.inputs["True"])
    tree.links.new(switch.outputs[0], group_out.inputs[0])
    ob.modifiers.new("RenderOnlyScale", "NODES").node_group = tree


def _particles(emitter, instance):
    emitter.modifiers.new("Particles", "PARTICLE_SYSTEM")
    settings = emitter.particle_systems[0].settings
    settings.count = PARTICLES
    settings.frame_start = settings.frame_end = 0  # born before frame 1, so all are alive
    settings.lifetime = 1000
    settings.physics_type = "NO"
    settings.emit_from = "FACE"
    settings.render_type = "OBJECT"
    settings.instance_object = instance
    settings.particle_size = 1.0
    settings.display_percentage = 0
    emitter.show_instancer_for_render = True


def build(scene=None):
    """Fill ``scene`` (default: the context's), emptied first; returns it."""
    scene = scene or bpy.context.scene
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.light_settings.distance = 1.0
    _plane("Floor", (0, 0, 0), 10)
    subdivided = _cube("Subdivided", (0, 0, 0.5))
    modifier = subdivided.modifiers.new("Subdivision", "SUBSURF")
    modifier.levels, modifier.render_levels = 0, 3
    _cube("ViewportDisabled", (2.2, 0, 0.5)).hide_viewport = True
    _cube("RenderHidden", (-2.2, 0, 0.5)).hide_render = True
    _is_viewport_modifier(_cube("IsViewport", (0, 2.2, 0.5)))
    pebble = _cube("Pebble", (0, -40, 0), size=0.25)  # instanced by the particles; behind the camera
    _particles(_plane("Emitter", (0, -2.2, 0.01), 1.6), pebble)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    camera.location = (0.0, -7.0, 6.0)
    camera.rotation_euler = (0.86, 0.0, 0.0)
    camera.data.clip_end = 100.0
    scene.camera = camera
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    scene.frame_start = scene.frame_end = 1
    scene.frame_set(1)
    return scene
