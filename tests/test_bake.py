"""AO bakes: UV layouts and vertices, against exact answers and against Cycles' AO bake.

Tolerances come from the noise: a texel's estimate from n rays has standard error at
most sqrt(p (1 - p) / n) (our stratified sequence only lowers it), and a difference of
two independent estimates at most sqrt(2) times that; z-scores beyond 4.5 should be
rare (a few per ten thousand texels). Cycles' bakes are cached under
build/reference/bake/ (keyed by scene, size, samples, margin and Blender version).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gi_layers.core.bake import coverage
from gi_layers.core.bake.coverage import SHARED_TEXELS_LIMIT
from gi_layers.core.bake.errors import BakeError
from gi_layers.core.bake.mesh import bake_mesh
from gi_layers.core.bake.topology import uv_border
from gi_layers.core.bake.uv import bake_uv
from gi_layers.core.bake.vertex import bake_vertices
from gi_layers.core.scene import SceneArrays, build_mesh
from tests import ztest
from tests.synthetic import planar_quad

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "build" / "reference" / "bake"


# -- core, no Blender -----------------------------------------------------------------------------


def grid_floor(n, size=2.0):
    """An n x n-quad floor at z = 0 facing +Z, UVs from x, y over [0.1, 0.9]."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    gx, gy = np.meshgrid(xs, xs)
    verts = np.stack([gx, gy, np.zeros_like(gx)], -1).reshape(-1, 3)
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    quads = np.stack([i, i + 1, i + n + 2, i + n + 1], -1)
    corners = quads.ravel()
    tris = np.arange(4 * n * n).reshape(-1, 4)
    tris = np.concatenate([tris[:, [0, 1, 2]], tris[:, [0, 2, 3]]])
    mesh = build_mesh("floor", verts, corners, np.tile([0.0, 0.0, 1.0], (corners.size, 1)), tris)
    uv = 0.1 + 0.8 * (verts[corners, :2] + size / 2) / size
    return mesh, uv


def scene_with(meshes, distance):
    return SceneArrays(camera=None, meshes=meshes, instance_mesh=np.arange(len(meshes)),
                       instance_to_camera=np.stack([np.eye(4)] * len(meshes)), ao_distance=distance)


def ceiling(height, half=30.0):
    return planar_quad("ceiling", [[-half, -half, height], [-half, half, height], [half, half, height], [half, -half, height]],
                       (0.0, 0.0, -1.0))


def test_floor_under_a_ceiling_matches_the_cosine_law():
    # A point under an infinite ceiling at height h, AO distance D > h: a cosine-
    # distributed ray escapes iff cos(theta) < h / D, with probability (h / D)^2.
    floor, uv = grid_floor(2)
    scene = scene_with([floor, ceiling(0.5)], 1.0)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    samples = 64
    result = bake_uv(scene, [mesh], (48, 48), samples, 1.0, margin=2)
    inside = result.kind == 1
    values = result.ao[inside]
    expected = 0.25
    se = np.sqrt(expected * (1 - expected) / samples)
    assert abs(values.mean() - expected) < 4.5 * se / np.sqrt(values.size)
    assert np.all(np.abs(values - expected) < 4.5 * se)
    assert np.all(result.ao[result.kind == 0] == 0)


def test_an_open_floor_is_unoccluded_and_the_texels_follow_blenders_rule():
    floor, uv = grid_floor(3)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    result = bake_uv(scene_with([floor], 1.0), [mesh], (40, 40), 8, 1.0, margin=3)
    assert np.all(result.ao[result.kind > 0] == 1.0)
    # Island [4, 36] texels: a texel is baked when its square, moved up-right by 1e-3,
    # meets the island (measured on Cycles), margin texels within 3 more (8-connected).
    i = np.arange(40)
    on = (i + 1.001 >= 4) & (i + 0.001 <= 36)
    near = (i + 4.001 >= 4) & (i - 2.999 <= 36)
    assert np.array_equal(result.kind == 1, on[:, None] & on[None, :])
    centres = bake_uv(scene_with([floor], 1.0), [mesh], (40, 40), 8, 1.0, margin=0, conservative=False)
    on = (i + 0.5 >= 4) & (i + 0.5 < 36)
    assert np.array_equal(centres.kind == 1, on[:, None] & on[None, :])
    assert np.array_equal(result.kind > 0, near[:, None] & near[None, :])


