"""The bake sub-panel's operator: AO of the selected objects into an image or a colour
attribute, with progress and cancel.

Modal: the bake is a generator (``core.bake.uv.iter_bake_uv`` / ``vertex.iter_bake_vertices``)
advanced one tile-pass per timer tick on Blender's main thread (the OpenGL context
belongs to it), so the UI stays responsive, the progress bar moves and Esc or right
click stop it between steps; nothing is written unless the bake finished.

Hooks for the add-on (``gi_layers/__init__.py``, ``ui.py``): call ``register()`` /
``unregister()`` and, inside the bake sub-panel's ``draw``, ``draw_bake_panel(layout,
context)``. Settings live in ``Scene.gi_layers_bake``.
"""

from __future__ import annotations

import bpy

from ..core.bake import denoise_settings
from ..core.bake.coverage import SHARED_TEXELS_LIMIT
from ..core.bake.uv import iter_bake_uv
from ..core.bake.vertex import iter_bake_vertices
from ..core.errors import GILayersError
from . import bake, classes


class GILayersBakeSettings(bpy.types.PropertyGroup):
    target: bpy.props.EnumProperty(
        name="Target", items=[("IMAGE", "Image", "Bake through the UV map into a float image"),
                              ("VERTEX", "Vertex Colors", "Bake into a colour attribute")], default="IMAGE")
    size: bpy.props.IntProperty(name="Size", default=1024, min=1, max=16384, description="Image width and height in texels")
    samples: bpy.props.IntProperty(name="Samples", default=128, min=1, max=65536, description="AO rays per texel or vertex")
    use_world_distance: bpy.props.BoolProperty(name="World Distance", default=True,
                                               description="Use the world's AO distance (World > Ambient Occlusion)")
    distance: bpy.props.FloatProperty(name="Distance", default=1.0, min=1e-6, subtype="DISTANCE")
    margin: bpy.props.IntProperty(name="Margin", default=16, min=0, max=1024, subtype="PIXEL",
                                  description="Texels filled around UV islands, so mip-mapping shows no seams")
    margin_type: bpy.props.EnumProperty(
        name="Margin Type", items=[("EXTEND", "Extend", "Extend border texels outwards"),
                                   ("ADJACENT_FACES", "Adjacent Faces", "Fill from the faces across each island edge")],
        default="EXTEND")
    uv_map: bpy.props.StringProperty(name="UV Map", default="", description="UV map to bake through (empty: the active one)")
    allow_overlap: bpy.props.BoolProperty(
        name="Allow Overlap", default=False,
        description=(f"Bake stacked or mirrored UV layouts too (more than {SHARED_TEXELS_LIMIT:.0%} of the texels "
                     "covered by two faces; fewer are always baked, with a warning): each such texel is baked from "
                     "the last face covering it"))
    denoise: bpy.props.EnumProperty(
        name="Denoise", items=[("off", "Off", "The raw estimate: unbiased, noisy at few samples"),
                               ("fast", "Fast", "Edge-aware filter on the surface: across UV seams, never across "
                                                "islands; the margin is filled from the denoised texels")],
        default="off")
    denoise_iterations: bpy.props.IntProperty(
        name="Iterations", default=4, min=1, max=denoise_settings.MAX_ITERATIONS,
        description=f"Fast denoiser: a-trous levels for images (4 reach {denoise_settings.reach(4)} texels), "
                    "rings of neighbours for vertices")
    domain: bpy.props.EnumProperty(name="Domain", items=[("POINT", "Vertex", ""), ("CORNER", "Face Corner", "")], default="POINT")
    attribute: bpy.props.StringProperty(name="Attribute", default="AO")
    image_name: bpy.props.StringProperty(name="Image", default="", description="Image datablock (empty: <object>_AO)")


