"""Every render computes the layers of its frame and hands them to its compositor.

How it works, and why:

- A ``render_pre`` handler runs before each frame of every render (F12, animation,
  ``blender -b -f N`` / ``-a``), after Blender has moved the scene to the frame and
  before the compositor runs. For each view layer with GI Layers enabled it evaluates
  the scene at that frame, renders the layers and writes the frame's multilayer EXR.
- Inside a render Blender refuses a second render (``extract``'s way of getting a
  render-mode depsgraph), so the frame is evaluated through the view layer's own
  depsgraph after ``scene.frame_set``: animated objects, cameras and deformations are
  per frame, but modifiers evaluate at their viewport settings and objects follow
  viewport visibility. The report says ``"evaluation": "viewport"``. Scripts that need
  render-mode evaluation render the layers outside a render first (``api``).
- The compositor gets the layers through a node group "GI Layers <view layer>" (an
  Image node reading the frame's EXR, its sockets wired to the group's outputs: ``AO``
  for the chosen method and one per layer by its EXR pass name). The handler points
  the Image at the new frame's file and reloads it: the compositor reads an Image
  node's file when it executes, after ``render_pre`` (measured in 4.5 and 5.x).

Blender calls render handlers from its render thread when rendering from the UI;
enabling the setting turns on ``render.use_lock_interface``, Blender's own guard for
handlers that change data while rendering.
"""

from __future__ import annotations

import sys
import time

import bpy
from bpy.app.handlers import persistent

from ..core.errors import GILayersError
from . import api, properties
from .extract import ExtractionEngine, arrays_from_depsgraph

GROUP_PREFIX = "GI Layers"
AO_SOCKET = "AO"
SOCKET_TYPES = {1: "NodeSocketFloat", 3: "NodeSocketVector", 4: "NodeSocketColor"}


def group_name(view_layer) -> str:
    return f"{GROUP_PREFIX} {view_layer.name}"


def enabled_view_layers(scene):
    return [vl for vl in scene.view_layers if vl.use and vl.gi_layers.enabled]


def compute_in_render(scene, view_layer, frame: int) -> dict:
    """The layers of ``frame`` during a render; the scene is already at the frame."""
    names, settings = properties.request(view_layer.gi_layers)
    folder = api.output_directory(scene, view_layer)
    folder.mkdir(parents=True, exist_ok=True)
    depsgraph = view_layer.depsgraph
    t0 = time.perf_counter()
    arrays = arrays_from_depsgraph(depsgraph, view_layer.name)
    report = api.write_frame(arrays, names, settings, api.frame_path(folder, scene, view_layer, frame), scene,
                             view_layer, frame, time.perf_counter() - t0, "viewport")
    update_group(view_layer, report)
    return report


@persistent
def render_pre(scene, _depsgraph=None) -> None:
    """Before each rendered frame: the layers of every enabled view layer, written and
    handed to the compositor.

    Blender cannot be told from a handler to stop a render. On failure the error is
    printed and the node's image is pointed at the frame's (unwritten) file, so the
    composite shows a missing image instead of silently reusing the previous frame's.
    """
    if scene.render.engine == ExtractionEngine.bl_idname:
        return  # extract()'s own evaluation render, not a user's render
    layers = enabled_view_layers(scene)
    if not layers:
        return
    for view_layer in layers:
        view_layer.depsgraph  # exists, so frame_set evaluates it at the frame
    # Blender set the frame without evaluating the view layers' depsgraphs at it.
    scene.frame_set(scene.frame_current, subframe=scene.frame_subframe)
    frame = scene.frame_current
    for view_layer in layers:
        t0 = time.perf_counter()
        try:
            report = compute_in_render(scene, view_layer, frame)
        except BaseException as exc:
            _point_at_missing(scene, view_layer, frame)
            print(f"GI Layers: error: view layer {view_layer.name!r}, frame {frame}: {exc}", file=sys.stderr, flush=True)
            if isinstance(exc, GILayersError):
                continue
            raise
        if bpy.app.background:
            print(f"GI Layers: frame {frame} {view_layer.name}: {', '.join(report['layers'])} "
                  f"in {time.perf_counter() - t0:.2f} s", flush=True)


