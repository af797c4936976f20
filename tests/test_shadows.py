"""shadow_rt: exact shadows of simple occluders, penumbrae against their integrals, and
Cycles' own shadow fraction (Diffuse Direct with / without shadows)."""

import numpy as np

from gilayers_dev.compare import dilate, silhouettes
from gi_layers.core.render import render_layers
from gi_layers.core.scene import Light, Lights
import ztest
from synthetic import aligned_box, quad, scene_of, translation

SIDE = 8.0  # the ortho camera sees SIDE x SIDE units of the floor
N = 48  # pixels per side


def top_view(objects, lights, resolution=N):
    """Orthographic camera 20 units above the z=0 floor, looking straight down; lights
    are given in world space and moved to the camera's frame here."""
    camera_to_world = translation(0, 0, 20)
    w2c = np.linalg.inv(camera_to_world)
    scene = scene_of([(mesh, w2c @ m) for mesh, m in objects], camera_to_world=camera_to_world,
                     projection="ORTHO", ortho_scale=SIDE, resolution=(resolution, resolution), clip_end=100.0)
    moved = []
    for light in lights:
        p = w2c @ np.append(light.position, 1.0)
        light.position = tuple(p[:3])
        moved.append(light)  # the camera is not rotated: directions and axes stay
    scene.lights = Lights.of(moved)
    return scene


def pixel_centres(resolution=N):
    """World x (columns) and y (rows, row 0 at the top) of each pixel centre."""
    c = (np.arange(resolution) + 0.5) / resolution * SIDE - SIDE / 2
    return np.meshgrid(c, c[::-1])


def shadow(scene, **settings):
    """The raw estimate unless a test asks for the denoiser."""
    settings = {"denoise": "off", **settings}
    return render_layers(scene, ["shadow_rt"], {f"shadow_rt.{k}": v for k, v in settings.items()}).layers["shadow_rt"][..., 0]


def test_sun_casts_the_occluders_projection_and_nothing_else():
    # A 2x2 plate at height 2 (seen from above it hides its own shadow's centre, so the
    # plate sits off to one side of it) and a sun from 45 degrees: the shadow is the
    # plate moved 2 units along x.
    plate = aligned_box("plate", (-3.0, -1.0, 2.0), (-1.0, 1.0, 2.05))
    sun = Light("SUN", direction=(1.0, 0.0, -1.0), color=(3.0, 3.0, 3.0), angle=0.0)
    scene = top_view([(quad(40.0), np.eye(4)), (plate, np.eye(4))], [sun])
    v = shadow(scene, samples=1)
    x, y = pixel_centres()
    on_plate = (x > -3) & (x < -1) & (np.abs(y) < 1)
    inside = (x > -1 + 0.02) & (x < 1 - 0.02 - 0.05) & (np.abs(y) < 1 - 0.02)  # shadow on the floor: x in (-1, 0.95)
    outside = ~on_plate & ~((x > -1 - 0.2) & (x < 1 + 0.2) & (np.abs(y) < 1 + 0.2))
    assert inside.sum() > 100 and np.all(v[inside] == 0.0)
    assert np.all(v[outside] == 1.0)
    assert np.all(v[on_plate] == 1.0)  # the plate's top is lit


