"""The Blender side of the extension: settings, panel, operators, render integration,
compositor node and scripting API, through bpy (both Blender versions)."""

import json

import bpy
import numpy as np
import pytest

import gi_layers
import render_mode_scene
from gi_layers.blender import api, extract, oidn, properties, reference, render_integration, scenes, ui
from gi_layers.core import output_files
from gi_layers.core.errors import GILayersError
from gi_layers.core.params import validate
from gi_layers.core.passes import GRAPH
from blender_compositor import file_output
from depth_match import assert_same_depth


@pytest.fixture
def registered():
    gi_layers.register()
    yield
    gi_layers.unregister()


def _scene(tmp_path, frames=(1, 3)):
    """A box on a floor, the camera moving between the frames; folder in tmp_path."""
    scene = scenes.empty_file()
    scenes.primitive("plane", "Floor", size=6)
    box = scenes.primitive("cube", "Box", size=1)
    box.location.z = 0.5
    camera = scenes.add_camera(scene, (3, -4, 3), (0, 0, 0.3))
    for frame, x in zip(frames, (3, -3), strict=True):
        camera.location.x = x
        camera.rotation_euler = scenes._look_rotation(np.subtract((0, 0, 0.3), camera.location))
        camera.keyframe_insert("location", frame=frame)
        camera.keyframe_insert("rotation_euler", frame=frame)
    scene.frame_start, scene.frame_end = frames
    scene.frame_set(frames[0])
    scenes.set_resolution(scene, 40, 30)
    settings = bpy.context.view_layer.gi_layers
    settings.output_directory = str(tmp_path / "gi")
    settings.preset = "LOW"
    return scene, settings


def test_register_unregister_leaves_nothing_and_registers_again():
    events = ("render_pre", "render_complete", "render_cancel")
    counts = {e: len(getattr(bpy.app.handlers, e)) for e in events}
    for _ in range(2):
        gi_layers.register()
        assert hasattr(bpy.types.ViewLayer, "gi_layers")
        assert ui.VIEWLAYER_PT_gi_layers.is_registered and hasattr(bpy.ops.gi_layers, "render")
        assert {e: len(getattr(bpy.app.handlers, e)) for e in events} == {e: n + 1 for e, n in counts.items()}
        gi_layers.unregister()
        assert not hasattr(bpy.types.ViewLayer, "gi_layers")
        assert not ui.VIEWLAYER_PT_gi_layers.is_registered
        assert {e: len(getattr(bpy.app.handlers, e)) for e in events} == counts


def test_settings_offer_every_layer_have_tooltips_and_are_saved(registered, tmp_path):
    scenes.empty_file()
    settings = bpy.context.view_layer.gi_layers
    rna = settings.bl_rna.properties
    ao_layers = {n for n in GRAPH.layer_specs if n.startswith("ao_")} | {"ao"}  # "ao": Auto
    assert {item.identifier for item in rna["ao_method"].enum_items} == ao_layers
    assert rna["ao_method"].enum_items[0].identifier == "ao" and rna["ao_method"].enum_items[0].name == "Auto"
    offered = set(GRAPH.layer_specs) - ao_layers
    assert {p[len("layer_"):] for p in rna.keys() if p.startswith("layer_")} == offered - {"color_darkened"}
    assert all(rna[p].description for p in rna.keys() if p not in ("rna_type", "name"))
    settings.enabled, settings.ao_method, settings.preset = True, "ao_ssao", "HIGH"
    settings.layer_depth, settings.use_world_distance, settings.ao_distance = True, False, 0.25
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    scenes.empty_file()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    loaded = bpy.context.view_layer.gi_layers
    assert (loaded.enabled, loaded.ao_method, loaded.preset, loaded.layer_depth) == (True, "ao_ssao", "HIGH", True)
    assert loaded.ao_distance == pytest.approx(0.25) and not loaded.use_world_distance


def test_settings_become_the_cores_checked_settings(registered):
    scenes.empty_file()
    settings = bpy.context.view_layer.gi_layers
    assert properties.request(settings) == (["ao_gtao"], {"preset": "medium"})
    settings.use_custom_samples, settings.samples = True, 5
    settings.use_custom_blur, settings.blur_radius = True, 0
    settings.resolution, settings.layer_depth = "0.25", True
    settings.ao_method = "ao_hbao"
    names, values = properties.request(settings)
    assert names == ["ao_hbao", "depth"]
    assert values == {"preset": "medium", "ao_hbao.directions": 5, "ao_hbao.blur_radius": 0, "ao_hbao.resolution": 0.25}
    assert validate(values, GRAPH.passes) == values
    settings.ao_method, settings.denoise, settings.layer_shadow_rt = "ao_rt", "QUALITY", True
    names, values = properties.request(settings)
    assert names == ["ao_rt", "depth", "shadow_rt"]
    assert values["ao_rt.denoise"] == values["shadow_rt.denoise"] == "quality"
    assert "ao_hbao.denoise" not in values
    settings.use_ao, settings.layer_depth, settings.layer_shadow_rt = False, False, False
    with pytest.raises(GILayersError, match="no layers selected"):
        properties.request(settings)


