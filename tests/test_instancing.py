"""Instanced meshes, traced in their object space, give the hits of their flattened
copies: the same triangle and distance as the float64 brute force over the flattened
scene, in both traversal modes bit for bit, for rotated, sheared, mirrored and
far-placed instances; and memory counts each mesh once."""

import numpy as np
import pytest

from gi_layers.core import gl
from gi_layers.core.camera import Camera
from gi_layers.core.gpu_layout import INSTANCE_REFERENCE, NO_INSTANCE, NO_TRIANGLE
from gi_layers.core.raytrace.gpu import GridTextures, trace_rays
from gi_layers.core.raytrace import instances as instances_module
from gi_layers.core.raytrace.instances import MeshGridCache, build_scene_grid
from gi_layers.core.raytrace.triangles import flatten
from gi_layers.core.render import render_layers
from gi_layers.core.scene import (VISIBLE_ALL, VISIBLE_CAMERA, VISIBLE_SHADOW, InstanceShading, LightPaths, SceneArrays,
                                  build_mesh)
from synthetic import geodesic_sphere
from test_raytrace import assert_matches, brute_force, unit

CAMERA = Camera(resolution=(32, 32), lens_mm=50.0, sensor_width=36.0, clip_start=0.01, clip_end=1000.0,
                camera_to_world=np.eye(4))


def mesh_of(name, triangles, normals=None):
    tris = np.asarray(triangles, np.float64).reshape(-1, 3)
    count = tris.shape[0]
    normals = tris if normals is None else normals
    return build_mesh(name, tris, np.arange(count), normals, np.arange(count).reshape(-1, 3))


def random_placements(rng, count, spread, mirrored_share=1 / 3):
    """Instance matrices: random rotations, anisotropic scales and shears, a share of
    them mirrored, spread over a box in front of the camera."""
    out = np.zeros((count, 4, 4))
    for k in range(count):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        scale = np.diag(rng.uniform(0.4, 1.6, 3) * (-1 if rng.uniform() < mirrored_share else 1) ** np.array([1, 0, 0]))
        shear = np.eye(3) + np.triu(rng.normal(0, 0.2, (3, 3)), 1)
        out[k, :3, :3] = q @ shear @ scale
        out[k, :3, 3] = rng.uniform(-spread, spread, 3) + [0, 0, -3 * spread]
        out[k, 3, 3] = 1
    return out


def field_scene(rng, offset=0.0):
    """A sphere instanced 24 times and a triangle soup 8 times (both kept in object
    space), and a floor placed once (flattened): every kind of hit in one scene."""
    sphere = mesh_of("sphere", geodesic_sphere(0.5, 3, [0, 0, 0]))
    soup = mesh_of("soup", rng.uniform(-0.4, 0.4, (1, 3)) + rng.normal(0, 0.2, (60, 3, 3)))
    w, y = 40.0, -6.0
    floor = mesh_of("floor", [[[-w, y, -w - 20], [w, y, w - 20], [w, y, -w - 20]],
                              [[-w, y, -w - 20], [-w, y, w - 20], [w, y, w - 20]]], np.tile([0, 1, 0], (6, 1)))
    matrices = np.concatenate([random_placements(rng, 24, 4.0), random_placements(rng, 8, 4.0), [np.eye(4)]])
    matrices[:, :3, 3] += offset
    return SceneArrays(CAMERA, [sphere, soup, floor], np.array([0] * 24 + [1] * 8 + [2]), matrices)


def exact_corners(scene):
    """(T, 3, 3) float64 view-space corners in ``flatten``'s order: mesh by mesh, each
    mesh's instances in order, each copy's triangles in the mesh's order."""
    parts = []
    for index, mesh in enumerate(scene.meshes):
        corners = mesh.vertex_positions[mesh.corner_vertices[mesh.triangles]].astype(np.float64)
        for m in scene.instance_to_camera[scene.instance_mesh == index]:
            parts.append(corners @ m[:3, :3].T + m[:3, 3])
    return np.concatenate(parts)


