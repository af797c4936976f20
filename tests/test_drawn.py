"""Camera hits from what the G-buffer drew: the G-buffer's record of each pixel's
triangle (scene instance, index in its mesh), translated by ``raytrace/drawn.py``,
names the triangle the grid's own walk hits, for flattened copies (some dropped by the
reach box), instanced and mirrored meshes near and far from the origin; and the
surface samples found that way are those of camera rays walked through the grid."""

import dataclasses

import numpy as np
import pytest

from gi_layers.core import gl
from gi_layers.core.camera import Camera
from gi_layers.core.gpu_layout import NO_INSTANCE, NO_TRIANGLE
from gi_layers.core.passes import raytrace as raytrace_passes
from gi_layers.core.raytrace import drawn
from gi_layers.core.raytrace.gpu import trace_rays
from gi_layers.core.readback import texture_rows
from gi_layers.core.render import render_layers
from gi_layers.core.scene import VISIBLE_ALL, VISIBLE_CAMERA, VISIBLE_SHADOW, SceneArrays
from synthetic import geodesic_sphere
from test_instancing import mesh_of, random_placements

CAMERA = Camera(resolution=(120, 90), lens_mm=30.0, sensor_width=36.0, clip_start=0.01, clip_end=1000.0,
                camera_to_world=np.eye(4))


def floor_mesh(half: float = 60.0, quads: int = 30, y: float = -3.0137):
    """A floor of quads reaching far behind the camera: the reach box drops the copies' triangles there."""
    x = np.linspace(-half, half, quads + 1) + 0.0123  # no pixel centre exactly on an edge
    tris = []
    for i in range(quads):
        for j in range(quads):
            a, b = [x[i], y, x[j]], [x[i + 1], y, x[j]]
            c, e = [x[i], y, x[j + 1]], [x[i + 1], y, x[j + 1]]
            tris += [[a, c, e], [a, e, b]]
    return mesh_of("floor", tris, np.tile([0.0, 1.0, 0.0], (len(tris) * 3, 1)))


ORTHO = dataclasses.replace(CAMERA, projection="ORTHO", ortho_scale=14.0)
BORDER = dataclasses.replace(CAMERA, border=(0.15, 0.1, 0.8, 0.75))


def scene_of(offset: float, camera: Camera = CAMERA) -> SceneArrays:
    """Spheres placed 20 times (a third mirrored), a floor placed twice (side by side,
    flattened), and a sphere hidden from the camera in front of the others (it still
    casts AO)."""
    rng = np.random.default_rng(11)
    sphere = mesh_of("sphere", geodesic_sphere(0.5, 3, [0, 0, 0]))
    spheres = random_placements(rng, 20, 3.0)
    floors = np.array([np.eye(4), np.eye(4)])
    floors[1, :3, 3] = [0.0, -0.5, -120.0]
    hidden = np.eye(4)
    hidden[:3, 3] = [0.3, 0.2, -4.0]
    matrices = np.concatenate([spheres, floors, [hidden]])
    matrices[:, :3, 3] += offset
    visibility = np.full(matrices.shape[0], VISIBLE_ALL, np.uint32)
    visibility[-1] = VISIBLE_SHADOW
    scene = SceneArrays(camera, [sphere, floor_mesh()], np.array([0] * 20 + [1, 1] + [0]), matrices,
                        instance_visibility=visibility, ao_distance=1.0)
    # Camera-relative: the camera sits at the offset, looking down -z.
    scene.instance_to_camera[:, :3, 3] -= offset
    return scene


def camera_rays(camera: Camera):
    """Pixel-centre camera rays of the rendered window in GL row order (row 0 at the
    bottom), as ``raytrace/camera_ray.glsl`` shoots them: t is planar depth."""
    window = camera.window()
    w, h = window.width, window.height
    left, right, bottom, top = camera.window_viewplane()
    x = left + (right - left) * (np.arange(w) + 0.5) / w
    y = bottom + (top - bottom) * (np.arange(h) + 0.5) / h
    plane = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -1.0), axis=-1).reshape(-1, 3)
    if camera.projection == "ORTHO":
        return plane * [1.0, 1.0, 0.0], np.tile([0.0, 0.0, -1.0], (plane.shape[0], 1))
    return np.zeros_like(plane), plane


def captured_surfaces(monkeypatch, scene, instancing: str, walk: bool = True) -> dict:
    """Render ``ao_rt`` and keep what the surfaces pass used and made, and the hits of
    the same camera rays walked through the grid. ``walk=False`` hands the pass a grid
    whose cells are empty, so that it finds only what the drawn triangles give."""
    seen = {}
    run = raytrace_passes.SurfacesPass.run

    def keeping(self, frame):
        grid, gbuffer = frame.resources["grid"], frame.resources["gbuffer"]
        if walk:
            run(self, frame)
        else:
            nx, ny, nz = grid.grid.dims
            empty = frame.gpu.own(gl.data_texture((nx, ny, nz), 4, bytes(16 * nx * ny * nz), "u4"))
            frame.resources["grid"] = dataclasses.replace(grid, cells=empty)
            run(self, frame)
            frame.resources["grid"] = grid
        w, h = gbuffer.size
        seen["drawn"] = np.frombuffer(gbuffer.drawn.read(), np.uint32).reshape(h, w, 2)
        seen["tables"] = drawn.tables(frame.scene, grid)
        seen["position"] = texture_rows(frame.resources["surfaces"].textures["u_surface_position"], 4)
        o, d = camera_rays(frame.scene.camera)
        seen["walked"] = trace_rays(grid, o, d, frame.scene.camera.clip_start, frame.scene.camera.clip_end,
                                    visibility=VISIBLE_CAMERA, width=w)
        seen["statistics"] = {**grid.grid.statistics(), **grid.instances.statistics()}
        hits = frame.resources["surfaces"].hits
        seen["hits"] = np.frombuffer(hits.read(), np.uint32).reshape(-1, 4)

    monkeypatch.setattr(raytrace_passes.SurfacesPass, "run", keeping)
    render_layers(scene, ["ao_rt"], {"grid.instancing": instancing, "ao_rt.samples": 1, "ao_rt.denoise": "off"})
    return seen


