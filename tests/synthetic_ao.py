"""Scenes and reference models for the AO tests, in plain numpy (no Blender).

``Corner``: a floor meeting a wall at 90 degrees, seen by a camera looking into the
corner. ``hbao_model`` evaluates the HBAO estimator on planar quads analytically
(ray-traced rather than read from a depth buffer), so a test can compare the GLSL pass
with what the method itself predicts for the same pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gi_layers.core.camera import Camera
from gi_layers.core.graph import Frame
from gi_layers.core.passes import GRAPH
from gi_layers.core.readback import read_texture
from gi_layers.core.scene import SceneArrays, build_mesh
from gi_layers.core import gl
from synthetic import planar_quad, rotation_x, translation


def uv_sphere(radius=1.0, rings=12, segments=24, name="sphere"):
    """A smooth-shaded UV sphere (coarse on purpose: its facets test the angle bias)."""
    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    i = np.arange(rings)[:, None] * segments + np.arange(segments)[None, :]
    j = np.arange(rings)[:, None] * segments + (np.arange(segments)[None, :] + 1) % segments
    a, b, c, d = i, j, j + segments, i + segments
    tris = np.concatenate([np.stack([a, c, b], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    return build_mesh(name, unit * radius, np.arange(len(unit)), unit, tris)


@dataclass
class Corner:
    """Floor z = 0 for y < 0 meeting a wall y = 0 of height ``wall_height``, world Z up.

    The camera stands at (0, -distance, height) looking at the base of the wall, so
    image rows are parallel to the wall: every floor pixel of one row is at the same
    distance from it.
    """

    wall_height: float = 0.35
    distance: float = 3.0
    height: float = 2.0
    width: float = 40.0
    resolution: tuple = (160, 120)
    offset: tuple = (0.0, 0.0, 0.0)  # everything, camera included, moved by this ...
    scale: float = 1.0  # ... after scaling the scene (and the camera's clip range) by this
    extra: tuple = ()  # more (mesh, object_to_world) pairs, before offset and scale

    def world(self):
        return translation(*self.offset) @ np.diag([self.scale, self.scale, self.scale, 1.0])

    def camera_to_world(self):
        """The camera's orthonormal frame (a camera is never scaled, only moved)."""
        tilt = np.arctan2(self.height, self.distance)
        position = self.world() @ np.array([0.0, -self.distance, self.height, 1.0])
        return translation(*position[:3]) @ rotation_x(np.pi / 2 - tilt)

    def camera(self) -> Camera:
        return Camera(resolution=self.resolution, camera_to_world=self.camera_to_world(),
                      clip_start=0.1 * self.scale, clip_end=100.0 * self.scale)

    def quads_world(self):
        w, h = self.width / 2, self.wall_height
        floor = [[-w, -self.width, 0], [w, -self.width, 0], [w, 0, 0], [-w, 0, 0]]
        wall = [[-w, 0, 0], [w, 0, 0], [w, 0, h], [-w, 0, h]]
        return [("floor", floor, (0, 0, 1)), ("wall", wall, (0, -1, 0))]

    def scene(self) -> SceneArrays:
        """Camera-relative instances, made in float64 as extraction makes them."""
        camera = self.camera()
        to_view = np.linalg.inv(camera.camera_to_world) @ self.world()
        pairs = [(planar_quad(name, c, n), np.eye(4)) for name, c, n in self.quads_world()] + list(self.extra)
        meshes = [m for m, _ in pairs]
        return SceneArrays(camera, meshes, np.arange(len(meshes)), np.array([to_view @ m for _, m in pairs]))

    def quads_view(self):
        """The floor's and the wall's corners and unit normals in view space (float64)."""
        to_view = np.linalg.inv(self.camera().camera_to_world) @ self.world()
        out = []
        for _, corners, normal in self.quads_world():
            c = (to_view @ np.c_[np.asarray(corners, float), np.ones(4)].T).T[:, :3]
            n = to_view[:3, :3] @ np.asarray(normal, float)
            out.append((c, n / np.linalg.norm(n)))
        return out

    def floor_rows(self):
        """(row index from the top, distance from the wall) of each floor row, at the centre column."""
        camera, quads = self.camera(), self.quads_view()
        w, h = self.resolution
        rows = np.arange(h)
        pixels = np.stack([np.full(h, w / 2 + 0.5), h - rows - 0.5], axis=-1)
        hit, which = trace(quads, camera, pixels)
        to_world = np.linalg.inv(np.linalg.inv(self.camera().camera_to_world) @ self.world())
        y = (to_world @ np.c_[hit, np.ones(h)].T)[1]
        return [(int(r), float(-y[r])) for r in rows if which[r] == 0]


