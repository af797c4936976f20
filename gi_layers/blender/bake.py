"""The Blender side of AO baking: read the baked objects and their UVs, hand the core a
bake frame, put results into image datablocks, colour attributes and files, and bake
the same thing with Cycles for comparison.

The UVs are read inside extraction's render-mode evaluation (``extract(visit=...)``),
so the baked triangles are exactly those the grid holds (render subdivision levels
and modifiers included) and no UV is read for objects that are not baked. The scene
needs no camera: extraction runs with an identity "camera", so instance matrices come
out object -> world in float64, and ``core.bake.frame.in_frame`` re-centres them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.bake import uv as uv_bake
from ..core.bake import vertex as vertex_bake
from ..core.bake.denoise_settings import check_denoise
from ..core.bake.errors import BakeError
from ..core.bake.frame import frame_of, in_frame
from ..core.bake.mesh import BakeMesh, bake_mesh
from ..core.camera import Camera
from ..core.scene import SceneArrays
from .extract import GEOMETRY_TYPES, extract, mesh_arrays


# How Blender's bake rasterizes a UV layout, measured against Cycles' bake at 64^2, 256
# samples (tests/test_bake.py's scenes; Blender 4.5.15, 5.0.1, 5.1.2 and 5.3.0 as bpy,
# 5.2.2 as Debian's binary in tests/real_blender). Which texels: from 5.3 every texel
# whose square meets a face, before it those whose centre a face covers (the other
# rule differs by 96-288 texels of 1,500-3,500). Where a texel's samples spread: from
# 5.2 over the whole texel, before it over half a texel (scan, mean z^2 against the
# bake: 5.1.2 0.18 with half a texel and 1.00 with a whole one; 5.2.2 1.05 and 0.33).
RASTER_RULES = {"conservative": bpy.app.version >= (5, 3, 0),
                "footprint": 1.0 if bpy.app.version >= (5, 2, 0) else 0.5}


@dataclass
class BakeInputs:
    scene: SceneArrays  # in the bake frame
    meshes: list[BakeMesh]
    world_to_frame: np.ndarray
    distance: float  # the AO distance to use (given, else the world's)
    extraction_seconds: float


def _uv_of(mesh, object_name: str, uv_map: str | None) -> np.ndarray | None:
    layers = mesh.uv_layers
    if uv_map:
        layer = layers.get(uv_map)
        if layer is None:
            names = ", ".join(repr(layer.name) for layer in layers) or "none"
            raise BakeError(f"object {object_name!r} has no UV map {uv_map!r} (its UV maps: {names})")
    else:
        layer = layers.active
        if layer is None:
            return None
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    if uv.size:
        layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)


def _corner_faces(mesh) -> np.ndarray:
    """The face (polygon index) of each face corner, for naming faces in reports."""
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    if starts.size:
        mesh.polygons.foreach_get("loop_start", starts)
    return (np.searchsorted(starts, np.arange(len(mesh.loops)), side="right") - 1).astype(np.int32)


def baked_objects(names: list[str]) -> list:
    if not names:
        raise BakeError("no object to bake: name at least one (--object NAME)")
    objects = []
    for name in names:
        ob = bpy.data.objects.get(name)
        if ob is None:
            meshes = sorted(o.name for o in bpy.data.objects if o.type == "MESH")
            raise BakeError(f"no object {name!r}; mesh objects: {', '.join(meshes) or 'none'}")
        if ob.type not in GEOMETRY_TYPES:
            raise BakeError(f"object {name!r} is a {ob.type.lower()}, which has no faces to bake")
        objects.append(ob)
    if len(set(names)) != len(names):
        raise BakeError("an object is named twice")
    return objects


def prepare(names: list[str], scene=None, view_layer=None, uv_map: str | None = None, need_uv: bool = True,
            distance: float | None = None) -> BakeInputs:
    """Evaluate the scene for rendering and read the baked objects, in their bake frame."""
    scene = scene or bpy.context.scene
    objects = baked_objects(names)
    read: dict[str, tuple] = {}

    def visit(depsgraph):
        for ob in objects:
            evaluated = ob.evaluated_get(depsgraph)
            temporary = evaluated.type != "MESH"
            mesh = evaluated.to_mesh() if temporary else evaluated.data
            try:
                if mesh is None:
                    raise BakeError(f"object {ob.name!r} has no faces to bake")
                arrays = mesh_arrays(ob.name, mesh)
                uv = _uv_of(mesh, ob.name, uv_map) if need_uv else None
                read[ob.name] = (arrays, uv, np.array(evaluated.matrix_world, dtype=np.float64),
                                 float(getattr(ob, "shadow_terminator_geometry_offset", 0.1)),
                                 _corner_faces(mesh) if need_uv else None)
            finally:
                if temporary:
                    evaluated.to_mesh_clear()

    t0 = time.perf_counter()
    world = extract(scene, view_layer, camera=Camera(), visit=visit)
    seconds = time.perf_counter() - t0
    for ob in objects:
        if ob.name not in read:
            raise BakeError(f"object {ob.name!r} was not evaluated (is it disabled in the view layer?)")
        if need_uv and read[ob.name][1] is None:
            raise BakeError(f"object {ob.name!r} has no UV map: add one (UV > Unwrap) or bake to vertices (--target vertex)")
    boxes = []
    for arrays, _, matrix, *_ in read.values():
        p = arrays.vertex_positions.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        if p.size == 0:
            raise BakeError(f"object {arrays.name!r} has no vertices")
        boxes.append((p.min(axis=0), p.max(axis=0)))
    world_to_frame = frame_of(boxes)
    meshes = [bake_mesh(name, arrays, world_to_frame @ matrix, uv, offset, faces)
              for name, (arrays, uv, matrix, offset, faces) in read.items()]
    if distance is None:
        distance = world.ao_distance
    return BakeInputs(in_frame(world, world_to_frame), meshes, world_to_frame, float(distance), seconds)


# -- results into Blender ------------------------------------------------------------------------


def store_image(result: uv_bake.UVBakeResult, name: str):
    """The bake as a float image datablock ``name`` (replaced if it exists), Non-Color."""
    h, w = result.ao.shape
    image = bpy.data.images.get(name)
    if image is not None and (tuple(image.size) != (w, h) or not image.is_float):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"
    image.pixels.foreach_set(result.rgba().ravel())  # both bottom row first
    image.update()
    return image


def store_colors(object_name: str, result: vertex_bake.VertexBakeResult, attribute: str = "AO"):
    """The bake as a float colour attribute on the object's mesh (replaced if it exists)."""
    ob = bpy.data.objects[object_name]
    mesh = ob.data
    expected = len(mesh.vertices) if result.domain == "POINT" else len(mesh.loops)
    if expected != result.values.size:
        raise BakeError(
            f"object {object_name!r}: its modifiers change the mesh ({result.values.size} baked "
            f"{'vertices' if result.domain == 'POINT' else 'corners'}, {expected} in the mesh); apply them, or bake to UV")
    existing = mesh.color_attributes.get(attribute)
    if existing is not None:
        mesh.color_attributes.remove(existing)
    attr = mesh.color_attributes.new(attribute, "FLOAT_COLOR", result.domain)
    v = result.values.astype(np.float32)
    attr.data.foreach_set("color", np.stack([v, v, v, np.ones_like(v)], axis=1).ravel())
    mesh.update()
    return attr


