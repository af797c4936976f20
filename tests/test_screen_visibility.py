"""What screen space cannot see (``passes/offscreen.py``) and the guard band that shows
it more (``passes/guard_band.py``): the measure against answers worked out here, the
warning in the report, the CLI and the panel, and the guard band's effect on GTAO."""

import json

import numpy as np
import pytest
from panel import drawn, registered, render_demo
from synthetic import aligned_box, quad
from synthetic_gtao import corner_visibility, look_at, world_scene
from test_cli import gilayers

from gi_layers.core import gl
from gi_layers.core.graph import Frame
from gi_layers.core.params import validate
from gi_layers.core.passes import GRAPH, offscreen
from gi_layers.core.render import render_layers

SCREEN_SPACE = ["ao_ssao", "ao_hbao", "ao_gtao"]


def visibility_of(scene, settings=None) -> offscreen.ScreenVisibility:
    """The frame's measure, as the screen-space passes get it."""
    frame = Frame(scene=scene, settings=validate(settings or {}, GRAPH.passes))
    with gl.current():
        try:
            for pass_class in GRAPH.plan(["ao_ssao"]).passes:
                if pass_class.name in ("gbuffer", "screen_visibility"):
                    pass_class().run(frame)
            return frame.resources["screen_visibility"]
        finally:
            frame.release()


def top_down(meshes, height, ao_distance, **camera):
    """An orthographic camera ``height`` above the world's XY plane, looking down (+Y up
    on screen)."""
    return world_scene(meshes, look_at((0, 0, height), (0, 0, 0), up=(0, 1, 0)), ao_distance,
                       projection="ORTHO", **camera)


def escaping_fraction(half_width, half_height, pixel, radius, seed=5, directions=4096):
    """Independent Monte Carlo: the cosine-weighted share of directions from floor points
    at the pixel centres (world units, (N, 2)) whose endpoint at ``radius`` leaves the
    rectangle |x| <= half_width, |y| <= half_height (an orthographic top-down frustum)."""
    u, v = np.random.default_rng(seed).random((2, directions))
    sin_theta, phi = np.sqrt(u), 2 * np.pi * v  # cosine-distributed: sin^2 theta uniform
    x = pixel[:, :1] + radius * sin_theta * np.cos(phi)
    y = pixel[:, 1:] + radius * sin_theta * np.sin(phi)
    return float(((np.abs(x) > half_width) | (np.abs(y) > half_height)).mean())


def test_an_open_ground_seen_from_above_hides_nothing():
    # A perspective camera 5 above a 40-unit ground, AO distance 0.05: only endpoints of
    # the outermost ~2 pixels can leave the frame, and the guard band takes them in.
    scene = world_scene([quad(40.0)], look_at((0, 0, 5), (0, 0, 0), up=(0, 1, 0)), 0.05, resolution=(160, 120))
    visibility = visibility_of(scene)
    assert visibility.unseen_fraction < 0.002
    assert 0 < visibility.unseen_without_guard_band < 0.03
    result = render_layers(scene, SCREEN_SPACE)
    assert "warnings" not in result.report
    for layer in SCREEN_SPACE:
        entry = result.report["scene"]["screen_space"][layer]
        assert entry["likely_biased"] is False and entry["unseen_fraction"] < 0.002


def closed_box_scene(ao_distance=3.0):
    """The camera inside a closed 4 x 4 x 2.5 box, looking at a wall and the floor."""
    room = aligned_box("room", (-2, -2, 0), (2, 2, 2.5))
    return world_scene([room], look_at((0, -1, 1.5), (0, 2, 0.8)), ao_distance, resolution=(96, 72))


def test_inside_a_closed_box_most_of_the_hemisphere_is_unseen_and_the_report_warns():
    scene = closed_box_scene()
    visibility = visibility_of(scene)
    assert visibility.unseen_fraction > 0.4
    # The walls behind the camera stay unseen however wide the guard band.
    assert visibility_of(scene, {"gbuffer.guard_band": 0.5}).unseen_fraction > 0.4
    assert visibility.unseen_without_guard_band >= visibility.unseen_fraction
    result = render_layers(scene, ["ao_ssao", "ao_gtao", "depth"])
    (line,) = result.report["warnings"]
    assert line.startswith("ao_ssao, ao_gtao: ") and f"{visibility.unseen_fraction:.0%}" in line
    layers = result.report["scene"]["screen_space"]
    assert set(layers) == {"ao_ssao", "ao_gtao"} and all(entry["likely_biased"] for entry in layers.values())
    assert result.report["scene"]["screen_visibility"]["unseen_fraction"] == pytest.approx(
        visibility.unseen_fraction, abs=1e-4)
    # A request without screen-space layers measures nothing and warns of nothing.
    assert "warnings" not in render_layers(scene, ["depth"]).report


