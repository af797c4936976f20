"""bpy scene -> ``SceneArrays``: the only place that reads Blender geometry.

The scene is evaluated *for rendering*: extraction runs inside the ``render`` callback
of a small RenderEngine, which is how Blender hands out a render-mode depsgraph
(render subdivision levels, ``hide_render``, render-only modifiers, particle render
amounts, geometry nodes' Is Viewport), the depsgraph Cycles sees, also from inside a
render (``evaluate``). ``depsgraph.object_instances`` brings collection instances,
geometry-node instances and particles. Arrays come out through ``foreach_get`` into
preallocated numpy buffers; the only Python loop is over instances, never vertices.
"""

from __future__ import annotations

import atexit
from collections import Counter
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.camera import Camera, orthonormal_frame
from ..core.errors import GILayersError, SceneError
from ..core.scene import (AREA_SHAPES, IMAGE_EXTENSIONS, IMAGE_INTERPOLATIONS, LIGHT_TYPES, VISIBLE_CAMERA,
                          VISIBLE_DIFFUSE, VISIBLE_GLOSSY, VISIBLE_SHADOW, VISIBLE_TRANSMISSION, BaseColorImage,
                          InstanceShading, LightPaths, Lights, MeshArrays, SceneArrays, WorldMap, build_mesh,
                          srgb_to_linear)

GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "FONT", "META"}
NO_SURFACE_TYPES = {"CURVES", "POINTCLOUD", "VOLUME", "GREASEPENCIL", "GPENCIL"}


def mesh_arrays(name: str, mesh, uv_map: str | None = None) -> MeshArrays:
    """Triangles of a bpy Mesh with Blender's own corner normals, without Python loops;
    with each corner's UV in ``uv_map`` when given ("": the UV map Cycles reads by
    default, the active render one).

    A mesh made only of triangles (three corners per face, as scans and game meshes
    are) is its own triangulation: its faces' corners are stored consecutively, so
    the triangles are 0 1 2, 3 4 5, ... and the slow per-item read of
    ``loop_triangles`` (most of the extraction time) is skipped.
    """
    n_vert, n_corner = len(mesh.vertices), len(mesh.loops)
    positions = np.empty(n_vert * 3, dtype=np.float32)
    corner_vertices = np.empty(n_corner, dtype=np.int32)
    corner_normals = np.empty(n_corner * 3, dtype=np.float32)
    only_triangles = n_corner == 3 * len(mesh.polygons)
    if only_triangles:
        triangles = np.arange(n_corner, dtype=np.int32)
    else:
        triangles = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("loops", triangles)
    mesh.attributes["position"].data.foreach_get("vector", positions)
    corner_vert = mesh.attributes.get(".corner_vert")
    if corner_vert is not None:  # a plain array copy; loops.vertex_index is ~100x slower
        corner_vert.data.foreach_get("value", corner_vertices)
    else:
        mesh.loops.foreach_get("vertex_index", corner_vertices)
    if n_corner:
        mesh.corner_normals.foreach_get("vector", corner_normals)
    uvs = None if uv_map is None else uv_map_floats(mesh, uv_map)
    return build_mesh(name, positions, corner_vertices, corner_normals, triangles, uvs)


def uv_map_floats(mesh, uv_map: str) -> np.ndarray:
    """(C * 2,) float32: u, v of each corner in turn in the mesh's UV map ``uv_map``
    ("": the active render one), a plain copy of its corner attribute; zeros where the
    mesh has no such map (Cycles reads a missing attribute as 0)."""
    layers = mesh.uv_layers
    layer = layers.get(uv_map) if uv_map else next((uv for uv in layers if uv.active_render), None)
    uvs = np.zeros(len(mesh.loops) * 2, np.float32)
    attribute = mesh.attributes.get(layer.name) if layer is not None else None
    if attribute is not None and uvs.size:
        attribute.data.foreach_get("vector", uvs)
    return uvs