def bake_uv(names: list[str], size, samples: int = 128, distance: float | None = None, scene=None, view_layer=None,
            uv_map: str | None = None, image_name: str | None = None, progress=None, denoise: str = "off",
            denoise_iterations: int = 4, **options):
    """Bake AO of ``names`` (all into one image) and store it as a datablock;
    returns (result, image). ``denoise``: "off" or "fast" (``core.bake.uv_denoise``),
    checked before the scene is read."""
    check_denoise(denoise, denoise_iterations)
    inputs = prepare(names, scene, view_layer, uv_map, True, distance)
    options = {**RASTER_RULES, **options}
    result = uv_bake.bake_uv(inputs.scene, inputs.meshes, size, samples, inputs.distance, progress,
                             denoise=denoise, denoise_iterations=denoise_iterations, **options)
    result.report["extraction_seconds"] = inputs.extraction_seconds
    image = store_image(result, image_name or f"{names[0]}_AO")
    return result, image


def bake_vertices(name: str, samples: int = 128, distance: float | None = None, scene=None, view_layer=None,
                  domain: str = "POINT", attribute: str = "AO", progress=None, denoise: str = "off",
                  denoise_iterations: int = 4, **options):
    check_denoise(denoise, denoise_iterations)
    inputs = prepare([name], scene, view_layer, None, False, distance)
    result = vertex_bake.bake_vertices(inputs.scene, inputs.meshes[0], samples, inputs.distance, progress,
                                       domain=domain, denoise=denoise, denoise_iterations=denoise_iterations,
                                       **options)
    result.report["extraction_seconds"] = inputs.extraction_seconds
    store_colors(name, result, attribute)
    return result


