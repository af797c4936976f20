"""reflection_rt: a mirror floor reflecting an emissive box (exact, per pixel), a glass
slab against its Fresnel series, and Cycles' own specular passes of the same scene."""

import numpy as np

from gi_layers.core.render import render_layers
from gi_layers.core.scene import InstanceShading, Light, Lights
import ztest
from synthetic import aligned_box, quad, rotation_x, scene_of, translation


def reflection(scene, **settings):
    """The raw estimate unless a test asks for the denoiser."""
    settings = {"denoise": "off", **settings}
    return render_layers(scene, ["reflection_rt"], {f"reflection_rt.{k}": v for k, v in settings.items()}).layers["reflection_rt"]


def box_hit(origins, directions, lo, hi):
    """Slab test: does each ray (t > 0) meet the axis-aligned box?"""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - origins) / directions
        tb = (hi - origins) / directions
    t0 = np.nanmax(np.minimum(ta, tb), axis=-1)
    t1 = np.nanmin(np.maximum(ta, tb), axis=-1)
    return (t1 >= np.maximum(t0, 0.0)), np.maximum(t0, 0.0), t1


def test_mirror_floor_shows_the_box_colour_where_its_reflection_hits_it_and_the_world_elsewhere():
    box_lo, box_hi = np.array([-1.0, 1.0, 0.5]), np.array([1.0, 2.0, 1.5])
    camera_to_world = translation(0, -6, 4) @ rotation_x(np.radians(60))
    w2c = np.linalg.inv(camera_to_world)
    scene = scene_of([(quad(30.0), w2c), (aligned_box("box", box_lo, box_hi), w2c)], camera_to_world=camera_to_world,
                     resolution=(64, 48), lens_mm=35.0, clip_end=100.0)
    colour, world = np.array([0.9, 0.3, 0.1]), np.array([0.05, 0.1, 0.2])
    scene.instance_shading = InstanceShading(albedo=np.zeros((2, 3)), emission=[[0, 0, 0], colour], glass_ior=[0, 0])
    scene.world_color = tuple(world)
    got = reflection(scene, samples=1)
    # Expected from the camera rays, analytically: floor hit (z = 0), mirrored in z.
    cam = scene.camera
    h, w = 48, 64
    left, right, bottom, top = cam.window_viewplane()
    px = left + (right - left) * (np.arange(w) + 0.5) / w
    py = top - (top - bottom) * (np.arange(h) + 0.5) / h  # row 0 at the top
    gx, gy = np.meshgrid(px, py)
    d_view = np.stack([gx, gy, -np.ones_like(gx)], axis=-1)
    d = d_view @ camera_to_world[:3, :3].T
    o = camera_to_world[:3, 3]
    t_floor = -o[2] / d[..., 2]
    p = o + d * t_floor[..., None]
    seen_box, _, _ = box_hit(o, d, box_lo, box_hi)
    floor = (t_floor > 0) & ~seen_box & (np.abs(p[..., 0]) < 15) & (np.abs(p[..., 1]) < 15)
    r = d * np.array([1, 1, -1])
    mirrored, _, _ = box_hit(p, r, box_lo, box_hi)
    # Leave out pixels whose neighbours disagree: their reflected ray grazes a box edge.
    edge = np.zeros_like(mirrored)
    for axis in (0, 1):
        change = np.diff(mirrored.astype(int), axis=axis) != 0
        edge |= np.pad(change, [(0, 1) if a == axis else (0, 0) for a in (0, 1)])
        edge |= np.pad(change, [(1, 0) if a == axis else (0, 0) for a in (0, 1)])
    check = floor & ~edge
    assert (check & mirrored).sum() > 30 and (check & ~mirrored).sum() > 300
    np.testing.assert_allclose(got[check & mirrored], np.broadcast_to(colour, got[check & mirrored].shape), atol=1e-6)
    np.testing.assert_allclose(got[check & ~mirrored], np.broadcast_to(world, got[check & ~mirrored].shape), atol=1e-6)
    # The box is a mirror too: its top face reflects the world above it, its front face
    # (facing the camera, -y) the black floor in front of it.
    _, t_box, _ = box_hit(o, d, box_lo, box_hi)
    top = seen_box & (np.abs((o + d * t_box[..., None])[..., 2] - box_hi[2]) < 1e-9)
    for axis in (0, 1):
        change = np.diff(top.astype(int), axis=axis) != 0
        edge |= np.pad(change, [(0, 1) if a == axis else (0, 0) for a in (0, 1)])
        edge |= np.pad(change, [(1, 0) if a == axis else (0, 0) for a in (0, 1)])
    assert (top & ~edge).sum() > 10 and (seen_box & ~top & ~edge).sum() > 10
    np.testing.assert_allclose(got[top & ~edge], np.broadcast_to(world, got[top & ~edge].shape), atol=1e-6)
    np.testing.assert_array_equal(got[seen_box & ~top & ~edge], 0.0)