def test_area_light_penumbra_follows_the_visible_part_of_the_light():
    # A half-plane occluder (x < 0) at height h; a square area light of side a at height
    # H centred over its edge. The penumbra on the floor is a * h / (H - h) wide; the
    # fraction at each point is the irradiance-weighted visible part of the light,
    # integrated here numerically.
    h, H, a = 1.0, 3.0, 2.0
    occluder = aligned_box("wall", (-30.0, -30.0, h), (0.0, 30.0, h + 0.01))
    light = Light("AREA", position=(0.0, 0.0, H), direction=(0.0, 0.0, -1.0), color=(500.0,) * 3, size=(a, a))
    scene = top_view([(quad(40.0), np.eye(4)), (occluder, np.eye(4))], [light], resolution=64)
    samples = 256
    v = shadow(scene, samples=samples)
    x, _ = pixel_centres(64)
    row = 32
    xs = x[row]
    g = (np.arange(400) + 0.5) / 400 * a - a / 2
    lx, ly = np.meshgrid(g, g)
    expected = []
    for px in xs:
        d2 = (lx - px) ** 2 + ly ** 2 + H ** 2
        w = H * H / d2 ** 2  # cos at the floor x cos at the light / d^2
        crossing = px + (lx - px) * h / H  # where the line to the light crosses z = h
        expected.append((w * (crossing >= 0)).sum() / w.sum())
    expected = np.array(expected)
    measured = v[row]
    floor = xs > 0  # x < 0 is the occluder's top (lit fully)
    width = a * h / (H - h)
    assert np.all(measured[xs < -0.01] == 1.0)
    # Noise of a stratified (scrambled Sobol) ratio estimate is far below the binomial
    # bound used here; the threshold is corrected for the number of pixels tested.
    sigma = np.sqrt(np.maximum(expected * (1 - expected), 1e-4) / samples)
    assert np.all(np.abs(measured[floor] - expected[floor]) < ztest.threshold(int(floor.sum())) * sigma[floor] + 0.01)
    # The penumbra ends where the whole light comes into view, x = w / 2 (pixel centres
    # lie 1/16 unit either side): short of it part of the light is hidden, past it none.
    assert np.all(measured[floor & (xs < width / 2)] < 1.0)
    assert np.all(measured[floor & (xs > width / 2)] == 1.0)


def test_point_light_outside_the_visible_box_still_casts_from_a_nearby_occluder():
    # The occluder floats near the light and is clipped away from the camera, far outside
    # the box of visible points: the grid must still hold it (its RAY_REACH grows the
    # box over the light). Its shadow: half-width 0.5 * 16 / (16 - 12) = 2.
    occluder = aligned_box("cap", (-0.5, -0.5, 12.0), (0.5, 0.5, 12.1))
    light = Light("POINT", position=(0.0, 0.0, 16.0), radius=0.0, color=(1e4,) * 3)
    scene = top_view([(quad(40.0), np.eye(4)), (occluder, np.eye(4))], [light])
    scene.camera = type(scene.camera)(**{**scene.camera.__dict__, "clip_start": 9.0})
    v = shadow(scene, samples=1)
    x, y = pixel_centres()
    r = np.maximum(np.abs(x), np.abs(y))
    assert np.all(v[r < 2.0 - 0.1] == 0.0)
    assert np.all(v[r > 2.0 + 0.1] == 1.0)


def test_spot_cone_non_casting_lights_and_background():
    plate = aligned_box("plate", (-0.5, -0.5, 2.0), (0.5, 0.5, 2.05))  # shadow half-width 0.5 * 4 / 1.95
    spot = Light("SPOT", position=(0.0, 0.0, 4.0), radius=0.0, color=(1000.0,) * 3, spot_size=np.radians(60), spot_blend=0.0)
    scene = top_view([(quad(6.0), np.eye(4)), (plate, np.eye(4))], [spot])
    v = shadow(scene, samples=1)
    x, y = pixel_centres()
    r = np.hypot(x, y)
    floor = np.maximum(np.abs(x), np.abs(y)) < 3.0 - 0.1
    assert np.all(v[np.maximum(np.abs(x), np.abs(y)) > 3.0 + 0.1] == 0.0)  # background
    cone = 4.0 * np.tan(np.radians(30))
    assert np.all(v[floor & (r > cone + 0.1)] == 1.0)  # outside the cone: no light reaches
    shadowed = floor & (np.maximum(np.abs(x), np.abs(y)) > 0.6) & (np.maximum(np.abs(x), np.abs(y)) < 0.5 * 4 / 1.95 - 0.1)
    assert shadowed.sum() > 20 and np.all(v[shadowed] == 0.0)
    spot.cast_shadow = False
    scene.lights = Lights.of([spot])
    v = shadow(scene, samples=1)
    assert np.all(v[floor] == 1.0)


def test_samples_converge_and_seeds_decorrelate():
    occluder = aligned_box("wall", (-30.0, -30.0, 1.0), (0.0, 30.0, 1.01))
    light = Light("POINT", position=(-1.0, 0.0, 3.0), radius=1.5, color=(1e3,) * 3)
    scene = top_view([(quad(40.0), np.eye(4)), (occluder, np.eye(4))], [light], resolution=32)
    a = shadow(scene, samples=8, seed=1)
    b = shadow(scene, samples=8, seed=2)
    ref = shadow(scene, samples=512)
    penumbra = (ref > 0.05) & (ref < 0.95)
    assert penumbra.sum() > 10
    assert not np.array_equal(a, b)
    assert np.abs(a - ref)[penumbra].mean() < 0.1
    assert np.abs(shadow(scene, samples=64) - ref)[penumbra].mean() < np.abs(a - ref)[penumbra].mean()


