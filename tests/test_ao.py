"""What holds for every screen-space AO method, and for the blur and upsampling they share."""

import numpy as np
import pytest

from gi_layers.core import gl
from gi_layers.core.graph import Frame
from gi_layers.core.passes import GRAPH
from gi_layers.core.passes.ao_common import RESOLUTIONS, AOSettings, finish_ao, gbuffer_at
from gi_layers.core.passes.gbuffer import GBufferPass
from gi_layers.core.render import render_layers
from synthetic import box, quad, rotation_x, scene_of, step_edge, translation

AO_LAYERS = [name for name in GRAPH.layer_specs if name.startswith("ao_")]
FLOAT_NOISE = 1e-4  # float32 view-space reconstruction, relative to the values' spread


def box_on_floor(offset=(0.0, 0.0, 0.0), unit=1.0):
    """A unit box on a floor, seen from above at 50 degrees; everything times ``unit``."""
    camera_to_world = translation(*offset) @ rotation_x(np.radians(50)) @ translation(0, 0, 5 * unit)
    world_to_camera = np.linalg.inv(camera_to_world)
    floor = quad(12 * unit)
    objects = [(floor, world_to_camera @ translation(*offset)),
               (box(unit), world_to_camera @ translation(*offset) @ translation(0, 0, 0.5 * unit))]
    return scene_of(objects, camera_to_world=camera_to_world, resolution=(96, 64), clip_start=0.01 * unit,
                    clip_end=100 * unit)


@pytest.mark.parametrize("layer", AO_LAYERS)
@pytest.mark.parametrize("preset", ["low", "medium", "high", "ultra"])
def test_every_preset_gives_finite_ao_in_range_and_zero_background(layer, preset):
    scene = box_on_floor()
    result = render_layers(scene, [layer, "depth"], {"preset": preset, "ao_distance": 1.0})
    ao, depth = result.layers[layer][..., 0], result.layers["depth"][..., 0]
    assert np.isfinite(ao).all() and ao.min() >= 0 and ao.max() <= 1
    assert np.all(ao[depth >= 1e9] == 0)
    covered = depth < 1e9
    assert ao[covered].min() < 0.9, "the box's contact with the floor must occlude"
    assert np.median(ao[covered]) > 0.5


@pytest.mark.parametrize("layer", AO_LAYERS)
@pytest.mark.parametrize("preset", ["low", "medium"])  # low: half resolution
def test_an_open_plane_is_unoccluded(layer, preset):
    camera_to_world = rotation_x(np.radians(60)) @ translation(0, 0, 3)
    scene = scene_of([(quad(200.0), np.linalg.inv(camera_to_world))], camera_to_world=camera_to_world,
                     resolution=(96, 64), clip_end=1000.0)
    ao = render_layers(scene, [layer], {"ao_distance": 0.5, "preset": preset})
    values = ao.layers[layer][..., 0]
    assert values.min() > 1 - 1e-3


@pytest.mark.parametrize("layer", AO_LAYERS)
def test_translating_or_scaling_the_scene_with_its_radius_changes_nothing(layer):
    base = render_layers(box_on_floor(), [layer], {"ao_distance": 1.0}).layers[layer]
    moved = render_layers(box_on_floor(offset=np.array([1e5, -1e5, 3e4])), [layer], {"ao_distance": 1.0}).layers[layer]
    np.testing.assert_allclose(moved, base, atol=FLOAT_NOISE * 10)
    for unit in (1e-3, 1e3):
        scaled = render_layers(box_on_floor(unit=unit), [layer], {"ao_distance": unit}).layers[layer]
        np.testing.assert_allclose(scaled, base, atol=FLOAT_NOISE * 10)


def _step_edge_frame(resolution):
    """Left half: a near plane; right half: a far plane. Returns (frame, raw AO texture)."""
    scene = step_edge()
    frame = Frame(scene=scene, settings={})
    GBufferPass().run(frame)
    low = gbuffer_at(frame, resolution)
    w, h = low.size
    depth = np.frombuffer(low.depth.read(), np.float32).reshape(h, w)
    # Raw AO: 0 on the near plane, 1 on the far one (GL rows, bottom first).
    raw_values = np.where(depth < 10, 0.0, 1.0).astype(np.float32)
    return frame, frame.gpu.texture((w, h), 1, raw_values.tobytes())


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_blur_and_upsampling_never_mix_across_a_depth_edge(resolution):
    with gl.current():
        frame, raw = _step_edge_frame(resolution)
        try:
            out = finish_ao(frame, raw, AOSettings(resolution=resolution, blur_radius=16, blur_tolerance=0.02))
        finally:
            frame.release()
    ao = out[..., 0]
    left, right = ao[:, :30], ao[:, 34:]
    assert np.all(left == 0.0) and np.all(right == 1.0)
