"""Operators: render the layers now (a frame or a range), add the compositor node,
multiply AO into the image.

``gi_layers.render`` is the one rendering operator for the panel's button, scripts and
farms. Run from the UI (invoke) it works one frame per timer tick, so Blender stays
responsive: window-manager progress, a status-bar line, Esc cancels between frames.
Run from a script or ``blender -b`` (exec) it renders the range at once and prints a
progress line per frame.
"""

from __future__ import annotations

import bpy

from ..core.errors import GILayersError
from . import api, classes, render_integration


def _view_layer(context, name: str):
    if not name:
        return context.view_layer
    layer = context.scene.view_layers.get(name)
    if layer is None:
        raise GILayersError(f"no view layer {name!r} in scene {context.scene.name!r}")
    return layer


def _frames(context, start: int, end: int) -> list[int]:
    if start < 0:
        return [context.scene.frame_current]
    end = start if end < 0 else end
    if end < start:
        raise GILayersError(f"frame_end {end} is before frame_start {start}")
    return list(range(start, end + 1))


def _show_current(job: api.FrameJob, reports: list[dict], current: int) -> None:
    """Hand the current frame's layers to the compositor node, if one was rendered."""
    for report in reports:
        if report["frame"] == current:
            render_integration.update_group(job.view_layer, report)


class GI_LAYERS_OT_render(bpy.types.Operator):
    """Render the GI Layers of this view layer now, into its folder (an EXR and a JSON report per frame)"""

    bl_idname = "gi_layers.render"
    bl_label = "Render GI Layers"
    bl_options = {"REGISTER"}

    frame_start: bpy.props.IntProperty(name="Start", default=-1, min=-1,
                                       description="First frame (-1: only the current frame)")
    frame_end: bpy.props.IntProperty(name="End", default=-1, min=-1,
                                     description="Last frame, included (-1: the start frame)")
    directory: bpy.props.StringProperty(name="Folder", subtype="DIR_PATH", default="",
                                        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
                                        description="Output folder (empty: the view layer's GI Layers folder)")
    view_layer: bpy.props.StringProperty(name="View Layer", default="",
                                         description="View layer to render (empty: the active one)")

    _job = None
    _timer = None
    _done = 0
    _reports: list

    def _prepare(self, context) -> api.FrameJob:
        return api.prepare(context.scene, _view_layer(context, self.view_layer),
                           _frames(context, self.frame_start, self.frame_end), self.directory or None)

    def execute(self, context):
        try:
            job = self._prepare(context)
            current = context.scene.frame_current
            reports = api.render_frames(job.scene, job.view_layer, job.frames, job.folder, job.names, job.settings)
            _show_current(job, reports, current)
        except GILayersError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for report in reports:
            self._warn(report)
        self.report({"INFO"}, f"GI Layers: {len(reports)} frame(s) written to {job.folder}")
        return {"FINISHED"}

    def invoke(self, context, event):
        if context.window is None:  # no UI to drive a modal operator from
            return self.execute(context)
        try:
            self._job = self._prepare(context)
        except GILayersError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._done, self._reports = 0, []
        self._start_frame = (context.scene.frame_current, context.scene.frame_subframe)
        wm = context.window_manager
        wm.progress_begin(0, len(self._job.frames))
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        self._status(context, "starting")
        return {"RUNNING_MODAL"}

    def _warn(self, report: dict) -> None:
        """A frame's warnings in Blender's report (the status bar and Info editor)."""
        for line in api.warning_lines(report):
            self.report({"WARNING"}, f"GI Layers: {line}")

    def _status(self, context, text: str | None) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(
                None if text is None else
                f"GI Layers: {self._done}/{len(self._job.frames)} frames, {text} (Esc to cancel)")

    def _finish(self, context, cancelled: bool):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)
        context.scene.frame_set(self._start_frame[0], subframe=self._start_frame[1])
        _show_current(self._job, self._reports, self._start_frame[0])
        if cancelled:
            self.report({"WARNING"}, f"GI Layers: cancelled after {self._done} of {len(self._job.frames)} frames")
            return {"CANCELLED"}
        self.report({"INFO"}, f"GI Layers: {self._done} frame(s) written to {self._job.folder}")
        return {"FINISHED"}

    def modal(self, context, event):
        if event.type == "ESC":
            return self._finish(context, True)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        frame = self._job.frames[self._done]
        try:
            report = self._job.render(frame)
        except GILayersError as exc:
            self.report({"ERROR"}, f"frame {frame}: {exc}")
            return self._finish(context, True)
        except BaseException:  # a bug: keep its traceback, but leave no timer or progress behind
            self._finish(context, True)
            raise
        self._reports.append(report)
        self._warn(report)
        self._done += 1
        context.window_manager.progress_update(self._done)
        self._status(context, f"frame {frame} took {report['total_seconds'] + report['extraction_seconds']:.2f} s")
        if self._done == len(self._job.frames):
            return self._finish(context, False)
        return {"RUNNING_MODAL"}

    def cancel(self, context):  # Blender stopping the operator (file load, quit)
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            context.window_manager.progress_end()
            self._status(context, None)


class _CompositorOperator:
    """Shared by the node operators: render the current frame first, so the node has
    its sockets (an Image node shows the passes of a file that exists) and shows the
    frame now, not only after the next render."""

    view_layer: bpy.props.StringProperty(name="View Layer", default="",
                                         description="View layer (empty: the active one)")

    def execute(self, context):
        try:
            view_layer = _view_layer(context, self.view_layer)
            (report,) = api.render_frames(context.scene, view_layer)
            render_integration.update_group(view_layer, report)
            self.apply(context.scene, view_layer)
        except GILayersError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class GI_LAYERS_OT_add_compositor_node(_CompositorOperator, bpy.types.Operator):
    """Add the "GI Layers" node to the compositor: one output per layer of this view layer, updated on every render"""

    bl_idname = "gi_layers.add_compositor_node"
    bl_label = "Add GI Layers Node"
    bl_options = {"REGISTER", "UNDO"}

    def apply(self, scene, view_layer):
        render_integration.add_group_node(scene, view_layer)


class GI_LAYERS_OT_multiply_ao(_CompositorOperator, bpy.types.Operator):
    """Multiply the GI Layers AO into the rendered image in the compositor (where the render covers)"""

    bl_idname = "gi_layers.multiply_ao"
    bl_label = "Multiply AO into Image"
    bl_options = {"REGISTER", "UNDO"}

    def apply(self, scene, view_layer):
        render_integration.multiply_ao(scene, view_layer)


CLASSES = (GI_LAYERS_OT_render, GI_LAYERS_OT_add_compositor_node, GI_LAYERS_OT_multiply_ao)


def register() -> None:
    classes.register(CLASSES)


def unregister() -> None:
    classes.unregister(CLASSES)