class _Recorder:
    """A UILayout stand-in that records ``prop``/``operator`` calls of a draw."""

    def __init__(self, log):
        self.log = log

    def prop(self, data, name, **kwargs):
        self.log.append(("prop", name))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))

    def label(self, **kwargs):
        self.log.append(("label", kwargs.get("text")))

    def column(self, **kwargs):
        return self

    row = column

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)


def test_panel_draws_every_setting_and_the_buttons(registered):
    scene = scenes.empty_file()
    settings = bpy.context.view_layer.gi_layers
    settings.use_world_distance = False
    log = []
    ui.draw_settings(_Recorder(log), settings, scene)
    drawn = {name for kind, name in log if kind == "prop"}
    wanted = {p.identifier for p in settings.bl_rna.properties} - {"rna_type", "name", "enabled"}
    assert drawn == wanted  # "enabled" is the panel header's checkbox
    assert [n for kind, n in log if kind == "operator"] == [
        "gi_layers.render", "gi_layers.add_compositor_node", "gi_layers.multiply_ao"]
    settings.use_world_distance = True
    log.clear()
    ui.draw_settings(_Recorder(log), settings, scene)
    assert ("prop", "distance") in log and ("prop", "ao_distance") not in log  # the world's, shown


def test_api_renders_a_frame_range_into_exrs_with_reports(registered, tmp_path):
    scene, settings = _scene(tmp_path)
    settings.layer_depth = True
    reports = api.render_frames(frames=range(1, 4), directory=tmp_path / "out")
    assert [r["frame"] for r in reports] == [1, 2, 3] and scene.frame_current == 1
    depths = []
    for frame in (1, 2, 3):
        path = tmp_path / "out" / f"Scene_ViewLayer_{frame:04d}.exr"
        report = json.loads(path.with_suffix(".json").read_text())
        assert report["frame"] == frame and report["evaluation"] == "render"
        channels = output_files.read_channels(path)
        assert sorted(channels) == ["ViewLayer.AO_GTAO.V", "ViewLayer.Depth.Z"]
        depths.append(channels["ViewLayer.Depth.Z"])
    assert not np.array_equal(depths[0], depths[2])  # the camera moved: each frame evaluated
    with pytest.raises(GILayersError, match="unknown layer"):
        api.render_frames(layers=["ao_nope"], directory=tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    with pytest.raises(api.Cancelled):
        api.render_frames(frames=[1, 2], directory=tmp_path / "c", should_cancel=lambda: True)


def test_render_operator_from_a_script(registered, tmp_path):
    _scene(tmp_path)
    assert bpy.ops.gi_layers.render(frame_start=2, frame_end=3, directory=str(tmp_path / "op")) == {"FINISHED"}
    assert sorted(p.name for p in (tmp_path / "op").iterdir()) == [
        "Scene_ViewLayer_0002.exr", "Scene_ViewLayer_0002.json", "Scene_ViewLayer_0003.exr", "Scene_ViewLayer_0003.json"]
    with pytest.raises(RuntimeError, match="before frame_start"):
        bpy.ops.gi_layers.render(frame_start=3, frame_end=2)


def _written(directory, frame=None):
    """The one EXR a File Output node wrote (of ``frame``, in an animation)."""
    (path,) = [p for p in directory.rglob("*.exr") if frame is None or p.stem.endswith(f"{frame:04d}")]
    return output_files.read_channels(path)


def test_every_rendered_frame_feeds_its_layers_to_the_compositor_node(registered, tmp_path):
    scene, settings = _scene(tmp_path)
    settings.enabled, settings.layer_normal = True, True
    assert scene.render.use_lock_interface  # turned on with the setting
    assert bpy.ops.gi_layers.add_compositor_node() == {"FINISHED"}
    tree = render_integration.compositor_tree(scene)
    (node,) = [n for n in tree.nodes if n.bl_idname == "CompositorNodeGroup"]
    assert [s.name for s in node.outputs] == ["AO", "AO_GTAO", "Normal"]
    assert [s.type for s in node.outputs] == ["VALUE", "VALUE", "VECTOR"]
    out = file_output(tree, tmp_path / "comp", "AO")
    tree.links.new(node.outputs["AO"], out.inputs["AO"])
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.render.filepath = str(tmp_path / "render" / "f_")
    bpy.ops.render.render(animation=True)
    first = None
    for frame in (1, 2, 3):
        layers = output_files.read_channels(tmp_path / "gi" / f"Scene_ViewLayer_{frame:04d}.exr")
        report = json.loads((tmp_path / "gi" / f"Scene_ViewLayer_{frame:04d}.json").read_text())
        assert report["evaluation"] == "render" and report["frame"] == frame
        composited = _written(tmp_path / "comp", frame)
        np.testing.assert_array_equal(composited["R"], layers["ViewLayer.AO_GTAO.V"])
        first = layers["ViewLayer.AO_GTAO.V"] if first is None else first
    assert not np.array_equal(first, layers["ViewLayer.AO_GTAO.V"])  # frame 3 is not frame 1 again


def test_multiply_ao_composites_image_times_ao(registered, tmp_path):
    scene, settings = _scene(tmp_path)
    settings.enabled = True
    scene.render.engine = "CYCLES"
    scene.cycles.samples, scene.cycles.use_denoising = 1, False
    scene.render.film_transparent = True
    assert bpy.ops.gi_layers.multiply_ao() == {"FINISHED"}
    tree = render_integration.compositor_tree(scene)
    (layers,) = [n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers"]
    image_out = file_output(tree, tmp_path / "image", "Image")
    tree.links.new(layers.outputs["Image"], image_out.inputs["Image"])
    image_settings = scene.render.image_settings
    if hasattr(image_settings, "media_type"):
        image_settings.media_type = "IMAGE"
    image_settings.file_format, image_settings.color_depth = "OPEN_EXR", "32"
    scene.render.filepath = str(tmp_path / "render" / "still")
    scene.frame_set(2)
    bpy.ops.render.render(write_still=True)
    composited = output_files.read_channels(tmp_path / "render" / "still.exr")
    rendered = _written(tmp_path / "image")
    ao = output_files.read_channels(tmp_path / "gi" / "Scene_ViewLayer_0002.exr")["ViewLayer.AO_GTAO.V"]
    alpha = rendered["A"]
    assert (alpha == 1).mean() > 0.3 and ao[alpha == 1].min() < 0.9  # the box occludes the floor
    for c in "RGB":  # mix(image, image * AO, alpha)
        np.testing.assert_allclose(composited[c], rendered[c] * (1 - alpha + alpha * ao), rtol=1e-5, atol=1e-6)


def _render_depths(scene, tmp_path):
    """F12 with GI Layers' depth enabled: (ours, Cycles' Depth pass) of that render."""
    view_layer = scene.view_layers[0]
    settings = view_layer.gi_layers
    settings.enabled, settings.use_ao, settings.layer_depth = True, False, True
    settings.output_directory = str(tmp_path / "gi")
    reference.configure_cycles(scene, view_layer, samples=1, ao_distance=None)
    scene.render.filepath = str(tmp_path / "cycles.exr")
    bpy.ops.render.render(write_still=True)
    theirs = output_files.read_channels(tmp_path / "cycles.exr")[f"{view_layer.name}.Depth.Z"][..., None]
    path = tmp_path / "gi" / f"Scene_ViewLayer_{scene.frame_current:04d}.exr"
    ours = output_files.read_channels(path)[f"{view_layer.name}.Depth.Z"][..., None]
    return ours, theirs


def test_a_renders_layers_are_of_the_geometry_blender_renders(registered, tmp_path):
    # Render levels, render visibility, particle render amounts and Is Viewport all
    # differ from the viewport here (render_mode_scene): the depth GI Layers hands to
    # the compositor during an F12 render must be Cycles' Depth pass of that render.
    scene = render_mode_scene.build(scenes.empty_file())
    assert_same_depth(*_render_depths(scene, tmp_path))
    report = json.loads((tmp_path / "gi" / "Scene_ViewLayer_0001.json").read_text())
    rendered = 2 + 768 + 12 + 12 + 2 + 12 * (render_mode_scene.PARTICLES + 1)  # RenderHidden left out
    assert report["evaluation"] == "render" and report["scene"]["triangles"] == rendered, report["scene"]
    assert [s.name for s in bpy.data.scenes] == ["Scene"] and scene.render.engine == "CYCLES"


def test_a_renders_layers_show_rigid_bodies_where_the_simulation_has_them(registered, tmp_path):
    scene, _ = _scene(tmp_path)
    box = bpy.data.objects["Box"]
    box.location.z, box.rotation_euler = 2.5, (0.4, 0.3, 0.0)
    for ob, kind in ((box, "ACTIVE"), (bpy.data.objects["Floor"], "PASSIVE")):
        bpy.context.view_layer.objects.active = ob
        bpy.ops.rigidbody.object_add(type=kind)
    for frame in range(1, 25):  # played as a user would, filling the simulation's cache
        scene.frame_set(frame)
    ours, theirs = _render_depths(scene, tmp_path)
    assert_same_depth(ours, theirs)
    assert abs(box.evaluated_get(bpy.context.evaluated_depsgraph_get()).matrix_world.translation.z - 2.5) > 0.5


def test_each_rendered_frame_is_evaluated_once_for_all_view_layers(registered, tmp_path, monkeypatch):
    scene, settings = _scene(tmp_path)
    settings.enabled = True
    second = scene.view_layers.new("Second")
    second.gi_layers.enabled, second.gi_layers.preset = True, "LOW"
    second.gi_layers.output_directory = str(tmp_path / "gi")
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.render.filepath = str(tmp_path / "render" / "f_")
    evaluated = []
    original = extract.evaluate

    def counted(scene, requests, inside_render=False):
        evaluated.append((scene.frame_current, sorted(r.view_layer for r in requests)))
        original(scene, requests, inside_render)

    monkeypatch.setattr(extract, "evaluate", counted)
    bpy.ops.render.render(animation=True)
    assert evaluated == [(f, ["Second", "ViewLayer"]) for f in (1, 2, 3)]
    for frame in (1, 2, 3):
        for name in ("ViewLayer", "Second"):
            assert json.loads((tmp_path / "gi" / f"Scene_{name}_{frame:04d}.json").read_text())["frame"] == frame


def test_an_evaluation_copy_is_never_saved_and_goes_when_the_render_ends(registered, tmp_path):
    # A copy made inside a render stays until the render ends (removing it earlier
    # crashes Blender); a file saved meanwhile must not hold it.
    scene, _ = _scene(tmp_path)
    request = extract._Request(view_layer=scene.view_layers[0].name)
    extract.evaluate(scene, [request], inside_render=True)
    assert request.result is not None and len(bpy.data.scenes) == 2
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved.blend"), copy=True)
    with bpy.data.libraries.load(str(tmp_path / "saved.blend")) as (data_from, _):
        assert data_from.scenes == ["Scene"]
    render_integration.render_end(scene)
    assert [s.name for s in bpy.data.scenes] == ["Scene"]


def test_an_animation_render_denoises_its_layers_with_open_image_denoise(registered, tmp_path):
    """Render Animation with the RT method and the Quality denoiser: each frame's layer is
    denoised by OIDN inside the render (the library called directly, which makes no
    datablock; the node fallback's may not be removed then, tests/test_oidn.py) and
    nothing of it is left once the render ends."""
    scene, settings = _scene(tmp_path)
    settings.enabled, settings.ao_method, settings.denoise = True, "ao_rt", "QUALITY"
    settings.use_custom_samples, settings.samples = True, 2
    scene.frame_end = 2
    scene.render.use_sequencer = False  # the set-up in which a removal mid-render crashes Blender 5.3
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.render.filepath = str(tmp_path / "render" / "f_")
    bpy.ops.render.render(animation=True)
    for frame in (1, 2):
        report = json.loads((tmp_path / "gi" / f"Scene_ViewLayer_{frame:04d}.json").read_text())
        assert report["scene"]["denoise"]["ao_rt"]["mode"] == "quality", report.get("error")
        assert report["scene"]["denoise"]["ao_rt"]["via"] == "library"  # OIDN called directly, in the render
        ao = output_files.read_channels(tmp_path / "gi" / f"Scene_ViewLayer_{frame:04d}.exr")["ViewLayer.AO_RT.V"]
        covered = ao > 0
        assert covered.any() and np.isfinite(ao).all()
        # 2 raw rays per pixel give 0, 0.5 or 1 (and cosine-free weights of the same); OIDN's
        # output is spread between them
        assert len(np.unique(np.round(ao[covered], 3))) > 50
    assert [s.name for s in bpy.data.scenes] == ["Scene"]
    assert not [b.name for c in (bpy.data.images, bpy.data.node_groups) for b in c if oidn.MARK in b]
