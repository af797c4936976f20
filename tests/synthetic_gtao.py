"""Scenes and exact answers for the GTAO tests: an open plane, a 90-degree corner and a box on a floor.

The corner is a floor (z = 0, normal +Z) meeting a wall (y = 0, normal -Y). For a floor
point at distance x from the wall, a direction w of the upper hemisphere is blocked
within R exactly when its ray meets the wall plane closer than R, i.e. w_y > x / R
(for a wall tall and wide enough that every such hit lands on it). The cosine-weighted
measure of a set of hemisphere directions is the area of its projection onto the
floor's unit disk (Nusselt's analogue), here the disk segment y > c, c = x / R, so

    AO(x) = 1 - (acos(c) - c sqrt(1 - c^2)) / pi.

``corner_visibility_quadrature`` integrates the same visibility numerically for a
finite wall, without that closed form; the tests check the two agree.
"""

import numpy as np

from gi_layers.core.camera import Camera
from gi_layers.core.scene import SceneArrays
from synthetic import aligned_box, planar_quad


def look_at(position, target, up=(0.0, 0.0, 1.0)):
    """Camera-to-world matrix of a camera at ``position`` looking at ``target`` (+Y up)."""
    position = np.asarray(position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, true_up, -forward, position
    return m


def world_scene(meshes, camera_to_world, ao_distance=1.0, **camera_settings):
    """Meshes given in world space (identity object matrices), seen by a camera."""
    camera = Camera(**{"resolution": (160, 120), **camera_settings, "camera_to_world": camera_to_world})
    to_camera = np.linalg.inv(camera_to_world)
    return SceneArrays(camera, list(meshes), np.arange(len(meshes)),
                       np.array([to_camera] * len(meshes)), ao_distance=ao_distance)


def corner_meshes(width=8.0, floor_depth=6.0, wall_height=3.0):
    floor = planar_quad("floor", [(-width / 2, -floor_depth, 0), (width / 2, -floor_depth, 0),
                                (width / 2, 0, 0), (-width / 2, 0, 0)], (0, 0, 1))
    wall = planar_quad("wall", [(-width / 2, 0, 0), (width / 2, 0, 0),
                              (width / 2, 0, wall_height), (-width / 2, 0, wall_height)], (0, -1, 0))
    return floor, wall


def world_positions(scene, depth):
    """World-space points of each pixel from the planar depth layer (full frame, no border)."""
    camera = scene.camera
    w, h = camera.resolution
    left, right, bottom, top = camera.window_viewplane()
    xs = left + (np.arange(w) + 0.5) / w * (right - left)
    ys = top - (np.arange(h) + 0.5) / h * (top - bottom)  # row 0 at the top
    px, py = np.meshgrid(xs, ys)
    d = depth.astype(np.float64)
    view = np.stack([px * d, py * d, -d, np.ones_like(d)], axis=-1)
    return (view @ camera.camera_to_world.T)[..., :3]


def corner_visibility(x, radius):
    """Exact cosine-weighted visibility within ``radius`` at distance ``x`` from the wall."""
    c = np.clip(np.asarray(x, dtype=np.float64) / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(c) - c * np.sqrt(1.0 - c * c)) / np.pi


def corner_visibility_quadrature(x, radius, wall_height, wall_half_width, n=800):
    """The same by midpoint quadrature over the hemisphere (polar angle, azimuth).

    A direction is blocked if its ray from (0, -x, 0) meets the wall rectangle
    (|X| <= wall_half_width, 0 <= Z <= wall_height) at a distance below ``radius``.
    """
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * (2 * np.pi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    wx, wy, wz = np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where(wy > 0, x / wy, np.inf)
    hit = (dist < radius) & (np.abs(dist * wx) <= wall_half_width) & (dist * wz <= wall_height)
    # cos(theta) sin(theta) dtheta dphi / pi: the cosine-weighted measure, total 1.
    weight = np.cos(t) * np.sin(t) * (np.pi / 2 / n) * (np.pi / n) / np.pi
    return 1.0 - float(np.sum(weight * hit))


def corner_bent_normal_quadrature(x, radius, wall_height, wall_half_width, n=800):
    """The exact bent normal there: the cosine-weighted mean of the open directions
    (world space, unit), by the same quadrature."""
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * (2 * np.pi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    w = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where(w[..., 1] > 0, x / w[..., 1], np.inf)
    hit = (dist < radius) & (np.abs(dist * w[..., 0]) <= wall_half_width) & (dist * w[..., 2] <= wall_height)
    weight = np.cos(t) * np.sin(t) * ~hit
    moment = np.sum(weight[..., None] * w, axis=(0, 1))
    return moment / np.linalg.norm(moment)


def box_visibility_quadrature(point, normal, radius, boxes, n=400):
    """Cosine-weighted visibility within ``radius`` at ``point`` (normal ``normal``)
    of the hemisphere, blocked by axis-aligned boxes ((low, high) pairs), by midpoint
    quadrature over polar angle and azimuth about the normal."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * (2 * np.pi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    d = (np.sin(t) * np.cos(p))[..., None] * u + (np.sin(t) * np.sin(p))[..., None] * w + np.cos(t)[..., None] * normal
    blocked = np.zeros(t.shape, dtype=bool)
    origin = np.asarray(point, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        for low, high in boxes:
            t0 = (np.asarray(low) - origin) / d
            t1 = (np.asarray(high) - origin) / d
            near = np.nanmax(np.minimum(t0, t1), axis=-1)
            far = np.nanmin(np.maximum(t0, t1), axis=-1)
            blocked |= (near <= far) & (far > 0) & (np.maximum(near, 0) < radius)
    weight = np.cos(t) * np.sin(t) * (np.pi / 2 / n) * (np.pi / n) / np.pi
    return 1.0 - float(np.sum(weight * blocked))


def box_on_floor_scene(resolution=(320, 240), ao_distance=0.5):
    """A unit cube standing on a wide floor, seen from above and in front: the contact
    shadow on the floor in front of it is smooth and fills a region of the frame."""
    floor = planar_quad("floor", [(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)], (0, 0, 1))
    cube = aligned_box("cube", (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0))
    camera = look_at((0.0, -3.0, 2.6), (0.0, 0.0, 0.2))
    return world_scene([floor, cube], camera, ao_distance=ao_distance, resolution=resolution, lens_mm=35.0)


def short_period_error(error, shortest_smooth_period=8.0):
    """How much of an error image lies at spatial periods shorter than
    ``shortest_smooth_period`` pixels, where a per-pixel dither lives (a smooth bias does
    not): (that share of its energy, its RMS). The error's mean is removed and a 2D Hann
    window keeps the region's borders out of the spectrum; the RMS is the window's,
    rescaled to the unwindowed signal."""
    e = np.asarray(error, dtype=np.float64)
    e = e - e.mean()
    window = np.hanning(e.shape[0])[:, None] * np.hanning(e.shape[1])[None, :]
    power = np.abs(np.fft.fft2(e * window)) ** 2
    fy, fx = np.fft.fftfreq(e.shape[0])[:, None], np.fft.fftfreq(e.shape[1])[None, :]
    short = np.hypot(fx, fy) >= 1.0 / shortest_smooth_period
    share = float(power[short].sum() / power.sum())
    # Parseval: the spectrum's sum is N times the windowed signal's sum of squares.
    rms = np.sqrt(power[short].sum() / e.size ** 2 / np.mean(window ** 2))
    return share, float(rms)
