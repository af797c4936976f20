"""Extraction from bpy: what Cycles would render, read without Python loops."""

import math

import bpy
import numpy as np
import pytest

from gi_layers.blender import scenes
from gi_layers.blender.extract import extract
from gi_layers.core.errors import SceneError
from gi_layers.core.render import render_layers
from gi_layers.core.scene import VISIBLE_ALL, VISIBLE_CAMERA


def test_render_settings_of_modifiers_are_used_not_viewport_ones():
    scene = scenes.empty_file()
    cube = scenes.primitive("cube", "Cube")
    sub = cube.modifiers.new("Subdivision", "SUBSURF")
    sub.levels, sub.render_levels = 0, 2
    scenes.add_camera(scene, (0, -5, 0), (0, 0, 0))
    assert extract(scene).triangle_count == 6 * 16 * 2


def test_objects_hidden_from_render_are_left_out_and_ray_visibility_is_kept():
    """Hidden from the camera an object still casts AO and shadows in Cycles, so it is
    extracted with its ray visibility; hidden from every ray or from render, it is not."""
    scene = scenes.empty_file()
    scenes.primitive("cube", "Shown")
    scenes.primitive("cube", "HiddenInRender", location=(3, 0, 0)).hide_render = True
    scenes.primitive("cube", "NotForCamera", location=(-3, 0, 0)).visible_camera = False
    no_rays = scenes.primitive("cube", "NoRays", location=(0, 3, 0))
    for flag in ("visible_camera", "visible_shadow", "visible_diffuse", "visible_glossy", "visible_transmission"):
        setattr(no_rays, flag, False)
    scenes.add_camera(scene, (0, -8, 0), (0, 0, 0))
    arrays = extract(scene)
    assert sorted(arrays.instance_names) == ["NotForCamera", "Shown"]
    visibility = dict(zip(arrays.instance_names, arrays.instance_visibility, strict=True))
    assert visibility["Shown"] == VISIBLE_ALL
    assert visibility["NotForCamera"] == VISIBLE_ALL & ~VISIBLE_CAMERA


def test_collection_and_geometry_node_instances_share_one_upload():
    scene = scenes.instances()
    arrays = extract(scene)
    assert arrays.instance_mesh.size == 1 + 20 + 12  # floor, collection instances, scattered
    cone_triangles = 32 * 2 - 2  # 32-sided cone: side triangles + a fan cap
    per_mesh = [m.triangle_count for m in arrays.meshes]
    assert len(arrays.meshes) <= 3 and cone_triangles in per_mesh
    cone = per_mesh.index(cone_triangles)
    assert np.count_nonzero(arrays.instance_mesh == cone) >= 20


def test_curves_text_and_metaballs_are_meshed():
    scene = scenes.empty_file()
    text = bpy.data.curves.new("Text", "FONT")
    text.body, text.extrude = "Hi", 0.1
    scenes.link(scene, "Text", text)
    curve = bpy.data.curves.new("Tube", "CURVE")
    curve.dimensions, curve.bevel_depth = "3D", 0.1
    spline = curve.splines.new("POLY")
    spline.points.add(2)
    spline.points.foreach_set("co", [0, 0, 0, 1, 1, 0, 0, 1, 1, 1, 0, 1])
    scenes.link(scene, "Tube", curve, location=(2, 0, 0))
    meta = bpy.data.metaballs.new("Blob")
    meta.elements.new().radius = 1.0
    scenes.link(scene, "Blob", meta, location=(-2, 0, 0))
    scenes.add_camera(scene, (0, -10, 0), (0, 0, 0))
    arrays = extract(scene)
    counts = dict(zip(arrays.instance_names, (arrays.meshes[i].triangle_count for i in arrays.instance_mesh), strict=True))
    assert set(counts) == {"Text", "Tube", "Blob"} and min(counts.values()) > 0


def test_mirrored_objects_keep_a_negative_determinant():
    scene = scenes.negative_scale()
    arrays = extract(scene)
    dets = dict(zip(arrays.instance_names, np.linalg.det(arrays.instance_to_camera[:, :3, :3]), strict=True))
    assert dets["MirroredSuzanne"] < 0 and dets["Squashed"] < 0 and dets["FlatMirrored"] < 0 and dets["Floor"] > 0


def _tiny_object_scene(origin):
    """A 1 cm cube 5 cm in front of the camera, everything shifted by ``origin``."""
    scene = scenes.empty_file()
    scenes.set_resolution(scene, 64, 64)
    scenes.primitive("cube", "Speck", size=0.01, location=origin, rotation=(0.3, 0.2, 0.1))
    cam = scenes.add_camera(scene, (origin[0], origin[1] - 0.0625, origin[2]), origin, lens=50)
    cam.data.clip_start = 0.001
    return scene