def pixel_rays(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """View-space ray directions (planar depth 1) through GL window ``pixels`` (x, y),
    for a perspective camera (every ray starts at the eye)."""
    assert camera.projection == "PERSP"
    left, right, bottom, top = camera.window_viewplane()
    w, h = camera.resolution
    x = left + (right - left) * pixels[..., 0] / w
    y = bottom + (top - bottom) * pixels[..., 1] / h
    return np.stack([x, y, -np.ones_like(x)], axis=-1)


def trace(quads, camera: Camera, pixels: np.ndarray):
    """Nearest hit of the camera rays through ``pixels`` with planar convex quads.

    Returns (points (..., 3), index of the quad hit or -1)."""
    rays = pixel_rays(camera, pixels)
    best = np.full(rays.shape[:-1], np.inf)
    which = np.full(rays.shape[:-1], -1)
    for index, (corners, normal) in enumerate(quads):
        denom = rays @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (corners[0] @ normal) / denom
        points = rays * lam[..., None]
        inside = np.isfinite(lam) & (lam > 0)
        for k in range(4):
            edge = corners[(k + 1) % 4] - corners[k]
            inside &= np.cross(edge, points - corners[k]) @ normal >= -1e-12
        depth = np.where(inside, lam, np.inf)  # planar depth: rays have z = -1
        closer = depth < best
        best = np.where(closer, depth, best)
        which = np.where(closer, index, which)
    points = rays * np.where(np.isfinite(best), best, 0.0)[..., None]
    return points, which


def hbao_model(quads, camera: Camera, pixel, radius, steps=None, directions=256, jitters=64,
               angle_bias=0.0, attenuation=False, snap=False):
    """The HBAO estimator at one pixel, evaluated on exact geometry.

    Follows the shader: Nd evenly spaced screen directions (here many, which is the
    mean over the random rotation), each marched from one pixel out to R projected at
    the pixel's depth; each sample's elevation sin(alpha) = D.v/|D| is compared with
    the tangent angle in the sample's own azimuth, raised by ``angle_bias``; samples
    beyond R or on the background are skipped, and the horizon is accumulated with
    W(r) (sin h_new - sin h_old). ``steps=None`` is the limit of infinitely many steps
    (a fine march, the continuous horizon); otherwise the mean over ``jitters`` evenly
    spaced start offsets of the shader's jittered steps, optionally snapped to texel
    centres as the shader does.
    """
    w, h = camera.resolution
    centre = np.asarray(pixel, dtype=np.float64)
    p, which = trace(quads, camera, centre[None])
    p, n = p[0], quads[which[0]][1]
    v = -p / np.linalg.norm(p)
    left, right, bottom, top = camera.window_viewplane()
    per_unit = np.array([w / (right - left), h / (top - bottom)]) / -p[2]
    theta = 2 * np.pi * (np.arange(directions) + 0.5) / directions
    line = np.stack([np.cos(theta), np.sin(theta)], -1) * radius * per_unit  # (Nd, 2) pixels
    length = np.linalg.norm(line, axis=-1)
    unit = line / length[:, None]
    if steps is None:
        fractions = np.linspace(0.0, 1.0, 2001)[None, :]  # one fine march
    else:
        jitter = (np.arange(jitters) + 0.5) / jitters
        fractions = (np.arange(steps)[None, :] + jitter[:, None]) / steps  # (J, S)
    # distance in pixels along each line: (Nd, J, S)
    along = 1.0 + fractions[None] * (length[:, None, None] - 1.0)
    at = centre + unit[:, None, None, :] * along[..., None]
    if snap:
        at = np.floor(at) + 0.5
    on_screen = np.all((at >= 0) & (at < (w, h)), axis=-1)
    on_screen = np.minimum.accumulate(on_screen, axis=-1)  # the march stops at the border
    s, hit = trace(quads, camera, at)
    d = s - p
    r2 = np.sum(d * d, axis=-1)
    along_v = d @ v
    across = d - along_v[..., None] * v
    across_len = np.linalg.norm(across, axis=-1)
    valid = on_screen & (hit >= 0) & (r2 < radius * radius) & (across_len > 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_elev = along_v / np.sqrt(r2)
        u = across / across_len[..., None]
        t = np.arctan2(-(u @ n), max(n @ v, 1e-4))
    above = sin_elev - np.sin(np.minimum(t + angle_bias, np.pi / 2))
    above = np.where(valid, above, 0.0)
    horizon = np.maximum.accumulate(np.maximum(above, 0.0), axis=-1)
    rise = np.diff(horizon, axis=-1, prepend=0.0)
    weight = 1.0 - r2 / radius**2 if attenuation else 1.0
    per_direction = np.sum(np.where(valid, weight * rise, 0.0), axis=-1)  # (Nd, J)
    return float(1.0 - per_direction.mean())


def render_raw(scene: SceneArrays, layer: str, settings: dict | None = None):
    """(raw AO texture before blur/upsampling, final layer) of one AO pass."""
    from gi_layers.core.params import validate

    frame = Frame(scene=scene, settings=validate(settings or {}, GRAPH.passes))
    with gl.current():
        try:
            for pass_class in GRAPH.plan([layer]).passes:
                pass_class().run(frame)
            raw = read_texture(frame.resources[f"{layer}:raw"].texture, 1)[..., 0].copy()
            final = frame.resources[layer][..., 0].copy()
        finally:
            frame.release()
    return raw, final
