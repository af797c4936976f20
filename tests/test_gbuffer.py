"""G-buffer on array scenes: exact depth, Cycles' normal conventions, stiff transforms."""

import numpy as np
import pytest

from gi_layers.core.errors import SceneError
from gi_layers.core.render import render_layers
from gi_layers.core.scene import build_mesh
from synthetic import box, quad, rotation_x, scale, scene_of, translation

FLOAT_NOISE = 1e-6  # relative; float32 interpolation of view-space depth


def centre(layer):
    h, w = layer.shape[:2]
    return layer[h // 2, w // 2]


def test_a_facing_plane_has_its_exact_depth_and_faces_the_camera():
    result = render_layers(scene_of([(quad(2.0), translation(z=-5))]), ["depth", "normal"])
    depth, normal = result.layers["depth"][..., 0], result.layers["normal"]
    covered = depth < 1e9
    assert covered.sum() > 100
    np.testing.assert_allclose(depth[covered], 5.0, rtol=FLOAT_NOISE)
    assert np.abs(normal[covered] - [0, 0, 1]).max() < 1e-6
    assert np.all(depth[~covered] == 1e10) and np.all(normal[~covered] == 0)


def test_planar_depth_is_along_the_view_axis_not_the_ray():
    # A wide plane: off-centre pixels are farther along their rays but not along -Z.
    result = render_layers(scene_of([(quad(40.0), translation(z=-3))]), ["depth"])
    np.testing.assert_allclose(result.layers["depth"], 3.0, rtol=FLOAT_NOISE)


def test_a_back_face_reports_the_flipped_normal_like_cycles():
    result = render_layers(scene_of([(quad(2.0), translation(z=-5) @ rotation_x(np.pi))]), ["normal"])
    np.testing.assert_allclose(centre(result.layers["normal"]), [0, 0, 1], atol=1e-6)


@pytest.mark.parametrize("mirror", [scale(-1, 1, 1), scale(1, 1, -1), scale(-2, 0.5, 1)])
def test_mirrored_instances_keep_front_faces_in_front(mirror):
    # The quad's winding normal is +Z; mirroring in X keeps it facing the camera, and a Z
    # mirror turns it away: Cycles then reports the viewer-facing flipped normal.
    result = render_layers(scene_of([(quad(2.0), translation(z=-5) @ mirror)]), ["normal"])
    np.testing.assert_allclose(centre(result.layers["normal"]), [0, 0, 1], atol=1e-6)


def test_non_uniform_scale_transforms_normals_by_the_inverse_transpose():
    # A 45-degree slope squashed 4x in Z: the true normal tilts towards +Z.
    v = np.array([[-1, -1, -1], [1, -1, 1], [1, 1, 1], [-1, 1, -1]], dtype=float)
    n = np.tile([-1.0, 0, 1.0], (4, 1)) / np.sqrt(2)
    slope = build_mesh("slope", v, np.arange(4), n, np.array([[0, 1, 2], [0, 2, 3]]))
    result = render_layers(scene_of([(slope, translation(z=-6) @ scale(1, 1, 0.25))]), ["normal"])
    expected = np.array([-0.25, 0, 1.0]) / np.linalg.norm([-0.25, 0, 1.0])
    np.testing.assert_allclose(centre(result.layers["normal"]), expected, atol=1e-5)


def test_degenerate_normals_fall_back_to_the_geometric_normal():
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float)
    bad = np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 0], [np.inf, 1, 0]])
    mesh = build_mesh("bad normals", v, np.arange(4), bad, np.array([[0, 1, 2], [0, 2, 3]]))
    normal = render_layers(scene_of([(mesh, translation(z=-4))]), ["normal"]).layers["normal"]
    covered = np.any(normal != 0, axis=-1)
    assert covered.sum() > 100 and np.isfinite(normal).all()
    assert np.abs(normal[covered] - [0, 0, 1]).max() < 1e-5


def test_camera_rotation_takes_normals_to_world_space():
    # Camera looking straight down world -Z from above: view +Z is world +Z... rotate it
    # 90 degrees about X so the camera looks along world +Y; a facing plane's normal is -Y.
    camera_to_world = rotation_x(np.pi / 2)
    scene = scene_of([(quad(2.0), translation(z=-5))], camera_to_world=camera_to_world)
    np.testing.assert_allclose(centre(render_layers(scene, ["normal"]).layers["normal"]), [0, -1, 0], atol=1e-6)


def test_orthographic_depth_and_coverage_do_not_change_with_distance():
    near = render_layers(scene_of([(quad(1.0), translation(z=-2))], projection="ORTHO", ortho_scale=4), ["depth"])
    far = render_layers(scene_of([(quad(1.0), translation(z=-20))], projection="ORTHO", ortho_scale=4), ["depth"])
    a, b = near.layers["depth"][..., 0], far.layers["depth"][..., 0]
    assert np.array_equal(a < 1e9, b < 1e9) and (a < 1e9).sum() == 16 * 16
    np.testing.assert_allclose(b[b < 1e9], 20.0, rtol=FLOAT_NOISE)