def test_a_centimetre_object_100_km_out_renders_as_at_the_origin():
    # Positions chosen exactly representable in Blender's float32 storage, so the only
    # error left is the renderer's: GI Layers subtracts in float64, Cycles would not.
    at_origin = render_layers(extract(_tiny_object_scene((0.0, 0.0, 0.0))), ["depth", "normal"]).layers
    far_out = render_layers(extract(_tiny_object_scene((1.0e5, 0.0, 0.0))), ["depth", "normal"]).layers
    covered = at_origin["depth"][..., 0] < 1e9
    assert covered.sum() > 150
    assert np.array_equal(covered, far_out["depth"][..., 0] < 1e9)
    np.testing.assert_allclose(far_out["depth"], at_origin["depth"], rtol=1e-5)
    assert np.abs(far_out["normal"] - at_origin["normal"]).max() < 1e-4


def test_a_panoramic_camera_is_refused_clearly():
    scene = scenes.persp()
    scene.camera.data.type = "PANO"
    with pytest.raises(SceneError, match="panoramic"):
        extract(scene)


def test_no_camera_is_refused_clearly():
    scene = scenes.empty_file()
    scenes.primitive("cube", "Cube")
    with pytest.raises(SceneError, match="no active camera"):
        extract(scene)


def test_nan_vertex_positions_are_refused_naming_the_object():
    scene = scenes.empty_file()
    cube = scenes.primitive("cube", "Broken")
    co = np.zeros(len(cube.data.vertices) * 3, dtype=np.float32)
    cube.data.vertices.foreach_get("co", co)
    co[4] = np.nan
    cube.data.vertices.foreach_set("co", co)
    cube.data.update()
    scenes.add_camera(scene, (0, -5, 0), (0, 0, 0))
    with pytest.raises(SceneError, match="'Broken'.*NaN"):
        extract(scene)


def test_camera_settings_reach_the_core_camera():
    scene = scenes.ortho_shift()
    cam = extract(scene).camera
    assert cam.projection == "ORTHO" and cam.ortho_scale == pytest.approx(4.0)
    assert cam.shift_x == pytest.approx(0.12) and cam.sensor_fit == "VERTICAL"
    assert cam.pixel_aspect == (1.0, 1.25) and cam.resolution == (90, 140)
    persp = extract(scenes.persp()).camera
    assert persp.resolution == (120, 78)  # 200x130 at 60 %
    assert math.isclose(persp.lens_mm, 35.0)


@pytest.mark.parametrize("triangulate", [True, False])
def test_triangles_are_blenders_loop_triangles(triangulate):
    # All-triangle meshes take a shortcut (their corners are their triangulation);
    # both paths must give exactly Blender's loop triangles, in Blender's order.
    scene = scenes.empty_file()
    ob = scenes.primitive("monkey", "Suzanne", smooth=True)
    if triangulate:
        ob.modifiers.new("Triangulate", "TRIANGULATE")
    scenes.add_camera(scene, (0, -5, 0), (0, 0, 0))
    arrays = extract(scene)
    evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    expected = np.empty(len(evaluated.loop_triangles) * 3, dtype=np.int32)
    evaluated.loop_triangles.foreach_get("loops", expected)
    assert (len(evaluated.loops) == 3 * len(evaluated.polygons)) == triangulate
    np.testing.assert_array_equal(arrays.meshes[0].triangles.ravel(), expected)


# -- base colour images ------------------------------------------------------------------

def _image(name, width, height, seed=0, float_buffer=False, colorspace="sRGB"):
    pixels = np.random.default_rng(seed).uniform(0, 1, (height, width, 4)).astype(np.float32)
    pixels[..., 3] = 1.0
    image = bpy.data.images.new(name, width, height, float_buffer=float_buffer, alpha=False)
    image.colorspace_settings.name = colorspace
    image.pixels.foreach_set(pixels.reshape(-1))
    image.pack()
    return image, pixels[..., :3]


def _textured_plane(image_args, shader="ShaderNodeBsdfPrincipled", vector=None, **inputs):
    """A plane under a camera whose material's base colour is an Image Texture node of
    ``_image(*image_args)``; ``vector(tree, texture)`` may link the texture's vector.
    Returns the scene, the plane and the image's pixels."""
    scene = scenes.empty_file()
    image, pixels = _image(*image_args)
    plane = scenes.primitive("plane", "Plane", size=2.0)
    scenes.add_camera(scene, (0, 0, 5), (0, 0, 0))
    material = bpy.data.materials.new("Textured")
    material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    bsdf, out, texture = (tree.nodes.new(kind) for kind in (shader, "ShaderNodeOutputMaterial", "ShaderNodeTexImage"))
    texture.image = image
    for key, value in inputs.items():
        setattr(texture, key, value) if hasattr(texture, key) else setattr(bsdf.inputs[key], "default_value", value)
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color" if "Principled" in shader else "Color"])
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    if vector is not None:
        vector(tree, texture)
    plane.data.materials.append(material)
    return scene, plane, pixels


