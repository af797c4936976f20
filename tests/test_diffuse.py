"""The path-traced diffuse passes: a furnace whose answer is a geometric series (bounce
counting, Russian roulette, colour-free division), Cycles' clamp rule, what is skipped,
and Cycles' own Diffuse Direct / Indirect / Color passes of a Cornell-style box."""

import dataclasses
import itertools

import numpy as np
import pytest

from gilayers_dev.compare import dilate, silhouettes
from gi_layers.core.graph import LayerSpec
from gi_layers.core.output_files import layer_channels
from gi_layers.core.passes import GRAPH
from gi_layers.core.render import render_layers
from gi_layers.core.scene import InstanceShading, Light, LightPaths, Lights, build_mesh
import ztest
from synthetic import aligned_box, geodesic_sphere, quad, rotation_x, scene_of, translation

LAYERS = ["diffuse_direct", "diffuse_indirect", "diffuse_color", "gi", "depth"]
ALBEDO = np.array([0.5, 0.4, 0.3])


def emitting_room(emission=1.0, albedo=ALBEDO, place=None, **paths):
    """The camera inside a closed box whose walls all have ``albedo`` and emit
    ``emission``: every bounce ray hits a wall, so the first hit's direct light is the
    emission exactly and each later bounce k adds emission x albedo^k."""
    scene = scene_of([(aligned_box("room", (-2, -2, -2), (2, 2, 2)), translation() if place is None else place)],
                     resolution=(32, 24), lens_mm=20.0, clip_end=100.0)
    scene.instance_shading = InstanceShading(albedo=[albedo], emission=[[emission] * 3], glass_ior=[0])
    scene.light_paths = LightPaths(**paths)
    return scene


def diffuse(scene, samples=64, seed=0, layers=LAYERS):
    return render_layers(scene, layers, {"diffuse.samples": samples, "diffuse.seed": seed, "diffuse.denoise": "off"})


@pytest.mark.parametrize("bounces", [0, 1, 4])
def test_a_furnace_room_gives_the_geometric_series_of_its_bounces(bounces):
    result = diffuse(emitting_room(diffuse_bounces=bounces), samples=64)
    layers = result.layers
    np.testing.assert_allclose(layers["diffuse_color"], np.broadcast_to(ALBEDO, (24, 32, 3)), rtol=1e-6)
    # The walls' light samples and the bounce rays that hit them, weighted against each
    # other, and Russian roulette are the noise: per pixel a mean of 64 paths, the pixels
    # independent, so the image mean's standard error is the pixels' spread / sqrt(N).
    for name, expected in (("diffuse_direct", np.ones(3)),
                           ("diffuse_indirect", [sum(a ** k for k in range(1, bounces + 1)) for a in ALBEDO])):
        values = layers[name].reshape(-1, 3)
        se = values.std(axis=0) / np.sqrt(values.shape[0]) + 1e-7
        assert np.all(np.abs(values.mean(axis=0) - expected) <= 4 * se), (name, values.mean(axis=0), expected, se)
    np.testing.assert_allclose(layers["gi"], (layers["diffuse_direct"] + layers["diffuse_indirect"]) * layers["diffuse_color"],
                               rtol=1e-6)
    assert result.report["scene"]["diffuse"]["diffuse_bounces"] == bounces


def test_the_total_bounce_limit_ends_paths_as_the_diffuse_one_does():
    few = diffuse(emitting_room(diffuse_bounces=4, max_bounces=1), samples=64).layers["diffuse_indirect"]
    np.testing.assert_allclose(few.reshape(-1, 3).mean(axis=0), ALBEDO, rtol=0.02)


