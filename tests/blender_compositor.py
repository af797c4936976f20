"""Compositor set-up shared by the tests that composite in bpy, for both compositor APIs
(Blender 4.5: ``scene.node_tree``; 5.x: ``scene.compositing_node_group`` and File Output
items). The Viewer node never runs in the background, so composited values are checked
through a File Output node's EXR."""

import glob
import os

import bpy

from gi_layers.blender import scenes


def compositor_tree(scene):
    if hasattr(scene, "compositing_node_group"):  # Blender 5.x
        tree = bpy.data.node_groups.new("Compositor", "CompositorNodeTree")
        scene.compositing_node_group = tree
        return tree
    scene.use_nodes = True  # Blender 4.5
    return scene.node_tree


def file_output(tree, directory, socket_name):
    """A File Output node writing 32-bit float EXRs of one input ``socket_name`` into ``directory``."""
    node = tree.nodes.new("CompositorNodeOutputFile")
    if hasattr(node.format, "media_type"):
        node.format.media_type = "IMAGE"
    node.format.file_format, node.format.color_depth = "OPEN_EXR", "32"
    if hasattr(node, "file_output_items"):  # Blender 5.x
        node.directory, node.file_name = str(directory), "out_"
        node.file_output_items.new("FLOAT", socket_name)
    else:
        node.base_path = os.path.join(str(directory), "out_")
        node.file_slots.new(socket_name)
    return node


def composite_image_socket(scene, image, socket_name, directory, size):
    """Render ``scene`` (empty but for a camera made here) through a compositor that
    sends ``image``'s ``socket_name`` output to a File Output node; returns (the Image
    node, the one EXR written)."""
    tree = compositor_tree(scene)
    node = tree.nodes.new("CompositorNodeImage")
    node.image = image
    out = file_output(tree, directory, socket_name)
    tree.links.new(node.outputs[socket_name], out.inputs[socket_name])
    scenes.set_resolution(scene, *size)
    scenes.add_camera(scene, (0, -1, 0), (0, 0, 0))
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    bpy.ops.render.render()
    written = glob.glob(os.path.join(str(directory), "**", "*.exr"), recursive=True)
    assert len(written) == 1, written
    return node, written[0]