def _uvs_by_corner(plane, name):
    mesh = plane.data
    uvs = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers[name].uv.foreach_get("vector", uvs)
    return uvs.reshape(-1, 2)


def test_a_base_colour_image_is_read_with_its_uvs_pixels_and_colour_space():
    scene, plane, pixels = _textured_plane(("Noise", 5, 3), Metallic=0.25, interpolation="Closest", extension="EXTEND")
    arrays = extract(scene)
    # A Principled BSDF's specular layer is read approximately; its image is not.
    assert not [r for r in arrays.notes.get("approximate_materials", {}) if "image" in r or "unlinked" in r]
    (read,) = arrays.images
    # Byte values as Blender stores them (still sRGB-encoded), row 0 at the bottom.
    assert read.srgb and read.pixels.shape == (3, 5, 3) and (read.interpolation, read.extension) == ("Closest", "EXTEND")
    np.testing.assert_allclose(read.pixels, np.round(pixels * 255) / 255, atol=1e-6)
    assert arrays.instance_shading.image.tolist() == [0]
    np.testing.assert_allclose(arrays.instance_shading.image_weight, [0.75])
    mesh = arrays.meshes[0]
    np.testing.assert_array_equal(mesh.corner_uvs, _uvs_by_corner(plane, plane.data.uv_layers[0].name))


@pytest.mark.parametrize("float_buffer, colorspace", [(False, "Non-Color"), (True, "Linear Rec.709")])
def test_linear_and_float_images_are_read_as_they_are(float_buffer, colorspace):
    scene, _, pixels = _textured_plane(("Data", 4, 4, 0, float_buffer, colorspace), shader="ShaderNodeBsdfDiffuse")
    arrays = extract(scene)
    (read,) = arrays.images
    assert not read.srgb and "approximate_materials" not in arrays.notes
    np.testing.assert_allclose(read.pixels, pixels if float_buffer else np.round(pixels * 255) / 255, atol=1e-6)
    assert arrays.instance_shading.image_weight.tolist() == [1.0]


def test_a_uv_map_node_picks_its_uv_map():
    def named(tree, texture):
        node = tree.nodes.new("ShaderNodeUVMap")
        node.uv_map = "Second"
        tree.links.new(node.outputs["UV"], texture.inputs["Vector"])

    scene, plane, _ = _textured_plane(("Noise", 4, 4), vector=named)
    second = plane.data.uv_layers.new(name="Second")
    uvs = np.random.default_rng(3).uniform(-2, 2, (len(plane.data.loops), 2)).astype(np.float32)
    second.uv.foreach_set("vector", uvs.reshape(-1))
    arrays = extract(scene)
    np.testing.assert_array_equal(arrays.meshes[0].corner_uvs, uvs)
    assert not [r for r in arrays.notes.get("approximate_materials", {}) if "image" in r or "unlinked" in r]


def test_mapped_coordinates_and_other_interpolations_are_reported_as_approximate():
    def mapped(tree, texture):
        mapping = tree.nodes.new("ShaderNodeMapping")
        tree.links.new(mapping.outputs["Vector"], texture.inputs["Vector"])

    scene, _, _ = _textured_plane(("Noise", 4, 4), vector=mapped)
    arrays = extract(scene)
    assert arrays.images == [] and arrays.meshes[0].corner_uvs is None
    reasons = arrays.notes["approximate_materials"]
    assert any("not a UV map" in r for r in reasons) and reasons[next(r for r in reasons if "not a UV map" in r)] == [
        "Plane"]
    # One note per cause: the coordinates, not the generic one for a texture-driven colour too.
    assert not [r for r in reasons if "from a texture" in r]
    scene, _, _ = _textured_plane(("Noise", 4, 4), shader="ShaderNodeBsdfDiffuse", projection="BOX")
    reasons = extract(scene).notes["approximate_materials"]
    assert list(reasons) == ["image texture with box projection: read as the unlinked colour"]
    scene, _, _ = _textured_plane(("Noise", 4, 4), shader="ShaderNodeBsdfDiffuse", interpolation="Cubic",
                                  extension="MIRROR")
    arrays = extract(scene)
    assert len(arrays.images) == 1 and (arrays.images[0].interpolation, arrays.images[0].extension) == (
        "Linear", "MIRROR")
    assert set(arrays.notes["approximate_materials"]) == {"image texture interpolation Cubic: read as Linear"}