def slab_scene(ior, albedo, emission, lights=()):
    """Ortho camera looking straight down through a glass slab (z in 1..1.5) at a floor."""
    camera_to_world = translation(0, 0, 10)
    w2c = np.linalg.inv(camera_to_world)
    slab = aligned_box("slab", (-5, -5, 1.0), (5, 5, 1.5))
    scene = scene_of([(quad(40.0), w2c), (slab, w2c)], camera_to_world=camera_to_world, projection="ORTHO",
                     ortho_scale=4.0, resolution=(24, 24), clip_end=100.0)
    scene.instance_shading = InstanceShading(albedo=[albedo, [0, 0, 0]], emission=[emission, [0, 0, 0]], glass_ior=[0, ior])
    scene.lights = Lights.of(list(lights))
    return scene


def fresnel_series(ior, floor, world):
    """Normal incidence through a slab: R = ((n - 1) / (n + 1))^2 at each face; X (going
    down inside at the bottom face) = T floor + R Y, Y (going up at the top) = T world + R X."""
    R = ((ior - 1) / (ior + 1)) ** 2
    T = 1 - R
    X = T * (floor + R * world) / (1 - R * R)
    return R * world + T * X, R


def test_glass_slab_at_normal_incidence_matches_the_fresnel_series():
    ior, c, world, samples = 1.5, np.array([1.0, 0.5, 0.25]), np.array([0.2, 0.4, 0.8]), 64
    scene = slab_scene(ior, [0, 0, 0], c, [])
    scene.world_color = tuple(world)
    got = reflection(scene, samples=samples, max_depth=32).reshape(-1, 3)
    expected, R = fresnel_series(ior, c, world)
    # Each path ends on the floor or the world: per pixel a Bernoulli mean of samples.
    p = R  # about the share of paths ending in the world
    sigma = np.sqrt(p * (1 - p) / (samples * got.shape[0])) * np.abs(c - world)
    assert np.all(np.abs(got.mean(axis=0) - expected) < 4 * sigma + 1e-4)
    # Per pixel: the share of its paths that end in the world, p, is binomial at most
    # (the sequence is stratified), so the pixel lies within the corrected threshold of
    # sqrt(p (1 - p) / samples) x |floor - world| of the series.
    p = (expected - c) / (world - c)
    pixel_sigma = np.sqrt(p * (1 - p) / samples) * np.abs(c - world)
    assert np.all(np.abs(got - expected) < ztest.threshold(got.size) * pixel_sigma)


def test_glass_slab_over_a_sunlit_diffuse_floor():
    # The sun casts no shadow (glass would block it), straight down: the floor's radiance
    # is albedo * S / pi, seen through the slab as the Fresnel series gives.
    ior, albedo, strength, samples = 1.45, np.array([0.8, 0.6, 0.4]), 2.0, 64
    sun = Light("SUN", direction=(0.0, 0.0, -1.0), color=(strength,) * 3, angle=0.0, cast_shadow=False)
    scene = slab_scene(ior, albedo, [0, 0, 0], [sun])
    got = reflection(scene, samples=samples, max_depth=32).reshape(-1, 3)
    expected, R = fresnel_series(ior, albedo * strength / np.pi, np.zeros(3))
    sigma = np.sqrt(R * (1 - R) / (samples * got.shape[0])) * albedo * strength / np.pi
    assert np.all(np.abs(got.mean(axis=0) - expected) < 4 * sigma + 1e-4)