class GI_LAYERS_OT_bake_ao(bpy.types.Operator):
    """Bake ray-traced ambient occlusion of the selected objects (GI Layers)"""

    bl_idname = "gi_layers.bake_ao"
    bl_label = "Bake AO"
    bl_options = {"REGISTER"}

    _timer = None
    _steps = None
    _finish = None

    @classmethod
    def poll(cls, context):
        return any(ob.type == "MESH" for ob in context.selected_objects)

    def invoke(self, context, event):
        settings = context.scene.gi_layers_bake
        names = [ob.name for ob in context.selected_objects if ob.type == "MESH"]
        distance = None if settings.use_world_distance else settings.distance
        try:
            if settings.target == "IMAGE":
                inputs = bake.prepare(names, context.scene, context.view_layer, settings.uv_map or None, True, distance)
                steps = iter_bake_uv(inputs.scene, inputs.meshes, (settings.size, settings.size), settings.samples,
                                     inputs.distance, margin=settings.margin, margin_type=settings.margin_type,
                                     allow_overlap=settings.allow_overlap, denoise=settings.denoise,
                                     denoise_iterations=settings.denoise_iterations, **bake.RASTER_RULES)
                image_name = settings.image_name or f"{names[0]}_AO"

                def finish(result):
                    image = bake.store_image(result, image_name)
                    self._warn(result)
                    return f"baked AO of {len(names)} object(s) into image {image.name!r}"
            else:
                steps, finish = self._vertex_steps(context, names, settings, distance)
        except GILayersError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._steps, self._finish = steps, finish
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _vertex_steps(self, context, names, settings, distance):
        """One generator over the objects in turn; results kept until all finished."""
        results = {}

        def chain():
            for index, name in enumerate(names):
                inputs = bake.prepare([name], context.scene, context.view_layer, None, False, distance)
                steps = iter_bake_vertices(inputs.scene, inputs.meshes[0], settings.samples, inputs.distance,
                                           domain=settings.domain, denoise=settings.denoise,
                                           denoise_iterations=settings.denoise_iterations)
                results[name] = yield from _scaled(steps, index, len(names))
            return results

        def finish(all_results):
            for name, result in all_results.items():
                bake.store_colors(name, result, settings.attribute)
            return f"baked AO of {len(names)} object(s) into colour attribute {settings.attribute!r}"

        return chain(), finish

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"}:
            self._steps.close()
            self._end(context)
            self.report({"WARNING"}, "AO bake cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            fraction = next(self._steps)
        except StopIteration as done:
            self._end(context)
            try:
                self.report({"INFO"}, self._finish(done.value))
            except GILayersError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            return {"FINISHED"}
        except GILayersError as exc:
            self._end(context)
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        context.window_manager.progress_update(fraction)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        """Without a window (scripts, tests): the same bake, run to completion."""
        settings = context.scene.gi_layers_bake
        names = [ob.name for ob in context.selected_objects if ob.type == "MESH"]
        distance = None if settings.use_world_distance else settings.distance
        try:
            if settings.target == "IMAGE":
                result, image = bake.bake_uv(names, (settings.size, settings.size), settings.samples, distance,
                                             context.scene, context.view_layer, settings.uv_map or None,
                                             settings.image_name or None, margin=settings.margin,
                                             margin_type=settings.margin_type, allow_overlap=settings.allow_overlap,
                                             denoise=settings.denoise, denoise_iterations=settings.denoise_iterations)
                self._warn(result)
                self.report({"INFO"}, f"baked AO into image {image.name!r}")
            else:
                for name in names:
                    bake.bake_vertices(name, settings.samples, distance, context.scene, context.view_layer,
                                       settings.domain, settings.attribute, denoise=settings.denoise,
                                       denoise_iterations=settings.denoise_iterations)
                self.report({"INFO"}, f"baked AO into colour attribute {settings.attribute!r}")
        except GILayersError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}

    def _warn(self, result) -> None:
        """The bake's warnings (texels shared by several faces) in Blender's report."""
        for line in result.warnings:
            self.report({"WARNING"}, line)

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()


def _scaled(generator, index: int, count: int):
    """A bake generator's progress mapped into the slice of object ``index`` of ``count``;
    returns the bake's result (for ``yield from``)."""
    while True:
        try:
            fraction = next(generator)
        except StopIteration as done:
            return done.value
        yield (index + fraction) / count


def draw_bake_panel(layout, context) -> None:
    """The bake sub-panel's contents; ``ui.py`` calls it from the panel's ``draw``."""
    settings = context.scene.gi_layers_bake
    layout.use_property_split = True
    layout.prop(settings, "target")
    if settings.target == "IMAGE":
        layout.prop(settings, "size")
        layout.prop(settings, "uv_map")
        layout.prop(settings, "image_name")
        layout.prop(settings, "allow_overlap")
        col = layout.column(align=True)
        col.prop(settings, "margin")
        col.prop(settings, "margin_type")
    else:
        layout.prop(settings, "domain")
        layout.prop(settings, "attribute")
    layout.prop(settings, "samples")
    col = layout.column(align=True)
    col.prop(settings, "denoise")
    sub = col.column(align=True)
    sub.active = settings.denoise == "fast"
    sub.prop(settings, "denoise_iterations")
    row = layout.row(heading="AO Distance")
    row.prop(settings, "use_world_distance", text="World")
    sub = row.row()
    sub.active = not settings.use_world_distance
    sub.prop(settings, "distance", text="")
    layout.operator(GI_LAYERS_OT_bake_ao.bl_idname, icon="RENDER_STILL")


CLASSES = (GILayersBakeSettings, GI_LAYERS_OT_bake_ao)


def register() -> None:
    classes.register(CLASSES)
    bpy.types.Scene.gi_layers_bake = bpy.props.PointerProperty(type=GILayersBakeSettings)


def unregister() -> None:
    if hasattr(bpy.types.Scene, "gi_layers_bake"):
        del bpy.types.Scene.gi_layers_bake
    classes.unregister(CLASSES)