def test_tiles_change_nothing_but_the_noise():
    floor, uv = grid_floor(4)
    scene = scene_with([floor, ceiling(0.3, 0.6)], 0.8)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    whole = bake_uv(scene, [mesh], (64, 64), 32, 0.8, margin=4, margin_type="ADJACENT_FACES")
    tiled = bake_uv(scene, [mesh], (64, 64), 32, 0.8, margin=4, margin_type="ADJACENT_FACES", tile=16)
    assert np.array_equal(whole.kind, tiled.kind)
    d, z = compare(whole.ao, whole.kind, tiled.ao, whole.kind == 1, 32)
    assert abs(z.mean()) < 4.5 / np.sqrt(z.size) and np.mean(np.abs(z) > 4.5) < 1e-3


def outline_triangles(texels):
    """Triangles with an edge on the outline of the square island the texels span."""
    lo, hi = texels.reshape(-1, 2).min(axis=0), texels.reshape(-1, 2).max(axis=0)
    a, b = texels, np.roll(texels, -1, axis=1)
    on = np.zeros(texels.shape[:2], bool)
    for axis in (0, 1):
        for edge in (lo[axis], hi[axis]):
            on |= (a[..., axis] == edge) & (b[..., axis] == edge)
    return on.any(axis=1)


def test_island_borders_are_the_edges_no_other_triangle_shares():
    floor, uv = grid_floor(4)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    texels = (mesh.uv[mesh.corners] * 64).astype(np.float32)
    border = uv_border(texels)
    assert np.array_equal(border, outline_triangles(texels)) and border.sum() == 14
    # A seam: the right half's UVs moved one texel apart make two islands, whose
    # facing edges are borders too.
    seamed = texels.copy()
    right = texels.mean(axis=1)[:, 0] > 32
    seamed[right, :, 0] += 1.0
    expected = outline_triangles(seamed[right]), outline_triangles(seamed[~right])
    border = uv_border(seamed)
    assert np.array_equal(border[right], expected[0]) and np.array_equal(border[~right], expected[1])
    assert border.sum() > 14
    # Two copies of one layout (overlaps allowed: mirrored halves often share UVs): an
    # outline edge is met twice, by faces on the same side, so it stays a border.
    single = uv_border(texels)
    assert np.array_equal(uv_border(np.concatenate([texels, texels])), np.concatenate([single, single]))


def test_stacked_islands_keep_their_whole_margin():
    floor, uv = grid_floor(4)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    twin = bake_mesh("twin", floor, np.eye(4), uv)
    scene = scene_with([floor], 1.0)
    alone = bake_uv(scene, [mesh], (48, 48), 1, 1.0, margin=6)
    stacked = bake_uv(scene, [mesh, twin], (48, 48), 1, 1.0, margin=6, allow_overlap=True)
    assert stacked.report["overlapping_texels"] > 0
    assert np.array_equal(alone.kind, stacked.kind) and (alone.kind == 2).sum() > 300


def test_a_dense_island_gets_the_margin_of_the_same_island_in_two_triangles():
    # Margin texels reach out only from island-border triangles (uv_border), so a
    # finely divided island must extend exactly as the same square as two triangles:
    # the same margin texels, the same nearest points (the AO under a bar agrees
    # within the noise of two 64-ray estimates).
    bar = planar_quad("bar", [[0.4, -2, 0.15], [0.4, 2, 0.15], [0.6, 2, 0.15], [0.6, -2, 0.15]], (0.0, 0.0, -1.0))
    results = []
    for n in (1, 8):
        floor, uv = grid_floor(n)
        mesh = bake_mesh("floor", floor, np.eye(4), uv)
        results.append(bake_uv(scene_with([floor, bar], 0.5), [mesh], (50, 50), 64, 0.5, margin=4, seed=n))
    coarse, dense = results
    assert dense.report["border_triangles"] == 30 and coarse.report["border_triangles"] == 2
    assert np.array_equal(coarse.kind, dense.kind)
    margin = dense.kind == 2
    assert margin.sum() > 500
    d, z = compare(coarse.ao, margin.astype(np.uint8), dense.ao, margin, 64)
    assert abs(z.mean()) < 4.5 / np.sqrt(z.size) and np.mean(np.abs(z) > 4.5) < 5e-3


def test_adjacent_faces_margins_extend_across_mesh_borders():
    # A floor's outline is a mesh border: no face lies across it to unfold into, so
    # the adjacent-faces margin extends there (Blender leaves such texels unbaked), and
    # reads what the extend margin reads, within the noise of two 64-ray estimates.
    bar = planar_quad("bar", [[0.4, -2, 0.15], [0.4, 2, 0.15], [0.6, 2, 0.15], [0.6, -2, 0.15]], (0.0, 0.0, -1.0))
    floor, uv = grid_floor(2)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    scene = scene_with([floor, bar], 0.5)
    extend = bake_uv(scene, [mesh], (50, 50), 64, 0.5, margin=3, margin_type="EXTEND", seed=1)
    adjacent = bake_uv(scene, [mesh], (50, 50), 64, 0.5, margin=3, margin_type="ADJACENT_FACES", seed=2)
    assert (adjacent.kind[extend.kind > 0] > 0).all()
    both = (extend.kind == 2) & (adjacent.kind == 2)
    assert both.sum() > 400
    d, z = compare(extend.ao, both.astype(np.uint8), adjacent.ao, both, 64)
    assert abs(z.mean()) < 4.5 / np.sqrt(z.size) and np.mean(np.abs(z) > 4.5) < 5e-3


