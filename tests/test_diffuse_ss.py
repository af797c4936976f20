"""The screen-space bounce (``diffuse_indirect_ss``) against the path tracer cut after one
bounce, where every sender it needs is on screen, and what it must not make up."""

import dataclasses

import numpy as np
import pytest

from gi_layers.core.render import render_layers
from gi_layers.core.scene import InstanceShading, Light, LightPaths, Lights
from synthetic import planar_quad, scene_of
import test_diffuse

# Converged on both sides: 256 one-bounce paths; the bounce gathered at every pixel over
# 16 slices of 16 steps from 16 direct paths per pixel.
CONVERGED = {"diffuse.samples": 256, "diffuse.denoise": "off", "diffuse_ss.denoise": "off",
             "diffuse_ss.direct_samples": 16, "diffuse_ss.slices": 16, "diffuse_ss.steps": 16,
             "diffuse_ss.resolution": 1.0}
RED = (0.6, 0.15, 0.1)


def floor_and_red_box(**settings):
    """A grey floor and a red box under a point light, one bounce: in front of the box
    the floor's indirect light comes from the box's front face, and the front face's
    from the floor before it, both on screen."""
    scene = test_diffuse.lit_floor(type="POINT", position=(0.0, -1.0, 3.0), color=(300.0,) * 3, radius=0.1)
    scene.instance_shading = InstanceShading(albedo=[[0.6] * 3, list(RED)], emission=[[0, 0, 0]] * 2, glass_ior=[0, 0])
    scene.light_paths = LightPaths(diffuse_bounces=1)
    return render_layers(scene, ["diffuse_indirect_ss", "diffuse_indirect", "diffuse_color"], {**CONVERGED, **settings})


@pytest.fixture(scope="module")
def converged():
    return floor_and_red_box()


def test_where_the_senders_are_on_screen_the_bounce_is_the_path_tracers_first(converged):
    """Per channel, over the pixels the bounce lights (the box's front face, the floor
    before it), within 15 % of the one-bounce path tracer, from below: what is left is
    the sides of the box and the far floor that the screen does not hold, and the 32
    sectors' rounding. Multiplying by pi, dropping the cosine, sending the direct light
    without the senders' colour, or letting the box's lit top send to the floor below
    it each move a channel out of this band (tried)."""
    ss, pt = converged.layers["diffuse_indirect_ss"], converged.layers["diffuse_indirect"]
    lit = pt[..., 0] > 0.02
    assert lit.sum() > 50
    ratio = ss[lit].mean(axis=0) / pt[lit].mean(axis=0)
    assert np.all((ratio > 0.85) & (ratio < 1.03)), ratio


def test_the_floor_takes_the_red_of_the_box(converged):
    """Colour bleeding: on the floor before the box the bounce is redder than white
    light, in the path tracer's proportions within 3 %."""
    ss, pt, colour = (converged.layers[n] for n in ("diffuse_indirect_ss", "diffuse_indirect", "diffuse_color"))
    floor = (pt[..., 0] > 0.02) & np.isclose(colour[..., 1], 0.6)
    assert floor.sum() > 20
    bleed = lambda image: image[floor].mean(axis=0) / image[floor].mean(axis=0)[0]
    np.testing.assert_allclose(bleed(ss), bleed(pt), rtol=0.03)
    assert bleed(ss)[1] < 0.5


def test_gathering_at_half_resolution_gives_the_full_resolution_light():
    """The receivers at half resolution, the senders at full, brought back depth-aware:
    on a 192x144 frame of the box the mean over the lit pixels within 3 % of the full
    resolution's, and the box's face and the floor each within 5 % (measured: 0.1 and
    1.3 %). Without the normal test at the box's foot the floor there takes the face's
    light: +15 % (tried)."""
    def at(resolution):
        scene = test_diffuse.lit_floor(type="POINT", position=(0.0, -1.0, 3.0), color=(300.0,) * 3, radius=0.1)
        scene = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, resolution=(192, 144)))
        scene.light_paths = LightPaths(diffuse_bounces=1)
        return render_layers(scene, ["diffuse_indirect_ss", "diffuse_color"],
                             {**CONVERGED, "diffuse_ss.resolution": resolution}).layers

    full, half = at(1.0), at(0.5)
    lit = full["diffuse_indirect_ss"][..., 0] > 0.02
    assert lit.sum() > 500
    mean = lambda layers, where: layers["diffuse_indirect_ss"][where].mean()
    assert abs(mean(half, lit) / mean(full, lit) - 1) < 0.03
    for albedo in (0.6, 0.3):
        part = lit & np.isclose(full["diffuse_color"][..., 0], albedo)
        assert part.sum() > 100 and abs(mean(half, part) / mean(full, part) - 1) < 0.05, albedo


