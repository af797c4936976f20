"""The G-buffer against Cycles' own Depth and Normal passes, pixel for pixel.

Cycles is rendered with one sample and its smallest pixel filter, so each of its
pixels is a point sample near the pixel centre, as a rasterizer's is. Coverage may
differ only where a sample that close to the centre can land on either side of an
edge: on silhouette pixels, found in Cycles' own depth.

Depth is computed by both in float32 from the same vertices: a handful of roundings
of relative size u = 2^-24 each (transforms, the intersection or the interpolation),
so even the 99th percentile of the relative difference stays within 32 u. Normals are
interpolated corner normals in both, ours at the pixel centre, Cycles' within 0.005
pixels of it (its smallest filter): off silhouettes that moves a normal by well under
0.05 degrees on these meshes, and float32 unit vectors resolve angles of 0.02 degrees
(arccos(1 - u) = sqrt(2 u) rad), so the 99th percentile stays below 0.1 degrees, except
where Cycles turns a smooth normal towards the viewer (its valid-reflection correction,
where the normal's mirror direction would dip below the face: 1-1.5 % of the pixels of
the low-poly spheres here), which our normal layer, the interpolated normal, does not.
"""

import numpy as np
import pytest

from gi_layers.blender import reference, scenes
from gi_layers.blender.extract import extract
from gilayers_dev.compare import COVERED_BELOW, gbuffer_agreement, silhouettes
from gi_layers.core.render import render_layers

SCENES = {  # name -> resolution override (None: the scene's own)
    "persp": None,
    "ortho_shift": None,
    "instances": None,
    "negative_scale": None,
    "showcase": (320, 180),
}


@pytest.fixture(scope="module", params=list(SCENES))
def pair(request):
    scene = scenes.build(request.param)
    if SCENES[request.param]:
        scenes.set_resolution(scene, *SCENES[request.param])
    arrays = extract(scene)
    ours = render_layers(arrays, ["depth", "normal"]).layers
    theirs, _ = reference.render_reference(scene, scene.view_layers[0], samples=1)
    return ours, theirs, gbuffer_agreement(ours, theirs), arrays.camera


def test_same_size_and_background_conventions(pair):
    ours, theirs, *_ = pair
    assert ours["depth"].shape == theirs["depth"].shape
    background = ours["depth"][..., 0] >= 1e9
    assert np.all(ours["depth"][background] == 1e10) and np.all(ours["normal"][background] == 0)


def test_coverage_differs_only_on_silhouettes(pair):
    agreement = pair[2]
    assert agreement["covered"] > 0.1 * agreement["pixels"]
    assert agreement["coverage_differs_off_silhouette"] == 0


def test_median_relative_depth_error_below_1e_5(pair):
    assert pair[2]["depth_rel_median"] < 1e-5


def test_median_normal_angle_below_half_a_degree(pair):
    assert pair[2]["normal_deg_median"] < 0.5


U = 2.0 ** -24  # float32's relative rounding unit


def test_99th_percentile_relative_depth_error_within_float32_rounding(pair):
    assert pair[2]["depth_rel_p99"] < 32 * U


def view_directions(camera, shape):
    """World-space unit direction of each pixel centre's camera ray."""
    h, w = shape
    left, right, bottom, top = camera.window_viewplane()
    x = left + (right - left) * (np.arange(w) + 0.5) / w
    y = top - (top - bottom) * (np.arange(h) + 0.5) / h  # row 0 at the top
    gx, gy = np.meshgrid(x, y)
    if camera.projection == "ORTHO":
        view = np.broadcast_to(np.array([0.0, 0.0, -1.0]), gx.shape + (3,))
    else:
        view = np.stack([gx, gy, -np.ones_like(gx)], axis=-1)
    world = view @ np.asarray(camera.camera_to_world)[:3, :3].T
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


def test_99th_percentile_normal_angle_below_a_tenth_of_a_degree_off_silhouettes(pair):
    ours, theirs, _, camera = pair
    a, b = ours["normal"].astype(np.float64), theirs["normal"].astype(np.float64)
    depth = theirs["depth"][..., 0]
    both = (ours["depth"][..., 0] < COVERED_BELOW) & (depth < COVERED_BELOW) & ~silhouettes(depth)
    cos = np.sum(a * b, axis=-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-30)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    towards = -view_directions(camera, depth.shape)
    turned = np.sum(b * towards, axis=-1) > np.sum(a * towards, axis=-1) + 1e-4  # Cycles' correction
    assert (both & turned).sum() <= 0.02 * both.sum()
    assert np.percentile(angle[both & ~turned], 99) < 0.1