def test_each_contribution_is_clamped_by_the_sum_of_its_components():
    """Cycles' film_clamp_light, on a floor under a uniform world: every bounce ray
    escapes, so each direct contribution is the floor's grey 0.4 x the world's 1, 3 x 0.4
    summed; a direct clamp of 0.4 scales each by 1/3 (a clamp on the largest component
    would leave them unchanged)."""
    def floor(clamp):
        camera_to_world = translation(0, 0, 5)
        scene = scene_of([(quad(50.0), np.linalg.inv(camera_to_world))], camera_to_world=camera_to_world,
                         projection="ORTHO", ortho_scale=4.0, resolution=(16, 16), clip_end=100.0)
        scene.instance_shading = InstanceShading(albedo=[[0.4] * 3], emission=[[0, 0, 0]], glass_ior=[0])
        scene.world_color = (1.0, 1.0, 1.0)
        scene.light_paths = LightPaths(diffuse_bounces=0, clamp_direct=clamp)
        return diffuse(scene, samples=4).layers["diffuse_direct"]

    np.testing.assert_allclose(floor(0.4), 1.0 / 3.0, rtol=1e-5)
    np.testing.assert_allclose(floor(0.0), 1.0, rtol=1e-5)


def test_nothing_emitting_traces_no_paths_and_says_so():
    result = diffuse(emitting_room(emission=0.0), samples=16)
    assert np.all(result.layers["diffuse_direct"] == 0) and np.all(result.layers["diffuse_indirect"] == 0)
    np.testing.assert_allclose(result.layers["diffuse_color"], np.broadcast_to(ALBEDO, (24, 32, 3)), rtol=1e-6)
    assert "nothing emits light" in result.report["scene"]["diffuse"]["skipped"]


def test_background_is_zero_and_a_black_surface_has_no_diffuse_light():
    scene = emitting_room(place=translation(0, 0, 50))  # behind the camera, which looks down -z
    result = diffuse(scene, samples=4)
    for name in ("diffuse_direct", "diffuse_indirect", "diffuse_color", "gi"):
        assert np.all(result.layers[name] == 0), name
    black = diffuse(emitting_room(albedo=np.zeros(3)), samples=4)
    for name in ("diffuse_direct", "diffuse_indirect", "diffuse_color", "gi"):
        assert np.all(black.layers[name] == 0), name


def test_pass_names_are_those_of_cycles_in_that_blender_version():
    image = {spec.name: np.zeros((2, 2, 3), np.float32) for spec in GRAPH.layer_specs.values()
             if spec.name.startswith("diffuse_")}
    specs = [GRAPH.layer_specs[name] for name in image]
    assert set(layer_channels(image, specs, "ViewLayer", (5, 3, 0))) >= {
        "ViewLayer.Diffuse Direct.R", "ViewLayer.Diffuse Indirect.G", "ViewLayer.Diffuse Color.B"}
    assert set(layer_channels(image, specs, "ViewLayer", (4, 5, 3))) >= {
        "ViewLayer.DiffDir.R", "ViewLayer.DiffInd.G", "ViewLayer.DiffCol.B"}
    assert LayerSpec("x", "X", ("V",), "").exr_pass_in((4, 2, 0)) == "X"


# -- against Cycles --------------------------------------------------------------------

CYCLES_SAMPLES = 256


def agreement_keep(depth, colour):
    """The pixels two renderers should agree on: covered, off silhouettes (depth jumps
    beyond 10 %: the walls recede too steeply for a finer step) and off the lines where
    walls of another colour meet; there Cycles' pixel filter and our centre sample may
    see different surfaces."""
    covered = depth < 1e9
    colour_edge = np.zeros_like(covered)
    for axis in (0, 1):
        step = np.abs(np.diff(colour, axis=axis)).max(axis=-1) > 1e-4
        colour_edge |= np.pad(step, [(0, 1) if a == axis else (0, 0) for a in (0, 1)])
        colour_edge |= np.pad(step, [(1, 0) if a == axis else (0, 0) for a in (0, 1)])
    return covered & ~silhouettes(depth, jump=0.1) & ~dilate(colour_edge, 1)


def surface_colours(arrays):
    """The diffuse colour layer with every image replaced by its node's constant colour:
    one colour per surface, whose changes are where surfaces meet."""
    shading = dataclasses.replace(arrays.instance_shading, image=None, image_weight=None)
    flat = dataclasses.replace(arrays, images=[], instance_shading=shading)
    return diffuse(flat, samples=1, layers=["diffuse_color"]).layers["diffuse_color"]