def as_flattened_index(hits, world, instances, scene):
    """The index of each hit's triangle in ``flatten(scene)``: what the brute force
    numbers (the instance each triangle of it belongs to, and its place in its mesh)."""
    full = flatten(scene)
    first_of = {int(s): int(np.flatnonzero(full.instance == s)[0]) for s in np.unique(full.instance)}
    out = np.full(hits.triangle.shape, NO_TRIANGLE, np.uint32)
    mesh_base = np.cumsum([world.triangles.count] + [g.triangles.count for g in instances.meshes])
    for ray in np.flatnonzero(hits.hit):
        tri, inst = int(hits.triangle[ray]), int(hits.instance[ray])
        if inst == NO_INSTANCE:
            owner = int(world.triangles.instance[tri])
            local = tri - int(np.flatnonzero(world.triangles.instance == owner)[0])
        else:
            owner = int(instances.scene_index[inst])
            local = tri - int(mesh_base[instances.mesh[inst]])
        out[ray] = first_of[owner] + local
    return out


def trace_modes(textures, o, d, tmin=0.0, tmax=np.inf, any_hit=False, visibility=VISIBLE_ALL):
    single = trace_rays(textures, o, d, tmin, tmax, any_hit, mode="single", visibility=visibility)
    staged = trace_rays(textures, o, d, tmin, tmax, any_hit, mode="staged", visibility=visibility)
    for field in ("triangle", "t", "uv", "instance"):
        np.testing.assert_array_equal(getattr(single, field), getattr(staged, field), err_msg=field)
    return single


@pytest.mark.parametrize("offset", [0.0, 30.0, 30000.0])
def test_instanced_hits_are_the_flattened_hits(offset):
    rng = np.random.default_rng(4)
    scene = field_scene(rng, offset)
    world, instances = build_scene_grid(scene, density=4.0, instancing="on")  # the floor, placed once, is flattened
    assert instances.count == 32 and len(instances.meshes) == 2 and world.triangles.count == 2
    assert instances.mirrored.any() and not instances.mirrored.all()
    # Rays from the camera (the view-space origin) over the field, and from points
    # among the instances in every direction (as AO and mirror rays start).
    n = 1500
    target = rng.uniform(-4, 4, (n, 3)) + [0, 0, -12] + offset
    o_camera = rng.normal(0, 0.1, (n, 3))
    o_near = rng.uniform(-4, 4, (n, 3)) + [0, 0, -12] + offset
    o = np.concatenate([o_camera, o_near])
    d = np.concatenate([unit(target - o_camera), unit(rng.normal(size=(n, 3)))])
    o, d = o.astype(np.float32), d.astype(np.float32)
    with gl.current():
        textures = GridTextures.upload(world, instances=instances)
        try:
            hits = trace_modes(textures, o, d)
            any_hits = trace_modes(textures, o, d, 0.0, 2.0, any_hit=True)
        finally:
            textures.release()
    # The truth is the exact geometry: float64 corners, which instancing keeps (exact in
    # object space, placed by the float64 matrix) and flattening rounds to float32.
    expected = brute_force(exact_corners(scene), o, d)
    mapped = type(hits)(hits.t, as_flattened_index(hits, world, instances, scene), hits.uv, hits.instance)
    assert_matches(mapped, expected, min_robust=0.8, label=f"instanced, offset {offset:g}")
    instanced = (hits.instance != NO_INSTANCE) & hits.hit
    assert instanced.mean() > 0.05 and (hits.hit & ~instanced).mean() > 0.05  # both kinds of hit are exercised
    near = brute_force(exact_corners(scene), o, d, 0.0, 2.0)
    robust = near[2]
    np.testing.assert_array_equal(any_hits.hit[robust], near[1][robust] != NO_TRIANGLE)