def _point_at_missing(scene, view_layer, frame: int) -> None:
    group = bpy.data.node_groups.get(group_name(view_layer))
    image = _image_node(group).image if group is not None else None
    if image is not None:
        path = api.frame_path(api.output_directory(scene, view_layer), scene, view_layer, frame)
        path.unlink(missing_ok=True)
        image.filepath = str(path)
        image.reload()


def ensure_group(view_layer):
    """The view layer's "GI Layers" node group (made once, kept in the .blend)."""
    name = group_name(view_layer)
    group = bpy.data.node_groups.get(name)
    if group is None:
        group = bpy.data.node_groups.new(name, "CompositorNodeTree")
        group.nodes.new("NodeGroupOutput").location = (300, 0)
        image_node = group.nodes.new("CompositorNodeImage")
        image_node.name = "GI Layers EXR"
        image_node.location = (0, 0)
    return group


def _image_node(group):
    return next(n for n in group.nodes if n.bl_idname == "CompositorNodeImage")


def _output_node(group):
    return next(n for n in group.nodes if n.bl_idname == "NodeGroupOutput")


def update_group(view_layer, report: dict) -> None:
    """Point the group's Image at ``report``'s EXR and give the group one output per
    layer: ``AO`` (the chosen method) first, then each layer under its EXR pass name."""
    group = ensure_group(view_layer)
    image_node = _image_node(group)
    path = report["exr"]
    image = image_node.image
    if image is None:
        image = bpy.data.images.load(path, check_existing=False)
        image.name = group.name
    elif bpy.path.abspath(image.filepath) != path:
        image.filepath = path
    image.reload()
    image_node.image = image  # refreshes the node's sockets to the file's passes
    from ..core.render import available_layers

    specs = available_layers()
    wanted = []  # (socket name, EXR pass, channel count)
    for name in report["layers"]:
        spec = specs[name]
        if name == view_layer.gi_layers.ao_method:
            wanted.append((AO_SOCKET, spec.exr_pass, len(spec.channels)))
        wanted.append((spec.exr_pass, spec.exr_pass, len(spec.channels)))
    outputs = [item for item in group.interface.items_tree if getattr(item, "in_out", None) == "OUTPUT"]
    for item in outputs:
        if item.name not in {w[0] for w in wanted}:
            group.interface.remove(item)
    present = {item.name: item for item in group.interface.items_tree if getattr(item, "in_out", None) == "OUTPUT"}
    for socket_name, _, channels in wanted:
        item = present.get(socket_name)
        if item is not None and item.socket_type != SOCKET_TYPES[channels]:
            group.interface.remove(item)
            item = None
        if item is None:
            group.interface.new_socket(socket_name, in_out="OUTPUT", socket_type=SOCKET_TYPES[channels],
                                       description=f"GI Layers {socket_name} of the frame being rendered")
    output_node = _output_node(group)
    for socket_name, exr_pass, _ in wanted:
        source = image_node.outputs.get(exr_pass)
        if source is None:
            raise GILayersError(f"the EXR {path} has no pass {exr_pass!r}; Blender shows "
                                f"{', '.join(s.name for s in image_node.outputs)}")
        target = output_node.inputs[socket_name]
        if not any(link.from_socket == source for link in target.links):
            group.links.new(source, target)


def compositor_tree(scene, create: bool = True):
    """The scene's compositor node tree: 5.x's ``compositing_node_group`` (a node group
    with a Group Output) or 4.5's ``node_tree`` with ``use_nodes``. Made with a Render
    Layers node wired to the output when ``create`` and missing."""
    if "compositing_node_group" in bpy.types.Scene.bl_rna.properties:  # Blender 5.x
        tree = scene.compositing_node_group
        if tree is None and create:
            tree = bpy.data.node_groups.new(f"{scene.name} Compositor", "CompositorNodeTree")
            scene.compositing_node_group = tree
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
            layers = tree.nodes.new("CompositorNodeRLayers")
            out = tree.nodes.new("NodeGroupOutput")
            out.location = (500, 0)
            tree.links.new(layers.outputs["Image"], out.inputs[0])
        return tree
    if not scene.use_nodes and create:
        scene.use_nodes = True  # 4.5 makes Render Layers -> Composite
    return scene.node_tree