def camera_from_scene(scene, camera_object) -> Camera:
    """Blender's camera and render settings as a core ``Camera``."""
    if camera_object is None:
        raise SceneError(f"scene {scene.name!r} has no active camera")
    cam = camera_object.data
    if cam.type == "PANO":
        raise SceneError(
            f"camera {camera_object.name!r} is panoramic: GI Layers renders perspective and "
            "orthographic cameras only"
        )
    r = scene.render
    pct = r.resolution_percentage
    resolution = (max(1, r.resolution_x * pct // 100), max(1, r.resolution_y * pct // 100))
    border = None
    if r.use_border:
        border = (r.border_min_x, r.border_min_y, r.border_max_x, r.border_max_y)
        if border == (0.0, 0.0, 1.0, 1.0):
            border = None
    return Camera(
        projection=cam.type,
        lens_mm=cam.lens,
        sensor_width=cam.sensor_width,
        sensor_height=cam.sensor_height,
        sensor_fit=cam.sensor_fit,
        ortho_scale=cam.ortho_scale,
        shift_x=cam.shift_x,
        shift_y=cam.shift_y,
        clip_start=cam.clip_start,
        clip_end=cam.clip_end,
        resolution=resolution,
        pixel_aspect=(r.pixel_aspect_x, r.pixel_aspect_y),
        border=border,
        crop_to_border=bool(r.use_crop_to_border),
        camera_to_world=orthonormal_frame(np.array(camera_object.matrix_world, dtype=np.float64)),
    )


VISIBILITY_FLAGS = (("visible_camera", VISIBLE_CAMERA), ("visible_shadow", VISIBLE_SHADOW),
                    ("visible_diffuse", VISIBLE_DIFFUSE), ("visible_glossy", VISIBLE_GLOSSY),
                    ("visible_transmission", VISIBLE_TRANSMISSION))


def ray_visibility(ob) -> int:
    """The object's ray visibility as VISIBLE_* bits (0: no ray sees it)."""
    return sum(bit for name, bit in VISIBILITY_FLAGS if getattr(ob, name, True))


def arrays_from_depsgraph(depsgraph, view_layer_name: str, camera: Camera | None = None) -> SceneArrays:
    """Walk the evaluated instances once; each unique geometry is read once.

    ``camera`` replaces the scene's camera as the view frame (a bake needs none)."""
    scene = depsgraph.scene
    if camera is None:
        if scene.camera is None:
            raise SceneError(f"scene {scene.name!r} has no active camera")
        camera = camera_from_scene(scene, scene.camera.evaluated_get(depsgraph))
    world_to_camera = camera.world_to_camera()

    meshes: list[MeshArrays] = []
    index_of: dict[tuple, int] = {}
    instance_mesh: list[int] = []
    matrices: list[np.ndarray] = []
    names: list[str] = []
    terminator_offsets: list[float] = []
    visibilities: list[int] = []
    unsupported: dict[str, int] = {}
    degenerate_only = 0  # zero-area triangles of meshes that had nothing else
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type in NO_SURFACE_TYPES:
            unsupported[ob.type] = unsupported.get(ob.type, 0) + 1
            continue
        if ob.type not in GEOMETRY_TYPES or not inst.show_self:
            continue
        visibility = ray_visibility(ob)
        if not visibility:
            continue
        # Objects sharing mesh data share its arrays, unless their materials read their
        # base colour images through different UV maps (or one reads none): each such
        # need is a mesh of its own, so every object is read at the UVs its image asks.
        uv_map = image_uv_map(_first_material(ob))
        key = (ob.type, ob.data.as_pointer() if ob.data is not None else ob.original.as_pointer(), uv_map)
        index = index_of.get(key)
        if index is None:
            mesh = _read_geometry(ob, uv_map)
            index = len(meshes) if mesh.triangle_count else -1  # -1: nothing to draw
            if mesh.triangle_count:
                meshes.append(mesh)
            else:
                degenerate_only += mesh.zero_area_triangles
            index_of[key] = index
        if index < 0:
            continue
        instance_mesh.append(index)
        matrices.append(np.array(inst.matrix_world, dtype=np.float64))
        names.append(ob.name)
        terminator_offsets.append(getattr(ob, "shadow_terminator_geometry_offset", 0.1))
        visibilities.append(visibility)

    to_camera = world_to_camera @ np.array(matrices).reshape(-1, 4, 4) if matrices else np.zeros((0, 4, 4))
    notes = {"objects_without_surfaces": unsupported} if unsupported else {}
    if degenerate_only:
        notes["zero_area_triangles_in_empty_meshes"] = degenerate_only
    return SceneArrays(
        camera=camera,
        meshes=meshes,
        instance_mesh=np.array(instance_mesh, dtype=np.int32),
        instance_to_camera=to_camera,
        instance_names=names,
        view_layer=view_layer_name,
        ao_distance=scene.world.light_settings.distance if scene.world else SceneArrays.ao_distance,
        notes=notes,
        instance_terminator_offset=np.array(terminator_offsets, dtype=np.float32),
        instance_visibility=np.array(visibilities, dtype=np.uint32),
    )


def _read_geometry(ob, uv_map: str | None = None) -> MeshArrays:
    if ob.type == "MESH":
        return mesh_arrays(ob.name, ob.data, uv_map)
    mesh = ob.to_mesh()
    try:
        if mesh is None:
            return build_mesh(ob.name, np.zeros((0, 3)), np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3), int))
        return mesh_arrays(ob.name, mesh, uv_map)
    finally:
        ob.to_mesh_clear()


@dataclass
class _Request:
    view_layer: str
    camera: Camera | None = None
    visit: object = None  # callable(depsgraph), run on the same render-mode evaluation
    result: SceneArrays | None = None
    error: BaseException | None = None


class ExtractionEngine(bpy.types.RenderEngine):
    """A render engine that renders nothing: it exists to receive the render depsgraph
    of each view layer it is asked for (``requests``, by view layer name)."""

    bl_idname = "GI_LAYERS_EXTRACT"
    bl_label = "GI Layers (scene extraction)"
    bl_use_postprocess = False
    bl_use_preview = False
    requests: dict[str, _Request] = {}

    def render(self, depsgraph):
        request = ExtractionEngine.requests.get(depsgraph.view_layer.name)
        if request is None:
            return
        try:
            request.result = arrays_from_depsgraph(depsgraph, request.view_layer, request.camera)
            add_lights_and_shading(depsgraph, request.result)
            if request.visit is not None:
                request.visit(depsgraph)
        except BaseException as exc:  # re-raised in evaluate() outside Blender's render job
            request.error = exc


