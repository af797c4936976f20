"""The panel's settings, stored on each view layer (``view_layer.gi_layers``).

The settings live on the view layer because a layer is what GI Layers renders (its
objects, its name in the EXR channels ``ViewLayer.Pass.Channel``); as a registered
PointerProperty they are saved in the .blend. They are built at registration from
the pass graph, so a new layer (``ao_rt``) appears in the panel without changes
here. ``request(settings)`` turns them into the ``render_layers`` arguments, checked
by the core exactly as ``--set``/``--preset`` are on the command line.
"""

from __future__ import annotations

import zlib

import bpy

from ..core import denoise
from ..core.errors import GILayersError
from ..core.params import PRESET_NAMES, validate

# The parameter a method's "samples" means: its per-pixel sample or slice count.
SAMPLE_PARAMETERS = ("samples", "directions", "slices")
RESOLUTIONS = (("PRESET", "Preset", "the preset's AO resolution", 0),
               ("1.0", "Full", "AO at the output resolution", 1),
               ("0.5", "Half", "AO at half the output resolution, upsampled depth-aware", 2),
               ("0.25", "Quarter", "AO at a quarter of the output resolution, upsampled depth-aware", 3))
DEFAULT_METHOD = "ao_gtao"
DENOISE_HELP = {"off": "no denoising: the raw, unbiased estimate",
                "fast": "edge-aware a-trous filter guided by the surfaces (GLSL)",
                "quality": "Open Image Denoise, the library behind Blender's Denoise node"}


def _graph():
    from ..core.passes import GRAPH

    return GRAPH


def auto_method() -> str:
    """The layer that picks its AO method per frame: the Method menu's Auto."""
    from ..core.passes.ao_auto import AOAutoPass

    return AOAutoPass.name


def is_ao_layer(name: str) -> bool:
    """The AO layers: the methods (``ao_*``) and ``ao``, which picks one per frame."""
    return name == auto_method() or name.startswith("ao_")


def ao_methods() -> list[str]:
    """AO layers in the graph's order, ``ao`` (Auto) first: the choices of the Method menu."""
    names = [name for name in _graph().layer_specs if is_ao_layer(name)]
    return sorted(names, key=lambda name: name != auto_method())


def _method_label(name: str) -> str:
    return "Auto" if name == auto_method() else name[3:].upper()


def extra_layers() -> list[str]:
    """Non-AO layers the panel offers: those that need no caller image, since a render
    has no colour image to give them before it has rendered (``color_darkened``)."""
    names = []
    for name in _graph().layer_specs:
        if is_ao_layer(name):
            continue
        try:
            _graph().plan([name])
        except GILayersError:
            continue
        names.append(name)
    return names


def _stable_number(identifier: str) -> int:
    """Enum value saved in the .blend for an item: derived from its name, so a file
    keeps its method when a new method is added before it in the menu."""
    return zlib.crc32(identifier.encode()) & 0x7FFFFFFF


def _lock_interface(self, context) -> None:
    """Handlers change data while rendering; Blender's lock keeps the UI off it."""
    if self.enabled and context is not None and context.scene is not None:
        context.scene.render.use_lock_interface = True


