"""Denoised bakes (``denoise="fast"``, ``gi_layers/core/bake/uv_denoise.py``, ``margin.py``
and ``vertex_denoise.py``): closer to a converged bake than the raw one at the same
samples, islands never mixed, UV seams invisible, margins filled from the denoised
texels, vertex bakes smoothed on the mesh.

References are raw bakes of the same scene at many samples (unbiased, so the
denoiser's error against them is its noise plus the bias it adds).
"""

import functools
import json

import numpy as np
import pytest

from gi_layers.core.bake import uv_denoise
from gi_layers.core.bake.errors import BakeError
from gi_layers.core.bake.mesh import bake_mesh
from gi_layers.core.bake.uv import bake_uv
from gi_layers.core.bake.vertex import bake_vertices
from gi_layers.core.scene import build_mesh
from tests.synthetic import planar_quad
from tests.test_bake import gilayers, grid_floor, scene_with


def bar():
    """A 0.2-wide bar 0.15 above the floor along y at x = 0.5: a soft shadow across x."""
    return planar_quad("bar", [[0.4, -2, 0.15], [0.4, 2, 0.15], [0.6, 2, 0.15], [0.6, -2, 0.15]], (0.0, 0.0, -1.0))


def seam_floor(n=8):
    """A floor over [-1, 1]^2 (n x n quads, one connected mesh) cut along x = 0 into two
    UV islands: the left half at u 0.05..0.45, the right half turned by 180 degrees at
    u 0.55..0.95, so its side of the seam lies at u = 0.95, far from the left half's
    (u = 0.45). Texel (i, j) of the left island's last column, 57 at 128^2, touches the
    seam where texel (121, 127 - j) of the right island does."""
    xs = np.linspace(-1, 1, n + 1)
    gx, gy = np.meshgrid(xs, xs)
    verts = np.stack([gx, gy, np.zeros_like(gx)], -1).reshape(-1, 3)
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    corners = np.stack([i, i + 1, i + n + 2, i + n + 1], -1).ravel()
    quads = np.arange(4 * n * n).reshape(-1, 4)
    mesh = build_mesh("floor", verts, corners, np.tile([0.0, 0.0, 1.0], (corners.size, 1)),
                      np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
    p = verts[corners]
    right = np.repeat(p.reshape(-1, 4, 3)[:, :, 0].mean(axis=1) > 0, 4)[:, None]
    uv = np.where(right, np.stack([0.95 - 0.4 * p[:, 0], 0.9 - 0.4 * (p[:, 1] + 1)], 1),
                  np.stack([0.05 + 0.4 * (p[:, 0] + 1), 0.1 + 0.4 * (p[:, 1] + 1)], 1))
    return mesh, uv


def wall_scene(floor):
    """A wall standing at x = 0.35, facing -x: AO on the floor falls towards it, steeply
    at the seam (x = 0)."""
    wall = planar_quad("wall", [[0.35, -2, 0], [0.35, -2, 1], [0.35, 2, 1], [0.35, 2, 0]], (-1.0, 0.0, 0.0))
    return scene_with([floor, wall], 1.0)


SEAM_SIZE = 128
LEFT_COLUMN, RIGHT_COLUMN = 57, 121


def seam_sides(result):
    """AO of the texels touching the seam, left island then right, matched row by row."""
    rows = np.arange(SEAM_SIZE)
    both = (result.kind[rows, LEFT_COLUMN] == 1) & (result.kind[SEAM_SIZE - 1 - rows, RIGHT_COLUMN] == 1)
    assert both.sum() > 90
    return result.ao[rows[both], LEFT_COLUMN], result.ao[SEAM_SIZE - 1 - rows[both], RIGHT_COLUMN]


def test_a_denoised_bake_is_much_closer_to_a_converged_one_and_unbiased(monkeypatch):
    floor, uv = grid_floor(4)
    scene = scene_with([floor, bar()], 0.5)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    reference = bake_uv(scene, [mesh], (128, 128), 1024, 0.5, margin=0, seed=9)
    raw = bake_uv(scene, [mesh], (128, 128), 4, 0.5, margin=0, seed=1)
    denoised = bake_uv(scene, [mesh], (128, 128), 4, 0.5, margin=0, seed=1, denoise="fast")
    inside = reference.kind == 1
    assert np.array_equal(denoised.kind, raw.kind)
    raw_error = np.abs(raw.ao - reference.ao)[inside].mean()
    error = (denoised.ao - reference.ao)[inside]
    # Measured: 0.045 raw, 0.0079 denoised; bias +0.0034 (the shadow's curvature, blurred).
    assert np.abs(error).mean() < raw_error / 4
    assert abs(error.mean()) < 0.006
    report = denoised.report["denoise"]
    assert report["mode"] == "fast" and report["iterations"] == 4 and report["islands"] == 1
    assert report["mean_shift"] == pytest.approx(float(np.mean(denoised.ao[inside], dtype=np.float64)
                                                       - np.mean(raw.ao[inside], dtype=np.float64)), abs=1e-5)
    assert raw.report["denoise"] == {"mode": "off"}
    # Denoised in 16-texel tiles, each with its apron of the reach: the very same image.
    tiles = uv_denoise.image_tiles
    monkeypatch.setattr(uv_denoise, "image_tiles", lambda size, tile: tiles(size, 16))
    tiled = bake_uv(scene, [mesh], (128, 128), 4, 0.5, margin=0, seed=1, denoise="fast")
    assert np.array_equal(tiled.ao, denoised.ao)


def test_islands_side_by_side_in_the_image_never_mix():
    # An open quad (AO exactly 1) and a quad under a low ceiling (AO ~0.1), far apart in
    # the scene and coplanar (so the plane and normal stops cannot tell them apart),
    # packed edge to edge in one image (an atlas of two objects). Filtering the image as
    # it is, as on screen (no stretch stop), mixes them.
    open_quad = planar_quad("open", [[-6, -1, 0], [-4, -1, 0], [-4, 1, 0], [-6, 1, 0]], (0.0, 0.0, 1.0))
    covered = planar_quad("covered", [[4, -1, 0], [6, -1, 0], [6, 1, 0], [4, 1, 0]], (0.0, 0.0, 1.0))
    lid = planar_quad("lid", [[3, -2, 0.3], [3, 2, 0.3], [7, 2, 0.3], [7, -2, 0.3]], (0.0, 0.0, -1.0))
    scene = scene_with([open_quad, covered, lid], 1.0)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    meshes = [bake_mesh("open", open_quad, np.eye(4), [0.1, 0.2] + square * [0.4, 0.6]),
              bake_mesh("covered", covered, np.eye(4), [0.5, 0.2] + square * [0.4, 0.6])]
    size = (64, 64)
    reference = bake_uv(scene, meshes, size, 1024, 1.0, margin=0, seed=9)
    denoised = bake_uv(scene, meshes, size, 4, 1.0, margin=0, seed=1, denoise="fast")
    inside = denoised.kind == 1
    left = inside & (np.arange(64) < 32)[None, :]
    right = inside & (np.arange(64) >= 32)[None, :]
    assert left.sum() > 500 and right.sum() > 500 and denoised.report["denoise"]["islands"] == 2
    # Every neighbour of an open texel on its own island is exactly 1: so is the result.
    assert np.all(denoised.ao[left] == 1.0)
    # The covered island's column beside the open one keeps its own (low) AO.
    edge = right & (np.arange(64) == 32)[None, :]
    assert edge.sum() > 30
    assert abs(float((denoised.ao - reference.ao)[edge].mean())) < 0.03
    assert reference.ao[edge].mean() < 0.3


def test_a_seam_of_one_surface_shows_no_step(monkeypatch):
    # The seam floor under a steep AO gradient across the seam. Denoised at 4 samples,
    # the texels touching the seam on its two sides (0.2 texel apart on the floor) agree
    # as the converged bake's do, within the noise of one denoised texel. Without the
    # seam links each side averages a one-sided neighbourhood, off by the slope times
    # its half-width in opposite directions: a step of several times that noise
    # (measured: 0.043 against noise 0.011; with the links 0.002 and 0.003).
    floor, uv = seam_floor()
    scene = wall_scene(floor)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    size = (SEAM_SIZE, SEAM_SIZE)
    reference = bake_uv(scene, [mesh], size, 2048, 1.0, margin=0, seed=9)
    left, right = seam_sides(reference)
    true_step = float(np.mean(right - left))

    def seam_error(seed):
        result = bake_uv(scene, [mesh], size, 4, 1.0, margin=0, seed=seed, denoise="fast")
        a, b = seam_sides(result)
        return float(np.mean(b - a)) - true_step, result

    errors, results = zip(*(seam_error(seed) for seed in (1, 2)), strict=True)
    assert results[0].report["denoise"]["seam_links"] > 1000
    # The noise of one denoised texel at the seam, from the two seeds' difference.
    a1, b1 = seam_sides(results[0])
    a2, b2 = seam_sides(results[1])
    noise = float(np.sqrt(np.mean(np.concatenate([a1 - a2, b1 - b2]) ** 2) / 2))
    assert 0.001 < noise < 0.03
    assert all(abs(e) < noise for e in errors), (errors, noise)

    monkeypatch.setattr(uv_denoise.UVDenoiser, "link_seams", lambda self, canvas: iter(()))
    unlinked, result = seam_error(1)
    assert result.report["denoise"]["seam_links"] == 0
    assert abs(unlinked) > 3 * noise, (unlinked, noise)


def test_margins_are_filled_from_the_denoised_texels_as_their_type_prescribes():
    # Extend: each margin texel repeats the island texel nearest to it. The island spans
    # 4.5..40.5 texels (texel centres on its outline, so the nearest texel is unique):
    # texels 4..40, and a margin texel's nearest island texel is itself clamped into them.
    floor, uv = grid_floor(2)
    scene = scene_with([floor, bar()], 0.5)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    raw = bake_uv(scene, [mesh], (45, 45), 4, 0.5, margin=3, seed=1)
    result = bake_uv(scene, [mesh], (45, 45), 4, 0.5, margin=3, seed=1, denoise="fast")
    assert np.array_equal(result.kind, raw.kind)
    assert result.report["margin"] == 3 and result.report["margin_type"] == "EXTEND"
    ys, xs = np.nonzero(result.kind == 1)
    assert (ys.min(), ys.max(), xs.min(), xs.max()) == (4, 40, 4, 40)
    my, mx = np.nonzero(result.kind == 2)
    assert my.size > 400
    assert np.array_equal(result.ao[my, mx], result.ao[np.clip(my, 4, 40), np.clip(mx, 4, 40)])
    assert result.report["denoise"]["margin_grown"] == 0

    # Adjacent faces: the margin beside the left island's seam edge (u = 0.45) copies the
    # right island's denoised texel where the unfolded margin point lies: texel (i, j)
    # maps to (floor(1.4 * 128 - i - 0.5), 127 - j). The margin unfolds into the one face
    # across the edge (bake/locate.frag), the upper-left triangle of the right island's
    # quad, which the map leaves for the rows within i's distance above a quad's lower edge.
    floor, uv = seam_floor()
    scene = wall_scene(floor)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    result = bake_uv(scene, [mesh], (SEAM_SIZE, SEAM_SIZE), 4, 1.0, margin=4, margin_type="ADJACENT_FACES",
                               seed=1, denoise="fast")
    assert result.report["margin_type"] == "ADJACENT_FACES"
    rows = np.arange(14, 116)  # the island's rows but its end quads' lower edges
    quad = 0.1 * SEAM_SIZE
    for i in range(LEFT_COLUMN + 1, LEFT_COLUMN + 5):
        assert np.all(result.kind[rows, i] == 2)
        within = rows[(rows + 0.5 - quad) % quad > i + 1.0 - 0.45 * SEAM_SIZE]
        assert within.size > 60
        source = int(np.floor(1.4 * SEAM_SIZE - i - 0.5))
        assert np.all(result.kind[SEAM_SIZE - 1 - within, source] == 1)
        assert np.array_equal(result.ao[within, i], result.ao[SEAM_SIZE - 1 - within, source])
    # and a denoised margin is no noisier than the island it copies
    raw = bake_uv(scene, [mesh], (SEAM_SIZE, SEAM_SIZE), 4, 1.0, margin=4, margin_type="ADJACENT_FACES",
                            seed=1)
    margin = result.kind == 2
    assert np.std(np.diff(result.ao[rows, LEFT_COLUMN + 2])) < np.std(np.diff(raw.ao[rows, LEFT_COLUMN + 2])) / 3
    assert margin.sum() == (raw.kind == 2).sum()


def test_vertex_bakes_are_smoothed_along_the_mesh():
    floor, uv = grid_floor(24)
    scene = scene_with([floor, bar()], 0.5)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    reference = bake_vertices(scene, mesh, 65536, 0.5, points=256, seed=9)
    raw = bake_vertices(scene, mesh, 16, 0.5, seed=1)
    denoised = bake_vertices(scene, mesh, 16, 0.5, seed=1, denoise="fast")
    raw_error = np.abs(raw.values - reference.values).mean()
    error = denoised.values - reference.values
    # Measured: 0.029 raw, 0.012 denoised.
    assert np.abs(error).mean() < 0.6 * raw_error
    assert abs(error.mean()) < 0.005
    report = denoised.report["denoise"]
    assert report["mode"] == "fast" and report["iterations"] == 4 and report["edges"] == 25 * 24 * 2 + 24 * 24
    assert raw.report["denoise"] == {"mode": "off"}
    # An open floor stays exactly 1, per vertex and per corner.
    open_scene = scene_with([floor], 0.5)
    for domain in ("POINT", "CORNER"):
        assert np.all(bake_vertices(open_scene, mesh, 4, 0.5, domain=domain, denoise="fast").values == 1.0)


def test_bad_denoise_settings_are_refused_in_one_line():
    floor, uv = grid_floor(1)
    scene = scene_with([floor], 1.0)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    for kwargs, message in (({"denoise": "smooth"}, "denoise must be one of off, fast, got 'smooth'"),
                            ({"denoise": "quality"}, "not available for bakes"),
                            ({"denoise": "fast", "denoise_iterations": 0}, "iterations must be a whole number 1..6"),
                            ({"denoise": "fast", "denoise_iterations": 7}, "iterations must be a whole number 1..6"),
                            ({"denoise": "fast", "denoise_iterations": 2.5}, "iterations must be a whole number")):
        for bake in (functools.partial(bake_uv, scene, [mesh], (16, 16), 1, 1.0, **kwargs),
                     functools.partial(bake_vertices, scene, mesh, 1, 1.0, **kwargs)):
            with pytest.raises(BakeError, match=message) as info:
                bake()
            assert "\n" not in str(info.value)


def test_the_cli_and_the_operator_denoise_bakes(tmp_path, monkeypatch):
    import bpy

    import gi_layers
    from gilayers_dev import bake_scenes

    bake_scenes.occluders()
    blend = tmp_path / "occluders.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    run = gilayers("bake", "--blend", blend, "--object", "Cube", "--size", 64, "--samples", 4, "--margin", 2,
                   "--denoise", "fast", "--out", tmp_path / "cube.exr")
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "cube.json").read_text())
    assert report["denoise"]["mode"] == "fast" and report["denoise"]["seam_links"] > 0
    assert report["margin"] == 2 and report["margin_type"] == "EXTEND"
    run = gilayers("bake", "--blend", blend, "--object", "Cube", "--target", "vertex", "--samples", 4,
                   "--denoise", "fast", "--denoise-iterations", 2, "--out", tmp_path / "v.blend")
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "v.json").read_text())["denoise"]["iterations"] == 2
    for args, message in ((("--denoise", "smooth"), "invalid choice: 'smooth'"),
                          (("--denoise", "fast", "--denoise-iterations", 9), "iterations must be a whole number 1..6")):
        bad = gilayers("bake", "--blend", blend, "--object", "Cube", "--size", 32, "--out", tmp_path / "x.png", *args)
        assert bad.returncode == 2 and message in bad.stderr and bad.stderr.count("\n") == 1, bad.stderr
    assert not (tmp_path / "x.png").exists()

    runs = []
    original = uv_denoise.UVDenoiser.run

    def counted(self):
        runs.append(self.iterations)
        return (yield from original(self))

    monkeypatch.setattr(uv_denoise.UVDenoiser, "run", counted)
    gi_layers.register()
    try:
        for ob in bpy.context.view_layer.objects:
            ob.select_set(ob.name == "Cube")
        settings = bpy.context.scene.gi_layers_bake
        settings.size, settings.samples, settings.margin = 64, 2, 2
        settings.denoise, settings.denoise_iterations = "fast", 3
        assert bpy.ops.gi_layers.bake_ao() == {"FINISHED"}
        assert runs == [3] and "Cube_AO" in bpy.data.images
    finally:
        gi_layers.unregister()