def register() -> None:
    if not getattr(ExtractionEngine, "is_registered", False):
        bpy.utils.register_class(ExtractionEngine)
        # bpy 4.5 as a module hangs at exit while a Python render engine is registered.
        atexit.register(unregister)


def unregister() -> None:
    if getattr(ExtractionEngine, "is_registered", False):
        bpy.utils.unregister_class(ExtractionEngine)
    # Disabling the add-on must not leave one exit callback behind per enable.
    atexit.unregister(unregister)


EVALUATION_COPY = "gi_layers_evaluation_copy"  # custom property marking evaluate()'s throwaway copies


def is_extraction(scene) -> bool:
    """Whether ``scene`` is a throwaway copy an extraction renders (render handlers see
    its render too, and must leave it alone)."""
    return scene.render.engine == ExtractionEngine.bl_idname


def remove_evaluation_copies() -> None:
    """Remove the copies ``evaluate`` left for after a render (none outside one).

    A copy has no users, so Blender never writes one into a .blend, even one a render
    left behind."""
    for copy in [s for s in bpy.data.scenes if s.get(EVALUATION_COPY)]:
        bpy.data.scenes.remove(copy)


def evaluate(scene, requests: list[_Request], inside_render: bool = False) -> None:
    """Evaluate ``scene`` for rendering, once, for every view layer named in
    ``requests``, filling each request's ``result`` (or raising its error).

    Blender hands out a render-mode depsgraph only to a render engine, so the scene is
    rendered with ``ExtractionEngine``. What is rendered is a throwaway copy of the
    scene: it shares the objects, collections, world and camera, and copies the frame
    and subframe, render settings and view layers (their collection exclusions included). Rendering
    a copy leaves the user's scene untouched, and it works inside a render of that
    scene (F12, ``-f``, ``-a``), where Blender's render of the scene itself is in use:
    a second render of the same scene would take over its render settings, a render
    of another scene does not. Only the requested view layers are enabled in the copy,
    so each is evaluated once and no other is.

    ``inside_render``: called during a render of ``scene``. The copy then stays until
    that render ends (``remove_evaluation_copies``, from the render integration's
    handlers): removing a scene while Blender goes on rendering another crashes Blender
    5.3 (measured with the sequencer off, on the next frame of an animation).
    """
    register()
    wanted = {r.view_layer: r for r in requests}
    copy = scene.copy()
    copy[EVALUATION_COPY] = True
    try:
        copy.render.engine = ExtractionEngine.bl_idname
        for view_layer in copy.view_layers:
            view_layer.use = view_layer.name in wanted
        copy.render.use_single_layer = False
        ExtractionEngine.requests = wanted
        try:
            bpy.ops.render.render(scene=copy.name)
        except RuntimeError as exc:
            raise GILayersError(f"Blender could not evaluate scene {scene.name!r}: {exc}") from exc
        finally:
            ExtractionEngine.requests = {}
    finally:
        if not inside_render:
            bpy.data.scenes.remove(copy)
    for request in requests:
        if request.error is not None:
            raise request.error
        if request.result is None:
            raise GILayersError(f"Blender did not evaluate view layer {request.view_layer!r} of scene {scene.name!r}")
    _place_rigid_bodies(scene, requests)


def _place_rigid_bodies(scene, requests: list[_Request]) -> None:
    """Rigid bodies where the scene's simulation has them at the frame.

    The Rigid Body World and its cache belong to the scene, and its copy starts with an
    empty cache, so there rigid bodies stay at their rest transforms. Their transforms
    come from the scene's own view layer evaluation at the frame instead, which reads
    the same cache a render of the scene reads.
    """
    world = scene.rigidbody_world
    if world is None or not world.enabled or world.collection is None:
        return
    bodies = {ob.name for ob in world.collection.all_objects if ob.rigid_body is not None}
    if not bodies:
        return
    depsgraphs = [scene.view_layers[r.view_layer].depsgraph for r in requests]  # exist, so frame_set evaluates them
    scene.frame_set(scene.frame_current, subframe=scene.frame_subframe)
    for request, depsgraph in zip(requests, depsgraphs, strict=True):
        arrays = request.result
        to_camera = arrays.camera.world_to_camera()
        count = Counter(arrays.instance_names)
        for i, name in enumerate(arrays.instance_names):
            if name in bodies and count[name] == 1:  # the object itself, not an instance of it
                world_matrix = np.array(bpy.data.objects[name].evaluated_get(depsgraph).matrix_world, np.float64)
                arrays.instance_to_camera[i] = to_camera @ world_matrix