def _settings_class():
    """The PropertyGroup, its annotations made from the pass graph at registration."""
    graph = _graph()
    methods = ao_methods()
    annotations = {
        "enabled": bpy.props.BoolProperty(
            name="Render with GI Layers",
            description="Compute the layers below on every render of this view layer (F12, animation, "
                        "command line) before compositing, for the GI Layers compositor node",
            default=False, update=_lock_interface),
        "use_ao": bpy.props.BoolProperty(
            name="Ambient Occlusion", default=True,
            description="Make an ambient-occlusion layer with the chosen method (the node's AO output)"),
        "ao_method": bpy.props.EnumProperty(
            name="Method",
            description="How ambient occlusion is computed",
            items=[(name, _method_label(name), graph.layer_specs[name].description, _stable_number(name))
                   for name in methods],
            default=DEFAULT_METHOD if DEFAULT_METHOD in methods else methods[0]),
        "preset": bpy.props.EnumProperty(
            name="Preset",
            description="Quality preset of every method: samples, steps, resolution and blur",
            items=[(p.upper(), p.title(), f"the methods' {p} settings", i) for i, p in enumerate(PRESET_NAMES)],
            default="MEDIUM"),
        "use_world_distance": bpy.props.BoolProperty(
            name="World AO Distance", default=True,
            description="Use the world's AO distance (World > Light Settings), as Cycles' AO pass does"),
        "ao_distance": bpy.props.FloatProperty(
            name="AO Distance", default=1.0, min=1e-5, soft_max=100.0, subtype="DISTANCE", unit="LENGTH",
            description="AO radius in scene units, used instead of the world's"),
        "use_custom_samples": bpy.props.BoolProperty(
            name="Custom Samples", default=False,
            description="Override the preset's sample count (SSAO samples, HBAO directions, GTAO slices)"),
        "samples": bpy.props.IntProperty(
            name="Samples", default=16, min=1, soft_max=64,
            description="Samples per pixel of the AO method: SSAO kernel points, HBAO directions, GTAO slices"),
        "use_custom_blur": bpy.props.BoolProperty(
            name="Custom Blur", default=False, description="Override the preset's bilateral blur radius"),
        "blur_radius": bpy.props.IntProperty(
            name="Blur", default=4, min=0, max=32,
            description="Taps each side of the depth-aware blur, at the AO resolution (0: no blur)"),
        "resolution": bpy.props.EnumProperty(
            name="Resolution", items=RESOLUTIONS, default="PRESET",
            description="Fraction of the output size the AO is computed at"),
        "denoise": bpy.props.EnumProperty(
            name="Denoise", default="PRESET",
            items=[("PRESET", "Preset", "the preset's denoiser", 0)]
            + [(m.upper(), m.title(), DENOISE_HELP[m], i + 1) for i, m in enumerate(denoise.MODES)],
            description="Denoiser of the ray-traced layers (RT AO, shadows, reflections, diffuse light)"),
        "output_directory": bpy.props.StringProperty(
            name="Folder", subtype="DIR_PATH", default="//gilayers/", options={"PATH_SUPPORTS_BLEND_RELATIVE"},
            description="Where each frame's multilayer EXR and JSON report are written "
                        "(// is the .blend's folder; unsaved files use the temporary folder)"),
    }
    for name in extra_layers():
        spec = graph.layer_specs[name]
        annotations[f"layer_{name}"] = bpy.props.BoolProperty(
            name=" ".join(w.upper() if w in ("rt", "ao", "gi", "ss") else w.title() for w in name.split("_")),
            description=spec.description, default=False)
    return type("GILayersSettings", (bpy.types.PropertyGroup,), {"__annotations__": annotations,
                                                                 "__doc__": "GI Layers settings of a view layer"})


Settings = None  # the registered class


def layers(settings) -> list[str]:
    """Layer names the settings ask for, AO first."""
    names = [settings.ao_method] if settings.use_ao else []
    return names + [name for name in extra_layers() if getattr(settings, f"layer_{name}", False)]


def request(settings, names=None) -> tuple[list[str], dict]:
    """(layers, core settings) of a view layer's settings, validated by the core;
    ``names`` replaces the ticked layers (a script's own list, same settings).

    Samples, blur and resolution apply to every AO method the request runs, through
    each method's own parameter (``SAMPLE_PARAMETERS``); a value outside a method's
    range is refused with the core's message naming the key.
    """
    names = layers(settings) if names is None else list(names)
    if not names:
        raise GILayersError("no layers selected: tick Ambient Occlusion or another layer in the GI Layers panel")
    values: dict = {"preset": settings.preset.lower()}
    if not settings.use_world_distance:
        values["ao_distance"] = settings.ao_distance
    plan = _graph().plan(names)
    for p in (*plan.passes, *plan.optional):  # the methods Auto may pick get them too
        if settings.use_custom_samples:
            sample = next((k for k in SAMPLE_PARAMETERS if k in p.parameters), None)
            if sample is not None:
                values[f"{p.name}.{sample}"] = settings.samples
        if settings.use_custom_blur and "blur_radius" in p.parameters:
            values[f"{p.name}.blur_radius"] = settings.blur_radius
        if settings.resolution != "PRESET" and "resolution" in p.parameters:
            values[f"{p.name}.resolution"] = float(settings.resolution)
        if settings.denoise != "PRESET" and "denoise" in p.parameters:
            values[f"{p.name}.denoise"] = settings.denoise.lower()
    return names, validate(values, _graph().passes)


def register() -> None:
    global Settings
    Settings = _settings_class()
    bpy.utils.register_class(Settings)
    bpy.types.ViewLayer.gi_layers = bpy.props.PointerProperty(type=Settings, name="GI Layers",
                                                              description="GI Layers settings of this view layer")


def unregister() -> None:
    global Settings
    if hasattr(bpy.types.ViewLayer, "gi_layers"):
        del bpy.types.ViewLayer.gi_layers
    if Settings is not None:
        bpy.utils.unregister_class(Settings)
        Settings = None