@pytest.mark.parametrize("any_hit", [False, True])
def test_a_large_instance_walked_to_the_rays_end_gives_the_brute_force_hits(any_hit):
    # A bumpy, concave shell spanning many top cells of a grid refined by a fine floor,
    # with small spheres on it: its top cells list it alone (walked once to the ray's
    # end, then skipped), with a sphere after it, or with the floor's triangles; rays
    # leave and re-enter it, and meet floor triangles nearer than its far side.
    rng = np.random.default_rng(11)
    shell = geodesic_sphere(3.0, 4, [0, 0, 0])
    shell = shell * (1 + 0.25 * np.sin(3 * shell[..., :1]) * np.cos(2 * shell[..., 2:]))
    big, small = mesh_of("shell", shell), mesh_of("bead", geodesic_sphere(0.3, 2, [0, 0, 0]))
    n = 24
    xs, zs = np.meshgrid(np.linspace(-12, 12, n + 1), np.linspace(-24, 0, n + 1))
    quads = [[[xs[i, j], -3.2, zs[i, j]], [xs[i + 1, j + 1], -3.2, zs[i + 1, j + 1]], [xs[i, j + 1], -3.2, zs[i, j + 1]],
              [xs[i, j], -3.2, zs[i, j]], [xs[i + 1, j], -3.2, zs[i + 1, j]], [xs[i + 1, j + 1], -3.2, zs[i + 1, j + 1]]]
             for i in range(n) for j in range(n)]
    floor = mesh_of("floor", np.reshape(quads, (-1, 3, 3)))
    centre = np.array([0.0, 0.0, -12.0])
    shells = np.array([np.eye(4), np.eye(4)])
    shells[0, :3, 3], shells[1, :3, 3] = centre, [60.0, 0.0, -12.0]  # a second copy, out of the way
    on_shell = unit(rng.normal(size=(20, 3))) * 3.1 + centre
    beads = np.tile(np.eye(4), (20, 1, 1))
    beads[:, :3, 3] = on_shell
    scene = SceneArrays(CAMERA, [big, small, floor], np.array([0, 0] + [1] * 20 + [2]),
                        np.concatenate([shells, beads, [np.eye(4)]]))
    world, instances = build_scene_grid(scene, density=4.0, instancing="on")
    lists = world.references[world.references.size - int(world.large_count.sum()):]
    assert np.count_nonzero(lists == INSTANCE_REFERENCE) > 20  # the near shell spans many top cells
    m = 2000
    o_camera = rng.normal(0, 0.05, (m, 3))
    o_near = centre + rng.uniform(-4, 4, (m, 3))
    o = np.concatenate([o_camera, o_near]).astype(np.float32)
    d = np.concatenate([unit(centre + rng.uniform(-4, 4, (m, 3)) - o_camera), unit(rng.normal(size=(m, 3)))])
    d = d.astype(np.float32)
    tmax = 2.5 if any_hit else np.inf
    with gl.current():
        textures = GridTextures.upload(world, instances=instances)
        try:
            hits = trace_modes(textures, o, d, 0.0, tmax, any_hit=any_hit)
        finally:
            textures.release()
    expected = brute_force(exact_corners(scene), o, d, 0.0, tmax)
    if any_hit:
        robust = expected[2]
        np.testing.assert_array_equal(hits.hit[robust], expected[1][robust] != NO_TRIANGLE)
        assert robust.mean() > 0.8 and 0.1 < hits.hit.mean() < 0.9  # hits and misses both exercised
    else:
        mapped = type(hits)(hits.t, as_flattened_index(hits, world, instances, scene), hits.uv, hits.instance)
        assert_matches(mapped, expected, min_robust=0.8, label="large instance")
        on_shell_hits = hits.hit & (hits.instance == 0)
        assert on_shell_hits.mean() > 0.2 and (hits.hit & (hits.instance == NO_INSTANCE)).mean() > 0.05


def test_memory_counts_each_mesh_once():
    rng = np.random.default_rng(1)
    sphere = mesh_of("sphere", geodesic_sphere(0.5, 4, [0, 0, 0]))  # 2,048 triangles
    matrices = random_placements(rng, 600, 30.0, mirrored_share=0)
    scene = SceneArrays(CAMERA, [sphere], np.zeros(600, np.int32), matrices)
    world, instances = build_scene_grid(scene)  # 1,228,800 triangles flattened: instanced by the auto rule
    assert instances.count == 600 and instances.unique_triangles == 2048 and world.triangles.count == 0
    flat_world, _ = build_scene_grid(scene, instancing="off")
    assert flat_world.triangles.count == 600 * 2048
    assert world.statistics()["gpu_bytes"] + instances.meshes[0].statistics()["gpu_bytes"] \
        < flat_world.statistics()["gpu_bytes"] / 50
    # The top level gives the field about a cell per instance, so few instances share one.
    lists = world.large_count[world.large_count > 0]
    assert (world.references >= INSTANCE_REFERENCE).all() and lists.mean() < 8