def extract(scene=None, view_layer=None, camera: Camera | None = None, visit=None) -> SceneArrays:
    """Scene arrays of ``scene`` (default: the context's) at its current frame, as
    Blender renders it (``evaluate``).

    ``camera``: a view frame to use instead of the scene's camera (bakes, which need
    none); ``visit(depsgraph)``: called on the same render-mode evaluation, so extra
    reads (a bake's UVs) see exactly the geometry the arrays hold."""
    scene = scene or bpy.context.scene
    if view_layer is None:
        view_layer = bpy.context.view_layer if scene == bpy.context.scene else scene.view_layers[0]
    return extract_view_layers(scene, [view_layer], camera, visit)[view_layer.name]


def extract_view_layers(scene, view_layers, camera: Camera | None = None, visit=None,
                        inside_render: bool = False) -> dict[str, SceneArrays]:
    """Scene arrays of each of ``view_layers`` from one render-mode evaluation of the
    scene at its current frame, by view layer name (``evaluate``)."""
    if camera is None:
        if scene.camera is None:
            raise SceneError(f"scene {scene.name!r} has no active camera")
        camera_from_scene(scene, scene.camera)  # refuse a panoramic camera before evaluating anything
    requests = [_Request(view_layer=vl.name, camera=camera, visit=visit) for vl in view_layers]
    evaluate(scene, requests, inside_render)
    return {r.view_layer: r.result for r in requests}


# -- lights, materials and world (for the ray-traced shadow and reflection layers) -------
# Kept apart from the geometry walk above: lights and shading are few and small, read
# after the geometry from the same render depsgraph.

DEFAULT_SHADING = ((0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 0.0)  # Cycles' default surface: grey diffuse
GLASS_TRANSMISSION = 0.5  # a Principled BSDF at or above this transmission counts as glass


def add_lights_and_shading(depsgraph, arrays: SceneArrays) -> None:
    """Fill ``arrays.lights``, ``instance_shading`` and ``world_color`` from ``depsgraph``."""
    arrays.lights = lights_from_depsgraph(depsgraph, arrays.camera.world_to_camera())
    approximate: dict[str, list[str]] = {}
    arrays.instance_shading = shading_of_instances(depsgraph, arrays.instance_names, approximate, arrays.images)
    arrays.world_color = world_color(depsgraph.scene.world, approximate)
    arrays.world_map = world_map(depsgraph.scene.world, approximate)
    if approximate:
        arrays.notes["approximate_materials"] = approximate
    arrays.light_paths = light_paths(depsgraph.scene)
    arrays.blender_version = tuple(bpy.app.version)


def light_paths(scene) -> LightPaths:
    """The scene's Cycles Light Paths settings (Blender's defaults where Cycles' own
    settings are not there, as in a build without Cycles)."""
    cycles = getattr(scene, "cycles", None)
    defaults = LightPaths()
    read = lambda name, default: getattr(cycles, name, default) if cycles is not None else default
    return LightPaths(diffuse_bounces=int(read("diffuse_bounces", defaults.diffuse_bounces)),
                      max_bounces=int(read("max_bounces", defaults.max_bounces)),
                      clamp_direct=float(read("sample_clamp_direct", defaults.clamp_direct)),
                      clamp_indirect=float(read("sample_clamp_indirect", defaults.clamp_indirect)),
                      min_light_bounces=int(read("min_light_bounces", defaults.min_light_bounces)))


def lights_from_depsgraph(depsgraph, world_to_camera: np.ndarray) -> Lights:
    """Every light the render sees, instanced ones included, camera-relative in float64.

    The per-light reads are a short loop (scenes have few lights); the transforms are
    one batched matrix product, as the instances'.
    """
    rows, matrices = [], []
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != "LIGHT" or not inst.show_self:
            continue
        light = ob.data
        color = np.array(light.color, np.float64)
        if getattr(light, "use_temperature", False):
            color = color * np.array(light.temperature_color, np.float64)
        power = float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))
        rows.append({
            "name": ob.name,
            "kind": LIGHT_TYPES.index(light.type),
            "color": color * power,
            "radius": float(getattr(light, "shadow_soft_size", 0.0)) if light.type in ("POINT", "SPOT") else 0.0,
            "angle": float(light.angle) if light.type == "SUN" else 0.0,
            "spot_size": float(light.spot_size) if light.type == "SPOT" else np.pi,
            "spot_blend": float(light.spot_blend) if light.type == "SPOT" else 0.0,
            "shape": AREA_SHAPES.index(light.shape) if light.type == "AREA" else 0,
            "size": (float(light.size), float(light.size_y)) if light.type == "AREA" else (0.0, 0.0),
            "cast_shadow": bool(light.use_shadow),
            "soft_falloff": bool(getattr(light, "use_soft_falloff", True)),
            "normalize": bool(getattr(light, "normalize", True)),
        })
        matrices.append(np.array(inst.matrix_world, dtype=np.float64))
    if not rows:
        return Lights.empty()
    m = world_to_camera @ np.array(matrices)
    axis_u, axis_v, axis_z = m[:, :3, 0], m[:, :3, 1], m[:, :3, 2]
    scale_u, scale_v = np.linalg.norm(axis_u, axis=1), np.linalg.norm(axis_v, axis=1)
    size = np.array([r["size"] for r in rows]) * np.stack([scale_u, scale_v], axis=1)  # Cycles scales area lights
    safe = lambda v: v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    column = lambda key: [r[key] for r in rows]
    return Lights(
        kind=column("kind"), position=m[:, :3, 3], direction=safe(-axis_z), axis_u=safe(axis_u), axis_v=safe(axis_v),
        color=column("color"), radius=column("radius"), angle=column("angle"), spot_size=column("spot_size"),
        spot_blend=column("spot_blend"), shape=column("shape"), size=size, cast_shadow=column("cast_shadow"),
        soft_falloff=column("soft_falloff"), normalize=column("normalize"), names=column("name"),
    )