def assert_agrees_with_cycles(scene, arrays, samples=CYCLES_SAMPLES):
    """Two renders a side with different seeds: per pass and channel, relative bias
    within 4 standard errors and below 1 % of the mean, and mean D^2 within 1.35x what
    the noise explains (tests/ztest.py); Diffuse Color equal where both see one surface."""
    from gi_layers.blender import reference

    ours = [diffuse(arrays, samples, seed) for seed in (3, 4)]
    theirs = [reference.render_diffuse_reference(scene, scene.view_layers[0], samples, seed=seed)[0]
              for seed in (5, 6)]
    colours = [o.layers["diffuse_color"] for o in ours]
    assert np.array_equal(colours[0], colours[1])
    depth = ours[0].layers["depth"][..., 0]
    # The light passes are colour-free: an image's edges are no edges of theirs. Only
    # where surfaces meet do the pixel filter and the centre sample see different light.
    keep = agreement_keep(depth, surface_colours(arrays) if arrays.images else colours[0])
    colour_keep = keep & agreement_keep(depth, colours[0])
    same_surface = colour_keep & (np.abs(colours[0] - theirs[0]["diffuse_color"]).max(axis=-1) < 1e-5)
    # The colour check must not pass on next to nothing. Without images colour_keep is
    # keep itself; the hdri court's checker ground (its squares a few pixels across at
    # 64 x 48, each edge dropped with a pixel either side) leaves 300 of keep's 1165
    # pixels (26 %) of one colour all round: a fifth is what any of these scenes clears.
    assert same_surface.sum() > 0.95 * colour_keep.sum() and colour_keep.sum() > 0.2 * keep.sum()
    for name in ("diffuse_direct", "diffuse_indirect"):
        d, variance = ztest.from_halves([o.layers[name] for o in ours], [t[name] for t in theirs])
        for c in range(3):
            truth = np.mean([t[name][..., c][keep].mean() for t in theirs])
            a = ztest.assert_agrees(f"{name} channel {c}", d[..., c][keep], variance[..., c][keep],
                                    z_variance=ztest.pooled(variance[..., c], keep)[keep], bias_se=4.0,
                                    ratio_max=1.35, outlier_share=0.003, min_pixels=1000)
            assert abs(a.bias) < 0.01 * truth, f"{name} channel {c}: bias {a.bias} against mean {truth}"
    return ours


@pytest.mark.parametrize("name, lights", [("cornell", 2), ("court", 1), ("hdri_court", 1)])
def test_diffuse_passes_agree_with_cycles(name, lights):
    """A Cornell box lit by an area and a point light; an open court under a sun and a
    uniform sky (the sky's light found by the bounces alone); the court under an
    Environment Texture sky with a small bright sun in it, turned by a Mapping node
    (the map's light found by its importance samples and the bounces), on a ground
    coloured by a checker image through a UV map."""
    from gilayers_dev.gi_scenes import SCENES
    from gi_layers.blender.extract import extract

    scene = SCENES[name](64, 48)
    arrays = extract(scene)
    assert arrays.light_paths == LightPaths() and arrays.lights.count == lights
    assert "approximate_materials" not in arrays.notes  # Diffuse BSDFs only: read exactly
    assert_agrees_with_cycles(scene, arrays)


def test_a_room_lit_only_by_a_small_bright_emitter_agrees_with_cycles():
    """The emitter's light samples carry the light (a bounce ray rarely finds a sphere of
    radius 0.08). Unclamped on both sides: with a bright emitter, clamping cuts what
    each estimator's own samples happen to weigh, which differs between two correct
    renderers with different light sampling."""
    from gilayers_dev.gi_scenes import cornell_scene
    from gi_layers.blender.extract import extract

    scene = cornell_scene(lit_by="emitter")
    scene.cycles.sample_clamp_indirect = 0.0
    arrays = extract(scene)
    assert arrays.lights.count == 0 and arrays.light_paths.clamp_indirect == 0.0
    ours = assert_agrees_with_cycles(scene, arrays)
    emitters = ours[0].report["scene"]["diffuse"]["emitters"]
    assert emitters["objects"] == 1 and emitters["triangles"] > 100