def test_a_layout_of_thousands_of_tiny_islands_is_refused_in_one_line():
    """1,600 separate quads, each its own island of a few texels: every island needs the
    filter's reach of room around it, a canvas hundreds of times the image. Refused
    before the filter runs, with what to do; the raw bake of the same layout works."""
    n = 40
    corners_xy = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
    cells = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2).astype(np.float64)
    verts = np.concatenate([np.concatenate([(cells[:, None] + corners_xy[None] * 0.8) / n,
                                            np.zeros((n * n, 4, 1))], -1).reshape(-1, 3)])
    corners = np.arange(4 * n * n)
    quads = corners.reshape(-1, 4)
    mesh = build_mesh("tiles", verts, corners, np.tile([0.0, 0.0, 1.0], (corners.size, 1)),
                      np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
    uv = verts[corners][:, :2]
    scene = scene_with([mesh], 0.5)
    baked = bake_mesh("tiles", mesh, np.eye(4), uv)
    assert bake_uv(scene, [baked], (128, 128), 1, 0.5, margin=0).report["texels_inside"] > 0
    with pytest.raises(BakeError, match=r"canvas of \d+x\d+ texels, \d+x the image \(1,600 UV islands") as error:
        bake_uv(scene, [baked], (128, 128), 1, 0.5, margin=0, denoise="fast")
    assert "\n" not in str(error.value)