def noted(approximate: dict | None, reason: str, who: str) -> None:
    """List ``who`` under ``reason`` in ``approximate`` (what extraction reads only
    approximately, for the report), unless there is no such list."""
    if approximate is not None:
        approximate.setdefault(reason, []).append(who)


def _first_material(ob):
    slots = [slot.material for slot in ob.material_slots if slot.material is not None]
    return slots[0] if slots else None


def shading_of_instances(depsgraph, instance_names: list[str], approximate: dict | None = None,
                         images: list[BaseColorImage] | None = None) -> InstanceShading:
    """Albedo, emission and glass IOR of each instance's object, from its first material,
    and the base colour image it reads (appended to ``images``, each image once).
    ``approximate`` (if given) gets, per reason a material is read approximately, the
    objects it affects (``material_approximations``)."""
    by_name: dict[str, tuple] = {}
    image_index: dict[tuple, int] = {}  # (image, interpolation, extension) -> index into images
    for name in dict.fromkeys(instance_names):
        ob = bpy.data.objects.get(name)
        material = None
        if ob is not None:
            ob = ob.evaluated_get(depsgraph)
            material = _first_material(ob)
            if approximate is not None and len({slot.material for slot in ob.material_slots}) > 1:
                noted(approximate, "several materials: the first is read", name)
        note = lambda reason, who=name: noted(approximate, reason, who)  # noqa: E731
        image, weight = base_color_image(material, images, image_index, note) if images is not None else (-1, 1.0)
        by_name[name] = (*material_shading(material), image, weight)
        for reason in material_approximations(material) if approximate is not None else ():
            noted(approximate, reason, name)
    table = [by_name[name] for name in instance_names]
    return InstanceShading(
        albedo=np.array([t[0] for t in table], np.float32).reshape(-1, 3),
        emission=np.array([t[1] for t in table], np.float32).reshape(-1, 3),
        glass_ior=np.array([t[2] for t in table], np.float32).reshape(-1),
        image=np.array([t[3] for t in table], np.int32),
        image_weight=np.array([t[4] for t in table], np.float32),
    )


BASE_COLOUR_SOCKETS = {"BSDF_PRINCIPLED": "Base Color", "BSDF_DIFFUSE": "Color"}


def _surface_shader(material):
    """The node a material's active output takes its surface from (None: none)."""
    if material is None:
        return None
    tree = material.node_tree if _uses_nodes(material) else None
    socket = _output_socket(tree, "OUTPUT_MATERIAL") if tree is not None else None
    return socket.links[0].from_node if socket is not None and socket.is_linked else None


def image_link(shader) -> tuple:
    """(Image Texture node, UV map name or "" for the default one, why it is read
    approximately or None) of what drives ``shader``'s base colour, when that is an
    Image Texture node's Color; (None, None, None) otherwise. Read exactly: a flat
    projection of an image, on the default UV map, a Texture Coordinate node's UV or a
    UV Map node's map (not from an instancer)."""
    name = BASE_COLOUR_SOCKETS.get(shader.type) if shader is not None else None
    colour = shader.inputs.get(name) if name else None
    if colour is None or not colour.is_linked:
        return None, None, None
    link = colour.links[0]
    node = link.from_node
    if node.type != "TEX_IMAGE" or link.from_socket.name != "Color" or link.is_muted or node.mute:
        return None, None, None
    if node.projection != "FLAT":
        return node, None, f"image texture with {node.projection.lower()} projection: read as the unlinked colour"
    vector = node.inputs.get("Vector")
    if vector is None or not vector.is_linked:
        return node, "", None
    source, socket = vector.links[0].from_node, vector.links[0].from_socket
    if source.type == "UVMAP" and not source.from_instancer:
        return node, source.uv_map, None
    if source.type == "TEX_COORD" and socket.name == "UV" and not source.from_instancer:
        return node, "", None
    return node, None, (f"image texture coordinates from {source.bl_label or source.type} (not a UV map): "
                        "read as the unlinked colour")


def image_uv_map(material) -> str | None:
    """The UV map whose corners a material's base colour image is read at (None: it
    reads none exactly)."""
    shader = _surface_shader(material)
    node, uv_map, reason = image_link(shader)
    return uv_map if node is not None and reason is None and node.image is not None else None