def test_endpoints_in_front_of_the_near_plane_are_unseen():
    # An orthographic camera 1.1 above a floor, clip start 0.1, AO distance 2, a frame
    # far wider than the radius: a direction at theta from the normal is unseen exactly
    # when 2 cos(theta) > 1.1 - 0.1, and cosine-distributed cos(theta) > c has
    # probability 1 - c^2 = 0.75. (16 directions resolve it to 1/16.)
    scene = top_down([quad(4000.0)], 1.1, 2.0, ortho_scale=1000.0, clip_start=0.1, resolution=(64, 48))
    visibility = visibility_of(scene, {"gbuffer.guard_band": 0.0})
    assert visibility.unseen_fraction == pytest.approx(0.75, abs=0.04)
    # Closer than that to the floor, at c = 0.9 / 2.5 (19 % unseen with 2.5):
    scene = top_down([quad(4000.0)], 1.0, 2.5, ortho_scale=1000.0, clip_start=0.1, resolution=(64, 48))
    assert visibility_of(scene).unseen_fraction == pytest.approx(1 - (0.9 / 2.5) ** 2, abs=0.04)


def test_the_frame_is_bounded_on_every_side_and_the_guard_band_widens_it():
    # An orthographic top-down frame 2 wide and 0.4 high (200 x 40 pixels of 0.01) over a
    # floor, AO distance 0.3: most endpoints leave through the top and bottom.
    radius = 0.3
    scene = top_down([quad(40.0)], 5.0, radius, ortho_scale=2.0, resolution=(200, 40))
    pixels = np.stack(np.meshgrid(np.arange(200) * 0.01 - 0.995, np.arange(40) * 0.01 - 0.195), -1).reshape(-1, 2)
    visibility = visibility_of(scene, {"gbuffer.guard_band": 0.0})
    assert visibility.margins == (0, 0, 0, 0)
    expected = escaping_fraction(1.0, 0.2, pixels, radius)
    assert expected > 0.3
    assert visibility.unseen_fraction == pytest.approx(expected, abs=0.015)
    # With the guard band: the radius is 30 pixels, rounded up to 32; top and bottom are
    # capped at half of 40, rounded down to 16 (margins are multiples of 16).
    visibility = visibility_of(scene, {"gbuffer.guard_band": 0.5})
    assert visibility.margins == (32, 32, 16, 16)
    assert visibility.unseen_without_guard_band == pytest.approx(expected, abs=0.015)
    assert visibility.unseen_fraction == pytest.approx(escaping_fraction(1.32, 0.36, pixels, radius), abs=0.015)


WALL = 1.82  # the block's face, just beyond the floor's right edge at x = 1.8
CENTRE_BOX = ((-1.2, 0.3), (-0.6, 0.9))  # its footprint on the floor


def wall_beyond_the_right_edge(guard_band, layers=("ao_gtao",), centre_box=False):
    """A 50 mm camera 5 above a floor, looking straight down: the floor spans x in
    [-1.8, 1.8]. A 1-high block stands from x = ``WALL`` on, wholly outside the frame
    (its top, nearer the camera, projects farther out still); with ``centre_box`` a
    0.4-high box on ``CENTRE_BOX`` inside it. AO distance 0.5. Returns the result and
    each pixel's floor position (x, y)."""
    block = aligned_box("block", (WALL, -3, 0), (3, 3, 1))
    (x0, y0), (x1, y1) = CENTRE_BOX
    meshes = [quad(12.0), block] + ([aligned_box("centre", (x0, y0, 0), (x1, y1, 0.4))] if centre_box else [])
    scene = world_scene(meshes, look_at((0, 0, 5), (0, 0, 0), up=(0, 1, 0)), 0.5, resolution=(128, 96))
    result = render_layers(scene, list(layers), {"gbuffer.guard_band": guard_band, "ao_gtao.blur_radius": 0})
    left, right, bottom, top = scene.camera.viewplane()
    x = 5 * (left + (np.arange(128) + 0.5) / 128 * (right - left))
    y = 5 * (top - (np.arange(96) + 0.5) / 96 * (top - bottom))
    return result, np.stack(np.meshgrid(x, y), axis=-1)


def test_the_guard_band_lets_an_occluder_beyond_the_frame_darken_its_edge():
    result, floor = wall_beyond_the_right_edge(0.25)
    # The AO distance reaches 20 pixels past the right edge (0.5 from x = 1.8 at depth
    # 4.75 or so), rounded up to the alignment; the wall's face is then seen up to 1.3
    # high or more.
    assert result.report["scene"]["screen_visibility"]["guard_band"][1] == 32
    edge = result.layers["ao_gtao"][..., 0].mean(axis=0)  # per column, at one distance from the wall
    distance = WALL - floor[0, :, 0]
    exact = corner_visibility(distance, 0.5)
    near = distance < 0.45
    assert exact[near].max() < 0.98 and exact[-1] < 0.6
    # Column means over 96 pixels at the medium preset, unblurred.
    error = np.abs(edge[near] - exact[near])
    assert error.mean() < 0.03 and error.max() < 0.08
    # Without it nothing in the depth buffer occludes the edge.
    result, _ = wall_beyond_the_right_edge(0.0)
    assert result.report["scene"]["screen_visibility"]["guard_band"] == [0, 0, 0, 0]
    assert result.layers["ao_gtao"][..., 0].mean(axis=0)[near].min() > 0.99