def test_shared_edges_through_texel_centres_are_not_overlaps():
    # 8 x 8 quads over 0.1..0.9 of a 40-texel image: every quad diagonal runs through
    # texel centres; each centre must belong to exactly one triangle.
    floor, uv = grid_floor(8)
    mesh = bake_mesh("floor", floor, np.eye(4), (uv - 0.1) / 0.8 * (32 / 40) + 4 / 40)
    result = bake_uv(scene_with([floor], 1.0), [mesh], (40, 40), 1, 1.0, margin=0)
    assert result.report["overlapping_texels"] == 0


def test_uv_problems_are_refused_with_a_clear_message():
    floor, uv = grid_floor(1)
    scene = scene_with([floor], 1.0)
    with pytest.raises(BakeError, match="no UV map"):
        bake_uv(scene, [bake_mesh("floor", floor, np.eye(4), None)], (16, 16), 1, 1.0)
    with pytest.raises(BakeError, match="no area"):
        bake_uv(scene, [bake_mesh("floor", floor, np.eye(4), np.zeros_like(uv))], (16, 16), 1, 1.0)
    with pytest.raises(BakeError, match="covers no texel"):
        bake_uv(scene, [bake_mesh("floor", floor, np.eye(4), uv + 2.0)], (16, 16), 1, 1.0)
    folded = uv.copy()
    folded[3] = folded[1]  # the second triangle (corners 0, 2, 3) folded onto the first (0, 1, 2)
    bad = bake_mesh("floor", floor, np.eye(4), folded)
    with pytest.raises(BakeError, match="overlapping UVs"):
        bake_uv(scene, [bad], (16, 16), 1, 1.0)
    assert bake_uv(scene, [bad], (16, 16), 1, 1.0, allow_overlap=True).report["overlapping_texels"] > 0
    with pytest.raises(BakeError, match="NaN"):
        bake_mesh("floor", floor, np.eye(4), np.full_like(uv, np.nan))
    good = bake_mesh("floor", floor, np.eye(4), uv)
    with pytest.raises(BakeError, match="footprint"):
        bake_uv(scene, [good], (16, 16), 1, 1.0, footprint=1.5)


def test_vertex_values_average_the_neighbourhood_instead_of_point_sampling():
    # A 2 x 2-quad floor (vertices 1 apart) under a 0.2-wide bar at x = 0.5, between
    # vertex columns: the vertex at x = 0 or 1 sees little of it, the faces between
    # are darkened. The vertex value must be the hat-weighted mean of the AO field,
    # which a fine UV bake of the same floor measures independently.
    floor, uv = grid_floor(2)
    bar = planar_quad("bar", [[0.4, -2, 0.15], [0.4, 2, 0.15], [0.6, 2, 0.15], [0.6, -2, 0.15]], (0.0, 0.0, -1.0))
    scene = scene_with([floor, bar], 0.5)
    mesh = bake_mesh("floor", floor, np.eye(4), uv)
    vertex = bake_vertices(scene, mesh, 2048, 0.5, points=64, seed=3)
    image = bake_uv(scene, [mesh], (160, 160), 64, 0.5, margin=0)
    # Hat function of vertex (x0, y0): (1 - |x - x0|)(1 - |y - y0|) on the unit grid
    # (bilinear on quads; the triangles' hat differs, so compare on its exact weights).
    t = (np.arange(160) + 0.5) / 160
    x = ((t - 0.1) / 0.8) * 2 - 1
    X, Y = np.meshgrid(x, x)
    inside = (image.kind == 1) & (np.abs(X) <= 1) & (np.abs(Y) <= 1)
    verts = floor.vertex_positions
    for v in (4, 5, 3):  # centre (0, 0), (1, 0) and (-1, 0)
        x0, y0 = verts[v, :2]
        # The triangulated hat: the barycentric weight of v in the triangle holding (X, Y).
        hat = np.clip(1 - np.maximum.reduce([np.abs(X - x0), np.abs(Y - y0), np.abs((X - x0) - (Y - y0))]), 0, None)
        weights = hat * inside
        expected = (image.ao * weights).sum() / weights.sum()
        assert abs(vertex.values[v] - expected) < 0.03, (v, vertex.values[v], expected)
    # and the middle vertex is clearly darker than its own point value would be
    centre_point = image.ao[80, 80]
    assert vertex.values[4] < centre_point - 0.03


