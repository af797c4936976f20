"""ao_gtao and bent_normal against exact answers: an open plane, a 90-degree corner.

GTAO integrates cosine-weighted visibility within R analytically inside each slice
(the paper's Eq. 10) and samples only the slice angle and the horizon search, so on
these scenes (height fields the camera sees whole) it must converge to the exact
visibility, and it already is close at 3 slices x 8 steps.
"""

import numpy as np
import pytest

from gi_layers.core.camera import Camera
from gi_layers.core.render import render_layers
from gi_layers.core.scene import SceneArrays
from synthetic import quad, rotation_x, scale, scene_of, translation
from synthetic import aligned_box, planar_quad
from synthetic_gtao import (
    box_on_floor_scene, box_visibility_quadrature, corner_bent_normal_quadrature, corner_meshes, corner_visibility,
    corner_visibility_quadrature, look_at, short_period_error, world_positions, world_scene,
)

LAYERS = ["ao_gtao", "bent_normal", "depth", "normal"]
RADIUS = 1.0
WALL_HEIGHT, WALL_HALF_WIDTH = 3.0, 4.0  # corner_meshes' defaults: both > 2 R
# The camera sees the wall up to z = 1.78 > R above the row the test reads, and R
# beyond its central columns on either side, so no horizon is cut by the image edge.
CORNER_CAMERA = dict(position=(0.0, -3.2, 2.0), target=(0.0, 0.0, 0.5), lens_mm=35.0)
COLUMNS = slice(50, 110)  # of 160: |X| < 0.9, so X +- R stays on screen and on the wall
# 3 x 8 at full resolution, blur off: the estimator itself, per pixel (medium evaluates
# half the resolution; that is test_reduced_resolution_evaluates_fewer_pixels_as_exactly's).
FULL = {"ao_gtao.resolution": 1.0}
FEW = {"ao_gtao.slices": 3, "ao_gtao.steps": 8, "ao_gtao.blur_radius": 0, **FULL}


def angle_deg(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)  # float32 arccos: 0.02 deg steps
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def oblique_plane(**camera):
    # A plane 57 degrees from facing the camera, filling the frame.
    return scene_of([(quad(200.0), translation(z=-6) @ rotation_x(-1.0))], resolution=(160, 120), **camera)


def corner_scene(offset=(0.0, 0.0, 0.0), factor=1.0, resolution=(160, 120)):
    floor, wall = corner_meshes(wall_height=WALL_HEIGHT, width=2 * WALL_HALF_WIDTH)
    position = np.asarray(CORNER_CAMERA["position"]) * factor + offset
    target = np.asarray(CORNER_CAMERA["target"]) * factor + offset
    camera_to_world = look_at(position, target)
    camera = Camera(resolution=resolution, lens_mm=CORNER_CAMERA["lens_mm"], clip_start=0.1 * factor,
                    clip_end=100.0 * factor, camera_to_world=camera_to_world)
    # Geometry placed by float64 object matrices, as extraction does; camera-relative.
    model = translation(*offset) @ scale(factor, factor, factor)
    to_camera = np.linalg.inv(camera_to_world) @ model
    return SceneArrays(camera, [floor, wall], np.arange(2), np.array([to_camera, to_camera]),
                       ao_distance=RADIUS * factor)


def corner_rows(settings, scene=None):
    """(x, mean AO, mean bent normal) per image row of floor pixels, x = distance to the wall."""
    scene = scene or corner_scene()
    result = render_layers(scene, LAYERS, settings)
    depth, normal = result.layers["depth"][..., 0], result.layers["normal"]
    x_all = -world_positions(scene, depth)[..., 1]
    floor = (depth < 1e9) & (normal[..., 2] > 0.999)
    rows = []
    for row in range(depth.shape[0]):
        mask = floor[row, COLUMNS]
        if mask.sum() < 0.9 * mask.size:
            continue
        x = x_all[row, COLUMNS][mask]
        assert np.ptp(x) < 1e-4  # the camera's x axis is parallel to the wall: a row is one x
        rows.append((x.mean(), result.layers["ao_gtao"][row, COLUMNS, 0][mask],
                     result.layers["bent_normal"][row, COLUMNS][mask]))
    return rows


