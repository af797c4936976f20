"""Every render computes the layers of its frame and hands them to its compositor.

How it works, and why:

- A ``render_pre`` handler runs before each frame of every render (F12, animation,
  ``blender -b -f N`` / ``-a``), after Blender has moved the scene to the frame and
  before the compositor runs. For each view layer with GI Layers enabled it evaluates
  the scene at that frame, renders the layers and writes the frame's multilayer EXR.
- The layers are of the geometry Blender renders: render modifier levels, render
  visibility, particle and instance render amounts, geometry nodes' Is Viewport. The
  handler evaluates the frame for rendering through ``extract.evaluate``, which renders
  a throwaway copy of the scene with the extraction engine: Blender lets a render of
  another scene run inside a render, and the copy shares the scene's objects at the
  same frame. All enabled view layers come from that one evaluation per frame.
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
from . import api, oidn, properties
from .extract import extract_view_layers, is_extraction, remove_evaluation_copies

GROUP_PREFIX = "GI Layers"
# The warnings of each view layer's current frame (its report's "warnings"), keyed by
# its settings' address, for the panel to show; a session's state, not saved.
_WARNINGS: dict[int, list[str]] = {}
# The same frame's choices of a layer that picks its method (``ao``: its report's
# ``choices``), one line each, for the panel.
_CHOICES: dict[int, list[str]] = {}
AO_SOCKET = "AO"
SOCKET_TYPES = {1: "NodeSocketFloat", 3: "NodeSocketVector", 4: "NodeSocketColor"}


def group_name(view_layer) -> str:
    return f"{GROUP_PREFIX} {view_layer.name}"


def enabled_view_layers(scene):
    return [vl for vl in scene.view_layers if vl.use and vl.gi_layers.enabled]


@persistent
def render_pre(scene, _depsgraph=None) -> None:
    """Before each rendered frame: the layers of every enabled view layer, written and
    handed to the compositor.

    Blender cannot be told from a handler to stop a render. On failure the error is
    printed and the node's image is pointed at the frame's (unwritten) file, so the
    composite shows a missing image instead of silently reusing the previous frame's.
    """
    if is_extraction(scene) or oidn.is_denoising_scene(scene):
        return  # our own evaluation or denoising render, not a user's render
    layers = enabled_view_layers(scene)
    if not layers:
        return
    frame = scene.frame_current
    t0 = time.perf_counter()
    try:
        arrays = extract_view_layers(scene, layers, inside_render=True)
    except BaseException as exc:
        _fail(scene, layers, frame, exc)
        return
    extraction_seconds = time.perf_counter() - t0
    for view_layer in layers:
        t1 = time.perf_counter()
        try:
            with oidn.in_render():
                report = compute_frame(scene, view_layer, frame, arrays[view_layer.name], extraction_seconds)
        except BaseException as exc:
            _fail(scene, [view_layer], frame, exc)
            continue
        for line in report.get("warnings", ()):
            print(f"GI Layers: warning: view layer {view_layer.name!r}, frame {frame}: {line}", file=sys.stderr, flush=True)
        if bpy.app.background:
            print(f"GI Layers: frame {frame} {view_layer.name}: {', '.join(report['layers'])} "
                  f"in {time.perf_counter() - t1 + extraction_seconds:.2f} s", flush=True)


@persistent
def render_end(scene, _depsgraph=None) -> None:
    """A user's render finished or was cancelled: its evaluation copies and what
    Open Image Denoise kept during it go."""
    if not (is_extraction(scene) or oidn.is_denoising_scene(scene)):
        remove_evaluation_copies()
        oidn.remove_leftovers()


HANDLERS = (("render_pre", render_pre), ("render_complete", render_end), ("render_cancel", render_end))


def compute_frame(scene, view_layer, frame: int, arrays, extraction_seconds: float) -> dict:
    """Render and write the view layer's layers of ``frame`` and point its compositor
    group at them."""
    names, settings = properties.request(view_layer.gi_layers)
    folder = api.output_directory(scene, view_layer)
    folder.mkdir(parents=True, exist_ok=True)
    report = api.write_frame(arrays, names, settings, api.frame_path(folder, scene, view_layer, frame), scene,
                             view_layer, frame, extraction_seconds)
    update_group(view_layer, report)
    return report


def _fail(scene, view_layers, frame: int, exc: BaseException) -> None:
    """Report a frame's failure for ``view_layers``; anything but a GI Layers error
    (a bug, an interrupt) goes on up."""
    for view_layer in view_layers:
        _point_at_missing(scene, view_layer, frame)
        print(f"GI Layers: error: view layer {view_layer.name!r}, frame {frame}: {exc}", file=sys.stderr, flush=True)
    if not isinstance(exc, GILayersError):
        raise exc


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
    layer: ``AO`` (the chosen method) first, then each layer under its EXR pass name.
    The report's warnings become the ones the panel shows (``warnings``)."""
    _WARNINGS[view_layer.gi_layers.as_pointer()] = list(report.get("warnings", ()))
    _CHOICES[view_layer.gi_layers.as_pointer()] = [c["line"] for c in report.get("choices", {}).values()]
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
        exr_pass = spec.exr_pass_in(bpy.app.version)  # as Cycles names that pass in this Blender
        if name == view_layer.gi_layers.ao_method:
            wanted.append((AO_SOCKET, exr_pass, len(spec.channels)))
        if exr_pass != AO_SOCKET or name != view_layer.gi_layers.ao_method:  # ``ao``'s pass is the AO socket
            wanted.append((exr_pass, exr_pass, len(spec.channels)))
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


def warnings(settings) -> list[str]:
    """The warnings of the frame whose layers the view layer's node shows (``settings``:
    its ``gi_layers``), for the panel."""
    return _WARNINGS.get(settings.as_pointer(), [])


def choices(settings) -> list[str]:
    """What the layers that pick their method picked for that frame, and why."""
    return _CHOICES.get(settings.as_pointer(), [])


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
    for event, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, event)
        if handler not in handlers:
            handlers.append(handler)


def unregister() -> None:
    for event, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, event)
        while handler in handlers:
            handlers.remove(handler)
