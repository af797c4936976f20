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

The layer is the chosen method's layer, bit for bit, at the tier chosen for it: the
cheapest tier that meets the requested one's budget, which may be another than the
requested (a few denoised rays can meet a budget sooner than many raw ones), so the
method runs with ``<method>.preset`` set to it, and the report's ``method_tier`` and
the line say so. A tier set by the user (``<method>.preset``), or a method also
requested by name (one run serves both layers), pins that method's tier. Its other
parameters are the request's ``<method>.*``. The requested quality is ``preset``.
``ao.method`` names a method instead of choosing (``auto``: choose). The report's
``choices.ao`` says which ran and why, with every candidate's expected MAE and seconds,
why it was not chosen and the unseen fraction compared; it is per frame (see
``ao_choice`` for why the choice is not held over an animation).

When ``ao`` runs a ray-traced method, the grid must cover what its rays reach
(``reach``, which ``passes/__init__`` registers with the grid's ``RAY_REACH``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import ao_choice
from ..graph import Frame, Pass
from ..params import DEFAULT_PRESET, Param, PassSettings, preset_name
from . import offscreen
from .ao_common import ao_layer_spec
from .raytrace import Box, reach_of_ao

METHODS = ao_choice.methods()
SHORT = {method[len("ao_"):]: method for method in METHODS}  # ao.method values: "rt" -> "ao_rt"
NAME = "ao"


@dataclass(frozen=True)
class AutoSettings(PassSettings):
    method: str


def pinned_tiers(settings: dict, requested) -> dict[str, str]:
    """method -> the one tier it may run at: the user's ``<method>.preset``, or its own
    preset when its layer is requested too (both layers are then one run)."""
    return {m: preset_name(m, settings) for m in METHODS if f"{m}.preset" in settings or m in requested}


def _forced(settings: dict) -> str | None:
    named = settings.get(f"{NAME}.method", "auto")
    return None if named == "auto" else SHORT[named]


def reach(frame: Frame, visible: Box) -> Box:
    """What ``ao``'s rays reach: the AO distance around the visible points when its pick
    traces rays, or may (the grid can be built before ``ao`` has chosen, for another
    ray layer); nothing beyond them when its pick is, or must be, a screen-space one."""
    picked = frame.choices.get(NAME, {}).get("method") or _forced(frame.settings)
    if picked is not None and ao_choice.is_screen_space(picked):
        return visible
    return reach_of_ao(frame, visible)


class AOAutoPass(Pass):
    name = NAME
    needs = ("gbuffer", "screen_visibility")
    may_need = METHODS
    makes = (NAME,)
    layers = (ao_layer_spec(NAME, "AO by the method and tier chosen for the frame and the preset from the measured "
                                  "error-vs-time model (the report says which and why); 0 for background"),)
    parameters = {"method": Param("auto", doc="AO method of the ao layer: auto (fastest within the preset's error "
                                  "budget on this frame) or one by name", choices=("auto", *SHORT))}
    Settings = AutoSettings

    def run(self, frame: Frame) -> None:
        named = self.settings(frame).method
        visibility = frame.resources["screen_visibility"]
        w, h = frame.scene.camera.output_size()
        choice = ao_choice.choose(
            str(frame.settings.get("preset", DEFAULT_PRESET)), w * h, visibility.unseen_fraction,
            offscreen.WARN_UNSEEN_FRACTION, pinned_tiers(frame.settings, frame.requested), forced=_forced(frame.settings),
            by="auto" if named == "auto" else f"ao.method={named}")
        report = choice.report()
        overridden = sorted(k for k in frame.settings if k.startswith(f"{choice.method}.")
                            and k != f"{choice.method}.preset")
        if overridden:
            report["note"] = f"the model's numbers are {choice.method}'s preset's; set here: {', '.join(overridden)}"
        frame.choices[NAME] = report
        # The method runs at the chosen tier's settings, in the report's settings too.
        frame.settings = {**frame.settings, f"{choice.method}.preset": choice.method_tier}
        frame.resources[NAME] = frame.need(choice.method)