def test_instance_visibility_is_per_instance():
    # Two instances of one mesh on one line of sight: the nearer seen by camera rays
    # only, the farther by shadow rays only (as AO rays are). Each ray kind meets its own.
    sphere = mesh_of("sphere", geodesic_sphere(0.5, 2, [0, 0, 0]))
    matrices = np.array([np.eye(4), np.eye(4)])
    matrices[0, :3, 3], matrices[1, :3, 3] = [0, 0, -3], [0, 0, -6]
    scene = SceneArrays(CAMERA, [sphere], np.array([0, 0]), matrices,
                        instance_visibility=np.array([VISIBLE_CAMERA, VISIBLE_SHADOW]))
    world, instances = build_scene_grid(scene, instancing="on")
    o, d = np.zeros((1, 3), np.float32), np.array([[0, 0, -1]], np.float32)
    with gl.current():
        textures = GridTextures.upload(world, instances=instances)
        try:
            camera_ray = trace_modes(textures, o, d, visibility=VISIBLE_CAMERA)
            shadow_ray = trace_modes(textures, o, d, visibility=VISIBLE_SHADOW)
        finally:
            textures.release()
    assert camera_ray.t[0] == pytest.approx(2.5, rel=1e-5) and camera_ray.instance[0] == 0
    assert shadow_ray.t[0] == pytest.approx(5.5, rel=1e-5) and shadow_ray.instance[0] == 1


def test_a_mesh_grid_is_reused_while_its_arrays_are_unchanged():
    rng = np.random.default_rng(2)
    sphere = mesh_of("sphere", geodesic_sphere(0.5, 2, [0, 0, 0]))
    matrices = random_placements(rng, 5, 3.0)
    first = build_scene_grid(SceneArrays(CAMERA, [sphere], np.zeros(5, np.int32), matrices), instancing="on")[1]
    # The next frame: the camera moved (other matrices), the mesh arrays are new but equal.
    moved = matrices.copy()
    moved[:, :3, 3] += 0.5
    again = mesh_of("sphere", geodesic_sphere(0.5, 2, [0, 0, 0]))
    second = build_scene_grid(SceneArrays(CAMERA, [again], np.zeros(5, np.int32), moved), instancing="on")[1]
    assert second.statistics()["mesh_grids_reused"] == 1 and second.meshes[0] is first.meshes[0]
    # An edited vertex, or another density, is a new grid.
    edited = mesh_of("sphere", geodesic_sphere(0.5, 2, [0, 0, 0]) * [1, 1, 1.001])
    third = build_scene_grid(SceneArrays(CAMERA, [edited], np.zeros(5, np.int32), moved), instancing="on")[1]
    assert third.statistics()["mesh_grids_built"] == 1 and third.meshes[0] is not first.meshes[0]
    fourth = build_scene_grid(SceneArrays(CAMERA, [edited], np.zeros(5, np.int32), moved), density=2.0,
                              instancing="on")[1]
    assert fourth.statistics()["mesh_grids_reused"] == 0