def base_color_image(material, images: list, index: dict, note) -> tuple[int, float]:
    """(index into ``images``, weight) of the image a material's base colour reads,
    appending it to ``images`` the first time (-1, 1: none); ``note(reason)`` lists what
    is read approximately. ``index`` keeps, per (image, interpolation, extension), its
    entry and the reasons it is read approximately, told again for every object that
    reads it."""
    shader = _surface_shader(material)
    node, uv_map, reason = image_link(shader)
    if node is None or reason is not None or node.image is None:
        return -1, 1.0
    key = (node.image.as_pointer(), node.interpolation, node.extension)
    if key not in index:
        reasons: list[str] = []
        image = _base_color_image(node, reasons.append)
        if image is not None:
            images.append(image)
        index[key] = (len(images) - 1 if image is not None else -1, reasons)
    entry, reasons = index[key]
    for reason in reasons:
        note(reason)
    if entry < 0:
        return -1, 1.0
    return entry, principled_diffuse_weight(shader) if shader.type == "BSDF_PRINCIPLED" else 1.0


def principled_diffuse_weight(node) -> float:
    """The share of a Principled BSDF's base colour its diffuse layer shows: (1 -
    metallic) x (1 - transmission), and none on a glass-like surface (transmission at
    or above ``GLASS_TRANSMISSION``), which the colour layers end paths at."""
    transmission = _value(node, "Transmission Weight", "Transmission")
    glass = transmission >= GLASS_TRANSMISSION
    return (1.0 - _value(node, "Metallic")) * (0.0 if glass else 1.0 - transmission)


def _image_mode(node, note) -> tuple[str, str]:
    """An Image Texture node's (interpolation, extension) as the shader reads them, what
    it reads approximately to ``note``."""
    interpolation, extension = node.interpolation, node.extension
    if interpolation not in IMAGE_INTERPOLATIONS:
        note(f"image texture interpolation {interpolation}: read as Linear")
        interpolation = "Linear"
    if extension not in IMAGE_EXTENSIONS:
        note(f"image texture extension {extension}: read as REPEAT")
        extension = "REPEAT"
    return interpolation, extension


def _base_color_image(node, note) -> BaseColorImage | None:
    """An Image Texture node's image as a ``BaseColorImage`` (None: no pixels), what it
    reads approximately to ``note``."""
    interpolation, extension = _image_mode(node, note)
    read = _image_rgb(node.image, note, base_colour=True)
    if read is None:
        note("image texture without pixels: read as the unlinked colour")
        return None
    rgb, srgb = read
    return BaseColorImage(rgb, srgb, interpolation, extension, node.image.name)


# Image sources whose pixels are one of several: Blender holds one UDIM tile or one
# frame of a sequence or movie, where Cycles picks the tile by UV and the frame by time.
SEVERAL_PICTURES = {"TILED": "UDIM tiles: the first tile is read at every UV",
                    "SEQUENCE": "image sequence: the frame Blender holds is read on every frame",
                    "MOVIE": "movie: the frame Blender holds is read on every frame"}


def _image_rgb(image, note, base_colour: bool) -> tuple[np.ndarray, bool] | None:
    """(H, W, 3) float32 pixels of an image, row 0 at the bottom, and whether they are
    sRGB-encoded (None: it has no pixels). Blender keeps float images in scene-linear
    colour; byte images keep their encoding: sRGB is told, linear and Non-Color are as
    they are, any other space is read as linear (noted). ``base_colour``: the image is
    an object's base colour (an alpha below 1, which the colour is read without, is
    noted), else the world's map."""
    what = "base colour" if base_colour else "environment"
    if image is None or not image.has_data and not _load(image):
        return None
    if image.source in SEVERAL_PICTURES:
        note(f"{what} image with {SEVERAL_PICTURES[image.source]}")
    w, h = image.size
    pixels = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(pixels)
    rgba = pixels.reshape(h, w, 4)
    space = image.colorspace_settings.name
    srgb = not image.is_float and space == "sRGB"
    if not image.is_float and space != "sRGB" and space not in LINEAR_SPACES:
        note(f"{what} image colour space {space!r}: read as linear Rec. 709")
    if base_colour and rgba[..., 3].min(initial=1.0) < 1.0:
        note("base colour image with alpha below 1: its colour is read without the alpha")
    return np.ascontiguousarray(rgba[..., :3]), srgb


def _uses_nodes(id_block) -> bool:
    """Blender 5 always renders node trees (``use_nodes`` is deprecated); 4.5 asks."""
    return bpy.app.version >= (5, 0, 0) or bool(id_block.use_nodes)


def _output_socket(tree, output_type: str):
    outputs = [n for n in tree.nodes if n.type == output_type]
    active = [n for n in outputs if getattr(n, "is_active_output", False)] or outputs
    return active[0].inputs[0] if active else None


def material_shading(material) -> tuple:
    """(albedo, emission, glass IOR or 0) of a material's surface shader, from the
    unlinked values of its nodes (a texture-driven colour reads as its default)."""
    if material is None:
        return DEFAULT_SHADING
    tree = material.node_tree if _uses_nodes(material) else None
    if tree is None:
        return tuple(material.diffuse_color[:3]), (0.0, 0.0, 0.0), 0.0
    socket = _output_socket(tree, "OUTPUT_MATERIAL")
    if socket is None or not socket.is_linked:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0  # Cycles renders an empty surface black
    return _shader_shading(socket.links[0].from_node, 0)