def test_the_room_1e5_units_from_the_origin_gives_the_layers_it_gives_at_the_origin():
    """Extraction keeps transforms camera-relative in float64 (Cycles flattens into float32
    world space and breaks there): moved by 1e5 with its camera and lights, the room's
    layers equal those at the origin, same seed, to float32 rounding of the geometry."""
    from gilayers_dev.gi_scenes import cornell_scene
    from gi_layers.blender.extract import extract

    scene = cornell_scene(32, 24)
    offset = np.array([1e5, -1e5, 1e5])
    for ob in scene.objects:
        ob.location = np.array(ob.location) + offset  # Blender stores it in float32: to 1/128 here
    far_arrays = extract(scene)
    far = diffuse(far_arrays, 64, seed=1).layers
    for ob in scene.objects:  # back by exactly the offset: the same room, stored exactly near 0
        ob.location = np.array(ob.location, np.float64) - offset
    near_arrays = extract(scene)
    near = diffuse(near_arrays, 64, seed=1).layers
    assert np.abs(far_arrays.instance_to_camera - near_arrays.instance_to_camera).max() < 1e-9
    for name in ("diffuse_direct", "diffuse_indirect", "diffuse_color"):
        assert np.abs(far[name] - near[name]).max() < 1e-4 * np.abs(near[name]).max(), name


@pytest.mark.parametrize("spheres", [
    [(0.15, (0.0, 0.0, 1.0), 40.0)],
    [(0.15, (0.0, 0.0, 1.0), 40.0), (0.06, (1.2, 0.8, 0.6), 150.0)],
], ids=["one", "two_unlike"])
def test_small_emitting_spheres_light_the_floor_as_points_of_intensity_pi_r2_l(spheres):
    """A sphere of uniform radiance L, wholly above a surface's horizon, gives it the
    irradiance of a point at its centre with intensity pi R^2 L: the colour-free direct
    light is the sum of L R^2 cos(theta) / D^2 (D the distance to a centre, theta from
    the normal). Lit only by the spheres' light samples and the bounce rays that hit
    them, weighted by the power heuristic: without the weights it doubles, with a wrong
    area density it scales, with a wrong choice between two unlike spheres (areas 6:1,
    radiance 1:4) their shares move. The floor is flat and the spheres black, so
    indirect is 0."""
    camera_to_world = translation(0, -4, 3) @ rotation_x(np.radians(55))
    w2c = np.linalg.inv(camera_to_world)
    objects = [(quad(20.0), w2c)]
    for radius, centre, _ in spheres:
        corners = geodesic_sphere(radius, 4, np.asarray(centre)).reshape(-1, 3)
        ball = build_mesh("ball", corners, np.arange(corners.shape[0]), corners - np.asarray(centre),
                          np.arange(corners.shape[0]).reshape(-1, 3))
        objects.append((ball, w2c))
    scene = scene_of(objects, camera_to_world=camera_to_world, resolution=(48, 36), lens_mm=35.0, clip_end=100.0)
    scene.instance_shading = InstanceShading(albedo=[ALBEDO] + [[0, 0, 0]] * len(spheres),
                                             emission=[[0, 0, 0]] + [[radiance] * 3 for *_, radiance in spheres],
                                             glass_ior=[0] * (1 + len(spheres)))
    layers = diffuse(scene, samples=256).layers
    floor = layers["diffuse_color"][..., 0] > 0
    assert floor.mean() > 0.8
    # The floor point each pixel centre sees.
    cam = scene.camera
    h, w = floor.shape
    left, right, bottom, top = cam.window_viewplane()
    gx, gy = np.meshgrid(left + (right - left) * (np.arange(w) + 0.5) / w, top - (top - bottom) * (np.arange(h) + 0.5) / h)
    d = np.stack([gx, gy, -np.ones_like(gx)], axis=-1) @ camera_to_world[:3, :3].T
    o = camera_to_world[:3, 3]
    p = o + d * (-o[2] / d[..., 2])[..., None]
    expected = np.zeros(floor.shape)
    for radius, centre, radiance in spheres:
        to_centre = np.asarray(centre) - p
        distance = np.linalg.norm(to_centre, axis=-1)
        expected += radiance * radius ** 2 * (to_centre[..., 2] / distance) / distance ** 2
    ratio = layers["diffuse_direct"][..., 0][floor].mean() / expected[floor].mean()
    # The inscribed 2,048-triangle spheres' silhouettes are 0.2-0.35 % smaller than the
    # spheres' (their projected areas, by direction); the rest is noise: the ratio's
    # spread over seeds is 0.4 % at 256 paths, so 1.5 % is over 3.5 standard deviations.
    assert abs(ratio - 0.997) < 0.015, ratio
    assert np.all(layers["diffuse_indirect"][floor] == 0)


