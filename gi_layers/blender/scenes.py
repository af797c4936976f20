"""Scenes built in code: the demo, and the cases the tests compare against Cycles.

Each builder starts from an empty file, so a scene is exactly what its function says;
``build(name)`` is what ``--demo NAME`` runs. Geometry is made with Blender's own
primitives (so normals, UVs and smoothing are Blender's) or from numpy arrays with
``foreach_set`` for large meshes.
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from ..core.errors import GILayersError


def empty_file() -> bpy.types.Scene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    world = bpy.data.worlds.new("World")
    world.light_settings.distance = 1.0
    scene.world = world
    return scene


def add_camera(scene, location, target, lens=50.0, **settings) -> bpy.types.Object:
    """A camera at ``location`` looking at ``target`` (Blender's -Z towards it, +Y up)."""
    data = bpy.data.cameras.new("Camera")
    data.lens = lens
    for key, value in settings.items():
        setattr(data, key, value)
    cam = bpy.data.objects.new("Camera", data)
    scene.collection.objects.link(cam)
    cam.location = location
    direction = np.subtract(target, location)
    cam.rotation_euler = _look_rotation(direction)
    scene.camera = cam
    return cam


def _look_rotation(direction):
    from mathutils import Vector

    return Vector(direction).to_track_quat("-Z", "Y").to_euler()


def mesh_from_arrays(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Mesh:
    """A mesh of equal-sided polygons from arrays, through ``foreach_set`` (no Python loop)."""
    vertices = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int32)
    sides = faces.shape[1]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, sides, dtype=np.int32))
    mesh.update()
    return mesh


def grid_mesh(name: str, nx: int, ny: int, size=(1.0, 1.0), height=None, triangles=False) -> bpy.types.Mesh:
    """An (nx x ny)-quad grid in the XY plane, optionally displaced by ``height(x, y)``;
    with ``triangles`` each quad is two triangle faces instead."""
    xs = np.linspace(-size[0] / 2, size[0] / 2, nx + 1)
    ys = np.linspace(-size[1] / 2, size[1] / 2, ny + 1)
    gx, gy = np.meshgrid(xs, ys)
    gz = height(gx, gy) if height else np.zeros_like(gx)
    verts = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3)
    i = np.arange(ny)[:, None] * (nx + 1) + np.arange(nx)[None, :]
    faces = np.stack([i, i + 1, i + nx + 2, i + nx + 1], axis=-1).reshape(-1, 4)
    if triangles:
        faces = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    return mesh_from_arrays(name, verts, faces)


def link(scene, name, data, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1), collection=None):
    ob = bpy.data.objects.new(name, data)
    (collection or scene.collection).objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = location, rotation, scale
    return ob


def primitive(kind: str, name: str, smooth=False, **kwargs) -> bpy.types.Object:
    getattr(bpy.ops.mesh, f"primitive_{kind}_add")(**kwargs)
    ob = bpy.context.active_object
    ob.name = name
    if smooth:
        ob.data.shade_smooth()
    return ob


def instance_source(ob, name: str) -> bpy.types.Collection:
    """Move ``ob`` out of the scene into a new collection, to be instanced."""
    for c in ob.users_collection:
        c.objects.unlink(ob)
    collection = bpy.data.collections.new(name)
    collection.objects.link(ob)
    return collection


def instance_of(scene, name, collection, location, rotation=(0, 0, 0), scale=(1, 1, 1)) -> bpy.types.Object:
    """An empty that instances ``collection`` (a collection instance)."""
    empty = bpy.data.objects.new(name, None)
    empty.instance_type, empty.instance_collection = "COLLECTION", collection
    empty.location, empty.rotation_euler, empty.scale = location, rotation, scale
    scene.collection.objects.link(empty)
    return empty


def set_resolution(scene, width, height, percentage=100):
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = percentage


# -- the scenes -------------------------------------------------------------------------