# -- against Cycles --------------------------------------------------------------------

CYCLES_SAMPLES = 64


def cycles_shadow_scene():
    """Floor, a cube and a smooth sphere under a sun, a rectangular area light and a soft
    spot (all casting), and a point light that casts no shadow."""
    import bpy

    from gi_layers.blender import scenes

    scene = scenes.empty_file()
    scenes.set_resolution(scene, 96, 72)  # enough pixels away from silhouettes
    scenes.link(scene, "Floor", scenes.grid_mesh("Floor", 1, 1, (8, 8)))
    scenes.primitive("cube", "Cube", size=1.0, location=(0.6, 0.4, 0.5), rotation=(0, 0, 0.4))
    scenes.primitive("uv_sphere", "Ball", smooth=True, radius=0.5, location=(-1.0, -0.4, 0.9), segments=16, ring_count=8)

    def light(name, kind, location, rotation=(0, 0, 0), **settings):
        data = bpy.data.lights.new(name, kind)
        for key, value in settings.items():
            setattr(data, key, value)
        ob = bpy.data.objects.new(name, data)
        scene.collection.objects.link(ob)
        ob.location, ob.rotation_euler = location, rotation
        return ob

    light("Sun", "SUN", (0, 0, 5), (0.5, 0.3, 0.0), energy=2.0, angle=np.radians(8.0))
    light("Area", "AREA", (1.8, -1.2, 2.5), (0.3, 0.4, 0.2), energy=150.0, shape="RECTANGLE", size=1.2, size_y=0.6)
    light("Spot", "SPOT", (-2.0, 1.5, 3.0), (-0.5, -0.5, 0.0), energy=300.0, shadow_soft_size=0.3,
          spot_size=np.radians(80.0), spot_blend=0.3)
    light("Fill", "POINT", (0.0, -2.5, 2.0), energy=200.0, shadow_soft_size=0.2, use_shadow=False)
    scenes.add_camera(scene, (3.5, -5.0, 4.0), (0.0, 0.0, 0.3), lens=30)
    return scene


def test_shadow_fraction_agrees_with_cycles():
    """Two renders a side with different seeds estimate each pixel's noise; the
    difference must be unbiased, explained by that noise (tests/ztest.py), and have no
    more outliers beyond the corrected threshold than ao_rt's comparison allows."""
    from gi_layers.blender import reference
    from gi_layers.blender.extract import extract

    scene = cycles_shadow_scene()
    arrays = extract(scene)
    assert arrays.lights.count == 4 and arrays.lights.cast_shadow.tolist().count(True) == 3
    ours = [render_layers(arrays, ["shadow_rt", "depth"], {"shadow_rt.samples": CYCLES_SAMPLES, "shadow_rt.seed": seed,
                                                          "shadow_rt.denoise": "off"})
            for seed in (3, 4)]
    v = [o.layers["shadow_rt"][..., 0] for o in ours]
    depth = ours[0].layers["depth"][..., 0]
    theirs = [reference.render_shadow_reference(scene, scene.view_layers[0], CYCLES_SAMPLES, seed=seed)[0]
              for seed in (5, 6)]
    covered = depth < 1e9
    assert np.all(v[0][~covered] == 0) and covered.sum() > 0.5 * covered.size
    # Silhouettes are left out as in ao_rt's comparison: there Cycles' pixel filter and
    # our centre sample may see different surfaces.
    keep = covered & ~dilate(silhouettes(depth), 1)
    truth = (theirs[0] + theirs[1])[keep] / 2
    assert ((truth > 0.05) & (truth < 0.95)).mean() > 0.05, "the scene must have penumbrae"
    assert (truth < 0.9).mean() > 0.05, "and shadows"
    d, variance = ztest.from_halves(v, theirs)
    ztest.assert_agrees("shadow_rt", d[keep], variance[keep], z_variance=ztest.pooled(variance, keep)[keep],
                        bias_se=4.0, bias_floor=1e-4, ratio_max=1.35, outlier_share=0.003, min_pixels=1000)
    assert abs(d[keep].mean()) < 0.01 and np.abs(d[keep]).mean() < 0.06