COLOUR_INPUTS = ("Base Color", "Color", "Emission Color", "Emission", "Emission Strength", "Strength",
                 "Metallic", "Transmission Weight", "Transmission")


def material_approximations(material) -> list[str]:
    """Why the colour layers read ``material`` only approximately (none: exactly): inputs
    driven by textures or other nodes read as their unlinked values, the specular layer
    of a Principled BSDF and shaders without a diffuse colour of their own are not
    carried by diffuse paths, glass ends them."""
    if material is None:
        return []
    tree = material.node_tree if _uses_nodes(material) else None
    socket = _output_socket(tree, "OUTPUT_MATERIAL") if tree is not None else None
    if socket is None or not socket.is_linked:
        return []
    surface = socket.links[0].from_node
    reasons, stack, seen = [], [surface], set()
    while stack:
        node = stack.pop()
        if node.name in seen:
            continue
        seen.add(node.name)
        # The surface shader's base colour, when an image drives it: read exactly, or
        # approximately for a reason of its own (one note per cause); an image without
        # pixels is noted where its pixels are read (base_color_image).
        explained = None
        if node.name == surface.name:
            image, uv_map, reason = image_link(node)
            if reason is not None:
                reasons.append(reason)
            if reason is not None or image is not None and image.image is not None:
                explained = BASE_COLOUR_SOCKETS[node.type]
        if any(s.is_linked for s in node.inputs if s.name in COLOUR_INPUTS and s.name != explained):
            reasons.append("colour, emission or weights from a texture or node: read as the unlinked value")
        glass = node.type == "BSDF_GLASS" or (
            node.type == "BSDF_PRINCIPLED" and _value(node, "Transmission Weight", "Transmission") >= GLASS_TRANSMISSION)
        if glass:
            reasons.append("glass-like: diffuse paths end there")
        elif node.type == "BSDF_PRINCIPLED":
            reasons.append("Principled BSDF: its diffuse colour is read without the share its specular layer takes "
                           "(a few % brighter than Cycles' Diffuse Color), and the layer is not carried by bounces")
        elif node.type in ("ADD_SHADER", "MIX_SHADER"):
            stack += [s.links[0].from_node for s in node.inputs if s.type == "SHADER" and s.is_linked]
            if node.type == "MIX_SHADER" and node.inputs[0].is_linked:
                reasons.append("mix factor from a node: read as 0.5")
        elif node.type not in ("BSDF_DIFFUSE", "EMISSION"):
            reasons.append(f"{node.bl_label or node.type}: read as black (no diffuse colour)")
    return list(dict.fromkeys(reasons))


def _value(node, *names, default=0.0):
    for name in names:
        socket = node.inputs.get(name)
        if socket is not None:
            v = socket.default_value
            return tuple(v[:3]) if hasattr(v, "__len__") else float(v)
    return default


def _shader_shading(node, depth: int) -> tuple:
    black = (0.0, 0.0, 0.0)
    if depth > 16:
        return black, black, 0.0
    kind = node.type
    if kind == "BSDF_PRINCIPLED":
        base = np.array(_value(node, "Base Color", default=(0.8, 0.8, 0.8)))
        strength = _value(node, "Emission Strength", default=1.0)
        emission = np.array(_value(node, "Emission Color", "Emission", default=black)) * strength
        glass = _value(node, "Transmission Weight", "Transmission") >= GLASS_TRANSMISSION
        albedo = base * principled_diffuse_weight(node)
        return tuple(albedo), tuple(emission), _value(node, "IOR", default=1.5) if glass else 0.0
    if kind == "BSDF_DIFFUSE":
        return _value(node, "Color", default=(0.8, 0.8, 0.8)), black, 0.0
    if kind == "EMISSION":
        return black, tuple(np.array(_value(node, "Color", default=(1.0, 1.0, 1.0))) * _value(node, "Strength", default=1.0)), 0.0
    if kind == "BSDF_GLASS":
        return black, black, _value(node, "IOR", default=1.5)
    if kind in ("ADD_SHADER", "MIX_SHADER"):
        shaders = [s for s in node.inputs if s.type == "SHADER"]
        parts = [_shader_shading(s.links[0].from_node, depth + 1) if s.is_linked else (black, black, 0.0) for s in shaders]
        if kind == "ADD_SHADER":
            weights = [1.0, 1.0]
        else:
            fac = node.inputs[0]
            f = 0.5 if fac.is_linked else float(fac.default_value)
            weights = [1.0 - f, f]
        albedo = sum(w * np.array(p[0]) for w, p in zip(weights, parts, strict=True))
        emission = sum(w * np.array(p[1]) for w, p in zip(weights, parts, strict=True))
        glass = [p[2] for w, p in zip(weights, parts, strict=True) if p[2] > 0 and w >= 0.5]
        return tuple(albedo), tuple(emission), glass[0] if glass else 0.0
    return black, black, 0.0  # glossy, translucent, ...: no diffuse colour of their own


