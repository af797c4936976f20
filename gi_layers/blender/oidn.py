"""Intel Open Image Denoise, the library Blender ships: called directly, or through the
compositor's Denoise node.

``denoise`` runs OIDN one of two ways (``via``), with the same settings, and so the same
result bit for bit (tests/test_oidn.py):

- ``LIBRARY`` (``oidn_library``): the library Blender loaded, called through its C API.
  The quality denoiser's way wherever the library is found: at 1920x1080 it saves the
  node's scene, render and EXR round trip (README: "Denoising the ray-traced layers"),
  and it touches no datablock, so nothing constrains it inside a render.
- ``NODE``: the compositor's Denoise node, what a user wires in Blender. The bench's
  Cycles + OIDN peers model that user with it, and it is the fallback where the library
  is not found (a Blender with OIDN linked into its binary, or a platform whose layout
  ``oidn_library`` does not know: only Linux is tested).

The node path builds a throwaway scene whose compositor is Image nodes (the inputs) ->
Denoise -> the output (5.x: a node group's Group Output; 4.5: ``node_tree``'s
Composite), renders it with ``write_still`` into a float EXR and reads that back (the
Viewer node never runs in the background). Why it is exact:

- The images are float and marked as data (Non-Color), so the Image nodes hand the
  compositor the values as they are; a float EXR holds the scene-linear result, which
  no view transform touches (Standard / None all the same, in case a version applies
  it). Without the Denoise node the round trip is bit-exact (measured in 4.5 and 5.3).
- The compositor has no Render Layers node, so Blender renders no geometry: the
  render engine is never called (measured in 4.5 and 5.3); the scene is empty anyway.

Inside a render (a ``render_pre`` handler) the node path may remove nothing: removing
any datablock there (a scene, an image, a node group) crashes Blender 5.3 when the
render goes on with the sequencer off (measured; 4.5 survives). With ``inside_render``
the datablocks stay, marked, and the next call reuses them (one set however many
frames), until ``remove_leftovers`` (for ``render_complete``/``render_cancel`` handlers)
or a node call outside a render removes them. Outside a render everything made is
removed before ``denoise`` returns or raises.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

import bpy
import numpy as np

from ..core import output_files
from ..core.errors import GILayersError
from . import oidn_library

LIBRARY = "library"  # ``via``: the library called directly (``oidn_library``)
NODE = "compositor node"  # ``via``: the compositor's Denoise node in a throwaway scene
NAME = "GI Layers OIDN"
MARK = "gi_layers_oidn"  # custom property naming each datablock's role, for reuse and removal
_node_available: bool | None = None
_render_handlers = 0  # how many render handlers are running ``denoise`` now (see ``in_render``)


@contextlib.contextmanager
def in_render():
    """Run by render handlers around their work: ``denoise`` calls made inside (which
    cannot know they are in a render) keep their datablocks."""
    global _render_handlers
    _render_handlers += 1
    try:
        yield
    finally:
        _render_handlers -= 1


def route() -> str:
    """The way ``denoise`` takes by default: ``LIBRARY`` where this Blender's library is
    found, else ``NODE``."""
    return LIBRARY if oidn_library.path() is not None else NODE


def denoise(color, normal=None, albedo=None, hdr: bool = True, inside_render: bool | None = None,
            via: str | None = None) -> np.ndarray:
    """OIDN's denoising of ``color``, (H, W, C) float32 with C 1 or 3, row 0 at the top.

    ``normal`` (H, W, 3; world or view space) and ``albedo`` (H, W, 3) are optional
    guides: OIDN keeps edges where they have them. OIDN uses a normal only with an
    albedo (the node ignores a normal alone, measured; the library refuses it), so a
    normal without one gets a white albedo where the normal is not zero (a surface; 0 on
    background), the right one for AO-like layers (better than a coloured one,
    measured). Guides are taken as noise-free (the node's prefilter None; ours come
    from rasterised passes), as OIDN's documentation advises for clean guides:
    Accurate, which denoises them first, is 3x slower for 1% less error, and Fast,
    which denoises them with the image, is worse (measured).
    ``hdr``: values are not limited to [0, 1]; OIDN's LDR mode is biased on sparse
    samples (a 0/1 image of mean 0.7 comes back near 1), so keep it for 1-spp data.
    ``inside_render``: called during a render (see the module; None: inside
    ``in_render``); only the node path cares. ``via``: ``LIBRARY`` or ``NODE`` (None:
    ``route()``). Returns the same shape and dtype (one channel: its RGB copy
    denoised, R taken back; OIDN's channels of a grey image come back apart, by up to
    0.15 at 1 spp, measured).
    """
    if inside_render is None:
        inside_render = _render_handlers > 0
    via = via or route()
    if via not in (LIBRARY, NODE):
        raise GILayersError(f"denoise: via must be {LIBRARY!r} or {NODE!r}, got {via!r}")
    color = np.asarray(color)
    if color.ndim != 3 or color.shape[2] not in (1, 3):
        raise GILayersError(f"denoise: color must be (H, W, 1) or (H, W, 3), got shape {color.shape}")
    guides = {"Normal": normal, "Albedo": albedo}
    for name, guide in guides.items():
        if guide is not None and np.shape(guide) != color.shape[:2] + (3,):
            raise GILayersError(f"denoise: {name.lower()} must be {color.shape[:2] + (3,)} like color, "
                                f"got shape {np.shape(guide)}")
    if via == NODE and not available(NODE, inside_render):
        raise GILayersError(f"Blender {bpy.app.version_string} has no Open Image Denoise (its compositor's "
                            "Denoise node passes images through): use a blender.org build")
    if normal is not None and albedo is None:
        surface = np.any(np.asarray(normal) != 0, axis=-1, keepdims=True)
        guides["Albedo"] = np.repeat(surface.astype(np.float32), 3, axis=-1)
    rgb = np.broadcast_to(color, color.shape[:2] + (3,))
    inputs = {"Image": rgb, **{k: v for k, v in guides.items() if v is not None}}
    out = _library_run(inputs, hdr) if via == LIBRARY else _run(inputs, hdr, inside_render)
    return np.ascontiguousarray(out[..., :color.shape[2]], dtype=color.dtype)


def available(via: str | None = None, inside_render: bool = False) -> bool:
    """Whether OIDN denoises here, ``via`` one way (None: ``route()``'s). The library
    denoises wherever it is found. A build without OIDN (or on a CPU OIDN does not
    support) has the node pass its image through, so for the node a tiny noisy image is
    denoised once and compared; the answer is kept for the session."""
    global _node_available
    if (via or route()) == LIBRARY:
        return oidn_library.path() is not None
    if _node_available is None:
        noisy = (np.random.default_rng(0).random((16, 16, 3)) < 0.5).astype(np.float32)
        _node_available = not np.array_equal(_run({"Image": noisy}, True, inside_render), noisy)
    return _node_available


def _library_run(inputs: dict[str, np.ndarray], hdr: bool) -> np.ndarray:
    """``inputs`` (by Denoise input name, row 0 at the top) through the library, rows in
    the order the node hands OIDN (Blender's, bottom up): the network is not symmetric
    under a flip (flipped, 1-spp AO moves by 0.01 on average, up to 0.2-0.6, measured), and
    in this order both ways give the same bits. Returns the (H, W, 3) float32 result."""
    images = {name.lower(): np.ascontiguousarray(pixels[::-1], dtype=np.float32)
              for name, pixels in inputs.items()}
    images["color"] = images.pop("image")
    return oidn_library.denoise(images, hdr)[::-1]


def is_denoising_scene(scene) -> bool:
    """Whether ``scene`` is the one ``denoise`` renders (render handlers leave it alone)."""
    return scene.get(MARK) == "scene"


def remove_leftovers() -> None:
    """Remove what calls with ``inside_render`` left (nothing otherwise); never call it
    during a render."""
    for collection in (bpy.data.scenes, bpy.data.node_groups, bpy.data.images):
        for block in [b for b in collection if MARK in b]:
            collection.remove(block)


def _run(inputs: dict[str, np.ndarray], hdr: bool, inside_render: bool) -> np.ndarray:
    """Composite Image nodes of ``inputs`` (by Denoise input name) through Denoise;
    returns the (H, W, 3) float32 result."""
    height, width = inputs["Image"].shape[:2]
    images = set(bpy.data.images)
    try:
        scene = _reused(bpy.data.scenes, "scene", lambda: bpy.data.scenes.new(NAME))
        _configure(scene, width, height)
        tree, output = _compositor(scene)
        node = tree.nodes.new("CompositorNodeDenoise")
        _set(node, "HDR", "use_hdr", hdr, hdr)
        _set(node, "Prefilter", "prefilter", "None", "NONE")
        _set(node, "Quality", "quality", "High", "HIGH")
        for name, pixels in inputs.items():
            image_node = tree.nodes.new("CompositorNodeImage")
            image_node.image = _image(name, pixels)
            tree.links.new(image_node.outputs["Image"], node.inputs[name])
        tree.links.new(node.outputs["Image"], output)
        with tempfile.TemporaryDirectory(prefix="gilayers-oidn-") as tmp:
            scene.render.filepath = str(Path(tmp) / "denoised.exr")
            bpy.ops.render.render(write_still=True, scene=scene.name)
            channels = output_files.read_channels(scene.render.filepath)
    finally:
        for image in set(bpy.data.images) - images:  # ours, Blender's "Render Result", 4.5's "Viewer Node"
            image[MARK] = image.get(MARK, "made by Blender")
        if not inside_render:
            remove_leftovers()
    return np.stack([channels[c] for c in "RGB"], axis=-1)


def _reused(collection, role: str, new):
    """The datablock of ``role`` a call inside a render left, else ``new()`` marked."""
    block = next((b for b in collection if b.get(MARK) == role), None)
    if block is None:
        block = new()
        block[MARK] = role
    return block


def _configure(scene, width: int, height: int) -> None:
    """The render: the images' size, nothing colour-managed, a 32-bit float RGB EXR."""
    render = scene.render
    render.resolution_x, render.resolution_y, render.resolution_percentage = width, height, 100
    render.engine = "BLENDER_WORKBENCH"  # never called (no Render Layers node); the cheapest if it were
    render.use_sequencer = False
    render.compositor_device = "CPU"
    render.compositor_precision = "FULL"
    render.dither_intensity = 0.0
    view = scene.view_settings
    view.view_transform, view.look, view.exposure, view.gamma = "Standard", "None", 0.0, 1.0
    view.use_curve_mapping = False
    settings = render.image_settings
    if hasattr(settings, "media_type"):  # Blender 5.x chooses formats per media type
        settings.media_type = "IMAGE"
    settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGB", "32"
    settings.exr_codec = "NONE"  # the file lives for one read; compressing it is wasted time


def _compositor(scene):
    """The scene's compositor tree, emptied, and the socket the final image goes into."""
    if "compositing_node_group" in bpy.types.Scene.bl_rna.properties:  # Blender 5.x
        def new():
            tree = bpy.data.node_groups.new(NAME, "CompositorNodeTree")
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
            return tree
        tree = _reused(bpy.data.node_groups, "compositor", new)
        if hasattr(scene, "compositor_effects"):  # 5.3 deprecates compositing_node_group for these
            effects = scene.compositor_effects
            (effects.active or effects.new(NAME)).node_group = tree
        else:
            scene.compositing_node_group = tree
        tree.nodes.clear()
        return tree, tree.nodes.new("NodeGroupOutput").inputs[0]
    scene.use_nodes = True  # Blender 4.5: the scene's own tree, freed with the scene
    tree = scene.node_tree
    tree.nodes.clear()
    return tree, tree.nodes.new("CompositorNodeComposite").inputs["Image"]


def _set(node, socket: str, prop: str, socket_value, prop_value) -> None:
    """A Denoise setting: an input socket in 5.x (menus by name), a property in 4.5
    (whose HDR is both; setting either works, measured)."""
    if socket in node.inputs:
        node.inputs[socket].default_value = socket_value
    else:
        setattr(node, prop, prop_value)


def _image(role: str, pixels: np.ndarray):
    """The float image of ``role`` holding (H, W, 3) ``pixels``, marked as data (no
    colour space applied); Blender's rows go bottom up."""
    height, width = pixels.shape[:2]
    image = _reused(bpy.data.images, role, lambda: bpy.data.images.new(
        f"{NAME} {role}", width, height, alpha=True, float_buffer=True, is_data=True))
    if tuple(image.size) != (width, height):
        image.scale(width, height)
    rgba = np.ones((height, width, 4), np.float32)
    rgba[..., :3] = pixels
    image.pixels.foreach_set(rgba[::-1].ravel())
    return image
