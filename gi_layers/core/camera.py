"""Blender's camera model in plain numpy.

The G-buffer must land on exactly the pixels Cycles renders, so the view plane is
computed the way Blender does (``BKE_camera_params_compute_viewplane``): the sensor
fit picks which image side the sensor spans, shift is a fraction of that side,
pixel aspect stretches the vertical extent, and the render border selects a
sub-window of the full frame. Pixel centres sit at half-integers of that frame, as in
Cycles' raster space. Everything here is float64; only the final matrix is cast.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SceneError

SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")
PROJECTIONS = ("PERSP", "ORTHO")


@dataclass(frozen=True)
class PixelWindow:
    """A rectangle of the full frame's pixels, x to the right, y up from the bottom."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        return self.y1 - self.y0


@dataclass(frozen=True)
class Camera:
    """Blender camera settings that decide where each pixel looks.

    ``camera_to_world`` is the orthonormal camera frame (Blender normalises away any
    object scale on cameras); it only rotates normals into world space, since all
    geometry is already given relative to the camera.
    """

    projection: str = "PERSP"
    lens_mm: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    ortho_scale: float = 6.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    clip_start: float = 0.1
    clip_end: float = 100.0
    resolution: tuple[int, int] = (1920, 1080)
    pixel_aspect: tuple[float, float] = (1.0, 1.0)
    border: tuple[float, float, float, float] | None = None
    crop_to_border: bool = False
    camera_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if self.projection not in PROJECTIONS:
            raise SceneError(
                f"camera projection {self.projection!r} is not supported: GI Layers renders "
                "perspective and orthographic cameras (panoramic cameras are refused)"
            )
        if self.sensor_fit not in SENSOR_FITS:
            raise SceneError(f"unknown sensor fit {self.sensor_fit!r}; expected one of {SENSOR_FITS}")
        w, h = self.resolution
        if int(w) != w or int(h) != h or w < 1 or h < 1:
            raise SceneError(f"resolution must be at least 1x1 whole pixels, got {w}x{h}")
        if not (0.0 < self.clip_start < self.clip_end) or not np.isfinite(self.clip_end):
            raise SceneError(
                f"camera clip range must satisfy 0 < start < end, got {self.clip_start}..{self.clip_end}"
            )
        if self.projection == "PERSP" and not self.lens_mm > 0:
            raise SceneError(f"camera focal length must be positive, got {self.lens_mm}")
        if self.projection == "ORTHO" and not self.ortho_scale > 0:
            raise SceneError(f"orthographic scale must be positive, got {self.ortho_scale}")
        if min(self.pixel_aspect) <= 0:
            raise SceneError(f"pixel aspect must be positive, got {self.pixel_aspect}")
        if self.border is not None:
            xmin, ymin, xmax, ymax = self.border
            if not (0 <= xmin < xmax <= 1 and 0 <= ymin < ymax <= 1):
                raise SceneError(f"render border must lie inside [0, 1] with min < max, got {self.border}")
        m = np.asarray(self.camera_to_world, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise SceneError("camera matrix must be a finite 4x4 matrix")
        object.__setattr__(self, "camera_to_world", m)

    # -- the view plane -------------------------------------------------------------

    def resolved_sensor_fit(self) -> str:
        """AUTO fits the sensor to the larger side, measured with pixel aspect."""
        if self.sensor_fit != "AUTO":
            return self.sensor_fit
        w, h = self.resolution
        ax, ay = self.pixel_aspect
        return "HORIZONTAL" if ax * w >= ay * h else "VERTICAL"

    def viewplane(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of the full frame.

        Perspective: on the plane at distance 1 in front of the camera.
        Orthographic: in view units. Follows ``BKE_camera_params_compute_viewplane``.
        """
        w, h = self.resolution
        ax, ay = self.pixel_aspect
        ycor = ay / ax
        sensor = self.sensor_height if self.sensor_fit == "VERTICAL" else self.sensor_width
        size = self.ortho_scale if self.projection == "ORTHO" else sensor / self.lens_mm
        viewfac = w if self.resolved_sensor_fit() == "HORIZONTAL" else ycor * h
        pixsize = size / viewfac
        dx = self.shift_x * viewfac
        dy = self.shift_y * viewfac
        return (
            pixsize * (-0.5 * w + dx),
            pixsize * (0.5 * w + dx),
            pixsize * (-0.5 * ycor * h + dy),
            pixsize * (0.5 * ycor * h + dy),
        )

    def window(self) -> PixelWindow:
        """Pixels that are rendered: the whole frame, or the border's (truncated like Blender)."""
        w, h = self.resolution
        if self.border is None:
            return PixelWindow(0, 0, w, h)
        # Blender multiplies in float32 and truncates; doing the same keeps 0.9 * 120 at 108.
        xmin, ymin, xmax, ymax = (np.float32(v) for v in self.border)
        fw, fh = np.float32(w), np.float32(h)
        win = PixelWindow(int(xmin * fw), int(ymin * fh), int(xmax * fw), int(ymax * fh))
        if win.width < 1 or win.height < 1:
            raise SceneError(f"render border {self.border} covers no whole pixel at {w}x{h}")
        return win

    def output_size(self) -> tuple[int, int]:
        """(width, height) of the layers: the border when cropping, else the full frame."""
        if self.border is not None and self.crop_to_border:
            win = self.window()
            return win.width, win.height
        return self.resolution

    def projection_matrix(self, window: PixelWindow | None = None) -> np.ndarray:
        """OpenGL clip matrix for ``window`` (default: the rendered window), float64.

        The frustum is the view plane cut to the window's pixels, so a sub-window
        renders exactly the pixels it would have in the full frame.
        """
        window = window or self.window()
        w, h = self.resolution
        left, right, bottom, top = self.viewplane()
        px = (right - left) / w
        py = (top - bottom) / h
        l, r = left + window.x0 * px, left + window.x1 * px
        b, t = bottom + window.y0 * py, bottom + window.y1 * py
        n, f = self.clip_start, self.clip_end
        m = np.zeros((4, 4))
        if self.projection == "PERSP":
            l, r, b, t = l * n, r * n, b * n, t * n
            m[0, 0] = 2 * n / (r - l)
            m[0, 2] = (r + l) / (r - l)
            m[1, 1] = 2 * n / (t - b)
            m[1, 2] = (t + b) / (t - b)
            m[2, 2] = -(f + n) / (f - n)
            m[2, 3] = -2 * f * n / (f - n)
            m[3, 2] = -1.0
        else:
            m[0, 0] = 2 / (r - l)
            m[0, 3] = -(r + l) / (r - l)
            m[1, 1] = 2 / (t - b)
            m[1, 3] = -(t + b) / (t - b)
            m[2, 2] = -2 / (f - n)
            m[2, 3] = -(f + n) / (f - n)
            m[3, 3] = 1.0
        return m

    def window_viewplane(self, window: PixelWindow | None = None) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) of ``window``'s pixels, in ``viewplane`` units.

        Screen-space passes turn a pixel and its depth back into a view-space point with
        it: perspective ``(x, y, -1) * depth``, orthographic ``(x, y, -depth)``.
        """
        window = window or self.window()
        w, h = self.resolution
        left, right, bottom, top = self.viewplane()
        px, py = (right - left) / w, (top - bottom) / h
        return (left + window.x0 * px, left + window.x1 * px, bottom + window.y0 * py, bottom + window.y1 * py)

    def world_to_camera(self) -> np.ndarray:
        """Inverse of the camera frame, float64: what makes geometry camera-relative."""
        return np.linalg.inv(self.camera_to_world)

    def rotation_to_world(self) -> np.ndarray:
        """3x3 rotation taking view-space directions to world space."""
        return self.camera_to_world[:3, :3].copy()


def orthonormal_frame(matrix: np.ndarray) -> np.ndarray:
    """Strip scale and shear from a camera's world matrix, keeping its position.

    Blender renders through ``normalize_m4`` of the camera matrix: a scaled camera
    object looks exactly like an unscaled one.
    """
    m = np.array(matrix, dtype=np.float64)
    axes = m[:3, :3]
    lengths = np.linalg.norm(axes, axis=0)
    if np.any(lengths == 0) or not np.all(np.isfinite(m)):
        raise SceneError("the camera's world matrix is degenerate (zero scale or non-finite)")
    m[:3, :3] = axes / lengths
    return m