def test_corner_values_keep_sharp_creases_apart():
    # Two faces meeting at a right angle with split normals: per-corner values of
    # the shared vertices differ between the faces (the floor sees the wall, the wall
    # sees the floor, both equally: symmetric), per-vertex values mix them.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1]], float)
    corners = np.array([0, 1, 2, 3, 0, 3, 5, 4])
    normals = np.array([[0, 0, 1]] * 4 + [[1, 0, 0]] * 4, float)
    tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    mesh = build_mesh("fold", v, corners, normals, tris)
    bm = bake_mesh("fold", mesh, np.eye(4), None)
    scene = scene_with([mesh], 1.0)
    corner = bake_vertices(scene, bm, 2048, 1.0, domain="CORNER", points=64)
    assert corner.values.shape == (8,)
    # Noise of the difference: mostly where the 64 points fall (AO runs from 0.5 at the
    # crease upwards); its standard deviation over 20 seeds was 0.018, so 5 of them.
    assert np.allclose(corner.values[[0, 3]], corner.values[[4, 5]], atol=0.09)
    point = bake_vertices(scene, bm, 512, 1.0, domain="POINT", points=16)
    assert point.values.shape == (6,)
    assert np.all((point.values > 0) & (point.values < 1))


# -- against Cycles (bpy) ----------------------------------------------------------------------------


def cycles_cached(builder, name, size, samples, margin=0, margin_type="EXTEND", **kwargs):
    import bpy

    from gi_layers.blender import bake

    CACHE.mkdir(parents=True, exist_ok=True)
    tag = "_".join(f"{k}{v}" for k, v in sorted(kwargs.items())).replace(" ", "")
    path = CACHE / f"{builder.__name__}{tag}_{name}_{size}_{samples}_{margin}{margin_type}_{bpy.app.version_string}.npz"
    if path.exists():
        data = np.load(path)
        return data["ao"], data["mask"]
    ao, mask, _ = bake.cycles_bake(name, (size, size), samples, margin, margin_type)
    np.savez_compressed(path, ao=ao, mask=mask)
    return ao, mask


def noise_variance(ours, theirs, samples):
    """Variance of the difference of two independent n-ray estimates, bounded from above
    by the binomial 2 p (1 - p) / n (p kept off 0 and 1, where a few rays decide)."""
    p = np.clip(0.5 * (ours + theirs), 0.02, 0.98)
    return 2 * p * (1 - p) / samples


def compare(ours, kind, theirs, mask, samples):
    both = (kind == 1) & mask
    d = (ours - theirs)[both]
    z = d / np.sqrt(noise_variance(ours, theirs, samples)[both])
    return d, z