# -- stiff and extreme cases ------------------------------------------------------------


def test_white_walls_keep_every_bounce():
    """Albedo 1: nothing is absorbed, Russian roulette never ends a path (its survival
    is min(1, sqrt(throughput)) = 1), and each of the 4 bounces adds the emission once."""
    layers = diffuse(emitting_room(albedo=np.ones(3)), samples=64).layers
    values = layers["diffuse_indirect"].reshape(-1, 3)
    assert np.isfinite(values).all()
    se = values.std(axis=0) / np.sqrt(values.shape[0])
    assert np.all(np.abs(values.mean(axis=0) - 4.0) <= 4 * se + 1e-6), values.mean(axis=0)


def closed_box_on_a_floor(inside_lights, inside_emitter):
    """A closed box on a floor, seen from outside, with whatever lights the scene has
    shut inside it (and, if asked, a small emitting box inside too)."""
    camera_to_world = translation(0, -6, 4) @ rotation_x(np.radians(60))
    w2c = np.linalg.inv(camera_to_world)
    objects = [(quad(30.0), w2c), (aligned_box("shell", (-1, -1, 0), (1, 1, 2)), w2c)]
    if inside_emitter:
        objects.append((aligned_box("glow", (-0.2, -0.2, 0.5), (0.2, 0.2, 0.9)), w2c))
    scene = scene_of(objects, camera_to_world=camera_to_world, resolution=(48, 36), lens_mm=35.0, clip_end=100.0)
    count = len(objects)
    scene.instance_shading = InstanceShading(albedo=[[0.8] * 3, [0.8] * 3, [0.5] * 3][:count],
                                             emission=[[0, 0, 0], [0, 0, 0], [50.0] * 3][:count],
                                             glass_ior=[0] * count)
    lights = [Light("POINT", position=(0.3, 0.0, 1.0), radius=0.1, color=(500.0,) * 3),
              Light("AREA", position=(0.0, 0.0, 1.9), direction=(0, 0, -1), size=(0.5, 0.5), color=(500.0,) * 3),
              Light("SPOT", position=(-0.5, 0.5, 1.5), direction=(0, 0, -1), radius=0.05, color=(500.0,) * 3)]
    if inside_lights:
        scene.lights = Lights.of([to_view(light, w2c) for light in lights])
    return scene


def to_view(light, world_to_camera):
    """A world-space ``Light`` in view space: its position moved, its axes turned."""
    turn = lambda v: tuple(world_to_camera[:3, :3] @ np.asarray(v, np.float64))
    return Light(**{**light.__dict__, "position": tuple((world_to_camera @ np.append(light.position, 1))[:3]),
                    "direction": turn(light.direction), "axis_u": turn(light.axis_u), "axis_v": turn(light.axis_v)})


