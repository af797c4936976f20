"""``ao``: ambient occlusion by the method the frame and the requested quality call for.

Why: no one method is right everywhere. In the open the screen-space methods reach a
tier's error at a fraction of the ray tracer's time; with the camera inside an
enclosure they cannot see most occluders and read far too light, where ``ao_rt`` is
right. The choice (``core/ao_choice.py``: the fastest method whose expected error on
this frame is within the tier's budget, from the measured error-vs-time model) needs
only the frame's unseen fraction, which is measured on the G-buffer every method's
frame draws anyway; so this pass needs just that, and runs the chosen method's passes
itself (``frame.need``): the others never run, and a method also requested by name
runs once, its layer and ``ao`` the same array.

The layer is the chosen method's layer, bit for bit, at the settings it would have
alone: its tier is its own preset (``<method>.preset``, else ``preset``), its
parameters the request's ``<method>.*``. The requested quality is ``preset`` (default
medium). ``ao.method`` names a method instead of choosing (``auto``: choose). The
report's ``choices.ao`` says which ran and why, with every candidate's expected MAE
and seconds and the unseen fraction compared; it is per frame (see ``ao_choice`` for
why the choice is not held over an animation).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import ao_choice
from ..graph import Frame, Pass
from ..params import Param, PassSettings
from . import offscreen
from .ao_common import ao_layer_spec
from .raytrace import RAY_REACH, reach_of_ao

METHODS = ao_choice.methods()
SHORT = {method[len("ao_"):]: method for method in METHODS}  # ao.method values: "rt" -> "ao_rt"


@dataclass(frozen=True)
class AutoSettings(PassSettings):
    method: str


def tier_of(method: str, settings: dict) -> str:
    """The preset ``method`` runs at under ``settings`` (as ``params.resolve`` picks it)."""
    return settings.get(f"{method}.preset", settings.get("preset", "medium"))


class AOAutoPass(Pass):
    name = "ao"
    needs = ("gbuffer", "screen_visibility")
    may_need = METHODS
    makes = ("ao",)
    layers = (ao_layer_spec("ao", "AO by the method chosen for the frame and the preset from the measured "
                                  "error-vs-time model (the report says which and why); 0 for background"),)
    parameters = {"method": Param("auto", doc="AO method of the ao layer: auto (fastest within the preset's error "
                                  "budget on this frame) or one by name", choices=("auto", *SHORT))}
    Settings = AutoSettings

    def run(self, frame: Frame) -> None:
        named = self.settings(frame).method
        visibility = frame.resources["screen_visibility"]
        w, h = frame.scene.camera.output_size()
        choice = ao_choice.choose(
            frame.settings.get("preset", "medium"), {m: tier_of(m, frame.settings) for m in METHODS}, w * h,
            visibility.unseen_fraction, offscreen.WARN_UNSEEN_FRACTION,
            forced=None if named == "auto" else SHORT[named], by="auto" if named == "auto" else f"ao.method={named}")
        report = choice.report()
        overridden = sorted(k for k in frame.settings if k.startswith(f"{choice.method}.")
                            and k != f"{choice.method}.preset")
        if overridden:
            report["note"] = f"the model's numbers are {choice.method}'s preset's; set here: {', '.join(overridden)}"
        frame.choices["ao"] = report
        frame.resources["ao"] = frame.need(choice.method)


# When ``ao`` picks ``ao_rt``, the grid covers what its rays reach, as for ``ao_rt``.
RAY_REACH["ao"] = reach_of_ao