CASES = {
    "scan": ("scan", {}),
    "lowpoly": ("lowpoly", {}),
    "occluders": ("occluders", {}),
    "mirrored": ("lowpoly", {"scale": (-1.0, 1.0, 1.0)}),
    "small_islands": ("small_islands", {}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_uv_bake_matches_cycles(case):
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    builder_name, kwargs = CASES[case]
    builder = getattr(bake_scenes, builder_name)
    size, samples = 64, 256
    scene, name = builder(**kwargs)
    theirs, mask = cycles_cached(builder, name, size, samples, **kwargs)
    scene, name = builder(**kwargs)
    result, _ = bake.bake_uv([name], (size, size), samples, margin=0, seed=1)
    kind = result.kind
    # Same texels (Blender's conservative rule), allowing a hair of float rounding.
    assert np.count_nonzero((kind > 0) != mask) <= max(2, 0.002 * mask.sum())
    both = (kind == 1) & mask
    # Outliers sit where AO jumps inside a texel (an object crossing the ground, a
    # contact edge) and on the border texels of islands a few texels wide, where
    # which point of the face Cycles samples for a texel whose centre lies outside it
    # is reproduced only approximately (see bake/locate.frag).
    # Blender 4.5 (to 5.1) spreads a texel's samples over half a texel (RASTER_RULES); with a
    # whole-texel footprint 1.5% of the scan's texels were beyond 4.5 sigma of its bake.
    limit = 0.05 if case == "small_islands" else 0.005
    # The variance is the binomial bound, 5 to 16 times both stratified samplers' here:
    # the mean of z^2 stays below 1 for a correct bake, except on islands a few texels
    # wide, where the approximate border texels are a large share of all.
    agreement = ztest.assert_agrees(case, (result.ao - theirs)[both], noise_variance(result.ao, theirs, samples)[both],
                                    bias_se=4.5, mean_z2_max=None if case == "small_islands" else 1.0,
                                    outlier_share=limit)
    # Over more than ~1500 texels the corrected threshold lies above 4.5: the share
    # beyond 4.5 is held to the same limit.
    assert agreement.beyond(4.5) <= limit, agreement


def test_margins_fill_like_cycles():
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    for margin_type, tolerance in (("EXTEND", 0.03), ("ADJACENT_FACES", 0.05)):
        scene, name = bake_scenes.occluders()
        theirs, mask = cycles_cached(bake_scenes.occluders, name, 64, 64, 4, margin_type)
        scene, name = bake_scenes.occluders()
        result, _ = bake.bake_uv([name], (64, 64), 64, margin=4, margin_type=margin_type)
        assert np.count_nonzero((result.kind > 0) != mask) < 0.03 * mask.sum()
        margin = (result.kind == 2) & mask
        assert margin.sum() > 300
        assert np.abs(result.ao - theirs)[margin].mean() < tolerance


def test_a_world_offset_of_1e5_bakes_as_at_the_origin():
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    bake_scenes.occluders()
    near, _ = bake.bake_uv(["Cube"], (48, 48), 64, margin=2, seed=4)
    bake_scenes.occluders(offset=(1e5, -1e5, 0.0))
    far, _ = bake.bake_uv(["Cube"], (48, 48), 64, margin=2, seed=4)
    assert np.array_equal(near.kind, far.kind)
    # Same seeds, same rays up to float32 rounding of the frame: nearly identical.
    assert np.abs(near.ao - far.ao).mean() < 0.01


def test_blender_side_errors_are_clear():
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    bake_scenes.without_uv()
    with pytest.raises(BakeError, match="'Cube' has no UV map"):
        bake.bake_uv(["Cube"], (32, 32), 4)
    bake_scenes.overlapping_uv()
    with pytest.raises(BakeError, match="overlapping UVs"):
        bake.bake_uv(["Cube"], (32, 32), 4)
    with pytest.raises(BakeError, match="no object 'Nope'"):
        bake.bake_uv(["Nope"], (32, 32), 4)
    with pytest.raises(BakeError, match="no UV map 'Other'"):
        bake.bake_uv(["Ground"], (32, 32), 4, uv_map="Other")


def test_image_datablock_and_colour_attribute():
    import bpy

    from gi_layers.blender import bake

    from gilayers_dev import bake_scenes

    bake_scenes.occluders()
    result, image = bake.bake_uv(["Cube", "Ground"], (32, 32), 8, margin=1, image_name="AO atlas", allow_overlap=True)
    assert image.name == "AO atlas" and tuple(image.size) == (32, 32) and image.is_float
    pixels = np.empty(32 * 32 * 4, np.float32)
    image.pixels.foreach_get(pixels)
    assert np.allclose(pixels.reshape(32, 32, 4), result.rgba())
    vertex = bake.bake_vertices("Cube", 64, domain="CORNER")
    attr = bpy.data.objects["Cube"].data.color_attributes["AO"]
    assert attr.domain == "CORNER" and len(attr.data) == 24 == vertex.values.size
    colors = np.empty(24 * 4, np.float32)
    attr.data.foreach_get("color", colors)
    assert np.allclose(colors.reshape(-1, 4)[:, 0], vertex.values)
    # the cube's bottom corners (on the ground side) are darker than its top corners
    assert vertex.values.min() < vertex.values.max() - 0.1


def gilayers(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "gilayers.py"), *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_cli_bakes_images_and_vertices(tmp_path):
    import bpy

    from gilayers_dev import bake_scenes
    from gi_layers.core import output_files

    bake_scenes.occluders()
    blend = tmp_path / "occluders.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "{object}.png"
    run = gilayers("bake", "--blend", blend, "--object", "Cube", "--object", "Ground", "--size", 32, "--samples", 4,
                   "--margin", 2, "--out", out, "--bits", 16)
    assert run.returncode == 0, run.stderr
    for name in ("Cube", "Ground"):
        png = tmp_path / f"{name}.png"
        report = json.loads((tmp_path / f"{name}.json").read_text())
        assert report["objects"] == [name] and report["samples"] == 4
        oiio = output_files.openimageio()
        spec = oiio.ImageInput.open(str(png)).spec()
        assert (spec.width, spec.height, spec.nchannels, str(spec.format)) == (32, 32, 4, "uint16")
    run = gilayers("bake", "--blend", blend, "--object", "Cube", "--target", "vertex", "--samples", 8,
                   "--out", tmp_path / "baked.blend", "--report", tmp_path / "v.json")
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "v.json").read_text())["values"] == 8
    bad = gilayers("bake", "--blend", blend, "--object", "Cube", "--size", 32, "--out", tmp_path / "x.jpg")
    assert bad.returncode == 2 and "must end in" in bad.stderr
    bad = gilayers("bake", "--blend", blend, "--object", "Cube", "--size", 32, "--out", tmp_path / "x.png", "--bits", 32)
    assert bad.returncode == 2 and "8 or 16" in bad.stderr
    assert not (tmp_path / "x.png").exists()


