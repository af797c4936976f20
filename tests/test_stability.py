"""Stability: every layer of the pass graph on scenes that stress its numerics.

Why: a renderer that is right on a unit box at the origin can still break on the
scenes users make: clip ranges of 1e-6 ... 1e6, worlds far from the origin, tiny and
huge units, extreme lenses, degenerate meshes, bad normals, doubled surfaces, a camera
inside a room, one pixel or 67 million, AO radii far from the scene's size, one sample.
Each stressed scene has an unstressed *twin* that a correct renderer must reproduce:
the same rays and surfaces expressed differently (moved, scaled, turned inside out,
clipped differently) or a known limit (no occlusion at a vanishing radius). Outputs
must be finite and in range, and differ from the twin's by no more than the layer's
*usual error*: twice what the twin itself changes when the camera moves by a third of
a pixel (every screen-space method is that sensitive to where its pixels sample), plus
a small floor. Layers are taken from ``GRAPH.layer_specs``, so a new layer is stressed
without a change here. The scenes have no lights and a black world, where
``shadow_rt`` is 1 and ``reflection_rt`` and the diffuse light 0 everywhere; every case
but the 170 degree lens and the single pixel therefore has a *lit twin* too, with three
shadow-casting lights (sun, area, point) and a grey-blue world, for those layers.

Bad input (NaN or infinite positions, an object with no polygons, no camera) goes
through the CLI: exit status 2, a one-line message, nothing written.

Cost: renders are small (96x64) and shared by all layers of one scene; the 170 degree
lens needs a 1472x912 frame (its centre is the twin). 8192x8192 runs the ``depth``
layer only: the size stresses the G-buffer (texture limits, viewport, read-back),
which every layer shares, while on a software rasteriser each full-screen AO pass
there would take tens of seconds and the normal target alone is 1 GiB.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from gi_layers.core.camera import Camera
from gilayers_dev.compare import COVERED_BELOW, silhouettes
from gi_layers.core.graph import INPUTS
from gi_layers.core.passes import GRAPH
from gi_layers.core.render import render_layers
from gi_layers.core.scene import DEFAULT_ALBEDO, InstanceShading, Light, Lights, SceneArrays, build_mesh
from synthetic import aligned_box, planar_quad, rotation_x, translation
from synthetic_ao import render_raw

LAYERS = list(GRAPH.layer_specs)
SIZE = (96, 64)
BACKGROUND = 1e10
# Layers normalised over the whole frame by design (Luft et al. normalise depth to the
# frame's range): a crop of the frame is not their twin.
FRAME_NORMALISED = {"depth_darkening", "color_darkened"}
COUNT_PARAMETERS = ("samples", "slices", "steps", "directions")


# -- scenes -----------------------------------------------------------------------------


def inside_out(mesh, name=None):
    """The same surface with reversed winding and negated normals: Cycles flips both
    towards the viewer, so it must render exactly as the original."""
    return build_mesh(name or mesh.name + "_inside_out", mesh.vertex_positions, mesh.corner_vertices,
                      -mesh.corner_normals, mesh.triangles[:, ::-1])


def floor_and_box(unit=1.0):
    floor = planar_quad("floor", [[-6, -6, 0], [6, -6, 0], [6, 6, 0], [-6, 6, 0]], (0, 0, 1))
    box = aligned_box("box", (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0))
    plate = aligned_box("plate", (0.7, -0.9, 0.0), (0.75, 0.3, 0.6))  # thinner than the radius
    s = np.diag([unit, unit, unit, 1.0])
    return [(floor, s), (box, s), (plate, s)]


def stage_lights():
    """World-space lights over the floor and box, all casting soft shadows and under the
    4-unit ceiling of ``room``: a sun from the side (5 degrees wide), a rectangular area
    light and a point light of radius 0.3."""
    sun = np.array([0.5, 0.3, -1.0]) / np.linalg.norm([0.5, 0.3, -1.0])
    return [Light("SUN", direction=tuple(sun), color=(1.0,) * 3, angle=float(np.radians(5.0)), name="Sun"),
            Light("AREA", position=(-1.2, 0.6, 3.5), direction=(0.0, 0.0, -1.0), shape="RECTANGLE", size=(1.0, 0.6),
                  color=(100.0,) * 3, name="Area"),
            Light("POINT", position=(1.5, 1.0, 3.0), radius=0.3, color=(100.0,) * 3, name="Point")]


LIT_WORLD = (0.25, 0.3, 0.4)
# Lit, the thin plate (every case's third object) emits too: the diffuse passes sample
# it as a light, and its radiance, unlike a lamp's power, is the same at every unit.
EMITTING_INSTANCE, LIT_EMISSION = 2, (1.5, 1.2, 0.9)


def lights_to_camera(world_to_camera, unit):
    """``stage_lights`` in view space, scaled by ``unit``: positions and sizes by it,
    powers of point and area lights by its square (so irradiance is unchanged; a sun's
    is irradiance already)."""
    rotation = world_to_camera[:3, :3]
    moved = []
    for light in stage_lights():
        light.position = tuple((world_to_camera @ np.append(unit * np.asarray(light.position), 1.0))[:3])
        light.direction, light.axis_u, light.axis_v = (tuple(rotation @ np.asarray(v)) for v in
                                                        (light.direction, light.axis_u, light.axis_v))
        light.radius, light.size = light.radius * unit, tuple(unit * np.asarray(light.size))
        if light.type != "SUN":
            light.color = tuple(unit * unit * np.asarray(light.color))
        moved.append(light)
    return Lights.of(moved)


def stage(objects=None, offset=(0.0, 0.0, 0.0), unit=1.0, clip=(0.01, 100.0), lit=False, **camera):
    """The scene every case starts from: a floor, a box and a thin plate seen from 50
    degrees above the floor, 5 units away; everything (camera too) scaled by ``unit``
    and moved by ``offset``. ``camera`` overrides Camera settings. ``lit``: with
    ``stage_lights`` (moved and scaled alike), a grey-blue world and an emitting plate,
    where ``shadow_rt``, ``reflection_rt`` and the diffuse light vary over the frame;
    unlit, the world is black and they are 1, 0 and 0 everywhere."""
    place = translation(*offset)
    camera_to_world = camera.pop("camera_to_world", place @ rotation_x(np.radians(50)) @ translation(0, 0, 5 * unit))
    settings = {"resolution": SIZE, "clip_start": clip[0] * unit, "clip_end": clip[1] * unit,
                "camera_to_world": camera_to_world, **camera}
    cam = Camera(**settings)
    world_to_camera = np.linalg.inv(camera_to_world)
    objects = floor_and_box(unit) if objects is None else objects
    meshes, index, instance_mesh, matrices = [], {}, [], []
    for mesh, matrix in objects:
        if id(mesh) not in index:
            index[id(mesh)] = len(meshes)
            meshes.append(mesh)
        instance_mesh.append(index[id(mesh)])
        matrices.append(world_to_camera @ place @ matrix)
    scene = SceneArrays(cam, meshes, instance_mesh, np.array(matrices), ao_distance=unit)
    if lit:
        scene.lights = lights_to_camera(world_to_camera @ place, unit)
        scene.world_color = LIT_WORLD
        count = len(instance_mesh)
        emission = np.zeros((count, 3))
        emission[EMITTING_INSTANCE] = LIT_EMISSION
        scene.instance_shading = InstanceShading(np.full((count, 3), DEFAULT_ALBEDO), emission, np.zeros(count))
    return scene


def degenerate_additions():
    """Slivers (area ~1e-12, zero normals), a zero-area triangle and a collinear one,
    floating above the floor: they must neither crash nor blot the image."""
    v = np.array([[0, 0, 0.2], [1, 0, 0.2], [0.5, 1e-12, 0.2],  # sliver
                  [0, 1, 0.3], [0, 1, 0.3], [1, 1, 0.3],  # two corners at one vertex: zero area
                  [-1, 0, 0.4], [-0.5, 0.5, 0.4], [0, 1, 0.4]], float)  # collinear
    mesh = build_mesh("degenerate", v, np.arange(9), np.zeros((9, 3)), np.arange(9).reshape(3, 3))
    return [(mesh, translation(-2.0, -1.0, 0.0))]


def bad_normals(kind):
    """The box with NaN or zero corner normals on every face: the G-buffer falls back
    to the geometric normal, which for a flat-shaded box is the normal it had."""
    box = aligned_box("box", (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0))
    normals = np.full_like(box.corner_normals, np.nan if kind == "nan" else 0.0)
    broken = build_mesh("box_" + kind, box.vertex_positions, box.corner_vertices, normals, box.triangles)
    floor, _, plate = floor_and_box()
    return [floor, (broken, np.eye(4)), plate]


def room(inward):
    """A closed 8x8x4 room around the camera with the floor-and-box inside; built
    facing inwards, or as a plain box seen from inside (its back faces)."""
    walls = aligned_box("room", (-4, -4, -0.01), (4, 4, 4))
    walls = walls if not inward else inside_out(walls, "room_inward")
    return floor_and_box() + [(walls, np.eye(4))]


def lens_for(half_angle_deg):
    return 18.0 / math.tan(math.radians(half_angle_deg))  # sensor width 36 mm, horizontal fit


# Wide angle: a 170 degree frame whose centre 128x80 pixels are, ray for ray, a 90
# degree frame. Same pixel pitch: twin lens = lens * W / w; centres align as W - w and
# H - h are even.
# The twin's frame sits at offsets that are multiples of 16 pixels, so the per-pixel
# noise tiles (4 texels) line up at every AO resolution (1, 1/2, 1/4).
WIDE_SIZE, WIDE_TWIN = (1472, 912), (128, 80)
WIDE_LENS = lens_for(85.0)
# 1 degree: so nearly orthographic that an orthographic camera framing the same area
# at the target is its twin (perspective changes the scale by 0.3 % across the box).
NARROW_DISTANCE = 300.0


def narrow(ortho, lit=False):
    half = NARROW_DISTANCE * math.tan(math.radians(0.5))
    place = rotation_x(np.radians(50)) @ translation(0, 0, NARROW_DISTANCE)
    camera = {"camera_to_world": place, "clip_start": 1.0, "clip_end": 1000.0}
    camera.update({"projection": "ORTHO", "ortho_scale": 2 * half} if ortho else {"lens_mm": lens_for(0.5)})
    return stage(lit=lit, **camera)


@functools.lru_cache(maxsize=None)
def case(name):
    """(stressed scene, its settings, twin scene, twin settings, crop of the stressed
    image that the twin shows or None, what is compared: 'all' or 'geometry'[, the
    stressed scene's unit, by which its depth is divided]). ``lit_<case>``: the case
    with ``stage(lit=True)`` on both sides."""
    lit = name.startswith("lit_")
    name = name[4:] if lit else name
    scene = functools.partial(stage, lit=lit)
    d = {"ao_distance": 1.0}
    if name == "clip_1e-6_to_1e6":
        return scene(clip=(1e-6, 1e6)), d, scene(), d, None, "all"
    if name == "clip_1e-3_to_1e6":
        return scene(clip=(1e-3, 1e6)), d, scene(), d, None, "all"
    if name == "offset_1e5":
        return scene(offset=(1e5, -1e5, 3e4)), d, scene(), d, None, "all"
    if name in ("unit_1e-3", "unit_1e3"):
        unit = float(name.split("_")[1])
        return scene(unit=unit), {"ao_distance": unit}, scene(), d, None, "all", unit
    if name == "orthographic_vs_1_degree":
        return (narrow(ortho=False, lit=lit), {"ao_distance": 1.0}, narrow(ortho=True, lit=lit), {"ao_distance": 1.0},
                None, "all")
    if name == "fov_170":
        (w, h), (tw, th) = WIDE_SIZE, WIDE_TWIN
        crop = ((h - th) // 2, (w - tw) // 2)
        return (scene(resolution=WIDE_SIZE, lens_mm=WIDE_LENS), {"ao_distance": 0.25},
                scene(resolution=WIDE_TWIN, lens_mm=WIDE_LENS * w / tw), {"ao_distance": 0.25}, crop, "all")
    if name == "degenerate_triangles":
        return scene(floor_and_box() + degenerate_additions()), d, scene(), d, None, "all"
    if name in ("nan_normals", "zero_normals"):
        return scene(bad_normals(name.split("_")[0])), d, scene(), d, None, "all"
    if name == "flipped_normals":
        flipped = [(inside_out(m), x) for m, x in floor_and_box()]
        return scene(flipped), d, scene(), d, None, "all"
    if name == "coincident_surfaces":
        doubled = floor_and_box() + [(planar_quad("floor2", [[-6, -6, 0], [6, -6, 0], [6, 6, 0], [-6, 6, 0]], (0, 0, 1)),
                                      np.eye(4)), (aligned_box("box2", (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0)), np.eye(4))]
        return scene(doubled), d, scene(), d, None, "all"
    if name == "camera_inside_geometry":
        return scene(room(inward=False)), d, scene(room(inward=True)), d, None, "all"
    if name == "resolution_1x1":
        # The one pixel's ray is the centre pixel's of a 3x3 frame with three times the lens.
        return scene(resolution=(1, 1)), d, scene(resolution=(3, 3), lens_mm=150.0), d, (1, 1), "geometry"
    if name == "ao_distance_huge":
        return scene(), {"ao_distance": 1e6}, scene(), {"ao_distance": 1e3}, None, "all"
    raise KeyError(name)


TWIN_CASES = ["clip_1e-6_to_1e6", "clip_1e-3_to_1e6", "offset_1e5", "unit_1e-3", "unit_1e3",
              "orthographic_vs_1_degree", "fov_170", "degenerate_triangles", "nan_normals", "zero_normals",
              "flipped_normals", "coincident_surfaces", "camera_inside_geometry", "resolution_1x1", "ao_distance_huge"]
# The same with lights and a non-black world, for the layers that shade with them (the
# 170 degree frame is left out for its cost, one pixel for having no neighbourhood).
LIT_CASES = ["lit_" + name for name in TWIN_CASES if name not in ("fov_170", "resolution_1x1")]
LIT_LAYERS = ("shadow_rt", "reflection_rt", "diffuse_direct", "diffuse_indirect", "gi", "diffuse_indirect_ss")
LIT_SPREAD = {"diffuse_indirect": 0.2, "diffuse_indirect_ss": 0.05}  # the lit frame's 1st to 99th percentile span it must reach (else 0.35)


# -- rendering and comparing --------------------------------------------------------------


def inputs_for(scene):
    """A caller image for every input a layer may need (``color``): a smooth ramp."""
    w, h = scene.camera.output_size()
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    out = {}
    for name, spec in INPUTS.items():
        c = spec.channels[-1]
        image = np.empty((h, w, c), np.float32)
        for k in range(c):
            image[..., k] = 0.2 + 0.6 * ((xs / max(w, 1) + ys / max(h, 1) + 0.3 * k) % 1.0)
        if c == 4:
            image[..., 3] = 1.0
        out[name] = image
    return out


def render(scene, settings, layers=None):
    layers = list(layers or LAYERS)
    result = render_layers(scene, layers + ([] if "depth" in layers else ["depth"]), settings, inputs_for(scene))
    return result.layers


def layers_of(name):
    return list(LIT_LAYERS) if name.startswith("lit_") else LAYERS


@functools.lru_cache(maxsize=None)
def rendered(name):
    stressed, settings, twin, twin_settings, *_ = case(name)
    return render(stressed, settings, layers_of(name)), render(twin, twin_settings, layers_of(name))


@functools.lru_cache(maxsize=None)
def usual_error(name):
    """Per layer: (mean, 99th percentile) of the difference the twin shows when its
    camera moves by a third of a pixel diagonally, over the compared pixels."""
    _, _, twin, twin_settings, *_ = case(name)
    w, h = twin.camera.output_size()
    cam = twin.camera
    step = 0.33 / max(w, h)  # a third of a pixel, diagonally (shift is in frame widths)
    moved_camera = Camera(**{**{f: getattr(cam, f) for f in cam.__dataclass_fields__},
                             "shift_x": cam.shift_x + step, "shift_y": cam.shift_y + step})
    moved = dataclasses.replace(twin, camera=moved_camera)
    a, b = render(twin, twin_settings, layers_of(name)), render(moved, twin_settings, layers_of(name))
    mask = compared(a["depth"][..., 0], b["depth"][..., 0])
    return {layer: difference(layer, b[layer], a[layer], mask) for layer in layers_of(name)}


def compared(depth_a, depth_b):
    """Covered in both, away from silhouettes of either."""
    covered = (depth_a < COVERED_BELOW) & (depth_b < COVERED_BELOW)
    return covered & ~silhouettes(depth_a) & ~silhouettes(depth_b)


def difference(layer, ours, theirs, mask):
    """(mean, 99th percentile) of the per-pixel difference: relative for depth, the
    largest channel's otherwise."""
    if not mask.any():
        return 0.0, 0.0
    if layer == "depth":
        d = np.abs(ours[..., 0] - theirs[..., 0]) / theirs[..., 0]
    else:
        d = np.abs(ours - theirs).max(axis=-1)
    d = d[mask].astype(np.float64)
    return float(d.mean()), float(np.percentile(d, 99))


def assert_valid(layer, image, depth, inputs=None):
    """Finite, and in the layer's range."""
    assert np.isfinite(image).all(), f"{layer}: {int((~np.isfinite(image)).sum())} non-finite values"
    covered = depth < COVERED_BELOW
    if layer == "depth":
        assert np.all((image[..., 0] > 0) & ((image[..., 0] < COVERED_BELOW) | (image[..., 0] == BACKGROUND)))
    elif layer.endswith("normal"):
        length = np.linalg.norm(image, axis=-1)
        assert np.all(np.abs(length[covered] - 1) < 1e-3), f"{layer}: not unit length on covered pixels"
        assert np.all(length[~covered] == 0)
    elif image.shape[-1] == 1:
        assert image.min() >= 0 and image.max() <= 1, f"{layer}: outside [0, 1]: {image.min()} .. {image.max()}"
    elif layer == "color_darkened" and inputs is not None:
        colour = inputs["color"]
        assert np.all(image[..., :3] >= 0) and np.all(image[..., :3] <= colour[..., :3] + 1e-6)
        np.testing.assert_array_equal(image[..., 3], colour[..., 3])


FLOOR = {"depth": 1e-5}  # the relative float32 noise of depth; others: 2e-3 of the value range


@pytest.mark.parametrize("name", TWIN_CASES)
@pytest.mark.parametrize("layer", LAYERS)
def test_a_stressed_scene_renders_like_its_unstressed_twin(layer, name):
    assert_like_twin(layer, name)


@pytest.mark.parametrize("name", LIT_CASES)
@pytest.mark.parametrize("layer", LIT_LAYERS)
def test_a_lit_stressed_scene_renders_like_its_lit_twin(layer, name):
    """As above, with lights and a world: then the shadow fraction, the mirror colour and
    the diffuse light vary over the frame, on both sides, and must vary alike. The 1st
    to 99th percentile of the compared pixels span 0.7 to 0.8 of the shadow fraction,
    0.65 to 0.9 of each reflected colour channel (the world, the lit floor and its
    shadows), 1.6 of the direct, 0.3 to 0.37 of the indirect, 0.09 to 0.26 of its
    screen-space bounce (least with the camera inside geometry, where the screen holds
    less) and 1.1 of the diffuse light x colour: demanding 0.35 (0.2 of the indirect,
    0.05 of the screen-space bounce), neither case can fall back to
    the unlit one's constant image unnoticed."""
    required = LIT_SPREAD.get(layer, 0.35)
    for image in rendered(name):
        mask = compared(image["depth"][..., 0], image["depth"][..., 0])
        low, high = np.percentile(image[layer][mask], [1, 99], axis=0)
        assert np.all(high - low > required), f"{name}: {layer} nearly constant (1st to 99th percentile {low} .. {high})"
    assert_like_twin(layer, name)


def assert_like_twin(layer, name):
    stressed_scene, _, twin_scene, _, crop, what, *unit = case(name)
    stressed, twin = rendered(name)
    assert_valid(layer, stressed[layer], stressed["depth"][..., 0], inputs_for(stressed_scene))
    if unit:
        depth = stressed["depth"]
        stressed = {**stressed, "depth": np.where(depth < COVERED_BELOW, depth / np.float32(unit[0]), depth)}
    if crop is not None:  # one image shows the other's pixels from (row, column) on
        if layer in FRAME_NORMALISED:
            return  # valid is all a crop can show of a frame-normalised layer
        small, large = (twin, stressed) if twin["depth"].size < stressed["depth"].size else (stressed, twin)
        th, tw = small["depth"].shape[:2]
        large = {k: v[crop[0]:crop[0] + th, crop[1]:crop[1] + tw] for k, v in large.items()}
        stressed, twin = (large, small) if small is twin else (small, large)
    if what == "geometry" and layer not in ("depth", "normal"):
        return  # one pixel has no neighbourhood to sample: valid is what it must be
    mask = compared(stressed["depth"][..., 0], twin["depth"][..., 0])
    if crop is not None and name == "fov_170":
        # The radius (4 px here, up to 2x with a preset's radius_scale) and the blur (up to 7
        # px), both doubled at half resolution, read beyond the twin's frame.
        margin = 24
        edge = np.zeros_like(mask)
        edge[margin:-margin, margin:-margin] = True
        mask &= edge
    assert mask.any(), f"{name}: no pixel to compare"
    mean, p99 = difference(layer, stressed[layer], twin[layer], mask)
    usual_mean, usual_p99 = usual_error(name)[layer] if what == "all" else (0.0, 0.0)
    floor = FLOOR.get(layer, 2e-3)
    assert mean <= 2 * usual_mean + floor, f"{layer} on {name}: mean difference {mean:.3g}, usual {usual_mean:.3g}"
    assert p99 <= 2 * usual_p99 + 10 * floor, f"{layer} on {name}: 99th percentile {p99:.3g}, usual {usual_p99:.3g}"


# The screen-space AO passes keep their raw texture (``<layer>:raw``). Their read-back
# maps NaN to 1 and clips to [0, 1] (as depth darkening's does), so the layers
# themselves are finite and in range by construction: a NaN the stressed scene makes
# would show up only as a pixel at 1.
RAW_LAYERS = ("ao_ssao", "ao_hbao", "ao_gtao")


@pytest.mark.parametrize("name", TWIN_CASES)
@pytest.mark.parametrize("layer", RAW_LAYERS)
def test_stressed_scenes_make_no_nan_that_the_read_back_would_hide(layer, name):
    scene, settings, *_ = case(name)
    raw, _ = render_raw(scene, layer, settings)
    assert np.isfinite(raw).all(), f"{layer} on {name}: {int((~np.isfinite(raw)).sum())} non-finite raw values"


@functools.lru_cache(maxsize=None)
def radius_dependent():
    """Layers whose output changes with the AO distance, found by rendering."""
    scene = stage()
    a, b = render(scene, {"ao_distance": 0.5}), render(scene, {"ao_distance": 1.0})
    return {layer for layer in LAYERS if not np.array_equal(a[layer], b[layer])}


@pytest.mark.parametrize("layer", LAYERS)
def test_a_vanishing_ao_distance_leaves_nothing_occluded(layer):
    """Radius 1e-6 of the scene: AO layers are 1 and the bent normal is the normal
    (the unoccluded limit); layers that do not use the radius do not change.

    Blurs are off: the bilateral blur lets taps of the other face in next to a convex
    edge, which bends a blurred bent normal there at any radius (a denoising matter,
    not this limit's). The shadow and mirror layers are rendered lit: their rays must
    not be confined to the AO distance."""
    scene = stage(lit=layer in LIT_LAYERS)
    no_blur = {f"{p.name}.blur_radius": 0 for p in GRAPH.passes if "blur_radius" in p.parameters}
    tiny = render(scene, {"ao_distance": 1e-6, **no_blur})
    usual = render(scene, {"ao_distance": 1.0, **no_blur})
    depth = tiny["depth"][..., 0]
    assert_valid(layer, tiny[layer], depth, inputs_for(scene))
    mask = compared(depth, depth)
    if layer not in radius_dependent():
        np.testing.assert_array_equal(tiny[layer], usual[layer])
    elif layer.startswith("ao_") or layer == "bent_normal":
        limit = np.ones_like(tiny[layer]) if layer.startswith("ao_") else tiny["normal"]
        mean, p99 = difference(layer, tiny[layer], limit, mask)
        assert mean < 2e-3 and p99 < 2e-2, f"{layer}: {mean:.3g} / {p99:.3g} away from the unoccluded limit"


def one_sample_settings():
    settings = {"ao_distance": 1.0}
    for p in GRAPH.passes:
        for name in COUNT_PARAMETERS:
            if name in p.parameters:
                settings[f"{p.name}.{name}"] = p.parameters[name].minimum
    return settings


@pytest.mark.parametrize("layer", LAYERS)
def test_one_sample_is_valid_and_near_the_default(layer):
    """Every sample count at its minimum: noisier, but valid, and its mean over the
    frame (where noise averages out) within 0.1 of the default's: a horizon walk of one
    step finds lower horizons, so one sample is lighter, not only noisier. The shadow
    and mirror layers are rendered lit (unlit they are constant)."""
    scene = stage(lit=layer in LIT_LAYERS)
    one, usual = render(scene, one_sample_settings()), render(scene, {"ao_distance": 1.0})
    depth = one["depth"][..., 0]
    assert_valid(layer, one[layer], depth, inputs_for(scene))
    mask = compared(depth, depth)
    shift = float(np.abs(one[layer][mask].mean(axis=0) - usual[layer][mask].mean(axis=0)).max())
    scale = 1.0 if layer != "depth" else float(usual[layer][mask].mean())
    assert shift <= 0.1 * scale, f"{layer}: one sample moves the frame mean by {shift:.3g}"


def test_8192_by_8192_depth_matches_a_small_render_block_by_block():
    """The largest frame (texture and viewport limits, a 256 MiB read-back): 128x128
    blocks of it average to the depth of the 64x64 render's pixels (depth is linear
    across a block on a plane; blocks on silhouettes are left out)."""
    big = render(stage(resolution=(8192, 8192)), {"ao_distance": 1.0}, ["depth"])["depth"][..., 0]
    small = render(stage(resolution=(64, 64)), {"ao_distance": 1.0}, ["depth"])["depth"][..., 0]
    assert np.isfinite(big).all()
    blocks = big.reshape(64, 128, 64, 128)
    covered = (blocks < COVERED_BELOW).all(axis=(1, 3))
    mean = blocks.astype(np.float64).mean(axis=(1, 3))
    mask = covered & ~silhouettes(small)
    rel = np.abs(mean[mask] - small[mask]) / small[mask]
    assert mask.sum() > 1000 and np.percentile(rel, 99) < 2e-3 and np.median(rel) < 1e-4


# -- bad input, through the CLI ----------------------------------------------------------

ENTRY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "gilayers.py")


def _blend(path, build):
    import bpy

    from gi_layers.blender import scenes

    scenes.empty_file()
    build(bpy, scenes)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def _cube_with(value):
    def build(bpy, scenes):
        cube = scenes.primitive("cube", "Cube")
        co = np.zeros(len(cube.data.vertices) * 3, dtype=np.float32)
        cube.data.vertices.foreach_get("co", co)
        co[4] = value
        cube.data.vertices.foreach_set("co", co)
        scenes.add_camera(bpy.context.scene, (0, -5, 0), (0, 0, 0))
    return build


def _edges_only(with_cube):
    def build(bpy, scenes):
        mesh = bpy.data.meshes.new("Wire")
        mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)], [])
        scenes.link(bpy.context.scene, "Wire", mesh)
        if with_cube:
            scenes.primitive("cube", "Cube")
        scenes.add_camera(bpy.context.scene, (0, -5, 0), (0, 0, 0))
    return build


def _no_camera(bpy, scenes):
    scenes.primitive("cube", "Cube")


@pytest.mark.parametrize("make, message", [
    (_cube_with(float("nan")), "NaN"),
    (_cube_with(float("inf")), "infinite"),
    (_edges_only(with_cube=False), "no renderable geometry"),
    (_no_camera, "no active camera"),
], ids=["nan_position", "inf_position", "no_polygons", "no_camera"])
def test_bad_input_is_refused_with_a_clear_message_and_no_output(tmp_path, make, message):
    path = _blend(tmp_path / "bad.blend", make)
    out = tmp_path / "out"
    out.mkdir()
    run = subprocess.run([sys.executable, ENTRY, "render", "--blend", path, "--layers", ",".join(
        n for n in LAYERS if n != "color_darkened"), "--out", out / "x.exr"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2, run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert os.listdir(out) == []


def test_an_object_without_polygons_beside_real_geometry_is_simply_not_drawn(tmp_path):
    path = _blend(tmp_path / "wire.blend", _edges_only(with_cube=True))
    run = subprocess.run([sys.executable, ENTRY, "render", "--blend", path, "--layers", "depth", "--out",
                          tmp_path / "x.exr", "--no-preview", "--resolution", "32x24"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