def corner_errors(settings):
    rows = corner_rows(settings)
    return np.array([ao.mean() - corner_visibility(x, RADIUS) for x, ao, _ in rows if x < 1.2 * RADIUS])


# -- (1) an open plane ----------------------------------------------------------------


@pytest.mark.parametrize("preset", ["low", "medium", "high", "ultra"])
@pytest.mark.parametrize("projection", ["PERSP", "ORTHO"])
def test_an_open_oblique_plane_is_unoccluded_and_bends_nothing(preset, projection):
    # Exact in the method: a sample between texel centres interpolates 1 / depth (depth,
    # orthographic), affine on screen over a plane, so it lies on the plane and at most at
    # its horizon (where Eq. 10's derivative vanishes), and the control-variate estimate
    # of an unoccluded slice set is 1 whatever its angles. Left: float32 rounding
    # (measured <= 3e-7), the reduced resolution of "low" included.
    scene = oblique_plane(projection=projection, ortho_scale=8.0)
    result = render_layers(scene, LAYERS, {"ao_distance": 0.5, "ao_gtao.preset": preset})
    covered = result.layers["depth"][..., 0] < 1e9
    assert covered.all()
    assert np.abs(result.layers["ao_gtao"][covered] - 1.0).max() < 1e-3
    # Bent normal: the open hemisphere's moment is (2/3) n exactly; float32 leaves ~1e-6 rad.
    assert angle_deg(result.layers["bent_normal"][covered], result.layers["normal"][covered]).max() < 0.01


# -- (2) a 90-degree corner -------------------------------------------------------------


def test_the_corner_reference_is_right_for_the_finite_wall():
    # The closed form assumes an unbounded wall; the test's wall (height and half-width
    # > 2 R) gives the same visibility by direct quadrature.
    for x in (0.05, 0.3, 0.6, 0.95):
        assert corner_visibility_quadrature(x, RADIUS, WALL_HEIGHT, WALL_HALF_WIDTH) == pytest.approx(
            corner_visibility(x, RADIUS), abs=2e-5)
    assert corner_visibility(0.0, RADIUS) == pytest.approx(0.5) and corner_visibility(RADIUS, RADIUS) == 1.0


def test_floor_ao_near_a_wall_matches_the_exact_visibility_within_r():
    # Per row (one x) the mean over >= 54 floor pixels, blur off so rows do not mix.
    # Tolerance, from the method's error terms at 3 slices x 8 steps:
    # - slices: the control variate is unbiased over the slice rotation; its per-pixel
    #   spread is sigma <= 0.015 here (measured <= 0.011), and the rotations of a row
    #   (the noise tile's: every row holds all four quarters of the rotation's range)
    #   are stratified, so a row mean is within 3 sigma / sqrt(54) = 0.006 even for
    #   independent pixels;
    # - steps: where two steps straddle R, the refinement samples the surface where it
    #   crosses R (on the wall's plane: exactly), and the rim step guarantees a straddle;
    #   left is a refinement that lands on the floor side of the crease, <= 0.002 at 8
    #   steps (RMS 0.021 at 2, see the convergence test);
    # - the horizon itself: exact for this height field (checked in Python to 4e-5).
    # So 0.008; measured 0.0022. Without the refinement the cut at R is short by a step
    # (0.036), without the rim step 0.026, with a 2 % falloff 0.041, without Eq. 10's
    # |n_p| weight 0.068.
    rows = corner_rows(FEW)
    near = [(x, ao) for x, ao, _ in rows if x < 1.2 * RADIUS]
    assert len(near) >= 30 and min(x for x, _ in near) < 0.1 and max(x for x, _ in near) > RADIUS
    for x, ao in near:
        assert ao.mean() == pytest.approx(corner_visibility(x, RADIUS), abs=0.008), f"x = {x:.3f}"