def world_color(world, approximate: dict | None = None) -> tuple:
    """The world's uniform background colour (Background node colour x strength). What
    it reads only approximately goes to ``approximate`` under ``WORLD``: a world shader
    other than a Background node (read as black), a colour or strength from another node
    than an Environment Texture (read as the unlinked value)."""
    note = lambda reason: noted(approximate, reason, WORLD)  # noqa: E731
    if world is None:
        return (0.0, 0.0, 0.0)
    tree = world.node_tree if _uses_nodes(world) else None
    socket = _output_socket(tree, "OUTPUT_WORLD") if tree is not None else None
    if socket is None:
        return tuple(world.color[:3])
    if not socket.is_linked:
        return (0.0, 0.0, 0.0)
    node = socket.links[0].from_node
    if node.type != "BACKGROUND":
        note(f"world shader {node.bl_label or node.type}: read as black")
        return (0.0, 0.0, 0.0)
    colour, strength = node.inputs.get("Color"), node.inputs.get("Strength")
    if colour is not None and colour.is_linked and colour.links[0].from_node.type != "TEX_ENVIRONMENT":
        note(f"world colour from {colour.links[0].from_node.bl_label or 'a node'}: read as its unlinked value")
    if strength is not None and strength.is_linked:
        note("world strength from a node: read as its unlinked value")
    return tuple(np.array(_value(node, "Color", default=(0.0, 0.0, 0.0))) * _value(node, "Strength", default=1.0))


WORLD = "World"  # what ``approximate`` names the world by
LINEAR_SPACES = ("Linear", "Linear Rec.709", "Non-Color", "Linear CIE-XYZ E")


def world_map(world, approximate: dict | None = None):
    """The world's Environment Texture, when its Background's colour is one
    (equirectangular, its image's pixels in linear colour x the Background's strength,
    turned by a Mapping node's rotation on its vector); None otherwise. What it reads
    only approximately goes to ``approximate`` under ``WORLD``."""
    if world is None or not _uses_nodes(world) or world.node_tree is None:
        return None
    socket = _output_socket(world.node_tree, "OUTPUT_WORLD")
    if socket is None or not socket.is_linked or socket.links[0].from_node.type != "BACKGROUND":
        return None
    background = socket.links[0].from_node
    colour = background.inputs.get("Color")
    if colour is None or not colour.is_linked or colour.links[0].from_node.type != "TEX_ENVIRONMENT":
        return None
    node = colour.links[0].from_node
    note = lambda reason: noted(approximate, reason, WORLD)  # noqa: E731
    read = _image_rgb(node.image, note, base_colour=False)
    if read is None:
        note("environment texture without an image: read as black")
        return WorldMap(np.zeros((1, 1, 3), np.float32), name="")
    if node.projection != "EQUIRECTANGULAR":
        note(f"environment texture projection {node.projection}: read as equirectangular")
    rgb, srgb = read
    rgb = srgb_to_linear(rgb) if srgb else rgb  # importance sampling wants linear pixels
    strength = float(_value(background, "Strength", default=1.0))
    return WorldMap(np.maximum(rgb * strength, 0.0), _map_rotation(node, note), name=node.image.name)


def _load(image) -> bool:
    """Make sure an image's pixels are loaded (a file image loads on first access)."""
    try:
        image.pixels[0]
    except (IndexError, RuntimeError):
        return False
    return image.has_data


def _map_rotation(node, note) -> np.ndarray:
    """World to texture directions: a Mapping node's rotation on the vector (Point or
    Vector type, Euler XYZ), identity without one; anything else on the vector is read
    as no mapping."""
    vector = node.inputs.get("Vector")
    if vector is None or not vector.is_linked:
        return np.eye(3)
    mapping = vector.links[0].from_node
    if mapping.type == "TEX_COORD" and vector.links[0].from_socket.name == "Generated":
        return np.eye(3)  # the world's Generated coordinate is the direction itself
    if mapping.type != "MAPPING" or mapping.vector_type not in ("POINT", "VECTOR"):
        note("environment texture vector from a node other than a Mapping node: read as unmapped")
        return np.eye(3)
    inputs = {socket.name: socket for socket in mapping.inputs}
    if any(inputs[name].is_linked for name in ("Location", "Rotation", "Scale") if name in inputs
           and name != "Vector") or (inputs["Vector"].is_linked and not (
               inputs["Vector"].links[0].from_node.type == "TEX_COORD"
               and inputs["Vector"].links[0].from_socket.name == "Generated")):
        note("environment mapping driven by nodes or other coordinates: read as its rotation of the direction")
    scale = np.array(inputs["Scale"].default_value) if "Scale" in inputs else np.ones(3)
    location = np.array(inputs["Location"].default_value) if "Location" in inputs else np.zeros(3)
    if not np.allclose(scale, scale[0]) or scale[0] <= 0 or (mapping.vector_type == "POINT" and np.any(location != 0)):
        note("environment mapping with a location or a non-uniform or negative scale: only its rotation is read")
    x, y, z = inputs["Rotation"].default_value if "Rotation" in inputs else (0.0, 0.0, 0.0)
    rx = np.array([[1, 0, 0], [0, np.cos(x), -np.sin(x)], [0, np.sin(x), np.cos(x)]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rz = np.array([[np.cos(z), -np.sin(z), 0], [np.sin(z), np.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx  # Blender's XYZ Euler: X first