@pytest.mark.parametrize("inside", ["lights", "emitter"])
def test_light_shut_inside_a_closed_box_lights_nothing_outside(inside):
    """Lights and an emitter inside closed geometry: every shadow ray and every bounce
    from outside meets the shell, so the light outside is exactly 0 (a leak through
    the walls by a ray origin's offset would show)."""
    layers = diffuse(closed_box_on_a_floor(inside == "lights", inside == "emitter"), samples=32).layers
    assert layers["diffuse_color"].max() > 0
    for name in ("diffuse_direct", "diffuse_indirect", "gi"):
        assert np.all(layers[name] == 0), f"{name}: light leaked out of the box ({layers[name].max()})"


def lit_floor(**light):
    """A floor and a box under one light above them, camera above at an angle."""
    camera_to_world = translation(0, -6, 4) @ rotation_x(np.radians(60))
    w2c = np.linalg.inv(camera_to_world)
    scene = scene_of([(quad(30.0), w2c), (aligned_box("box", (-1, 0, 0), (1, 1, 1)), w2c)],
                     camera_to_world=camera_to_world, resolution=(48, 36), lens_mm=35.0, clip_end=1e5)
    scene.instance_shading = InstanceShading(albedo=[[0.6] * 3, [0.3] * 3], emission=[[0, 0, 0]] * 2, glass_ior=[0, 0])
    scene.lights = Lights.of([to_view(Light(**light), w2c)])
    return scene


def test_a_vanishing_point_light_lights_as_its_point_limit():
    """A point light of radius 1e-7 against one of 1e-3: at 3 units both are points to
    every surface, so the frame means agree within their noise (2 %)."""
    common = {"type": "POINT", "position": (0.0, -1.0, 3.0), "color": (300.0,) * 3}
    tiny = diffuse(lit_floor(**common, radius=1e-7), samples=64).layers
    small = diffuse(lit_floor(**common, radius=1e-3), samples=64).layers
    for name in ("diffuse_direct", "diffuse_indirect"):
        assert np.isfinite(tiny[name]).all() and tiny[name].min() >= 0, name
        assert abs(tiny[name].mean() - small[name].mean()) <= 0.02 * small[name].mean(), name


@pytest.mark.parametrize("light", [
    {"type": "AREA", "position": (0.0, 0.0, 5e3), "size": (1e4, 1e4), "color": (1e9,) * 3},
    {"type": "AREA", "position": (0.0, -1.0, 3.0), "size": (1e-6, 1e-6), "color": (300.0,) * 3},
    {"type": "SUN", "angle": 1e-7, "direction": tuple(np.array([0.3, 0.2, -1.0]) / np.sqrt(1.13)), "color": (3.0,) * 3},
], ids=["huge_area", "tiny_area", "tiny_sun"])
def test_huge_and_tiny_lights_give_finite_non_negative_light(light):
    layers = diffuse(lit_floor(**{"position": (0.0, 0.0, 0.0), **light}), samples=16).layers
    for name in ("diffuse_direct", "diffuse_indirect", "gi"):
        assert np.isfinite(layers[name]).all() and layers[name].min() >= 0, name
    assert layers["diffuse_direct"].max() > 0


def test_a_light_of_no_power_is_left_out_and_the_report_says_so():
    scene = lit_floor(type="POINT", position=(0.0, -1.0, 3.0), color=(300.0,) * 3, name="Lamp")
    lamp = scene.lights
    dark = Lights.of([Light("POINT", position=tuple(lamp.position[0]), color=(0.0,) * 3, name="Off")])
    scene.lights = Lights(**{name: np.concatenate([getattr(lamp, name), getattr(dark, name)]) for name in Lights.FIELDS},
                          names=["Lamp", "Off"])
    both = diffuse(scene, samples=8)
    assert both.report["scene"]["diffuse"]["lights"] == 1
    assert both.report["scene"]["diffuse"]["lights_skipped"] == {"no power": ["Off"]}
    scene.lights = lamp
    alone = diffuse(scene, samples=8)
    np.testing.assert_array_equal(both.layers["diffuse_direct"], alone.layers["diffuse_direct"])