def showcase():
    """The demo: a room corner with Suzanne, instanced spheres, a mirrored box and text."""
    scene = empty_file()
    set_resolution(scene, 960, 540)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (8, 8)))
    link(scene, "Wall", grid_mesh("Wall", 1, 1, (8, 4)), location=(0, 3, 2), rotation=(math.pi / 2, 0, 0))
    monkey = primitive("monkey", "Suzanne", smooth=True, location=(0, 0, 1))
    sub = monkey.modifiers.new("Subdivision", "SUBSURF")
    sub.levels, sub.render_levels = 1, 2
    box = primitive("cube", "MirroredBox", size=0.8, location=(-2, 0.5, 0.4))
    box.scale = (-1.0, 1.3, 1.0)
    primitive("torus", "Torus", location=(2, 0.5, 0.3), major_radius=0.6, minor_radius=0.25)

    spheres = instance_source(primitive("uv_sphere", "Sphere", smooth=True, radius=0.2, location=(0, 0, 0.2)), "Spheres")
    for i, x in enumerate(np.linspace(-3, 3, 7)):
        instance_of(scene, f"SphereInstance{i}", spheres, (x, -1.8, 0))

    text = bpy.data.curves.new("Title", "FONT")
    text.body, text.extrude, text.size = "GI", 0.05, 0.8
    link(scene, "Title", text, location=(1.2, 2.9, 1.8), rotation=(math.pi / 2, 0, 0))
    add_camera(scene, (0.0, -6.5, 2.6), (0.0, 0.5, 0.9), lens=32)
    return scene


def persp():
    """Perspective camera, non-square resolution with percentage; flat, smooth, sharp-edged and custom normals."""
    scene = empty_file()
    set_resolution(scene, 200, 130, 60)
    link(scene, "Floor", grid_mesh("Floor", 4, 4, (6, 6)))
    primitive("monkey", "Suzanne", smooth=True, location=(0, 0, 0.8))
    primitive("cube", "Cube", size=0.7, location=(1.4, 0.6, 0.35), rotation=(0, 0, 0.5))
    primitive("ico_sphere", "Ico", subdivisions=2, radius=0.4, location=(-1.3, 0.4, 0.4))
    sharp = primitive("cylinder", "SharpCylinder", vertices=12, radius=0.3, depth=0.6, location=(-0.4, 1.4, 0.3))
    sharp.data.set_sharp_from_angle(angle=math.radians(40))  # smooth sides, sharp rims
    tilted = primitive("plane", "CustomNormals", size=0.8, location=(0.9, -0.6, 0.02))
    tilted.data.normals_split_custom_set_from_vertices([(0.3, -0.2, 0.93)] * len(tilted.data.vertices))
    add_camera(scene, (1.0, -4.5, 2.0), (0.0, 0.0, 0.6), lens=35, sensor_fit="AUTO")
    return scene


def ortho_shift():
    """Orthographic camera with lens shift, vertical sensor fit and pixel aspect."""
    scene = empty_file()
    set_resolution(scene, 90, 140)
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = 1.0, 1.25
    link(scene, "Floor", grid_mesh("Floor", 2, 2, (6, 6)))
    primitive("monkey", "Suzanne", smooth=True, location=(0, 0, 0.8))
    primitive("cylinder", "Cylinder", radius=0.3, depth=1.2, location=(-1.2, 0.8, 0.6))
    add_camera(
        scene, (3.0, -3.0, 3.0), (0.0, 0.0, 0.5), type="ORTHO", ortho_scale=4.0,
        shift_x=0.12, shift_y=-0.08, sensor_fit="VERTICAL", clip_start=0.5, clip_end=20.0,
    )
    return scene


def instances():
    """Collection instances and geometry-node instances of one mesh, with a border crop."""
    scene = empty_file()
    set_resolution(scene, 160, 120)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (10, 10)))
    cone = primitive("cone", "Cone", radius1=0.3, depth=0.8, location=(0, 0, 0.4))
    source = instance_source(cone, "Source")
    for i in range(5):
        for j in range(4):
            instance_of(scene, f"Cone{i}{j}", source, (i - 2.0, j - 1.0, 0.0), (0.0, 0.0, 0.3 * i + 0.2 * j),
                        (1.0, 1.0, 0.6 + 0.1 * j))
    scatter = link(scene, "Scatter", grid_mesh("ScatterGrid", 3, 2, (2.0, 1.5)), location=(0.5, 2.2, 0.0))
    _instance_on_points(scatter, cone)
    scene.render.use_border = True
    scene.render.border_min_x, scene.render.border_max_x = 0.1, 0.85
    scene.render.border_min_y, scene.render.border_max_y = 0.2, 0.9
    scene.render.use_crop_to_border = True
    add_camera(scene, (0.5, -5.5, 3.2), (0.3, 0.5, 0.2), lens=30)
    return scene


