"""SSAO against its own estimator, evaluated exactly in Python for a concave corner.

SSAO does not estimate Cycles' cosine-weighted AO: it counts the kernel points that
fall inside geometry. For a floor meeting a wall that count has a closed form per
pixel (a kernel point is occluded exactly when it lies behind the wall plane), so the
shader must reproduce it up to depth-buffer quantisation at the wall's edge.
"""

import numpy as np

from gi_layers.core.passes.ssao import hemisphere_kernel
from gi_layers.core.render import render_layers
from gi_layers.core.scene import build_mesh
from synthetic import rotation_x, scene_of, translation

RADIUS = 0.5
WALL_Y = 1.0


def pcg3d(v):
    """The shader's hash (common/sampling.glsl), in uint32 numpy arithmetic."""
    v = v.astype(np.uint32) * np.uint32(1664525) + np.uint32(1013904223)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    x = x + y * z; y = y + z * x; z = z + x * y
    x ^= x >> np.uint32(16); y ^= y >> np.uint32(16); z ^= z >> np.uint32(16)
    x = x + y * z; y = y + z * x; z = z + x * y
    return np.stack([x, y, z], -1).astype(np.float64) / 4294967296.0


def corner_scene():
    """Floor z=0 (y < WALL_Y) and a wall y=WALL_Y facing -y, seen from the front and above."""
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    floor = build_mesh("floor", np.array([[-5, -5, 0], [5, -5, 0], [5, WALL_Y, 0], [-5, WALL_Y, 0]], float),
                       np.arange(4), np.tile([0, 0, 1.0], (4, 1)), quad)
    wall = build_mesh("wall", np.array([[-5, WALL_Y, 0], [5, WALL_Y, 0], [5, WALL_Y, 5], [-5, WALL_Y, 5]], float),
                      np.arange(4), np.tile([0, -1.0, 0], (4, 1)), np.array([[0, 2, 1], [0, 3, 2]]))
    camera_to_world = translation(0, -2.0, 2.0) @ rotation_x(np.radians(50))
    to_camera = np.linalg.inv(camera_to_world)
    return scene_of([(floor, to_camera), (wall, to_camera)], camera_to_world=camera_to_world,
                    resolution=(160, 120), clip_end=100.0), camera_to_world


def expected_ssao(depth, camera, camera_to_world, samples, noise_size, bias):
    h, w = depth.shape
    left, right, bottom, top = camera.window_viewplane()
    gy, gx = np.mgrid[0:h, 0:w]
    gl_y = h - 1 - gy  # rows are stored top first; GL counts from the bottom
    px = left + (gx + 0.5) / w * (right - left)
    py = bottom + (gl_y + 0.5) / h * (top - bottom)
    p_view = np.stack([px * depth, py * depth, -depth], -1)
    rotation = camera_to_world[:3, :3]
    n = rotation.T @ [0, 0, 1.0]  # the floor normal in view space
    noise = pcg3d(np.stack([gx % noise_size, gl_y % noise_size, np.full_like(gx, 17)], -1))[..., :2] * 2 - 1
    rv = np.concatenate([noise, np.zeros_like(noise[..., :1])], -1)
    tangent = rv - n * (rv @ n)[..., None]
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    bitangent = np.cross(n, tangent)
    kernel = hemisphere_kernel(samples).astype(np.float64)
    offsets = (kernel[:, 0, None, None, None] * tangent + kernel[:, 1, None, None, None] * bitangent
               + kernel[:, 2, None, None, None] * n) * RADIUS
    world_y = ((p_view + offsets) @ rotation.T)[..., 1] + camera_to_world[1, 3]
    occluded = world_y > WALL_Y + bias * RADIUS
    return 1.0 - occluded.mean(axis=0)


def test_ssao_reproduces_its_estimator_on_a_concave_corner():
    scene, camera_to_world = corner_scene()
    samples, noise_size, bias = 32, 4, 0.025
    result = render_layers(scene, ["ao_ssao", "depth", "normal"], {
        "ao_distance": RADIUS, "ao_ssao.samples": samples, "ao_ssao.blur_radius": 0,
        "ao_ssao.noise_size": noise_size, "ao_ssao.bias": bias, "ao_ssao.radius_scale": 1.0,
        "ao_ssao.resolution": 1.0})
    depth = result.layers["depth"][..., 0].astype(np.float64)
    floor = (result.layers["normal"][..., 2] > 0.99) & (depth < 1e9)
    expected = expected_ssao(depth, scene.camera, camera_to_world, samples, noise_size, bias)
    ao = result.layers["ao_ssao"][..., 0]
    near_wall = floor & (expected < 0.999)
    assert near_wall.sum() > 500, "the corner must fill a good part of the frame"
    diff = ao[near_wall] - expected[near_wall]
    # Per pixel, only kernel points within about a pixel of the wall plane may disagree
    # (the depth buffer is sampled at texel centres): a few of 32 points, rarely.
    assert np.mean(np.abs(diff)) < 0.02 and abs(np.mean(diff)) < 0.01
    assert np.percentile(np.abs(diff), 95) <= 3 / samples + 1e-6
    # Where no kernel point reaches the wall plane at all, nothing occludes.
    clear = expected_ssao(depth, scene.camera, camera_to_world, samples, noise_size, bias=0.0) == 1.0
    assert (floor & clear).sum() > 1000 and np.all(ao[floor & clear] > 1 - 1e-6)