def test_a_large_mesh_placed_once_is_kept_in_object_space_when_seen_again(monkeypatch):
    # A still frame flattens it; the next frame of the same mesh (the camera moved: other
    # matrices, equal arrays) keeps it in object space and the one after reuses that
    # grid. An edited mesh, or one mostly beyond what rays can reach, is flattened.
    monkeypatch.setattr(instances_module, "MESH_GRIDS", MeshGridCache())
    monkeypatch.setattr(instances_module, "OBJECT_SPACE_MIN_TRIANGLES", 512)

    def frame(shift, sphere_scale=1.0, box=None, instancing="auto"):
        sphere = mesh_of("sphere", geodesic_sphere(0.5, 3, [0, 0, 0]) * sphere_scale)  # 512 triangles
        floor = mesh_of("floor", [[[-1, -1, -5], [1, -1, -3], [1, -1, -5]]])  # a floor of its size: not crowded
        matrices = np.array([np.eye(4), np.eye(4)])
        matrices[0, :3, 3] = [shift, 0, -4]
        scene = SceneArrays(CAMERA, [sphere, floor], np.array([0, 1]), matrices)
        world, kept = build_scene_grid(scene, box, instancing=instancing)
        return world, kept.statistics()

    world, first = frame(0.0)
    assert first["instances"] == 0 and world.triangles.count == 513
    world, second = frame(0.1)
    assert second["instances"] == 1 and second["mesh_grids_built"] == 1 and world.triangles.count == 1
    _, third = frame(0.2)
    assert third["instances"] == 1 and third["mesh_grids_reused"] == 1
    _, edited = frame(0.3, sphere_scale=1.001)
    assert edited["instances"] == 0
    _, off = frame(0.3, sphere_scale=1.001, instancing="off")
    _, after_off = frame(0.3, sphere_scale=1.001)
    assert off["instances"] == 0 and after_off["instances"] == 0  # "off" remembers nothing
    # Rays reach only the sphere's left third: flattening keeps just that part.
    reach = (np.array([-10.0, -10.0, -10.0]), np.array([0.1 - 0.2, 10.0, 10.0]))
    frame(0.1, box=reach)
    _, clipped = frame(0.1, box=reach)
    assert clipped["instances"] == 0


def test_a_dense_mesh_in_a_big_room_is_kept_in_object_space_at_once(monkeypatch):
    # Flattened, the sphere's 2,048 triangles would share the one top cell of a grid
    # sized by the 400-unit floor; beside a small floor it fills its share of the cells.
    monkeypatch.setattr(instances_module, "OBJECT_SPACE_MIN_TRIANGLES", 512)

    def first_frame(floor_half_width):
        w = floor_half_width
        sphere = mesh_of("sphere", geodesic_sphere(0.5, 4, [0, 0, 0]))
        floor = mesh_of("floor", [[[-w, -1, -w], [w, -1, w], [w, -1, -w]], [[-w, -1, -w], [-w, -1, w], [w, -1, w]]])
        matrices = np.array([np.eye(4), np.eye(4)])
        matrices[:, :3, 3] = [0, 0, -4]
        monkeypatch.setattr(instances_module, "MESH_GRIDS", MeshGridCache())  # never seen before
        scene = SceneArrays(CAMERA, [sphere, floor], np.array([0, 1]), matrices)
        return build_scene_grid(scene)[1].statistics()

    assert first_frame(200.0)["instances"] == 1
    assert first_frame(1.0)["instances"] == 0
    # A flat mesh has a box of no volume: it spans one layer of top cells, not one cell.
    n = 32
    xs, zs = np.meshgrid(np.linspace(-1, 1, n + 1), np.linspace(-1, 1, n + 1))
    tiles = [[[xs[i, j], -1, zs[i, j]], [xs[i + 1, j + 1], -1, zs[i + 1, j + 1]], [xs[i, j + 1], -1, zs[i, j + 1]],
              [xs[i, j], -1, zs[i, j]], [xs[i + 1, j], -1, zs[i + 1, j]], [xs[i + 1, j + 1], -1, zs[i + 1, j + 1]]]
             for i in range(n) for j in range(n)]
    plane = mesh_of("plane", np.reshape(tiles, (-1, 3, 3)))  # 2,048 triangles
    ceiling = mesh_of("ceiling", [[[-1, 1.5, -1], [1, 1.5, 1], [1, 1.5, -1]]])
    monkeypatch.setattr(instances_module, "MESH_GRIDS", MeshGridCache())
    room = SceneArrays(CAMERA, [plane, ceiling], np.array([0, 1]), np.array([np.eye(4), np.eye(4)]))
    assert build_scene_grid(room)[1].statistics()["instances"] == 0


