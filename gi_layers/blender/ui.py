"""The "GI Layers" panel in View Layer Properties.

``draw_settings`` is the whole panel body, written against the layout calls only, so
tests can draw it into a recording layout and check that every setting is shown.
"""

from __future__ import annotations

import textwrap

import bpy

from . import classes, properties, render_integration

WARNING_COLUMNS = 60  # characters of a warning per line of the panel


def _draw_wrapped(layout, lines: list[str], icon: str) -> None:
    """``lines`` wrapped to the panel's width, ``icon`` before each line's first row;
    nothing at all (not an empty column) when there are none."""
    if not lines:
        return
    col = layout.column(align=True)
    for line in lines:
        for i, part in enumerate(textwrap.wrap(line, WARNING_COLUMNS)):
            col.label(text=part, icon=icon if i == 0 else "BLANK1")


def draw_warnings(layout, lines: list[str]) -> None:
    """The current frame's warnings (its report's)."""
    _draw_wrapped(layout, lines, "ERROR")


def draw_choices(layout, lines: list[str]) -> None:
    """The method the Auto AO layer ran for the current frame and why."""
    _draw_wrapped(layout, lines, "INFO")


def draw_settings(layout, settings, scene) -> None:
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.active = settings.enabled

    col = layout.column(heading="Layers")
    col.prop(settings, "use_ao")
    for name in properties.extra_layers():
        col.prop(settings, f"layer_{name}")

    col = layout.column()
    col.active = settings.use_ao
    col.prop(settings, "ao_method")
    draw_choices(col, render_integration.choices(settings) if settings.ao_method == properties.auto_method() else [])
    col.prop(settings, "preset")
    col.prop(settings, "use_world_distance")
    row = col.row()
    if settings.use_world_distance:
        row.enabled = False
        if scene.world is not None:
            row.prop(scene.world.light_settings, "distance", text="AO Distance")
        else:
            row.label(text="No world: AO distance 10 m")
    else:
        row.prop(settings, "ao_distance")
    row = col.row(heading="Samples")
    row.prop(settings, "use_custom_samples", text="")
    sub = row.row()
    sub.active = settings.use_custom_samples
    sub.prop(settings, "samples", text="")
    row = col.row(heading="Blur")
    row.prop(settings, "use_custom_blur", text="")
    sub = row.row()
    sub.active = settings.use_custom_blur
    sub.prop(settings, "blur_radius", text="")
    col.prop(settings, "resolution")
    col.prop(settings, "denoise")

    layout.prop(settings, "output_directory")
    if settings.enabled and not scene.render.use_lock_interface:
        layout.label(text="Render > Lock Interface is off: rendering from the UI may be unsafe", icon="ERROR")
    draw_warnings(layout, render_integration.warnings(settings))

    col = layout.column(align=True)
    col.operator("gi_layers.render", text="Render Layers Now", icon="RENDER_STILL")
    col.operator("gi_layers.add_compositor_node", icon="NODETREE")
    col.operator("gi_layers.multiply_ao", icon="MOD_MASK")


class VIEWLAYER_PT_gi_layers(bpy.types.Panel):
    """GI Layers settings of the active view layer"""

    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"
    bl_label = "GI Layers"

    @classmethod
    def poll(cls, context):
        return context.view_layer is not None and hasattr(context.view_layer, "gi_layers")

    def draw_header(self, context):
        self.layout.prop(context.view_layer.gi_layers, "enabled", text="")

    def draw(self, context):
        draw_settings(self.layout, context.view_layer.gi_layers, context.scene)


class VIEWLAYER_PT_gi_layers_bake(bpy.types.Panel):
    """Bake AO of the selected objects into an image or a colour attribute"""

    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"
    bl_label = "Bake AO"
    bl_parent_id = "VIEWLAYER_PT_gi_layers"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return hasattr(context.scene, "gi_layers_bake")

    def draw(self, context):
        from .bake_operator import draw_bake_panel

        draw_bake_panel(self.layout, context)


PANELS = (VIEWLAYER_PT_gi_layers, VIEWLAYER_PT_gi_layers_bake)


def register() -> None:
    classes.register(PANELS)


def unregister() -> None:
    classes.unregister(PANELS)