# -- shared texels: UV islands touching within a texel, stacked layouts -------------------------------


def test_a_few_shared_texels_bake_from_the_last_object_and_more_than_the_limit_are_refused(monkeypatch):
    # An open floor (AO exactly 1) and a patch under a low ceiling (AO near 0), the
    # patch's UV square over k x k of the floor island's 32 x 32 texel centres (40^2
    # image): 3 x 3 = 0.88 % of the texels bakes, with a warning, each shared texel from
    # the object named last; 4 x 4 = 1.56 % is over the 1 % limit, refused unless allowed.
    floor, uv = grid_floor(2)
    patch_at = [[4.0, -1.0, 0.0], [6.0, -1.0, 0.0], [6.0, 1.0, 0.0], [4.0, 1.0, 0.0]]
    lid = planar_quad("lid", [[3.0, -2.0, 0.05], [3.0, 2.0, 0.05], [7.0, 2.0, 0.05], [7.0, -2.0, 0.05]], (0.0, 0.0, -1.0))
    patch = planar_quad("patch", patch_at, (0.0, 0.0, 1.0))
    scene = scene_with([floor, patch, lid], 1.0)
    floor_mesh = bake_mesh("floor", floor, np.eye(4), uv)

    def patch_mesh(k):
        square = np.array([[10.0, 10.0], [10.0 + k, 10.0], [10.0 + k, 10.0 + k], [10.0, 10.0 + k]]) / 40
        return bake_mesh("patch", patch, np.eye(4), square)

    texels = [(x, y) for y in range(10, 13) for x in range(10, 13)]
    result = bake_uv(scene, [floor_mesh, patch_mesh(3)], (40, 40), 8, 1.0, margin=0)
    shared = result.report["shared_texels"]
    assert (shared["count"], shared["covered_texels"], shared["listed"]) == (9, 1024, 9)
    assert [(x, y) for x, y, _, _ in shared["texels"]] == texels
    assert {name for _, _, name, _ in shared["texels"]} == {"patch"} and shared["columns"][3] == "triangle"
    assert len(result.warnings) == 1 and result.warnings[0].startswith("9 of 1,024 baked texels (0.88%)")
    assert result.report["warnings"] == result.warnings
    ys, xs = np.array(texels).T[::-1]
    assert np.all(result.ao[ys, xs] < 0.5)  # the patch's AO under the lid
    floor_only = (result.kind == 1).copy()
    floor_only[ys, xs] = False
    assert np.all(result.ao[floor_only] == 1.0)
    # Named the other way round, the floor is last: its texels are open again.
    swapped = bake_uv(scene, [patch_mesh(3), floor_mesh], (40, 40), 8, 1.0, margin=0)
    assert np.all(swapped.ao[ys, xs] == 1.0)
    assert {name for _, _, name, _ in swapped.report["shared_texels"]["texels"]} == {"floor"}
    with pytest.raises(BakeError) as refused:
        bake_uv(scene, [floor_mesh, patch_mesh(4)], (40, 40), 8, 1.0, margin=0)
    message = str(refused.value)
    assert "\n" not in message
    for part in ("16 of 1,024 baked texels (1.56%)", "over the 1%", "--allow-overlap", "allow_overlap=True"):
        assert part in message, message
    allowed = bake_uv(scene, [floor_mesh, patch_mesh(4)], (40, 40), 8, 1.0, margin=0, allow_overlap=True)
    assert allowed.report["shared_texels"]["count"] == 16 and allowed.warnings[0].startswith("16 of 1,024")
    # A report lists at most SHARED_TEXELS_LISTED of them (the count stays whole).
    monkeypatch.setattr(coverage, "SHARED_TEXELS_LISTED", 5)
    capped = bake_uv(scene, [floor_mesh, patch_mesh(3)], (40, 40), 1, 1.0, margin=0)
    assert capped.report["shared_texels"]["count"] == 9 and len(capped.report["shared_texels"]["texels"]) == 5
    assert capped.report["shared_texels"]["listed"] == 5