def test_the_guard_band_leaves_the_frames_own_g_buffer_and_its_pixels_where_they_were():
    layers = ("depth", "normal", "ao_ssao", "ao_hbao", "ao_gtao", "bent_normal")
    with_guard, floor = wall_beyond_the_right_edge(0.25, layers, centre_box=True)
    without, _ = wall_beyond_the_right_edge(0.0, layers, centre_box=True)
    assert with_guard.report["scene"]["screen_visibility"]["guard_band"] != [0, 0, 0, 0]
    for name in ("depth", "normal"):
        assert np.array_equal(with_guard.layers[name], without.layers[name])
    for name in layers:
        assert with_guard.layers[name].shape == without.layers[name].shape == (96, 128, with_guard.layers[name].shape[2])
    # Farther than the largest search radius (2 x 0.5, and the blur) from the block
    # nothing beyond the frame matters. There the open floor is 1 either way (to the
    # float rounding of GTAO's depth pyramid),
    # and round the centre box the methods see the same depth buffer, pixel for pixel,
    # but for float rounding (the guard band is rasterised through its own projection)
    # and, for HBAO, the per-pixel noise, which follows the guard band's pixel
    # coordinates.
    (x0, y0), (x1, y1) = CENTRE_BOX
    from_box = np.hypot(np.maximum.reduce([x0 - floor[..., 0], floor[..., 0] - x1, np.zeros(floor.shape[:2])]),
                        np.maximum.reduce([y0 - floor[..., 1], floor[..., 1] - y1, np.zeros(floor.shape[:2])]))
    unaffected = WALL - floor[..., 0] > 1.2
    open_floor, round_box = unaffected & (from_box > 1.2), unaffected & (from_box < 0.8)
    assert open_floor.sum() > 1000 and round_box.sum() > 2000
    for name in ("ao_ssao", "ao_hbao", "ao_gtao"):
        a, b = with_guard.layers[name][..., 0], without.layers[name][..., 0]
        assert np.abs(a[open_floor] - 1.0).max() < 1e-6 and np.abs(b[open_floor] - 1.0).max() < 1e-6, name
        # Measured: SSAO equal, GTAO within 1e-5 on average, HBAO 0.005 apart on
        # average (the noise), its mean 0.001 apart.
        spread, shift = (0.01, 0.003) if name == "ao_hbao" else (1e-4, 1e-4)
        assert np.abs(a[round_box] - b[round_box]).mean() < spread, name
        assert abs(float(a[round_box].mean() - b[round_box].mean())) < shift, name


def test_the_cli_warns_inside_the_closed_room_and_not_in_the_open(tmp_path):
    out = tmp_path / "room.exr"
    run = gilayers("render", "--demo", "closed_room", "--layers", "ao_ssao,depth", "--out", out,
                   "--resolution", "64x36", "--no-preview")
    assert run.returncode == 0, run.stderr
    report = json.loads(out.with_suffix(".json").read_text())
    (line,) = report["warnings"]
    assert f"gilayers: warning: {line} (listed in {out.with_suffix('.json')})" in run.stderr.splitlines()
    assert line.startswith("ao_ssao: ") and report["scene"]["screen_space"]["ao_ssao"]["likely_biased"]
    out = tmp_path / "open.exr"
    run = gilayers("render", "--demo", "corner_room", "--layers", "ao_ssao", "--out", out,
                   "--resolution", "64x36", "--no-preview")
    assert run.returncode == 0, run.stderr
    report = json.loads(out.with_suffix(".json").read_text())
    assert "warning" not in run.stderr and "warnings" not in report
    assert report["scene"]["screen_space"]["ao_ssao"]["likely_biased"] is False


def test_the_panel_shows_the_current_frames_warning(tmp_path, capfd):
    from gi_layers.blender import render_integration, ui

    with registered():
        scene, settings, report = render_demo(tmp_path, "closed_room", "ao_ssao")
        (line,) = report["warnings"]
        assert render_integration.warnings(settings) == [line]
        layout = drawn(ui.draw_warnings, render_integration.warnings(settings))
        assert layout.text == line
        assert layout.labels[0][1] == "ERROR" and all(len(text) <= ui.WARNING_COLUMNS for text, _ in layout.labels)
        assert f"GI Layers: frame {scene.frame_current}: {line}" in capfd.readouterr().out  # the operator's report
        # An open scene's frame clears it, and the panel draws nothing for it.
        _, settings, _ = render_demo(tmp_path / "open", "corner_room", "ao_ssao")
        assert render_integration.warnings(settings) == []
        assert drawn(ui.draw_warnings, []).columns == 0