def test_a_mesh_kept_in_object_space_renders_as_flattened(monkeypatch):
    # A frame with every mesh flattened, and the same frame with the field and the large
    # mesh in object space (its rays enter it as an instance, walking it to their end
    # where it is a top cell's only instance): the same layers but for rays float32
    # sends the other way at an edge.
    monkeypatch.setattr(instances_module, "MESH_GRIDS", MeshGridCache())
    monkeypatch.setattr(instances_module, "OBJECT_SPACE_MIN_TRIANGLES", 512)
    rng = np.random.default_rng(7)
    base = field_scene(rng)
    # A soup of 2,048 triangles that shadow each other, apart from the field, so its top
    # cells list it alone: each AO ray walks it to the ray's end, and a pixel's later
    # rays must not take the earlier rays' walks for their own.
    blob = mesh_of("blob", rng.normal(0, 0.5, (2048, 1, 3)) + rng.normal(0, 0.15, (2048, 3, 3)))
    place = np.eye(4)
    place[:3, 3] = [2.0, -0.5, -5.0]
    camera = Camera(resolution=(96, 72), lens_mm=35.0, sensor_width=36.0, clip_start=0.01, clip_end=1000.0,
                    camera_to_world=np.eye(4))
    scene = SceneArrays(camera, [*base.meshes, blob], np.append(base.instance_mesh, 3),
                        np.concatenate([base.instance_to_camera, [place]]), world_color=(0.6, 0.7, 0.8),
                        ao_distance=1.5)
    settings = {"ao_rt.samples": 8, "ao_rt.denoise": "off"}
    flat = render_layers(scene, ["ao_rt"], {**settings, "grid.instancing": "off"})
    render_layers(scene, ["ao_rt"], {**settings, "grid.instancing": "on"})  # the field in object space; the blob seen
    kept = render_layers(scene, ["ao_rt"], {**settings, "grid.instancing": "on"})
    assert flat.report["scene"]["grid"]["instances"] == 0
    assert kept.report["scene"]["grid"]["instances"] == 33
    differ = np.abs(kept.layers["ao_rt"] - flat.layers["ao_rt"]).max(axis=-1) > 1e-4
    assert differ.mean() < 0.01, f"{differ.mean():.2%} of pixels differ"


def test_layers_of_instanced_meshes_are_those_of_their_flattened_copies():
    # The same render with the meshes kept in object space and flattened: AO, and mirror
    # reflections that shade each hit by its own instance's colour, agree pixel for
    # pixel but for the rare ray that float32 sends the other way at an edge. Mirrored
    # instances are among them: a wrong winding would flip their normals and move
    # every reflection off them.
    rng = np.random.default_rng(5)
    base = field_scene(rng)
    count = base.instance_mesh.size
    camera = Camera(resolution=(96, 72), lens_mm=35.0, sensor_width=36.0, clip_start=0.01, clip_end=1000.0,
                    camera_to_world=np.eye(4))
    scene = SceneArrays(camera, base.meshes, base.instance_mesh, base.instance_to_camera,
                        instance_shading=InstanceShading(rng.uniform(0.1, 0.9, (count, 3)), np.zeros((count, 3)),
                                                         np.zeros(count)),
                        world_color=(0.6, 0.7, 0.8), ao_distance=1.0)
    # The diffuse passes too, lit by the world alone and one bounce: their colour is the
    # hit's own instance's, their light found by rays through both kinds of grid.
    scene.light_paths = LightPaths(diffuse_bounces=1)
    layers = ["ao_rt", "reflection_rt", "diffuse_direct", "diffuse_indirect", "diffuse_color"]
    settings = {"ao_rt.samples": 8, "ao_rt.denoise": "off", "reflection_rt.samples": 4, "reflection_rt.denoise": "off",
                "diffuse.samples": 4, "diffuse.denoise": "off"}
    kept = render_layers(scene, layers, {**settings, "grid.instancing": "on"})
    flat = render_layers(scene, layers, {**settings, "grid.instancing": "off"})
    assert kept.report["scene"]["grid"]["instances"] == 32
    assert flat.report["scene"]["grid"]["instances"] == 0
    for name in layers:
        differ = np.abs(kept.layers[name] - flat.layers[name]).max(axis=-1) > 1e-4
        assert differ.mean() < 0.01, f"{name}: {differ.mean():.2%} of pixels differ"
    covered = flat.layers["ao_rt"][..., 0] > 0
    assert covered.mean() > 0.5 and flat.layers["reflection_rt"].std() > 0.05  # the scene shows something