def translated(seen) -> tuple[np.ndarray, np.ndarray]:
    """The grid triangle and instance each pixel's drawn triangle is, by the tables."""
    ids = seen["drawn"].reshape(-1, 2).astype(np.int64)
    per_instance, entries = seen["tables"]
    tri = np.full(ids.shape[0], NO_TRIANGLE, np.uint32)
    instance = np.full(ids.shape[0], NO_INSTANCE, np.uint32)
    for p in np.flatnonzero(ids[:, 0]):
        where, first = per_instance[ids[p, 0] - 1]
        if first == NO_TRIANGLE:
            continue
        instance[p] = where
        tri[p] = first + ids[p, 1] if where != NO_INSTANCE else entries[first + ids[p, 1]]
    return tri, instance


@pytest.mark.parametrize("instancing", ["on", "off"])
@pytest.mark.parametrize("offset", [0.0, 30000.0])
def test_the_drawn_triangle_is_the_one_the_grid_walk_hits(monkeypatch, instancing, offset):
    seen = captured_surfaces(monkeypatch, scene_of(offset), instancing)
    stats = seen["statistics"]
    if instancing == "on":
        assert stats["instances"] == 23
    else:
        assert stats["instances"] == 0 and stats["triangles"] < 2 * 1800 + 21 * 1280  # the reach box dropped some
    walked = seen["walked"]
    tri, instance = translated(seen)
    hit = walked.hit
    assert 0.4 < hit.mean() < 0.98  # spheres and floor, and sky above the horizon
    drawn_here = seen["drawn"].reshape(-1, 2)[:, 0] > 0
    # The rasteriser and the watertight test may choose differently at a pixel centre
    # within rounding of an edge: a few pixels in a thousand.
    same = (tri == walked.triangle) & (instance == walked.instance)
    assert (same | ~hit).mean() > 0.995 and (drawn_here == hit).mean() > 0.995
    # The sphere hidden from the camera lies in front of others: it is not drawn.
    assert not (seen["drawn"].reshape(-1, 2)[:, 0] == 23).any()


@pytest.mark.parametrize("camera", [CAMERA, ORTHO, BORDER], ids=["perspective", "orthographic", "border"])
@pytest.mark.parametrize("instancing", ["on", "off"])
@pytest.mark.parametrize("walk", [True, False])
def test_surface_samples_from_the_drawn_triangles_are_the_walked_ones(monkeypatch, instancing, walk, camera):
    # With the grid to walk where the drawn triangle cannot tell, every pixel finds what
    # the walk finds; with nothing to walk, all but the few pixels at edges still do.
    # The samples record the hit they are (what reflection_rt shades) as the walk names it.
    seen = captured_surfaces(monkeypatch, scene_of(0.0, camera), instancing, walk)
    walked = seen["walked"]
    position = seen["position"].reshape(-1, 4)
    covered = position[:, 3] > 0.5
    if walk:
        np.testing.assert_array_equal(covered, walked.hit)
    else:
        assert not (covered & ~walked.hit).any() and (covered == walked.hit).mean() > 0.995
    both = covered & walked.hit
    o, d = camera_rays(camera)
    # The sample is the barycentric point on the triangle, the walk's t the distance
    # along the ray: the same point to float32 rounding of the scene's size.
    np.testing.assert_allclose(position[both, :3], o[both] + d[both] * walked.t[both, None], rtol=0, atol=2e-5 * 120)
    hits = seen["hits"]
    assert (hits[~covered, 0] == NO_TRIANGLE).all()
    same = (hits[:, 0] == walked.triangle) & (hits[:, 1] == walked.instance)
    assert same[both].mean() > 0.995


def test_a_mesh_beyond_the_gpus_textures_is_refused_in_one_line(monkeypatch):
    # Face corners and vertices go to row-major textures: one row of a texel each, a
    # 60,000-corner floor needs more rows than any GPU's textures have.
    from gi_layers.core.errors import GILayersError
    from gi_layers.core.passes import mesh_uploads

    monkeypatch.setattr(mesh_uploads, "ROW_MAJOR_TEXTURE_WIDTH", 1)
    scene = SceneArrays(CAMERA, [floor_mesh(quads=100)], np.array([0]), np.eye(4)[None])
    with pytest.raises(GILayersError, match="more than this GPU's textures hold"):
        render_layers(scene, ["depth"])