@pytest.mark.parametrize("resolution", [0.5, 0.25])
def test_reduced_resolution_evaluates_fewer_pixels_as_exactly(resolution):
    # The search reads the full-resolution depth from each reduced texel's surface
    # point; what is left is upsampling across the rows (the function of x is smooth but
    # steep at the crease, left out as in the blurred test below). Measured <= 0.0035.
    rows = corner_rows({**FEW, "ao_gtao.resolution": resolution})
    errors = [ao.mean() - corner_visibility(x, RADIUS) for x, ao, _ in rows if 0.2 < x < 1.2 * RADIUS]
    assert len(errors) >= 25 and np.abs(errors).max() < 0.008


def denoised_corner_visibility(x_rows, step):
    """The exact visibility per image row as the defaults' denoiser sees it: GTAO's box
    over one noise tile ([1 2 2 2 1] / 8) at the AO resolution, whose texels are
    ``step`` rows apart, then (at half resolution) the upsampling's mean of the two
    nearest; each tap at its own row's x (rows are not evenly spaced in x)."""
    index = np.arange(len(x_rows), dtype=np.float64)
    box = ((-2, 1), (-1, 2), (0, 2), (1, 2), (2, 1))
    upsample = ((-0.5, 0.5), (0.5, 0.5)) if step == 2 else ((0.0, 1.0),)
    total = np.zeros(len(x_rows))
    for offset, weight in box:
        for shift, share in upsample:
            x = np.interp(index + offset * step + shift, index, x_rows)
            total += weight / 8 * share * corner_visibility(x, RADIUS)
    return total


def test_blurred_defaults_stay_close_to_the_exact_visibility():
    # The defaults (medium) evaluate half the resolution and average each noise tile
    # there: the kernel spans +-4 rows (a row is 0.02-0.04 in x), so it adds its
    # curvature term, up to 0.011 where AO bends into 1 at x = R (AO is concave in x:
    # darker). That term is the kernel's, computed here from the exact visibility
    # (denoised_corner_visibility); against it the rows agree within what the slices
    # and steps leave, 0.008 as for the raw estimate at 3 x 8 above (measured 0.0060
    # at 2 x 6, 0.0063 against the exact visibility itself). Within 4 rows of the crease the taps lie on one side only (the wall is
    # off the floor's plane) and the slope biases them up: those rows are left out.
    rows = [(x, ao.mean()) for x, ao, _ in corner_rows({})]
    x_rows = np.array([x for x, _ in rows])
    expected = denoised_corner_visibility(x_rows, step=2)
    errors = np.array([ao - e for (x, ao), e in zip(rows, expected, strict=True) if 0.2 < x < 1.2 * RADIUS])
    assert len(errors) >= 25 and np.abs(errors).max() < 0.008 and abs(errors.mean()) < 0.003


# -- (3) ranges, coverage, bent normals -------------------------------------------------


def cluttered_scene():
    floor = quad(3.0)
    boxes = [aligned_box("cube", (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0)), aligned_box("slab", (0.6, -1.0, 0.0), (0.7, 1.0, 0.3))]
    camera = look_at((2.5, -4.0, 3.0), (0.0, 0.0, 0.3))
    meshes = [floor, *boxes]
    scene = world_scene(meshes, camera, ao_distance=0.6)
    return scene


@pytest.mark.parametrize("settings", [{}, {"ao_gtao.preset": "low"}, {"ao_gtao.resolution": 0.25},
                                      {"ao_gtao.thickness": 0.5}, {"ao_gtao.falloff": 0.2}])
def test_outputs_are_finite_in_range_and_zero_on_background(settings):
    result = render_layers(cluttered_scene(), LAYERS, settings)
    ao, bent = result.layers["ao_gtao"][..., 0], result.layers["bent_normal"]
    covered = result.layers["depth"][..., 0] < 1e9
    assert 0.2 < covered.mean() < 0.9
    assert np.isfinite(ao).all() and np.isfinite(bent).all()
    assert ao.dtype == bent.dtype == np.float32 and bent.shape == (*ao.shape, 3)
    assert ao.min() >= 0.0 and ao.max() <= 1.0
    assert np.all(ao[~covered] == 0) and np.all(bent[~covered] == 0)
    assert ao[covered].min() < 0.6  # the creases are found
    np.testing.assert_allclose(np.linalg.norm(bent[covered], axis=-1), 1.0, atol=1e-5)
    # A bent normal stays in the (closed) hemisphere of its normal.
    assert np.all(np.sum(bent[covered] * result.layers["normal"][covered], axis=-1) > -1e-6)
    assert result.report["layers"]["bent_normal"]["channels"] == [
        "ViewLayer.BentNormal.X", "ViewLayer.BentNormal.Y", "ViewLayer.BentNormal.Z"]