def test_a_long_thin_mesh_keeps_its_grid_of_1024_cells():
    # A strip 1000 long and 0.5 wide of 24,000 triangles: its grid has the most cells an
    # axis may have, which must survive the packing of the mesh's grid size.
    n = 12000
    x = np.linspace(-500, 500, n + 1)
    a = np.stack([x[:-1], np.zeros(n), np.zeros(n)], 1)
    b = np.stack([x[1:], np.zeros(n), np.zeros(n)], 1)
    c, e = a + [0, 0.5, 0], b + [0, 0.5, 0]
    strip = mesh_of("strip", np.concatenate([np.stack([a, b, e], 1), np.stack([a, e, c], 1)]))
    matrices = np.array([np.eye(4), np.eye(4)])
    matrices[0, :3, 3], matrices[1, :3, 3] = [0, 0, -10], [0, 0, -20]
    scene = SceneArrays(CAMERA, [strip], np.array([0, 0]), matrices)
    world, instances = build_scene_grid(scene, instancing="on")
    assert max(instances.meshes[0].dims) == 1024
    xs = np.linspace(-490, 490, 200)
    o = np.stack([xs, np.full(200, 0.25), np.zeros(200)], 1).astype(np.float32)
    d = np.tile(np.float32([0, 0, -1]), (200, 1))
    with gl.current():
        textures = GridTextures.upload(world, instances=instances)
        try:
            hits = trace_modes(textures, o, d)
        finally:
            textures.release()
    assert hits.hit.all() and (hits.instance == 0).all()
    np.testing.assert_allclose(hits.t, 10.0, rtol=1e-6)


def test_a_traced_gbuffer_equals_the_rasterised_one(monkeypatch):
    # Above a number of instanced triangles per pixel the G-buffer is traced rather than
    # rasterised: the same depth and shading normals at the same pixel centres, but for
    # the rare pixel whose centre lies on a silhouette edge, where the two may choose
    # either side.
    from gi_layers.core.passes import traced_gbuffer

    rng = np.random.default_rng(8)
    base = field_scene(rng)
    camera = Camera(resolution=(96, 72), lens_mm=35.0, sensor_width=36.0, clip_start=0.01, clip_end=1000.0,
                    camera_to_world=np.eye(4))
    scene = SceneArrays(camera, base.meshes, base.instance_mesh, base.instance_to_camera, world_color=(0.6, 0.7, 0.8))
    layers = ["depth", "normal", "ao_rt", "reflection_rt"]
    settings = {"grid.instancing": "on", "ao_rt.samples": 4, "ao_rt.denoise": "off", "ao_distance": 1.0,
                "reflection_rt.samples": 2, "reflection_rt.denoise": "off"}
    rasterised = render_layers(scene, layers, settings)
    assert "gbuffer" not in rasterised.report["scene"]
    monkeypatch.setattr(traced_gbuffer, "TRACED_TRIANGLES_PER_PIXEL", 1)
    traced = render_layers(scene, layers, settings)
    assert traced.report["scene"]["surfaces"] == "from the traced G-buffer"  # not traced again
    assert traced.report["scene"]["gbuffer"]["method"] == "traced"
    assert traced.report["scene"]["grid"]["instances"] == 32
    depth_r, depth_t = rasterised.layers["depth"][..., 0], traced.layers["depth"][..., 0]
    covered = depth_r < 1e9
    assert 0.3 < covered.mean() < 0.99
    same_side = np.abs(depth_t - depth_r) <= 1e-4 * depth_r
    assert same_side.mean() > 0.99
    n_r, n_t = rasterised.layers["normal"], traced.layers["normal"]
    agree = (np.abs(n_r - n_t).max(axis=-1) < 1e-3) | ~covered
    assert (agree | ~same_side).all() and agree.mean() > 0.98
    # The AO rays leave from the traced G-buffer's own surface samples: the same rays.
    ao_differ = np.abs(traced.layers["ao_rt"] - rasterised.layers["ao_rt"])[..., 0] > 1e-4
    assert ao_differ.mean() < 0.01
    # Mirror rays start from the camera hits each G-buffer recorded with its samples.
    reflected = rasterised.layers["reflection_rt"]
    assert (reflected[covered] > 0).any(axis=-1).mean() > 0.8  # the sky, and objects it lights
    reflection_differ = np.abs(traced.layers["reflection_rt"] - reflected).max(axis=-1) > 1e-4
    assert reflection_differ.mean() < 0.01
