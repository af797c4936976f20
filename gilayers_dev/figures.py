"""Figures for the benchmarks, drawn with numpy and OpenImageIO only.

Why not matplotlib: the project's environments pin every package (bpy 4.5 holds numpy
below 2), and an error-against-time scatter with Pareto fronts and a labelled contact
sheet need only lines, markers and text. OpenImageIO, already a dependency for EXR,
renders the text with the fonts it ships. Images are float RGB (H, W, 3) in [0, 1],
row 0 at the top, written with ``preview.write_png``.
"""

from __future__ import annotations

import itertools
import math
from typing import Sequence

import numpy as np

from gi_layers.core.output_files import openimageio

# Distinguishable on white, one per method, in the order methods are met.
PALETTE = ((0.12, 0.47, 0.71), (1.00, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
           (0.58, 0.40, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.50, 0.50, 0.50))
MARKERS = ("circle", "square", "diamond", "triangle")


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both time and error (lower is
    better in both), ordered by time: the best error each time budget can buy."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


class Canvas:
    """An RGB image to draw on with anti-aliased primitives."""

    def __init__(self, width: int, height: int, background=(1.0, 1.0, 1.0)):
        self.pixels = np.empty((height, width, 3), dtype=np.float32)
        self.pixels[...] = background

    @property
    def size(self) -> tuple[int, int]:
        return self.pixels.shape[1], self.pixels.shape[0]

    def _blend(self, x0, y0, coverage: np.ndarray, color) -> None:
        h, w = coverage.shape
        region = self.pixels[y0:y0 + h, x0:x0 + w]
        c = coverage[: region.shape[0], : region.shape[1], None]
        region[...] = region * (1 - c) + np.asarray(color, dtype=np.float32) * c

    def _shape(self, bounds, distance, color) -> None:
        """Fill where ``distance(xs, ys)`` (pixels, negative inside) is below 0.5."""
        w, h = self.size
        x0, y0 = max(0, int(math.floor(bounds[0])) - 1), max(0, int(math.floor(bounds[1])) - 1)
        x1, y1 = min(w, int(math.ceil(bounds[2])) + 2), min(h, int(math.ceil(bounds[3])) + 2)
        if x1 <= x0 or y1 <= y0:
            return
        ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32) + 0.5
        self._blend(x0, y0, np.clip(0.5 - distance(xs, ys), 0.0, 1.0), color)

    def line(self, a, b, color, width: float = 1.5) -> None:
        (ax, ay), (bx, by) = a, b
        dx, dy = bx - ax, by - ay
        length2 = max(dx * dx + dy * dy, 1e-12)

        def distance(xs, ys):
            t = np.clip(((xs - ax) * dx + (ys - ay) * dy) / length2, 0.0, 1.0)
            return np.hypot(xs - (ax + t * dx), ys - (ay + t * dy)) - width / 2

        pad = width
        self._shape((min(ax, bx) - pad, min(ay, by) - pad, max(ax, bx) + pad, max(ay, by) + pad), distance, color)

    def polyline(self, points, color, width: float = 1.5) -> None:
        for a, b in itertools.pairwise(points):
            self.line(a, b, color, width)

    def rect(self, x0, y0, x1, y1, color) -> None:
        self._shape((x0, y0, x1, y1), lambda xs, ys: np.maximum(np.maximum(x0 - xs, xs - x1),
                                                                 np.maximum(y0 - ys, ys - y1)), color)

    def marker(self, x, y, shape: str, color, size: float = 5.0) -> None:
        r = size
        if shape == "circle":
            distance = lambda xs, ys: np.hypot(xs - x, ys - y) - r  # noqa: E731
        elif shape == "square":
            distance = lambda xs, ys: np.maximum(np.abs(xs - x), np.abs(ys - y)) - r * 0.85  # noqa: E731
        elif shape == "diamond":
            distance = lambda xs, ys: (np.abs(xs - x) + np.abs(ys - y)) / math.sqrt(2) - r * 0.8  # noqa: E731
        else:  # triangle, pointing up
            def distance(xs, ys):
                qx, qy = np.abs(xs - x), ys - y
                return np.maximum(qx * 0.866 + qy * 0.5 - r * 0.5, -qy - r * 0.5) / 0.9
        self._shape((x - r - 1, y - r - 1, x + r + 1, y + r + 1), distance, color)

    def text(self, x, y, text: str, size: int = 14, color=(0.0, 0.0, 0.0), align: str = "left") -> None:
        """Text with its baseline at ``y``; ``align`` left, center or right of ``x``."""
        oiio = openimageio()
        box = oiio.ImageBufAlgo.text_size(text, size, "")
        width = box.xend - box.xbegin
        if align == "center":
            x -= width / 2
        elif align == "right":
            x -= width
        w, h = self.size
        buf = oiio.ImageBuf(oiio.ImageSpec(w, h, 1, oiio.FLOAT))
        oiio.ImageBufAlgo.render_text(buf, int(round(x)), int(round(y)), text, size, "", (1.0,))
        coverage = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(h, w)
        self._blend(0, 0, coverage, color)

    def image(self, x, y, rgb: np.ndarray) -> None:
        h, w = rgb.shape[:2]
        self.pixels[y:y + h, x:x + w] = rgb[: self.size[1] - y, : self.size[0] - x]