def test_glass_slab_over_a_textured_floor_shows_the_image():
    """The sunlit floor's base colour is an image through a UV map spanning the view: each
    pixel sees, through the slab, the floor straight below it, whose radiance is its
    texel's colour x S / pi (not the constant albedo)."""
    from gi_layers.core.scene import BaseColorImage, build_mesh

    ior, strength, samples = 1.45, 2.0, 64
    sun = Light("SUN", direction=(0.0, 0.0, -1.0), color=(strength,) * 3, angle=0.0, cast_shadow=False)
    scene = slab_scene(ior, [0.1, 0.1, 0.1], [0, 0, 0], [sun])
    floor = scene.meshes[0]
    # u, v = 0 .. 1 across the 4-unit view: 24 pixels over 4 x 3 texels, centres off texel edges
    uvs = floor.vertex_positions[floor.corner_vertices, :2] / 4.0 + 0.5
    scene.meshes[0] = build_mesh("quad", floor.vertex_positions, floor.corner_vertices, floor.corner_normals,
                                 floor.triangles, uvs)
    texels = np.random.default_rng(5).uniform(0.2, 1.0, (3, 4, 3)).astype(np.float32)
    scene.images = [BaseColorImage(texels, interpolation="Closest", extension="CLIP")]
    scene.instance_shading.image[:] = [0, -1]
    got = reflection(scene, samples=samples, max_depth=32).reshape(24, 24, 3)
    i = (np.arange(24) + 0.5) / 24 * 4  # the texel column under each pixel column
    j = (1 - (np.arange(24) + 0.5) / 24) * 3  # row 0 of the output at the top: v = 1
    floor_radiance = texels[j.astype(int)[:, None], i.astype(int)[None, :]] * strength / np.pi
    expected, _ = fresnel_series(ior, floor_radiance, np.zeros(3))
    # Per pixel its paths end on the floor (with its radiance) or in the black world: a
    # binomial share p of the floor's radiance, as for the untextured floor.
    p = expected / floor_radiance
    pixel_sigma = np.sqrt(p * (1 - p) / samples) * floor_radiance
    assert np.all(np.abs(got - expected) < ztest.threshold(got.size) * pixel_sigma + 1e-6)
    flat, _ = fresnel_series(ior, 0.1 * strength / np.pi, np.zeros(3))
    assert np.abs(got.mean(axis=(0, 1)) - flat).min() > 10 * pixel_sigma.max()


def test_background_is_zero_and_samples_must_be_positive():
    # Under a bright world: the glass at the centre shows it, the background is 0 all the same.
    scene = slab_scene(1.5, [0.5, 0.5, 0.5], [0, 0, 0])
    scene.world_color = (0.2, 0.4, 0.8)
    scene.camera = type(scene.camera)(**{**scene.camera.__dict__, "ortho_scale": 200.0})
    got = reflection(scene, samples=1)
    assert np.all(got[0, 0] == 0.0) and np.all(got[12, 12] > 0.0)
    import pytest
    from gi_layers.core.errors import GILayersError

    with pytest.raises(GILayersError, match="reflection_rt.samples"):
        reflection(scene, samples=0)


# -- against Cycles --------------------------------------------------------------------

CYCLES_SAMPLES = 64