def test_bent_normals_by_the_wall_tilt_away_from_it_by_the_exact_angle():
    # The exact cosine-weighted mean open direction (quadrature) leans away from the wall
    # (towards -Y) by up to 30 degrees at the crease; per row the mean agrees within
    # 0.5 degrees (measured <= 0.18).
    rows = corner_rows(FEW)
    tilted = 0
    for x, _, bent in rows:
        mean = bent.mean(axis=0)
        exact = corner_bent_normal_quadrature(min(x, 2.0), RADIUS, WALL_HEIGHT, WALL_HALF_WIDTH)
        assert angle_deg(mean, exact) < 0.5, f"x = {x:.3f}"
        if x < 0.5 * RADIUS:
            assert np.all(bent[:, 1] < -0.1) and np.all(bent[:, 2] > 0.8)
            tilted += 1
    assert tilted >= 5


# -- the thickness heuristic -----------------------------------------------------------


def test_thickness_lifts_the_height_field_shadow_of_a_thin_pole_and_nothing_else():
    # A pole 6 cm thick, 15 cm in front of a wall: the depth buffer cannot tell it from a
    # fin reaching back to the wall, so the pure height field (thickness 0) darkens the
    # wall next to it far beyond the exact visibility (0.44 against 0.76, measured);
    # letting the horizon relax behind it brings that within 0.05 (measured 0.014).
    wall = planar_quad("wall", [(-4, 0, -3), (4, 0, -3), (4, 0, 3), (-4, 0, 3)], (0, -1, 0))
    pole_box = ((-0.03, -0.18, -2.0), (0.03, -0.12, 2.0))
    scene = world_scene([wall, aligned_box("pole", *pole_box)], look_at((0.6, -3.0, 0.3), (0.0, 0.0, 0.0)))
    exact = box_visibility_quadrature((0.0, 0.0, 0.0), (0, -1, 0), RADIUS, [pole_box], n=200)
    errors = {}
    for thickness in (0.0, 0.5):
        result = render_layers(scene, LAYERS, {**FULL, "ao_gtao.blur_radius": 0, "ao_gtao.slices": 8,
                                               "ao_gtao.steps": 16, "ao_gtao.thickness": thickness})
        points = world_positions(scene, result.layers["depth"][..., 0])
        beside = (np.abs(points[..., 1]) < 1e-4) & (np.abs(points[..., 2]) < 0.3) & (np.abs(points[..., 0]) < 0.02)
        assert beside.sum() >= 5
        errors[thickness] = result.layers["ao_gtao"][beside, 0].mean() - exact
    assert errors[0.0] < -0.2 and abs(errors[0.5]) < 0.05
    # A height field that is one (floor and wall) has no horizon to relax: unchanged.
    base, thin = (corner_errors({**FEW, "ao_gtao.thickness": t}) for t in (0.0, 0.9))
    np.testing.assert_allclose(thin, base, atol=1e-6)


# -- (4) position and scale -------------------------------------------------------------


