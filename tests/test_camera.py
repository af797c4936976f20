"""Blender's view-plane rules, checked against values worked out by hand."""

import numpy as np
import pytest

from gi_layers.core.camera import Camera, PixelWindow, orthonormal_frame
from gi_layers.core.errors import SceneError


def test_horizontal_fit_half_width_is_sensor_over_twice_the_lens():
    left, right, bottom, top = Camera(lens_mm=50, sensor_width=36, resolution=(200, 100)).viewplane()
    assert right == pytest.approx(0.36) and left == pytest.approx(-0.36)
    assert top == pytest.approx(0.18) and bottom == pytest.approx(-0.18)


def test_auto_fit_spans_the_longer_side_with_the_sensor_width():
    left, right, bottom, top = Camera(lens_mm=50, sensor_width=36, resolution=(100, 200)).viewplane()
    assert top == pytest.approx(0.36) and right == pytest.approx(0.18)


def test_vertical_fit_uses_sensor_height():
    cam = Camera(lens_mm=50, sensor_width=36, sensor_height=24, sensor_fit="VERTICAL", resolution=(300, 100))
    left, right, bottom, top = cam.viewplane()
    assert top == pytest.approx(0.24) and right == pytest.approx(0.72)


def test_shift_is_a_fraction_of_the_fitted_side():
    cam = Camera(lens_mm=50, sensor_width=36, resolution=(200, 100), shift_x=0.25, shift_y=0.1)
    left, right, bottom, top = cam.viewplane()
    assert (left + right) / 2 == pytest.approx(0.25 * 0.72)
    assert (bottom + top) / 2 == pytest.approx(0.1 * 0.72)


def test_pixel_aspect_stretches_height_relative_to_width():
    cam = Camera(lens_mm=50, sensor_width=36, resolution=(200, 100), pixel_aspect=(1.0, 2.0))
    left, right, bottom, top = cam.viewplane()
    assert right == pytest.approx(0.36) and top == pytest.approx(0.36)


def test_orthographic_scale_spans_the_fitted_side():
    left, right, bottom, top = Camera(projection="ORTHO", ortho_scale=4.0, resolution=(100, 50)).viewplane()
    assert right - left == pytest.approx(4.0) and top - bottom == pytest.approx(2.0)


@pytest.mark.parametrize("projection", ["PERSP", "ORTHO"])
def test_border_window_projects_points_to_the_same_pixels_as_the_full_frame(projection):
    cam = Camera(projection=projection, resolution=(160, 90), shift_x=0.1, border=(0.2, 0.1, 0.7, 0.8))
    win = cam.window()
    assert (win.x0, win.y0, win.x1, win.y1) == (32, 9, 112, 72)
    full = PixelWindow(0, 0, 160, 90)
    points = np.array([[0.3, -0.2, -3.0, 1.0], [-0.1, 0.25, -5.0, 1.0]])

    def pixels(window):
        clip = points @ cam.projection_matrix(window).T
        ndc = clip[:, :2] / clip[:, 3:]
        return (ndc + 1) / 2 * [window.width, window.height] + [window.x0, window.y0]

    np.testing.assert_allclose(pixels(win), pixels(full), atol=1e-9)
    assert cam.output_size() == (160, 90)
    assert Camera(resolution=(160, 90), border=(0.2, 0.1, 0.7, 0.8), crop_to_border=True).output_size() == (80, 63)


def test_perspective_depth_maps_clip_range_to_ndc_range():
    cam = Camera(clip_start=0.5, clip_end=50.0)
    m = cam.projection_matrix()
    for z, ndc in ((-0.5, -1.0), (-50.0, 1.0)):
        clip = m @ [0, 0, z, 1]
        assert clip[2] / clip[3] == pytest.approx(ndc)


@pytest.mark.parametrize(
    "settings",
    [
        {"projection": "PANO"},
        {"resolution": (0, 10)},
        {"clip_start": 0.0},
        {"clip_start": 2.0, "clip_end": 1.0},
        {"lens_mm": 0.0},
        {"border": (0.5, 0.5, 0.4, 0.9)},
        {"camera_to_world": np.full((4, 4), np.nan)},
    ],
)
def test_bad_camera_settings_are_refused_with_a_message(settings):
    with pytest.raises(SceneError):
        Camera(**settings)


def test_camera_scale_is_removed_like_blender_does():
    m = np.diag([2.0, 3.0, 0.5, 1.0])
    m[:3, 3] = (1, 2, 3)
    frame = orthonormal_frame(m)
    np.testing.assert_allclose(frame[:3, :3], np.eye(3))
    np.testing.assert_allclose(frame[:3, 3], (1, 2, 3))