def _log_ticks(lo: float, hi: float) -> list[float]:
    """1, 2, 5 times powers of ten inside [lo, hi] (fewer when the range is wide)."""
    ticks = []
    for exponent in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1):
        for mantissa in ((1, 2, 5) if math.log10(hi / lo) < 3 else (1,)):
            v = mantissa * 10.0 ** exponent
            if lo <= v <= hi:
                ticks.append(v)
    return ticks


def _nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    raw = (hi - lo) / count
    step = 10 ** math.floor(math.log10(raw))
    step *= next(m for m in (1, 2, 5, 10) if m * step >= raw)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]


def _time_label(seconds: float) -> str:
    if seconds >= 1:
        return f"{seconds:g} s"
    return f"{seconds * 1e3:g} ms"


def error_time_plot(series: dict[str, list[tuple[float, float, str]]], title: str, ylabel: str = "mean absolute error",
                    size=(1200, 760), note: str = "") -> np.ndarray:
    """Error against time, time on a log axis: each method's points and the line of
    its Pareto front. ``series`` maps a method to (seconds, error, point label)."""
    canvas = Canvas(*size)
    left, right, top, bottom = 90, size[0] - 230, 50, size[1] - 70
    points = [p for pts in series.values() for p in pts if p[0] > 0 and math.isfinite(p[1])]
    if not points:
        canvas.text(size[0] / 2, size[1] / 2, "no data", 18, align="center")
        return canvas.pixels
    t_lo, t_hi = min(p[0] for p in points), max(p[0] for p in points)
    t_lo, t_hi = t_lo / 1.5, t_hi * 1.5
    e_hi = max(p[1] for p in points) * 1.08
    e_lo = 0.0

    def to_px(t, e):
        x = left + (math.log10(t) - math.log10(t_lo)) / (math.log10(t_hi) - math.log10(t_lo)) * (right - left)
        y = bottom - (e - e_lo) / (e_hi - e_lo) * (bottom - top)
        return x, y

    grid, axis = (0.88, 0.88, 0.88), (0.2, 0.2, 0.2)
    for t in _log_ticks(t_lo, t_hi):
        x, _ = to_px(t, 0)
        canvas.line((x, top), (x, bottom), grid, 1.0)
        canvas.text(x, bottom + 20, _time_label(t), 13, axis, "center")
    for e in _nice_ticks(e_lo, e_hi):
        _, y = to_px(t_lo, e)
        canvas.line((left, y), (right, y), grid, 1.0)
        canvas.text(left - 8, y + 5, f"{e:.3g}", 13, axis, "right")
    canvas.line((left, bottom), (right, bottom), axis, 1.5)
    canvas.line((left, top), (left, bottom), axis, 1.5)
    canvas.text((left + right) / 2, size[1] - 22, "time per frame (log scale)", 15, axis, "center")
    canvas.text(left - 70, top - 18, ylabel, 15, axis)
    canvas.text((left + right) / 2, 28, title, 18, (0, 0, 0), "center")
    for k, (method, pts) in enumerate(series.items()):
        color, shape = PALETTE[k % len(PALETTE)], MARKERS[k % len(MARKERS)]
        pts = [p for p in pts if p[0] > 0 and math.isfinite(p[1])]
        front = pareto_front([(p[0], p[1]) for p in pts])
        canvas.polyline([to_px(pts[i][0], pts[i][1]) for i in front], color, 2.0)
        for t, e, label in pts:
            x, y = to_px(t, e)
            canvas.marker(x, y, shape, color, 5.0)
            canvas.text(x + 7, y - 6, label, 11, tuple(0.5 * c for c in color))
        ly = top + 10 + 26 * k
        canvas.marker(right + 30, ly, shape, color, 6.0)
        canvas.line((right + 18, ly), (right + 42, ly), color, 2.0)
        canvas.text(right + 52, ly + 5, method, 15, (0, 0, 0))
    if note:
        canvas.text(right + 18, top + 26 * len(series) + 30, "lines: Pareto fronts", 12, (0.3, 0.3, 0.3))
        for i, part in enumerate(note.split("\n")):
            canvas.text(right + 18, top + 26 * len(series) + 50 + 17 * i, part, 12, (0.3, 0.3, 0.3))
    return canvas.pixels