def uv_triangles(name, size):
    """The object's UV triangles in texel units (T, 3, 2) and the face of each, read from
    its mesh (Blender's loop triangles), independently of the bake's extraction."""
    import bpy

    mesh = bpy.data.objects[name].data
    mesh.calc_loop_triangles()
    loops = np.empty(len(mesh.loop_triangles) * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", loops)
    faces = np.empty(len(mesh.loop_triangles), np.int32)
    mesh.loop_triangles.foreach_get("polygon_index", faces)
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers.active.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2).astype(np.float64)[loops.reshape(-1, 3)] * size, faces


def centre_owners(triangles, faces, size, rounding=1e-4):
    """Every (texel, triangle) whose UV triangle holds the texel's centre, in float64:
    arrays of texel key (y * size + x), face, and whether the centre lies within
    ``rounding`` texels of one of its edges (where float32 rounding decides)."""
    lo = np.clip(np.ceil(triangles.min(axis=1) - 0.5), 0, size).astype(np.int64)
    hi = np.clip(np.floor(triangles.max(axis=1) - 0.5), -1, size - 1).astype(np.int64)
    n = np.clip(hi - lo + 1, 0, None)
    count = n[:, 0] * n[:, 1]
    t = np.repeat(np.arange(triangles.shape[0]), count)
    k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    x, y = lo[t, 0] + k % n[t, 0], lo[t, 1] + k // n[t, 0]
    p, v = np.stack([x, y], axis=1) + 0.5, triangles[t]

    def cross(a, b):
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

    area = cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    distance = np.stack([np.sign(area) * cross(v[:, (i + 1) % 3] - v[:, i], p - v[:, i])
                         / np.maximum(np.linalg.norm(v[:, (i + 1) % 3] - v[:, i], axis=1), 1e-300) for i in range(3)], 1)
    inside = (area != 0) & (distance > rounding).all(axis=1)
    edge = (area != 0) & (distance >= -rounding).all(axis=1) & ~inside
    keep = inside | edge
    return (y * size + x)[keep], faces[t[keep]], edge[keep]


def assert_shared_texels_follow_the_rule(shared, name, size):
    """The report's shared texels are exactly the texel centres two or more of the
    object's UV triangles hold, and each was baked from the highest-numbered face
    holding it; centres within rounding of an edge are left out of both checks."""
    key, face, edge = centre_owners(*uv_triangles(name, size), size)
    unsure = set(key[edge].tolist())
    holders = np.bincount(key[~edge], minlength=size * size)
    last = np.full(size * size, -1)
    np.maximum.at(last, key[~edge], face[~edge])
    expected = set(np.flatnonzero(holders >= 2).tolist()) - unsure
    listed = {y * size + x: f for x, y, obj, f in shared["texels"]}
    assert shared["listed"] == shared["count"] == len(listed) and shared["columns"][3] == "face"
    assert {obj for _, _, obj, _ in shared["texels"]} == {name}
    assert len(expected) > 0.9 * len(listed)
    assert set(listed) - unsure == expected
    wrong = [k for k in expected if listed[k] != last[k]]
    assert not wrong, f"{len(wrong)} shared texels not baked from the last face, e.g. {wrong[:5]}"


def test_a_smart_uv_layout_bakes_with_a_warning_and_matches_cycles():
    # Smart UV Project at its defaults packs islands edge to edge; where two touch within
    # a texel its centre lies in faces of both (a Smart-UV scan of the Stanford bunny:
    # 34 of 71,811 texels at 512^2). Those texels bake, each from the last face, as
    # Cycles' bake does, with a warning; the whole bake, and the shared texels alone,
    # agree with Cycles' within the noise.
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    size, samples = 512, 16
    scene, name = bake_scenes.smart_uv()
    theirs, mask = cycles_cached(bake_scenes.smart_uv, name, size, samples)
    scene, name = bake_scenes.smart_uv()
    result, _ = bake.bake_uv([name], (size, size), samples, margin=0, seed=1)
    shared = result.report["shared_texels"]
    assert shared["count"] > 20 and shared["share"] <= SHARED_TEXELS_LIMIT
    assert len(result.warnings) == 1 and result.warnings[0].startswith(f"{shared['count']:,} of {shared['covered_texels']:,}")
    assert_shared_texels_follow_the_rule(shared, name, size)
    kind = result.kind
    assert np.count_nonzero((kind > 0) != mask) <= max(2, 0.002 * mask.sum())
    d, z = compare(result.ao, kind, theirs, mask, samples)
    assert d.size > 100_000
    assert abs(z.mean()) < 4.5 / np.sqrt(z.size), f"bias {d.mean():.5f}"
    assert np.mean(np.abs(z) > 4.5) < 0.005
    # The shared texels alone: the mean of z^2 stays within 4 standard errors of the 1
    # the binomial variance bound gives at most (baked from the first face instead,
    # they gave 1.44 against Cycles here; from the last, 0.39).
    on_shared = np.zeros_like(kind)
    for x, y, _, _ in shared["texels"]:
        on_shared[y, x] = kind[y, x]
    d, z = compare(result.ao, on_shared, theirs, mask, samples)
    assert d.size > 0.9 * shared["count"]
    assert np.mean(z ** 2) < 1 + 4 * np.sqrt(2 / z.size), f"mean z^2 {np.mean(z ** 2):.2f} over {z.size} shared texels"


