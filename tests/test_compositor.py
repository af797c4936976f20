"""A GI Layers EXR is a multilayer image Blender's compositor reads, values intact."""

import glob

import bpy
import numpy as np

from addon.blender import scenes
from blender_compositor import compositor_tree, file_output
from addon.blender.extract import extract
from addon.core import exr
from addon.core.render import render_layers


def test_image_node_shows_layers_as_sockets_and_passes_values_through(tmp_path):
    scene = scenes.persp()
    result = render_layers(extract(scene), ["depth", "normal"])
    path = tmp_path / "layers.exr"
    exr.write_multilayer(path, exr.layer_channels(result.layers, result.specs, "ViewLayer"))

    scene = scenes.empty_file()
    tree = compositor_tree(scene)
    image_node = tree.nodes.new("CompositorNodeImage")
    image_node.image = bpy.data.images.load(str(path))
    sockets = {s.name: s.type for s in image_node.outputs if s.enabled}
    assert sockets.get("Depth") == "VALUE" and sockets.get("Normal") == "VECTOR"

    out = file_output(tree, str(tmp_path / "composited"), "Depth")
    tree.links.new(image_node.outputs["Depth"], out.inputs["Depth"])
    h, w = result.layers["depth"].shape[:2]
    scenes.set_resolution(scene, w, h)
    scenes.add_camera(scene, (0, -1, 0), (0, 0, 0))
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    bpy.ops.render.render()
    written = glob.glob(str(tmp_path / "composited" / "**" / "*.exr"), recursive=True)
    assert len(written) == 1
    channels = exr.read_channels(written[0])
    np.testing.assert_array_equal(channels["R"], result.layers["depth"][..., 0])