def error_colors(error: np.ndarray, scale: float = 0.25) -> np.ndarray:
    """Signed error as colour: blue where too dark (negative), red where too light,
    white for none, full colour at ``scale``; NaN (not compared) grey."""
    e = np.clip(np.nan_to_num(error, nan=0.0) / scale, -1.0, 1.0)[..., None]
    rgb = np.where(e > 0, 1 - e * np.array([0.0, 1.0, 1.0]), 1 + e * np.array([1.0, 1.0, 0.0]))
    return np.where(np.isnan(error)[..., None], 0.6, rgb).astype(np.float32)


def labelled_grid(rows: list[tuple[str, list[tuple[str, np.ndarray]]]], tile_width: int = 320, gap: int = 6,
                  title: str = "") -> np.ndarray:
    """Rows of captioned tiles (each (H, W, 3) in [0, 1], resized to ``tile_width``),
    a row label on the left: the contact sheet of a benchmark."""
    def fit(img):
        h, w = img.shape[:2]
        th = max(1, round(h * tile_width / w))
        ys = np.minimum((np.arange(th) + 0.5) * h / th, h - 1).astype(int)
        xs = np.minimum((np.arange(tile_width) + 0.5) * w / tile_width, w - 1).astype(int)
        return img[ys][:, xs]

    fitted = [(label, [(caption, fit(t)) for caption, t in tiles]) for label, tiles in rows]
    label_w, caption_h, title_h = 150, 20, 36 if title else 0
    columns = max(len(tiles) for _, tiles in fitted)
    heights = [max(t.shape[0] for _, t in tiles) for _, tiles in fitted]
    width = label_w + columns * (tile_width + gap)
    height = title_h + sum(h + caption_h + gap for h in heights)
    canvas = Canvas(width, height)
    if title:
        canvas.text(width / 2, 24, title, 17, align="center")
    y = title_h
    for (label, tiles), h in zip(fitted, heights, strict=True):
        canvas.text(8, y + caption_h + h / 2, label, 14)
        for c, (caption, tile) in enumerate(tiles):
            x = label_w + c * (tile_width + gap)
            canvas.text(x + tile_width / 2, y + 15, caption, 12, align="center")
            canvas.image(x, y + caption_h, tile)
        y += h + caption_h + gap
    return canvas.pixels