def test_lights_that_reach_no_surface_are_left_out_and_the_report_says_why():
    """A spot pointing at the sky and an area light facing it light nothing: they are
    left out by name and reason, and the layers are those of the scene without them,
    bit for bit. A spot high above whose narrow cone misses the scene's centre but
    finds the floor 10 units out is kept (a cull on the centre alone, or on the box's
    corners, would drop it)."""
    camera_to_world = translation(0, -6, 4) @ rotation_x(np.radians(60))
    w2c = np.linalg.inv(camera_to_world)
    scene = lit_floor(type="POINT", position=(0.0, -1.0, 3.0), color=(300.0,) * 3, name="Lamp")
    aim = np.array([10.0, 0.0, -50.0]) / np.linalg.norm([10.0, 0.0, -50.0])
    far = Light("SPOT", position=(0.0, 0.0, 50.0), direction=tuple(aim), spot_size=float(np.radians(5.0)),
                color=(1e5,) * 3, name="Far")
    idle = [Light("SPOT", position=(0.0, 0.0, 3.0), direction=(0.0, 0.0, 1.0), color=(500.0,) * 3, name="SpotUp"),
            Light("AREA", position=(0.0, 0.0, 3.0), direction=(0.0, 0.0, 1.0), color=(500.0,) * 3, name="AreaUp")]
    lamp = scene.lights

    def with_lights(extra):
        more = Lights.of([to_view(light, w2c) for light in extra])
        return dataclasses.replace(scene, lights=Lights(
            **{name: np.concatenate([getattr(lamp, name), getattr(more, name)]) for name in Lights.FIELDS},
            names=["Lamp"] + [light.name for light in extra]))

    every = diffuse(with_lights([idle[0], far, idle[1]]), samples=8)
    note = every.report["scene"]["diffuse"]
    assert note["lights"] == 2
    assert note["lights_skipped"] == {"its cone misses every surface": ["SpotUp"],
                                      "every surface lies behind it": ["AreaUp"]}
    needed = diffuse(with_lights([far]), samples=8)
    for name in ("diffuse_direct", "diffuse_indirect"):
        np.testing.assert_array_equal(every.layers[name], needed.layers[name])


def test_the_light_cull_keeps_lights_whose_shape_reaches_past_its_plane_or_axis():
    """``reaching`` on hand-made boxes: an area light whose axes lean out of its plane
    (a sheared parent) has points up to that lean behind the plane through its centre,
    so a box just behind that plane may be lit and is kept, while the same light square
    to its direction leaves it out; a spot's direction is an axis whatever its length
    (a box 17 degrees off the axis of a 45 degree cone is kept)."""
    from gi_layers.core.passes.diffuse import AREA_FACES_AWAY, reaching

    def box(low, high):
        return np.array(list(itertools.product(*zip(low, high, strict=True))), float)[None]

    below = box((-1.0, -1.0, 0.05), (1.0, 1.0, 0.1))  # just above an area light pointing down from z = 0
    square = Light("AREA", direction=(0.0, 0.0, -1.0), size=(2.0, 2.0), name="square")
    leaning = Light("AREA", direction=(0.0, 0.0, -1.0), axis_u=tuple(np.array([1.0, 0.0, 0.2]) / np.sqrt(1.04)),
                    size=(2.0, 2.0), name="leaning")
    kept, skipped = reaching(Lights.of([square, leaning]), below)
    assert kept.names == ["leaning"] and skipped == {AREA_FACES_AWAY: ["square"]}
    off_axis = np.tan(np.radians(17.0)) * 5.0
    target = box((off_axis - 0.1, -0.1, -5.1), (off_axis + 0.1, 0.1, -4.9))
    short = Light("SPOT", direction=(0.0, 0.0, -0.5), spot_size=float(np.radians(45.0)), radius=0.0, name="short")
    kept, skipped = reaching(Lights.of([short]), target)
    assert kept.names == ["short"] and skipped == {}