def test_pixel_centres_follow_blender_raster_convention():
    # A 64x48 frame; a quad exactly covering the right half of the view plane is drawn on
    # columns 32..63 only: pixel centres sit at half-integers, so no column is shared.
    cam_half_width = 0.36 * 5  # 50 mm lens, 36 mm sensor, 5 units away
    v = np.array([[0, -5, 0], [cam_half_width * 2, -5, 0], [cam_half_width * 2, 5, 0], [0, 5, 0]], dtype=float)
    mesh = build_mesh("half", v, np.arange(4), np.tile([0, 0, 1.0], (4, 1)), np.array([[0, 1, 2], [0, 2, 3]]))
    depth = render_layers(scene_of([(mesh, translation(z=-5))]), ["depth"]).layers["depth"][..., 0]
    columns = np.flatnonzero((depth < 1e9).any(axis=0))
    assert columns.min() == 32 and columns.max() == 63


def test_rows_are_stored_top_first():
    # Geometry only in the upper half of the view shows in the first rows of the array.
    mesh = quad(2.0)
    depth = render_layers(scene_of([(mesh, translation(y=1.2, z=-5))]), ["depth"]).layers["depth"][..., 0]
    rows = np.flatnonzero((depth < 1e9).any(axis=1))
    assert rows.max() < 24


def test_border_without_crop_fills_the_rest_of_the_frame_with_background():
    scene = scene_of([(quad(40.0), translation(z=-5))], border=(0.25, 0.5, 0.75, 1.0))
    depth = render_layers(scene, ["depth"]).layers["depth"][..., 0]
    assert depth.shape == (48, 64)
    covered = depth < 1e9
    assert covered[:24, 16:48].all() and covered.sum() == 24 * 32


def test_far_from_the_camera_origin_is_as_exact_as_near_it():
    # Object and camera both 1e5 units out: only the float64 difference reaches the GPU.
    near = render_layers(scene_of([(quad(0.01), translation(z=-0.05))], clip_start=0.001), ["depth"])
    offset = translation(1e5, -2e5, 1e5)
    far_scene = scene_of([(quad(0.01), offset @ translation(z=-0.05))], clip_start=0.001, camera_to_world=offset)
    far_scene.instance_to_camera = np.linalg.inv(offset) @ far_scene.instance_to_camera
    far = render_layers(far_scene, ["depth"])
    np.testing.assert_array_equal(near.layers["depth"], far.layers["depth"])


def test_zero_area_triangles_are_dropped_and_counted():
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [2, 2, 0]], dtype=float)
    mesh = build_mesh("sliver", v, np.arange(4), np.tile([0, 0, 1.0], (4, 1)), np.array([[0, 1, 2], [0, 2, 3], [1, 1, 2]]))
    assert mesh.triangle_count == 1 and mesh.zero_area_triangles == 2
    result = render_layers(scene_of([(mesh, translation(z=-5))]), ["depth"])
    assert result.report["scene"]["zero_area_triangles_skipped"] == 2


def test_non_finite_positions_are_refused_naming_the_mesh():
    v = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]])
    with pytest.raises(SceneError, match="'broken'.*NaN"):
        build_mesh("broken", v, np.arange(3), np.zeros((3, 3)), np.array([[0, 1, 2]]))


def test_an_empty_scene_is_refused():
    with pytest.raises(SceneError, match="no renderable geometry"):
        render_layers(scene_of([]), ["depth"])


def test_report_lists_passes_skipped_and_exr_channel_names():
    report = render_layers(scene_of([(quad(), translation(z=-3))]), ["normal"]).report
    assert [p["name"] for p in report["passes"]] == ["gbuffer", "normal"]
    assert all(p["seconds"] >= 0 for p in report["passes"])
    assert {"name": "depth", "why": "no requested layer depends on it"} in report["skipped"]
    assert report["layers"]["normal"]["channels"] == ["ViewLayer.Normal.X", "ViewLayer.Normal.Y", "ViewLayer.Normal.Z"]
    assert report["total_seconds"] >= sum(p["seconds"] for p in report["passes"])


def test_unchanged_meshes_are_not_uploaded_again_on_the_next_frame():
    """An animation re-extracts each frame; meshes equal to last frame's are drawn from
    the buffers already on the GPU, changed ones are uploaded, and the image is the same."""
    floor, cube = quad(10.0), box(1.0)
    camera_to_world = rotation_x(np.radians(50)) @ translation(0, 0, 5)
    view = np.linalg.inv(camera_to_world)
    first = render_layers(scene_of([(floor, view), (cube, view)], camera_to_world=camera_to_world), ["depth"])
    # The next frame: the cube moved (a transform), the floor's arrays were extracted anew (equal copies).
    floor_copy = build_mesh(floor.name, floor.vertex_positions.copy(), floor.corner_vertices.copy(),
                            floor.corner_normals.copy(), floor.triangles.copy())
    moved = render_layers(scene_of([(floor_copy, view), (cube, view @ translation(0.5, 0, 0))],
                                   camera_to_world=camera_to_world), ["depth"])
    assert moved.report["scene"]["meshes_reused"] == 2 and moved.report["scene"]["meshes_uploaded"] == 0
    assert not np.array_equal(moved.layers["depth"], first.layers["depth"])  # the cube did move
    # A deformed mesh is uploaded again, and drawn deformed.
    bent = build_mesh(floor.name, floor.vertex_positions * np.float32([1, 1, 0]) + np.float32([0, 0, 0.3]),
                      floor.corner_vertices, floor.corner_normals, floor.triangles)
    raised = render_layers(scene_of([(bent, view), (cube, view @ translation(0.5, 0, 0))],
                                    camera_to_world=camera_to_world), ["depth"])
    assert raised.report["scene"]["meshes_uploaded"] == 1 and raised.report["scene"]["meshes_reused"] == 1
    assert raised.layers["depth"].min() < moved.layers["depth"].min()
