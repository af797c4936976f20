"""What screen space cannot see: the share of the AO hemisphere that lies outside the
view frustum, measured per frame, and the guard band that would bring it into view.

Why: the screen-space methods (``ao_ssao``, ``ao_hbao``, ``ao_gtao``) find occluders
only in the depth buffer. Where the camera stands inside an enclosure, the walls
behind and beside it occlude much of every visible point's hemisphere, and no depth
buffer holds them: on the bench's closed room (camera inside, AO distance 3, 1920x1080,
medium presets) SSAO reads 0.34 too light against Cycles, HBAO 0.23, GTAO 0.25, and
nothing else said so.

What is measured (``unseen_fraction``). For visible points p (every ``stride``-th
G-buffer pixel in each direction, about ``SAMPLED_PIXELS`` of them) and
``DIRECTIONS`` cosine-distributed directions d about each point's shading normal
(Hammersley points through the polar cosine map, turned about the normal by a
per-pixel angle), the segment p + t d, t in (0, R], R the AO distance, is *unseen*
when it leaves the view frustum of the G-buffer the screen-space passes search: past
the frame's sides, widened by the guard band (``guard_band.py``), in front of the
near clip plane (behind the camera included) or past the far one. The frustum is
convex and p lies inside it, so the segment leaves it exactly when its endpoint
p + R d does: one projection per direction decides it. The frame's measure is the
mean over the sampled covered pixels of the fraction of their directions whose
segment is unseen: the cosine-weighted share of the AO hemisphere (within the AO
distance, as Cycles' AO pass integrates it) that the depth buffer cannot hold.

Why it bounds the bias. Cycles' AO is the cosine-weighted share of the hemisphere's
directions that no surface blocks within R. A direction whose segment stays in the
frustum can still be misjudged (hidden behind a visible surface: the height-field
assumption, which this does not measure); one whose segment leaves it may be blocked
by a surface the depth buffer never holds, and a screen-space method then counts it
open. So an unseen fraction f lets up to f of occlusion go missing: the layer may be
up to f too light, per pixel and on average over the frame.

The threshold, ``WARN_UNSEEN_FRACTION`` = 0.15, from measurements (960x540, the
default guard band; README, Measured): the demo and AO bench scenes lie at or below
0.014, the two with surfaces close to the camera at 0.07 (``dense_in_hall``) and 0.09
(``negative_scale``), the closed room at 0.34 (0.52 without a guard band), where the
methods are 0.10 to 0.29 too light against ray-traced AO (480x270, guard band on).
0.15 sits between, with a factor of about 2 to either side, and is the mean absolute
error the screen-space methods show against Cycles on the bench scenes (0.09 to
0.15): above it, what they cannot see may be the larger part of their error. Without
the guard band the frame's edges count as unseen too, and open scenes reach 0.06 to
0.18 (0.18: ``persp``).

The same segments size the guard band: how far the AO distance reaches past each side
of the frame, in pixels (``margins``): the farthest projection of any segment's part
between the clip planes, capped at ``gbuffer.guard_band`` of the frame's width or
height.

Cost: one small draw picking the sampled pixels (``ao/subsample.frag``) and its
read-back, then numpy on ``SAMPLED_PIXELS`` x ``DIRECTIONS`` endpoints; measured in
the README (Layers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import gl
from ..camera import Camera, PixelWindow
from ..gl_objects import GLObjects
from ..gpu_layout import GTAO_DEPTH_MIPS
from ..graph import Frame, Pass
from ..readback import texture_rows
from .gbuffer import GBufferPass

SAMPLED_PIXELS = 4096  # about this many G-buffer pixels are measured, at any resolution
DIRECTIONS = 16  # cosine-distributed directions per measured pixel
WARN_UNSEEN_FRACTION = 0.15  # a possible bias this large gets a warning (see the docstring)
# Guard-band margins are multiples of this many pixels, so that the frame's pixels keep
# their place in every grid the screen-space passes build over the G-buffer they search:
# the half and quarter resolutions' texels and checkerboard (8) and GTAO's depth
# pyramid, whose coarsest texel covers 2^(GTAO_DEPTH_MIPS - 1) pixels (ao_common.evaluate).
MARGIN_ALIGNMENT = max(8, 1 << (GTAO_DEPTH_MIPS - 1))


@dataclass(frozen=True)
class ScreenVisibility:
    """The frame's measure: ``unseen_fraction`` with the guard band counted as seen,
    ``unseen_without_guard_band`` without it, and the guard band's ``margins`` (left,
    right, bottom, top pixels beyond the camera's window; zeros when off)."""

    unseen_fraction: float
    unseen_without_guard_band: float
    margins: tuple[int, int, int, int]
    pixels: int

    @property
    def likely_biased(self) -> bool:
        return self.unseen_fraction > WARN_UNSEEN_FRACTION

    def report(self) -> dict:
        return {"unseen_fraction": round(self.unseen_fraction, 4),
                "unseen_without_guard_band": round(self.unseen_without_guard_band, 4),
                "guard_band": list(self.margins), "pixels": self.pixels, "directions": DIRECTIONS,
                "warn_above": WARN_UNSEEN_FRACTION}