def composite_input(tree):
    """The socket the final image goes into (5.x: Group Output's first; 4.5: Composite)."""
    for node in tree.nodes:
        if node.bl_idname == "CompositorNodeComposite":
            return node.inputs["Image"]
    for node in tree.nodes:
        if node.bl_idname == "NodeGroupOutput" and node.inputs and node.inputs[0].type != "CUSTOM":
            return node.inputs[0]
    raise GILayersError("the compositor has no Composite node / Group Output image to multiply AO into")


def add_group_node(scene, view_layer):
    """A group node of the view layer's "GI Layers" group in the compositor (reused if
    present); the group must already have the frame's layers (``update_group``)."""
    tree = compositor_tree(scene)
    group = ensure_group(view_layer)
    for node in tree.nodes:
        if node.bl_idname == "CompositorNodeGroup" and node.node_tree == group:
            return node
    node = tree.nodes.new("CompositorNodeGroup")
    node.node_tree = group
    node.label = group.name
    node.location = (0, -300)
    return node


def _render_layers_node(tree, view_layer):
    for node in tree.nodes:
        if node.bl_idname == "CompositorNodeRLayers" and node.layer == view_layer.name:
            return node
    node = tree.nodes.new("CompositorNodeRLayers")
    node.layer = view_layer.name
    return node


def multiply_ao(scene, view_layer):
    """Composite = rendered image × AO, where the render covers (factor: its alpha).

    AO is 0 on background pixels, as in Cycles' AO pass; weighting by alpha keeps a
    transparent film's background untouched. Returns the mix node.
    """
    tree = compositor_tree(scene)
    gi = add_group_node(scene, view_layer)
    if AO_SOCKET not in gi.outputs:
        raise GILayersError("the GI Layers node has no AO output: tick Ambient Occlusion and render the layers")
    layers = _render_layers_node(tree, view_layer)
    target = composite_input(tree)
    mix = _mix_node(tree)
    mix.location = (300, 0)
    inputs = _mix_inputs(mix)
    tree.links.new(layers.outputs["Alpha"], inputs[0])
    tree.links.new(layers.outputs["Image"], inputs[1])
    tree.links.new(gi.outputs[AO_SOCKET], inputs[2])
    tree.links.new(_mix_output(mix), target)
    return mix


def _mix_node(tree):
    """A multiply colour mix: 4.5's CompositorNodeMixRGB, 5.x's ShaderNodeMix (RGBA)."""
    try:
        node = tree.nodes.new("CompositorNodeMixRGB")
    except RuntimeError:
        node = tree.nodes.new("ShaderNodeMix")
        node.data_type = "RGBA"
    node.blend_type = "MULTIPLY"
    node.label = "GI Layers: multiply AO"
    return node


def _mix_inputs(mix):
    """(factor, A, B) of either mix node (ShaderNodeMix has inputs for every type)."""
    if mix.bl_idname == "ShaderNodeMix":
        colour = [s for s in mix.inputs if s.type == "RGBA"]
        return mix.inputs["Factor"], colour[0], colour[1]
    return mix.inputs[0], mix.inputs[1], mix.inputs[2]


def _mix_output(mix):
    if mix.bl_idname == "ShaderNodeMix":
        return next(s for s in mix.outputs if s.type == "RGBA")
    return mix.outputs[0]


def register() -> None:
    if render_pre not in bpy.app.handlers.render_pre:
        bpy.app.handlers.render_pre.append(render_pre)


def unregister() -> None:
    while render_pre in bpy.app.handlers.render_pre:
        bpy.app.handlers.render_pre.remove(render_pre)