# -- Cycles' AO bake, for comparison ------------------------------------------------------------


def cycles_bake(object_name: str, size: tuple[int, int], samples: int, margin: int = 0, margin_type: str = "EXTEND",
                distance: float | None = None, scene=None, seed: int = 0, uv_map: str | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Cycles' AO bake of one object into a new float image: (AO (H, W) row 0 at the
    bottom, baked mask (H, W) bool, seconds). Cycles writes alpha 1 into the texels it
    bakes; the image starts at alpha 0, so the mask is exactly what it wrote.

    The object's materials get a temporary active Image Texture node with the target
    (a temporary material when it has none); everything is removed afterwards."""
    scene = scene or bpy.context.scene
    ob = baked_objects([object_name])[0]
    w, h = size
    image = bpy.data.images.new("gilayers-cycles-bake", w, h, alpha=True, float_buffer=True)
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    added_nodes, temporary_material, filled_slots, appended = [], None, [], False
    previous = (scene.render.engine, scene.cycles.device, scene.cycles.samples, scene.cycles.seed)
    try:
        empty = [slot for slot in ob.material_slots if slot.material is None]
        if not ob.material_slots or empty:
            temporary_material = bpy.data.materials.new("gilayers-cycles-bake")
            if bpy.app.version < (5, 0, 0):
                temporary_material.use_nodes = True
            if not ob.material_slots:
                ob.data.materials.append(temporary_material)
                appended = True
            for slot in empty:
                slot.material = temporary_material
                filled_slots.append(slot)
        for mat in {slot.material for slot in ob.material_slots if slot.material is not None}:
            if bpy.app.version < (5, 0, 0):
                mat.use_nodes = True
            node = mat.node_tree.nodes.new("ShaderNodeTexImage")
            node.image = image
            mat.node_tree.nodes.active = node
            added_nodes.append((mat, node))
        if uv_map:
            ob.data.uv_layers.active = ob.data.uv_layers[uv_map]
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.seed = seed
        if scene.world is None:
            scene.world = bpy.data.worlds.new("World")
        if distance is not None:
            scene.world.light_settings.distance = distance
        scene.render.bake.margin = margin
        scene.render.bake.margin_type = margin_type
        scene.render.bake.target = "IMAGE_TEXTURES"
        view_layer = bpy.context.view_layer
        for other in view_layer.objects:
            other.select_set(False)
        ob.select_set(True)
        view_layer.objects.active = ob
        t0 = time.perf_counter()
        bpy.ops.object.bake(type="AO", margin=margin, margin_type=margin_type, use_clear=False, target="IMAGE_TEXTURES")
        seconds = time.perf_counter() - t0
        pixels = np.empty(w * h * 4, np.float32)
        image.pixels.foreach_get(pixels)
        pixels = pixels.reshape(h, w, 4)
        return pixels[..., 0].copy(), pixels[..., 3] > 0.5, seconds
    finally:
        for mat, node in added_nodes:
            mat.node_tree.nodes.remove(node)
        for slot in filled_slots:
            slot.material = None
        if appended:
            ob.data.materials.pop()
        if temporary_material is not None:
            bpy.data.materials.remove(temporary_material)
        bpy.data.images.remove(image)
        scene.render.engine, scene.cycles.device, scene.cycles.samples, scene.cycles.seed = previous