def cosine_directions(count: int = DIRECTIONS) -> np.ndarray:
    """``count`` unit vectors about +Z, cosine-distributed: Hammersley points mapped by
    r = sqrt(u), phi = 2 pi v, so each carries an equal share of the cosine-weighted
    hemisphere and their plain mean is a cosine-weighted mean."""
    i = np.arange(count)
    u = (i + 0.5) / count
    v = np.array([int(f"{k:032b}"[::-1], 2) for k in i], dtype=np.float64) / 2.0**32  # radical inverse
    r, phi = np.sqrt(u), 2.0 * np.pi * v
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u))], axis=-1).astype(np.float32)


def tangent_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each unit normal to an orthonormal frame (Duff et
    al. 2017, branchless)."""
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=-1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=-1)
    return t, s


def sample_stride(size: tuple[int, int]) -> int:
    return max(1, round(math.sqrt(size[0] * size[1] / SAMPLED_PIXELS)))


def sampled_points(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """Every ``stride``-th pixel of the frame's G-buffer, covered ones only: their view
    positions and unit normals (float32)."""
    gbuffer = frame.resources["gbuffer"]
    stride = sample_stride(gbuffer.size)
    size = tuple(-(-s // stride) for s in gbuffer.size)
    with GLObjects() as scratch:
        target = scratch.target(size, components=4)
        gl.fullscreen("ao/subsample.frag", target.fbo, {"u_normal": gbuffer.normal, "u_depth": gbuffer.depth},
                      {"u_stride": stride})
        picked = texture_rows(target.texture, 4).reshape(-1, 4)
    ys, xs = np.divmod(np.arange(size[0] * size[1]), size[0])
    pixels = np.stack([np.minimum(xs * stride + stride // 2, gbuffer.size[0] - 1),
                       np.minimum(ys * stride + stride // 2, gbuffer.size[1] - 1)], axis=-1) + 0.5
    covered = picked[:, 3] > 0
    pixels, normal, depth = pixels[covered], picked[covered, :3], picked[covered, 3]
    camera = frame.scene.camera
    plane = plane_of_pixels(camera, camera.window(), pixels)
    position = (np.concatenate([plane, -np.ones((len(depth), 1))], axis=-1) * depth[:, None]
                if camera.projection == "PERSP" else np.concatenate([plane, -depth[:, None]], axis=-1))
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    return position.astype(np.float32), (normal / np.where(length > 0, length, 1.0)).astype(np.float32)


def plane_of_pixels(camera: Camera, window: PixelWindow, pixels: np.ndarray) -> np.ndarray:
    """Pixel coordinates within ``window`` (GL's, y up) -> ``Camera.window_viewplane``
    units (common/view.glsl)."""
    left, right, bottom, top = camera.window_viewplane(window)
    t = pixels / np.array([window.width, window.height], dtype=np.float64)
    return np.stack([left + (right - left) * t[:, 0], bottom + (top - bottom) * t[:, 1]], axis=-1)


def endpoints(position: np.ndarray, normal: np.ndarray, radius: float) -> np.ndarray:
    """(points, DIRECTIONS, 3): p + R d for the cosine-distributed directions d about
    each normal, the set turned about it by a per-point angle (golden-ratio sequence)
    so that a plane's points do not all test the same directions."""
    turn = (2.0 * np.pi * ((np.arange(len(position)) * 0.6180339887498949) % 1.0)).astype(np.float32)
    c, s = np.cos(turn)[:, None], np.sin(turn)[:, None]
    t, b = tangent_frames(normal)
    # Rows: the turned tangent, bitangent and the normal, each scaled by R.
    frames = np.float32(radius) * np.stack([c * t + s * b, c * b - s * t, normal], axis=1)
    return position[:, None, :] + np.matmul(cosine_directions()[None], frames)


def project(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, in depth) of view-space points: frame pixel coordinates (GL's, y up) and
    whether each lies in front of the near plane and before the far one; x and y are
    only meaningful where it does."""
    depth = -points[..., 2]
    in_depth = (depth >= camera.clip_start) & (depth <= camera.clip_end)
    x, y = points[..., 0], points[..., 1]
    if camera.projection == "PERSP":
        inverse = 1.0 / np.where(in_depth, depth, 1.0)
        x, y = x * inverse, y * inverse
    left, right, bottom, top = camera.viewplane()
    w, h = camera.resolution
    return (x - left) * (w / (right - left)), (y - bottom) * (h / (top - bottom)), in_depth


def unseen(x: np.ndarray, y: np.ndarray, in_depth: np.ndarray, window: PixelWindow) -> np.ndarray:
    """Which projected endpoints fall outside ``window``'s frustum."""
    return ~(in_depth & (x >= window.x0) & (x <= window.x1) & (y >= window.y0) & (y <= window.y1))


def within_depth_range(camera: Camera, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Segments from visible points ``start`` to endpoints ``end`` beyond the clip range
    (both (N, 3)), cut where they leave it: their last point a depth buffer can hold,
    whose projection is as far as the segment reaches on screen (a segment running
    beside the frame and on past the far plane still passes beside the frame)."""
    near, far = -start[:, 2], -end[:, 2]
    limit = np.clip(far, camera.clip_start, camera.clip_end)
    change = far - near
    # A hair inside the range, so that the cut point still projects.
    share = (limit - near) / np.where(change != 0, change, 1.0) * (1 - 1e-6)
    return start + share[:, None] * (end - start)


def margins_needed(x: np.ndarray, y: np.ndarray, window: PixelWindow, cap: float) -> tuple[int, int, int, int]:
    """Pixels beyond each side (left, right, bottom, top) of ``window`` that the points
    at frame pixel coordinates (x, y) reach, each capped at ``cap`` of the window's
    width or height and rounded to ``MARGIN_ALIGNMENT``."""
    x, y = x.ravel(), y.ravel()
    if x.size == 0:
        return (0, 0, 0, 0)
    reach = (window.x0 - x.min(), x.max() - window.x1, window.y0 - y.min(), y.max() - window.y1)
    sides = (window.width, window.width, window.height, window.height)
    margins = []
    for past, side in zip(reach, sides, strict=True):
        most = MARGIN_ALIGNMENT * int(cap * side // MARGIN_ALIGNMENT)
        margins.append(min(most, MARGIN_ALIGNMENT * math.ceil(max(0.0, float(past)) / MARGIN_ALIGNMENT)))
    return tuple(margins)


def widened(window: PixelWindow, margins: tuple[int, int, int, int]) -> PixelWindow:
    left, right, bottom, top = margins
    return PixelWindow(window.x0 - left, window.y0 - bottom, window.x1 + right, window.y1 + top)


def measure(frame: Frame, cap: float) -> ScreenVisibility:
    """The frame's ``ScreenVisibility`` for a guard band of at most ``cap`` per side
    (0: none)."""
    position, normal = sampled_points(frame)
    camera = frame.scene.camera
    window = camera.window()
    if len(position) == 0:
        return ScreenVisibility(0.0, 0.0, (0, 0, 0, 0), 0)
    ends = endpoints(position, normal, frame.ao_distance)
    x, y, in_depth = project(camera, ends)
    margins = (0, 0, 0, 0)
    if cap > 0:
        beyond = ~in_depth
        starts = np.broadcast_to(position[:, None, :], ends.shape)[beyond]
        cut_x, cut_y, _ = project(camera, within_depth_range(camera, starts, ends[beyond]))
        margins = margins_needed(np.concatenate([x[in_depth], cut_x]), np.concatenate([y[in_depth], cut_y]),
                                 window, cap)
    without = float(unseen(x, y, in_depth, window).mean())
    with_guard = float(unseen(x, y, in_depth, widened(window, margins)).mean()) if any(margins) else without
    return ScreenVisibility(with_guard, without, margins, len(position))


def is_traced(frame: Frame) -> bool:
    """Whether the frame's G-buffer was traced (``traced_gbuffer.py``), which draws no
    guard band."""
    return frame.notes.get("gbuffer", {}).get("method") == "traced"


class ScreenVisibilityPass(Pass):
    """Measures what the screen-space AO passes cannot see and sizes their guard band."""

    name = "screen_visibility"
    needs = ("gbuffer",)
    makes = ("screen_visibility",)

    def run(self, frame: Frame) -> None:
        cap = 0.0 if is_traced(frame) else GBufferPass.settings(frame).guard_band
        visibility = frame.resources["screen_visibility"] = measure(frame, cap)
        frame.notes["screen_visibility"] = visibility.report()


def note_layer(frame: Frame, layer: str) -> None:
    """Report the frame's measure for screen-space layer ``layer`` (the report's
    ``scene.screen_space.<layer>``) and, when it may be biased, the frame's one warning
    line naming every such layer."""
    visibility = frame.resources["screen_visibility"]
    layers = frame.notes.setdefault("screen_space", {})
    layers[layer] = {"unseen_fraction": round(visibility.unseen_fraction, 4),
                     "likely_biased": visibility.likely_biased, "guard_band": list(visibility.margins)}
    biased = [name for name, entry in layers.items() if entry["likely_biased"]]
    if biased:
        frame.warnings["screen_space"] = (
            f"{', '.join(biased)}: {visibility.unseen_fraction:.0%} of the AO hemisphere within the AO distance "
            f"({frame.ao_distance:g}) lies outside the view (beyond the frame or the near plane), where screen space "
            f"cannot see occluders: these layers may be up to {visibility.unseen_fraction:.2f} too light "
            "(the camera is likely inside an enclosure; ao_rt sees everything)")
