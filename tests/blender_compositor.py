"""Compositor set-up shared by the tests that composite in bpy, for both compositor APIs
(Blender 4.5: ``scene.node_tree``; 5.x: ``scene.compositing_node_group`` and File Output
items). The Viewer node never runs in the background, so composited values are checked
through a File Output node's EXR."""

import os

import bpy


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
