"""A GI Layers EXR is a multilayer image Blender's compositor reads, values intact."""


import bpy
import numpy as np

from gi_layers.blender import scenes
from blender_compositor import composite_image_socket
from gi_layers.blender.extract import extract
from gi_layers.core import output_files
from gi_layers.core.render import render_layers


def test_image_node_shows_layers_as_sockets_and_passes_values_through(tmp_path):
    scene = scenes.persp()
    result = render_layers(extract(scene), ["depth", "normal"])
    path = tmp_path / "layers.exr"
    output_files.write_multilayer(path, output_files.layer_channels(result.layers, result.specs, "ViewLayer"))

    scene = scenes.empty_file()
    h, w = result.layers["depth"].shape[:2]
    image_node, written = composite_image_socket(scene, bpy.data.images.load(str(path)), "Depth",
                                                 tmp_path / "composited", (w, h))
    sockets = {s.name: s.type for s in image_node.outputs if s.enabled}
    assert sockets.get("Depth") == "VALUE" and sockets.get("Normal") == "VECTOR"
    channels = output_files.read_channels(written)
    np.testing.assert_array_equal(channels["R"], result.layers["depth"][..., 0])