def _instance_on_points(ob, instanced):
    """Geometry nodes: put ``instanced`` on every vertex of ``ob`` (its grid hidden)."""
    tree = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = tree.nodes, tree.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    points = nodes.new("GeometryNodeInstanceOnPoints")
    info = nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = instanced
    links.new(group_in.outputs[0], points.inputs["Points"])
    links.new(info.outputs["Geometry"], points.inputs["Instance"])
    links.new(points.outputs["Instances"], group_out.inputs[0])
    ob.modifiers.new("Scatter", "NODES").node_group = tree


def negative_scale():
    """Mirrored and non-uniformly scaled objects, seen from outside and from inside."""
    scene = empty_file()
    set_resolution(scene, 150, 100)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (8, 8)))
    mirrored = primitive("monkey", "MirroredSuzanne", smooth=True, location=(-0.9, 0, 0.8))
    mirrored.scale = (-1.0, 1.0, 1.0)
    squashed = primitive("uv_sphere", "Squashed", smooth=True, radius=0.6, location=(0.9, 0, 0.6))
    squashed.scale = (1.6, -0.5, 0.9)
    flat = primitive("cube", "FlatMirrored", size=0.5, location=(0.0, 1.2, 0.25), rotation=(0, 0, 0.7))
    flat.scale = (-1.0, -1.0, -1.5)
    add_camera(scene, (0.6, -4.0, 1.8), (0.0, 0.2, 0.6), lens=40, sensor_fit="HORIZONTAL")
    return scene


# -- scenes for measuring AO against Cycles (issue: screen-space AO family) --------------


def _ao_world(scene, distance):
    scene.world.light_settings.distance = distance
    set_resolution(scene, 1920, 1080)


def corner_room():
    """An open corner room: floor, two walls and a ceiling strip, with furniture-like boxes."""
    scene = empty_file()
    _ao_world(scene, 1.0)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (6, 6)), location=(0, 0, 0))
    link(scene, "WallBack", grid_mesh("WallBack", 1, 1, (6, 3)), location=(0, 3, 1.5), rotation=(math.pi / 2, 0, 0))
    link(scene, "WallSide", grid_mesh("WallSide", 1, 1, (6, 3)), location=(-3, 0, 1.5), rotation=(math.pi / 2, 0, math.pi / 2))
    link(scene, "Ceiling", grid_mesh("Ceiling", 1, 1, (6, 1.5)), location=(0, 2.25, 3), rotation=(math.pi, 0, 0))
    primitive("cube", "Cabinet", size=1.0, location=(-2.4, 2.4, 0.5))
    shelf = primitive("cube", "Shelf", size=1.0, location=(0.6, 2.8, 1.4))
    shelf.scale = (1.2, 0.2, 0.05)
    primitive("monkey", "Suzanne", smooth=True, location=(0.2, 0.6, 0.55), rotation=(0.3, 0, 0.4))
    primitive("uv_sphere", "Ball", smooth=True, radius=0.35, location=(-1.2, 0.2, 0.35))
    add_camera(scene, (2.6, -4.2, 2.2), (-0.6, 1.2, 0.8), lens=26)
    return scene


def stairs_columns():
    """A flight of stairs beside a row of columns on a podium."""
    scene = empty_file()
    _ao_world(scene, 0.8)
    link(scene, "Ground", grid_mesh("Ground", 1, 1, (20, 20)))
    for i in range(8):
        step = primitive("cube", f"Step{i}", size=1.0, location=(-1.5, 0.35 * i, 0.1 + 0.2 * i))
        step.scale = (2.0, 0.35, 0.2 + 0.4 * i)
        step.location.z = (0.2 + 0.4 * i) / 2
    podium = primitive("cube", "Podium", size=1.0, location=(2.0, 1.5, 0.15))
    podium.scale = (2.5, 4.0, 0.3)
    for i in range(5):
        primitive("cylinder", f"Column{i}", vertices=24, radius=0.22, depth=2.6, location=(1.4, -0.2 + 0.85 * i, 1.6))
        primitive("cylinder", f"ColumnB{i}", vertices=24, radius=0.22, depth=2.6, location=(2.6, -0.2 + 0.85 * i, 1.6))
    add_camera(scene, (4.5, -5.0, 3.0), (0.4, 1.5, 0.8), lens=28)
    return scene