def test_a_scene_without_images_reads_no_uvs():
    scene = scenes.empty_file()
    scenes.primitive("plane", "Plane")
    scenes.add_camera(scene, (0, 0, 5), (0, 0, 0))
    arrays = extract(scene)
    assert arrays.images == [] and arrays.meshes[0].corner_uvs is None


def _link(ob, material):
    """Give ``ob`` ``material`` in an object-linked slot: objects sharing one mesh can then
    differ in material."""
    ob.material_slots[0].link = "OBJECT"
    ob.material_slots[0].material = material


def test_objects_sharing_a_mesh_read_the_uv_map_their_own_material_asks():
    """One mesh, three objects: the mesh's material reads the default UV map, one object's
    own material reads a second map, another's reads no image. Each is read at its UVs."""
    scene, plane, _ = _textured_plane(("Noise", 4, 4))
    second = plane.data.uv_layers.new(name="Second")
    uvs = np.random.default_rng(4).uniform(-2, 2, (len(plane.data.loops), 2)).astype(np.float32)
    second.uv.foreach_set("vector", uvs.reshape(-1))
    textured = plane.data.materials[0]
    on_second = textured.copy()
    node = on_second.node_tree.nodes.new("ShaderNodeUVMap")
    node.uv_map = "Second"
    image_node = next(n for n in on_second.node_tree.nodes if n.type == "TEX_IMAGE")
    on_second.node_tree.links.new(node.outputs["UV"], image_node.inputs["Vector"])
    plain = bpy.data.materials.new("Plain")
    for name, material, x in (("Twin", on_second, 3.0), ("Untextured", plain, -3.0)):
        ob = bpy.data.objects.new(name, plane.data)
        scene.collection.objects.link(ob)
        ob.location.x = x
        _link(ob, material)
    arrays = extract(scene)
    default_uvs = _uvs_by_corner(plane, plane.data.uv_layers[0].name)
    by_name = dict(zip(arrays.instance_names, range(len(arrays.instance_names)), strict=True))
    mesh_of = {name: arrays.meshes[arrays.instance_mesh[i]] for name, i in by_name.items()}
    np.testing.assert_array_equal(mesh_of["Plane"].corner_uvs, default_uvs)
    np.testing.assert_array_equal(mesh_of["Twin"].corner_uvs, uvs)
    assert mesh_of["Untextured"].corner_uvs is None
    images = arrays.instance_shading.image
    assert images[by_name["Plane"]] >= 0 and images[by_name["Twin"]] >= 0 and images[by_name["Untextured"]] == -1
    render_layers(arrays, ["diffuse_color"], {"diffuse.samples": 1})  # every textured instance has UVs


def test_every_object_reading_an_image_gets_its_notes():
    """The image is read once; what it reads approximately is told of each object."""
    scene, plane, _ = _textured_plane(("Tiles", 4, 4), shader="ShaderNodeBsdfDiffuse", interpolation="Smart")
    image = bpy.data.images["Tiles"]
    pixels = np.ones(4 * 4 * 4, np.float32)
    pixels[3::4] = 0.5
    image.alpha_mode = "STRAIGHT"
    image.pixels.foreach_set(pixels)
    image.pack()
    twin = bpy.data.objects.new("Twin", plane.data)
    scene.collection.objects.link(twin)
    twin.location.x = 3.0
    arrays = extract(scene)
    assert len(arrays.images) == 1
    reasons = arrays.notes["approximate_materials"]
    for reason in ("image texture interpolation Smart: read as Linear",
                   "base colour image with alpha below 1: its colour is read without the alpha"):
        assert sorted(reasons[reason]) == ["Plane", "Twin"], (reason, reasons)


def test_udim_tiles_are_read_as_their_first_tile_and_said_so():
    scene, plane, _ = _textured_plane(("Noise", 4, 4), shader="ShaderNodeBsdfDiffuse")
    tiled = bpy.data.images.new("UDIM", 4, 4, tiled=True)
    tiled.tiles.new(tile_number=1002)
    next(n for n in plane.data.materials[0].node_tree.nodes if n.type == "TEX_IMAGE").image = tiled
    arrays = extract(scene)
    assert len(arrays.images) == 1
    assert arrays.notes["approximate_materials"] == {
        "base colour image with UDIM tiles: the first tile is read at every UV": ["Plane"]}
