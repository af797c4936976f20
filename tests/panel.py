"""Rendering through the GI Layers panel's operator and drawing what it shows, for the
tests of what the panel tells the user about a frame (warnings, the ``ao`` choice)."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path


class Labels:
    """A UILayout stand-in for the panel's draw helpers: records its labels."""

    def __init__(self):
        self.labels = []
        self.columns = 0

    def column(self, **kwargs):
        self.columns += 1
        return self

    def label(self, text="", icon="NONE"):
        self.labels.append((text, icon))

    @property
    def text(self) -> str:
        return " ".join(text for text, _ in self.labels)


def drawn(draw, lines: list[str]) -> Labels:
    """What ``draw`` (``ui.draw_warnings``, ``ui.draw_choices``) puts in a layout."""
    layout = Labels()
    draw(layout, lines)
    return layout


@contextmanager
def registered():
    import gi_layers

    gi_layers.register()
    try:
        yield
    finally:
        gi_layers.unregister()


def render_demo(directory: Path, name: str, ao_method: str, preset: str = "LOW", size=(48, 27)):
    """Demo scene ``name`` at ``size``, rendered by the panel's operator into
    ``directory`` with ``ao_method`` at ``preset``: (scene, the view layer's settings,
    the frame's report)."""
    import bpy

    from gi_layers.blender import scenes

    scene = scenes.build(name)
    scenes.set_resolution(scene, *size)
    settings = bpy.context.view_layer.gi_layers
    settings.enabled, settings.use_ao, settings.ao_method, settings.preset = True, True, ao_method, preset
    assert bpy.ops.gi_layers.render(directory=str(directory)) == {"FINISHED"}
    (report,) = Path(directory).glob("*.json")
    return scene, settings, json.loads(report.read_text())