def _fractal_noise(x, y, octaves=6, seed=3):
    rng = np.random.default_rng(seed)
    total = np.zeros_like(x)
    amplitude, frequency = 1.0, 1.0
    for _ in range(octaves):
        phase = rng.uniform(0, 2 * np.pi, 4)
        kx, ky = rng.normal(size=2)
        total += amplitude * np.sin(frequency * (kx * x + ky * y) * 3 + phase[0]) * np.cos(frequency * (ky * x - kx * y) * 3 + phase[1])
        amplitude *= 0.5
        frequency *= 2.1
    return total


def scanned():
    """A dense scanned-style mesh: a 720k-triangle eroded rock on a noisy ground."""
    scene = empty_file()
    _ao_world(scene, 0.5)
    n = 600

    def rock(x, y):
        r2 = (x / 1.6) ** 2 + (y / 1.2) ** 2
        dome = np.sqrt(np.clip(1 - r2, 0, None)) * 1.4
        return dome * (1 + 0.25 * _fractal_noise(x, y, 7)) + 0.05 * _fractal_noise(x * 4, y * 4, 4, seed=5)

    mesh = grid_mesh("Rock", n, n, (4.0, 4.0), height=rock)
    mesh.shade_smooth()
    link(scene, "Rock", mesh)
    ground = grid_mesh("Ground", 120, 120, (12, 12), height=lambda x, y: 0.04 * _fractal_noise(x, y, 5, seed=9))
    link(scene, "Ground", ground)
    add_camera(scene, (3.2, -4.0, 2.6), (0.0, 0.0, 0.5), lens=35)
    return scene


def instance_field():
    """Hundreds of instances: 400 rotated, scaled boulders and crates on a plane."""
    scene = empty_file()
    _ao_world(scene, 0.6)
    link(scene, "Ground", grid_mesh("Ground", 1, 1, (30, 30)))
    kinds = [instance_source(primitive("ico_sphere", "Boulder", subdivisions=2, radius=0.35), "Boulder"),
             instance_source(primitive("cube", "Crate", size=0.5), "Crate")]
    rng = np.random.default_rng(11)
    for i in range(400):
        x, y = rng.uniform(-7, 7, 2)
        s = rng.uniform(0.5, 1.4)
        instance_of(scene, f"Item{i}", kinds[i % 2], (x, y, 0.15 * s), rng.uniform(0, 2 * np.pi, 3), (s, s, s))
    add_camera(scene, (0.0, -10.0, 5.0), (0.0, 0.0, 0.0), lens=30)
    return scene


def thin_plates():
    """Thin stacked plates with small gaps: occluders thinner than the AO radius."""
    scene = empty_file()
    _ao_world(scene, 0.5)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (10, 10)))
    for i in range(6):
        plate = primitive("cube", f"Plate{i}", size=1.0, location=(0.0, 0.0, 0.12 + 0.14 * i), rotation=(0, 0, 0.12 * i))
        plate.scale = (2.0 - 0.2 * i, 1.4 - 0.12 * i, 0.02)
    for i in range(4):
        fin = primitive("cube", f"Fin{i}", size=1.0, location=(2.2 + 0.18 * i, 0.3, 0.5))
        fin.scale = (0.015, 1.2, 1.0)
    add_camera(scene, (3.5, -4.0, 2.2), (0.6, 0.0, 0.4), lens=35)
    return scene


def smooth_lowpoly():
    """Low-poly smooth-shaded meshes, where Cycles' shadow terminator offset matters:
    instanced Suzannes (500 faces each) and a 12-segment sphere on a floor."""
    scene = empty_file()
    _ao_world(scene, 0.6)
    link(scene, "Floor", grid_mesh("Floor", 1, 1, (12, 12)))
    suzanne = instance_source(primitive("monkey", "Suzanne", smooth=True), "Suzanne")
    for i, (x, y, turn) in enumerate([(-1.6, 0.4, 0.3), (0.0, 1.2, -0.5), (1.5, 0.2, 0.9), (0.2, -0.9, 2.0)]):
        instance_of(scene, f"Suzanne{i}", suzanne, (x, y, 0.5), (0.6, 0.0, turn), (0.8, 0.8, 0.8))
    primitive("uv_sphere", "LowSphere", smooth=True, segments=12, ring_count=6, radius=0.45, location=(-0.3, -2.0, 0.45))
    add_camera(scene, (3.8, -5.2, 3.0), (0.0, 0.0, 0.4), lens=32)
    return scene