def test_nothing_emitting_gives_zero_and_the_report_says_what_it_misses():
    result = render_layers(test_diffuse.emitting_room(emission=0.0), ["diffuse_indirect_ss"], {})
    assert np.all(result.layers["diffuse_indirect_ss"] == 0)
    note = result.report["scene"]["diffuse_ss"]
    assert "skipped" in note and "off screen" in note["misses"]


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, np.cross(r, f), -f, eye
    return m


def lit_corner(bounces, **settings):
    """A white floor and an orange and a blue wall meeting in a corner, a point light inside, the
    camera looking in: every surface that sends light to another, at every bounce, is on
    screen."""
    camera_to_world = look_at((7.0, 6.0, 5.0), (1.0, 1.0, 0.8))
    w2c = np.linalg.inv(camera_to_world)
    side = 3.0
    planes = [planar_quad("floor", [[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0]], (0, 0, 1)),
              planar_quad("wall_x", [[0, 0, 0], [0, side, 0], [0, side, side], [0, 0, side]], (1, 0, 0)),
              planar_quad("wall_y", [[0, 0, 0], [0, 0, side], [side, 0, side], [side, 0, 0]], (0, 1, 0))]
    scene = scene_of([(p, w2c) for p in planes], camera_to_world=camera_to_world, resolution=(64, 48),
                                  lens_mm=35.0, clip_end=100.0)
    scene.instance_shading = InstanceShading(albedo=[[0.8] * 3, [0.8, 0.4, 0.2], [0.2, 0.4, 0.8]], emission=[[0, 0, 0]] * 3, glass_ior=[0] * 3)
    scene.lights = Lights.of([test_diffuse.to_view(
        Light("POINT", position=(1.2, 1.6, 1.5), radius=0.1, color=(200.0,) * 3), w2c)])
    scene.light_paths = LightPaths(diffuse_bounces=bounces)
    return render_layers(scene, ["diffuse_indirect_ss", "diffuse_indirect"], {**CONVERGED, **settings}).layers


def test_each_further_bounce_is_one_more_gather_of_what_the_screen_sends():
    """In a lit corner seen from outside, every sender of every bounce is on screen:
    per channel the gathers stay within 12 % of the path tracer from below, at one
    bounce and at two (measured 7-11 %: the sectors' rounding, the far ends of the
    walls), and the second bounce adds what it adds there, within 5 %. Stopping after
    one gather, adding the first gather's light uncoloured, or not joining samples of
    one surface (the gaps between their slabs then let sky through the far walls:
    measured 12-16 % low) each fail."""
    one, two = lit_corner(1), lit_corner(2)
    lit = two["diffuse_indirect"].min(axis=-1) > 0.02
    assert lit.sum() > 500
    for layers in (one, two):
        ratio = layers["diffuse_indirect_ss"][lit].mean(axis=0) / layers["diffuse_indirect"][lit].mean(axis=0)
        assert np.all((ratio > 0.88) & (ratio < 1.03)), ratio
    gained = two["diffuse_indirect_ss"][lit].mean(axis=0) / one["diffuse_indirect_ss"][lit].mean(axis=0)
    expected = two["diffuse_indirect"][lit].mean(axis=0) / one["diffuse_indirect"][lit].mean(axis=0)
    np.testing.assert_allclose(gained, expected, rtol=0.05)


def test_it_says_when_the_screen_hides_most_senders_and_not_when_it_shows_them(converged):
    """The camera inside a closed room sees one wall: nearly every direction from it
    meets a wall the screen does not show, and the render warns. Before the box on its
    floor the screen shows what the light-carrying directions meet (what escapes sends
    nothing), and nothing is said."""
    inside = render_layers(test_diffuse.emitting_room(), ["diffuse_indirect_ss"], {})
    note = inside.report["scene"]["diffuse_ss"]
    warned = lambda report: any(line.startswith("diffuse_indirect_ss:") for line in report.get("warnings", []))
    assert note["unseen_senders"] > 0.5 and warned(inside.report), note
    open_note = converged.report["scene"]["diffuse_ss"]
    assert open_note["unseen_senders"] < open_note["warn_above"] and not warned(converged.report), open_note


@pytest.mark.parametrize("border", [(0.25, 0.25, 1.0, 1.0), (0.3, 0.0, 0.8, 0.7)])
def test_a_border_render_measures_the_senders_in_its_own_window(border):
    """With a render border off the frame's corner the G-buffer covers only the border's
    pixels, and hits are looked up there: on the open scene (0.008 unbordered) the
    measure rises only by the senders now outside the window (measured 0.020 and 0.022,
    at 96x72), where looking hits up as if the window began at the frame's corner gives
    0.077 and 0.087."""
    scene = test_diffuse.lit_floor(type="POINT", position=(0.0, -1.0, 3.0), color=(300.0,) * 3, radius=0.1)
    scene = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, border=border, resolution=(96, 72)))
    scene.light_paths = LightPaths(diffuse_bounces=1)
    note = render_layers(scene, ["diffuse_indirect_ss"], {}).report["scene"]["diffuse_ss"]
    assert note["unseen_senders"] < 0.04, note