def cycles_mirror_scene():
    """Emissive surfaces that are perfect mirrors for camera rays only (a Light Path
    node), a glass sphere, a coloured world: Cycles' Glossy + Transmission passes are
    then exactly what reflection_rt defines."""
    import bpy

    from gi_layers.blender import scenes

    scene = scenes.empty_file()
    scenes.set_resolution(scene, 64, 48)
    world = scene.world
    world.use_nodes = True
    background = world.node_tree.nodes.get("Background")
    background.inputs["Color"].default_value = (0.1, 0.2, 0.4, 1.0)
    background.inputs["Strength"].default_value = 1.0

    def mirror_emissive(name, colour):
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes, links = mat.node_tree.nodes, mat.node_tree.links
        nodes.clear()
        out = nodes.new("ShaderNodeOutputMaterial")
        emission = nodes.new("ShaderNodeEmission")
        emission.inputs["Color"].default_value = (*colour, 1.0)
        glossy = nodes.new("ShaderNodeBsdfGlossy")
        glossy.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        glossy.inputs["Roughness"].default_value = 0.0
        add, mix, path = nodes.new("ShaderNodeAddShader"), nodes.new("ShaderNodeMixShader"), nodes.new("ShaderNodeLightPath")
        links.new(emission.outputs[0], add.inputs[0])
        links.new(glossy.outputs[0], add.inputs[1])
        links.new(path.outputs["Is Camera Ray"], mix.inputs[0])
        links.new(emission.outputs[0], mix.inputs[1])
        links.new(add.outputs[0], mix.inputs[2])
        links.new(mix.outputs[0], out.inputs["Surface"])
        return mat

    glass = bpy.data.materials.new("Glass")
    glass.use_nodes = True
    nodes = glass.node_tree.nodes
    nodes.clear()
    g, out = nodes.new("ShaderNodeBsdfGlass"), nodes.new("ShaderNodeOutputMaterial")
    g.inputs["IOR"].default_value = 1.45
    g.inputs["Roughness"].default_value = 0.0
    glass.node_tree.links.new(g.outputs[0], out.inputs["Surface"])

    floor = scenes.link(scene, "Floor", scenes.grid_mesh("Floor", 1, 1, (8, 8)))
    floor.data.materials.append(mirror_emissive("FloorMat", (0.3, 0.3, 0.3)))
    red = scenes.primitive("cube", "Red", size=1.0, location=(0.9, 0.8, 0.5), rotation=(0, 0, 0.3))
    red.data.materials.append(mirror_emissive("RedMat", (0.9, 0.1, 0.05)))
    blue = scenes.primitive("cube", "Blue", size=0.8, location=(-1.3, 1.2, 0.4))
    blue.data.materials.append(mirror_emissive("BlueMat", (0.05, 0.2, 0.9)))
    ball = scenes.primitive("uv_sphere", "Ball", smooth=True, radius=0.55, location=(-0.2, -0.6, 0.6))
    ball.data.materials.append(glass)
    scenes.add_camera(scene, (2.5, -5.0, 2.5), (0.0, 0.3, 0.4), lens=32)
    return scene


def test_reflection_agrees_with_cycles_specular_passes():
    from gi_layers.blender import reference
    from gi_layers.blender.extract import extract

    scene = cycles_mirror_scene()
    arrays = extract(scene)
    names = arrays.instance_names
    shading = arrays.instance_shading
    np.testing.assert_allclose(shading.emission[names.index("Red")], (0.9, 0.1, 0.05), atol=1e-6)
    np.testing.assert_allclose(shading.albedo, 0.0, atol=1e-6)
    assert shading.glass_ior[names.index("Ball")] == np.float32(1.45) and shading.glass_ior[names.index("Red")] == 0
    np.testing.assert_allclose(arrays.world_color, (0.1, 0.2, 0.4), atol=1e-6)
    ours = [render_layers(arrays, ["reflection_rt", "depth"], {"reflection_rt.samples": CYCLES_SAMPLES,
                                                                "reflection_rt.max_depth": 16, "reflection_rt.seed": seed})
            for seed in (3, 4)]
    got, depth = [o.layers["reflection_rt"] for o in ours], ours[0].layers["depth"][..., 0]
    theirs = [reference.render_specular_reference(scene, scene.view_layers[0], CYCLES_SAMPLES, seed=seed, bounces=16)[0]
              for seed in (5, 6)]
    covered = depth < 1e9
    assert np.all(got[0][~covered] == 0)
    d, variance = ztest.from_halves(got, theirs)
    # Mirror paths that end on an emitter or the world are deterministic in both
    # renderers (both seeds give the same value): there the two agree to float rounding,
    # but for a few pixels (2 of ~1600 here, by under 0.01), so the 99th percentile is
    # held to rounding.
    mirror = covered & (got[0] == got[1]).all(axis=-1) & (theirs[0] == theirs[1]).all(axis=-1)
    assert mirror.sum() > 0.5 * covered.sum()
    assert np.percentile(np.abs(d[mirror]).max(axis=-1), 99) < 1e-5
    # The mean per channel within 4 standard errors of each pixel's noise (the glass),
    # plus 1e-3: where a reflected edge passes within Cycles' 0.01-pixel filter of a
    # pixel centre, Cycles mixes both sides and our centre sample sees one, a difference
    # of up to the edge's contrast (0.9) that no noise explains; a few such pixels in
    # ~1800 move the mean by about 1e-3.
    for c in range(3):
        ztest.assert_unbiased(f"reflection_rt channel {c}", d[..., c][covered], variance[..., c][covered],
                              bias_se=4.0, bias_floor=1e-3)