# Two scenes unlike the AO scenes, for measuring what was tuned on those elsewhere:
# closed_room and dense_in_hall.


def closed_room():
    """The camera inside a closed room (walls, floor and ceiling all around it, some behind
    the camera) with furniture, AO distance 3: most of each point's hemisphere is
    occluded by surfaces no screen-space buffer holds."""
    scene = empty_file()
    _ao_world(scene, 3.0)
    size = (8.0, 6.0, 3.0)
    for name, location, rotation, extent in (
            ("Floor", (0, 0, 0), (0, 0, 0), (size[0], size[1])),
            ("Ceiling", (0, 0, size[2]), (math.pi, 0, 0), (size[0], size[1])),
            ("WallNorth", (0, size[1] / 2, size[2] / 2), (math.pi / 2, 0, 0), (size[0], size[2])),
            ("WallSouth", (0, -size[1] / 2, size[2] / 2), (-math.pi / 2, 0, 0), (size[0], size[2])),
            ("WallEast", (size[0] / 2, 0, size[2] / 2), (math.pi / 2, 0, -math.pi / 2), (size[1], size[2])),
            ("WallWest", (-size[0] / 2, 0, size[2] / 2), (math.pi / 2, 0, math.pi / 2), (size[1], size[2]))):
        link(scene, name, grid_mesh(name, 1, 1, extent), location=location, rotation=rotation)
    table = primitive("cube", "Table", size=1.0, location=(0.5, 1.0, 0.75))
    table.scale = (1.6, 0.9, 0.06)
    for i, (x, y) in enumerate(((-0.2, 0.65), (1.2, 0.65), (-0.2, 1.35), (1.2, 1.35))):
        leg = primitive("cube", f"Leg{i}", size=1.0, location=(x, y, 0.36))
        leg.scale = (0.06, 0.06, 0.72)
    primitive("cube", "Wardrobe", size=1.0, location=(-3.4, 2.4, 1.0), scale=(1.0, 1.0, 2.0))
    primitive("uv_sphere", "Globe", smooth=True, radius=0.2, location=(0.6, 1.1, 0.98))
    primitive("monkey", "Bust", smooth=True, location=(2.8, -1.5, 0.5), rotation=(0.2, 0, 2.2))
    add_camera(scene, (2.6, -2.4, 1.6), (-0.5, 1.2, 0.8), lens=24)
    return scene


def dense_in_hall():
    """A small dense model (a Suzanne subdivided to 31k triangles, half a metre tall) on
    the floor of a 40 m hall beside a crate: the model's AO comes from triangles
    packed into a few cells of a grid sized by the hall."""
    scene = empty_file()
    _ao_world(scene, 0.5)
    link(scene, "HallFloor", grid_mesh("HallFloor", 1, 1, (40, 40)))
    link(scene, "HallWall", grid_mesh("HallWall", 1, 1, (40, 8)), location=(0, 1.0, 4.0), rotation=(math.pi / 2, 0, 0))
    bust = primitive("monkey", "DenseBust", smooth=True, location=(0.0, 0.4, 0.25), rotation=(0.5, 0, 0.3))
    bust.scale = (0.3, 0.3, 0.3)
    modifier = bust.modifiers.new("Subdivision", "SUBSURF")
    modifier.levels = modifier.render_levels = 3
    primitive("cube", "Crate", size=0.4, location=(0.55, 0.55, 0.2), rotation=(0, 0, 0.4))
    add_camera(scene, (0.9, -1.2, 0.7), (0.1, 0.4, 0.25), lens=40)
    return scene


AO_SCENES = ("corner_room", "stairs_columns", "scanned", "instance_field", "thin_plates", "smooth_lowpoly")


SCENES = {
    "showcase": showcase,
    "persp": persp,
    "ortho_shift": ortho_shift,
    "instances": instances,
    "negative_scale": negative_scale,
    "corner_room": corner_room,
    "stairs_columns": stairs_columns,
    "scanned": scanned,
    "instance_field": instance_field,
    "thin_plates": thin_plates,
    "smooth_lowpoly": smooth_lowpoly,
    "closed_room": closed_room,
    "dense_in_hall": dense_in_hall,
}


def build(name: str) -> bpy.types.Scene:
    try:
        builder = SCENES[name]
    except KeyError:
        raise GILayersError(f"unknown demo scene {name!r}; available: {', '.join(SCENES)}") from None
    return builder()