@pytest.mark.parametrize("offset, factor", [((1e5, -1e5, 1e5), 1.0), ((0, 0, 0), 1e-3), ((0, 0, 0), 1e3)])
def test_translation_and_scale_change_nothing_but_float_noise(offset, factor):
    # Everything reaching the GPU is camera-relative and the shader's tests are relative
    # to R or to depth, so it sees the same numbers to float32 rounding (1e-7 relative;
    # measured: identical when translated, <= 1.3e-6 when scaled, 1e-7 on average).
    # A value exactly on a comparison (R, a depth step, the blur's plane tolerance) can
    # flip at isolated pixels, by up to a neighbour's share of the blur: rare, and small.
    # The denoiser's box over a 4 x 4 noise tile carries one raw flip to its 5 x 5 taps,
    # each by at least 1/64 of it, so the share of changed pixels is 25 times the raw
    # flips' (measured when scaled: 4 raw pixels of 19,200, 46 after it).
    settings = {"ao_gtao.preset": "high"}
    base = render_layers(corner_scene(), LAYERS, settings).layers
    moved = render_layers(corner_scene(np.asarray(offset, dtype=float), factor), LAYERS,
                          {**settings, "ao_distance": RADIUS * factor}).layers
    d_ao = np.abs(moved["ao_gtao"] - base["ao_gtao"])
    assert np.mean(d_ao > 1e-4) < 25 * 2e-4 and d_ao.max() < 0.02 and d_ao.mean() < 1e-5
    covered = base["depth"][..., 0] < 1e9
    assert np.array_equal(covered, moved["depth"][..., 0] < 1e9)
    bent = angle_deg(moved["bent_normal"][covered], base["bent_normal"][covered])
    assert np.mean(bent > 0.01) < 25 * 2e-4 and bent.max() < 1.0  # the same flips, through the same denoiser


# -- (5) convergence --------------------------------------------------------------------


def test_more_slices_and_steps_reduce_the_corner_error():
    # Few steps miss the wall within R; few slices leave rotation noise.
    # Measured RMS over the rows: 2x2: 0.021, 3x8: 0.0009, 16x32: 0.00004.
    rms = [np.sqrt(np.mean(corner_errors({**FULL, "ao_gtao.blur_radius": 0, "ao_gtao.slices": s, "ao_gtao.steps": k}) ** 2))
           for s, k in ((2, 2), (3, 8), (16, 32))]
    assert rms[0] > 10 * rms[1] and rms[1] > 3 * rms[2] and rms[2] < 2e-4


# -- (6) noise without a pattern --------------------------------------------------------


@pytest.fixture(scope="module")
def contact_shadow():
    """The box-on-floor scene, the floor's rectangle of pixels in front of the box (from
    3 cm off its face to 0.8 m, |X| < 1), and there GTAO nearly converged: 16 slices x 24
    steps, each pixel's slices in 16 rotations over the noise tile (256 in all)."""
    scene = box_on_floor_scene()
    result = render_layers(scene, ["ao_gtao", "depth"], {**FULL, "ao_gtao.slices": 16, "ao_gtao.steps": 24})
    depth = result.layers["depth"][..., 0]
    points = world_positions(scene, depth)
    floor = (depth < 1e9) & (np.abs(points[..., 2]) < 1e-4)
    front = floor & (points[..., 1] < -0.53) & (points[..., 1] > -1.3) & (np.abs(points[..., 0]) < 1.0)
    rows, columns = np.nonzero(front)
    region = (slice(rows.min(), rows.max() + 1), slice(columns.min(), columns.max() + 1))
    assert floor[region].all() and front.sum() > 8000
    return scene, region, result.layers["ao_gtao"][..., 0]


@pytest.mark.parametrize("preset", ["low", "medium", "high"])
def test_the_contact_shadow_on_a_floor_shows_no_dither(contact_shadow, preset):
    # Each pixel's slice rotation and step offset come from a 4 x 4 tile, and the
    # denoiser is a box over exactly one tile, whose response is zero at the tile's
    # frequencies: on a flat floor the periodic error cancels. What is left at periods
    # under two tiles (8 px), where any per-pixel dither lives, must be well below what
    # an 8-bit preview shows (1/255 = 0.0039): RMS under 0.0015. Its share of the error
    # is reported, not bounded: it grows as the whole error shrinks at higher tiers
    # (53 % of a small error at high), while the pattern's amplitude, which is what
    # shows, stays at 0.0004-0.0008. With interleaved gradient noise and a Gaussian of
    # one or no taps it was 0.0025-0.0052, 85-97 % of the error (the dither of the
    # showcase's contact shadows).
    scene, region, converged = contact_shadow
    ao = render_layers(scene, ["ao_gtao"], {"ao_gtao.preset": preset}).layers["ao_gtao"][..., 0]
    share, rms = short_period_error((ao - converged)[region])
    assert rms < 0.0015, f"{share:.1%} of the error at short periods, RMS {rms:.5f}"
