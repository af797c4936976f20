"""The guard band: the G-buffer drawn beyond the frame's edges, for the screen-space
AO searches.

Why: a screen-space method finds occluders only in the depth buffer it searches, and
the frame's stops at the frame's edges: a wall just past the edge, a column beside the
camera, occlude the edge pixels in Cycles and in nothing the frame's depth buffer
holds. So the screen-space passes search a larger G-buffer, the frame's window widened
on each side by how far the AO distance reaches past that side from the visible points
(``offscreen.margins_needed``, measured on the same segments as the unseen fraction),
capped at ``gbuffer.guard_band`` of the frame's width or height (0: off) and rounded
to ``offscreen.MARGIN_ALIGNMENT`` pixels. They evaluate only the frame's texels among
it and crop their outputs to them (``ao_common.evaluate``), so the layers keep the
requested size and pixels; blur, upsampling and read-back run on the frame's own
G-buffer as without a guard band.

The frame's own G-buffer stays as it is, so every other layer (depth, normal, the
ray-traced ones) is bit-identical with and without the guard band; the guard band is
a second raster of the scene over the widened window (and its downsampling when a
method runs at reduced resolution). A traced G-buffer (``traced_gbuffer.py``) draws
none.
"""

from __future__ import annotations

from ..graph import Frame, Pass
from .ao_common import GUARD_GBUFFER
from .gbuffer import rasterise
from .offscreen import widened


class GuardBandPass(Pass):
    name = "guard_band"
    needs = ("gbuffer", "screen_visibility")
    makes = (GUARD_GBUFFER,)

    def run(self, frame: Frame) -> None:
        margins = frame.resources["screen_visibility"].margins
        frame.resources[GUARD_GBUFFER] = None
        if any(margins):
            window = widened(frame.scene.camera.window(), margins)
            # The frame's raster has already kept the meshes it drew on the GPU.
            frame.resources[GUARD_GBUFFER] = rasterise(frame, window, [])