def test_stacked_uvs_are_refused_over_the_limit_and_baked_from_the_last_face_when_allowed():
    # Half a Suzanne unwrapped, mirrored onto the same UVs: every texel is shared.
    from gi_layers.blender import bake
    from gilayers_dev import bake_scenes

    scene, name = bake_scenes.smart_uv(levels=1, mirrored=True)
    with pytest.raises(BakeError) as refused:
        bake.bake_uv([name], (128, 128), 1, margin=0)
    message = str(refused.value)
    for part in ("(100.00%)", "over the 1%", "stacked or mirrored", "--allow-overlap", "allow_overlap=True",
                 "Allow Overlap"):
        assert part in message, message
    result, _ = bake.bake_uv([name], (128, 128), 1, margin=0, allow_overlap=True)
    shared = result.report["shared_texels"]
    assert shared["share"] > 0.95 and "stacked or mirrored" in result.warnings[0]
    assert_shared_texels_follow_the_rule(shared, name, 128)


def test_the_bake_operator_warns_of_shared_texels_and_refuses_stacked_uvs(capfd):
    import re

    import bpy

    import gi_layers
    from gilayers_dev import bake_scenes

    def bake_selected(name, size, allow_overlap=False):
        for ob in bpy.context.view_layer.objects:
            ob.select_set(ob.name == name)
        bpy.context.view_layer.objects.active = bpy.data.objects[name]
        settings = bpy.context.scene.gi_layers_bake
        settings.size, settings.samples, settings.margin, settings.allow_overlap = size, 1, 0, allow_overlap
        return bpy.ops.gi_layers.bake_ao()

    gi_layers.register()
    try:
        bake_scenes.smart_uv(levels=2)
        capfd.readouterr()
        assert bake_selected("Suzanne", 512) == {"FINISHED"}
        out = capfd.readouterr().out
        assert re.search(r"Warning: [\d,]+ of [\d,]+ baked texels \(0\.\d\d%\) are covered by more than one face", out), out
        assert "Suzanne_AO" in bpy.data.images
        bake_scenes.smart_uv(levels=1, mirrored=True)
        with pytest.raises(RuntimeError, match=r"over the 1%.*Allow Overlap"):
            bake_selected("Suzanne", 128)
        capfd.readouterr()
        assert bake_selected("Suzanne", 128, allow_overlap=True) == {"FINISHED"}
        assert "Warning: " in capfd.readouterr().out
    finally:
        gi_layers.unregister()


def test_cli_bakes_shared_texels_with_a_warning_and_refuses_stacked_uvs(tmp_path):
    import bpy

    from gilayers_dev import bake_scenes

    bake_scenes.smart_uv(levels=2)
    touching = tmp_path / "touching.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(touching))
    bake_scenes.smart_uv(levels=1, mirrored=True)
    stacked = tmp_path / "stacked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(stacked))
    run = gilayers("bake", "--blend", touching, "--object", "Suzanne", "--size", 512, "--samples", 1, "--margin", 0,
                   "--out", tmp_path / "touching.png")
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "touching.json").read_text())
    shared = report["shared_texels"]
    assert 0 < shared["count"] == len(shared["texels"]) and shared["share"] <= SHARED_TEXELS_LIMIT
    assert f"gilayers: warning: {shared['count']:,} of {shared['covered_texels']:,} baked texels" in run.stderr
    assert report["warnings"] and all(f >= 0 for _, _, _, f in shared["texels"])
    out = tmp_path / "stacked.png"
    bad = gilayers("bake", "--blend", stacked, "--object", "Suzanne", "--size", 128, "--samples", 1, "--out", out)
    assert bad.returncode == 2 and not out.exists()
    assert bad.stderr.startswith("gilayers: error: overlapping UVs:") and bad.stderr.count("\n") == 1, bad.stderr
    assert "(100.00%)" in bad.stderr and "--allow-overlap" in bad.stderr
    run = gilayers("bake", "--blend", stacked, "--object", "Suzanne", "--size", 128, "--samples", 1, "--out", out,
                   "--allow-overlap")
    assert run.returncode == 0 and out.exists() and "gilayers: warning:" in run.stderr, run.stderr
