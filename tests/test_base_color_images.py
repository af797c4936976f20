"""Base colour from an image through a UV map, as Cycles samples it, at every path vertex.

The expected colours are computed here from Cycles' image lookup written out
independently of the shader (kernel/device/cpu/image.h: Linear blends the four texels
around (u w - 1/2, v h - 1/2), Closest takes texel floor(u w, v h); Repeat wraps, Extend
clamps, Clip reads 0 outside, Mirror reflects with the edge texel repeated at each fold;
an 8-bit sRGB image is filtered encoded and decoded after).
"""

import numpy as np
import pytest

from gi_layers.core.errors import SceneError
from gi_layers.core.render import render_layers
from gi_layers.core.raytrace import box_filter, shading
from gi_layers.core.scene import BaseColorImage, InstanceShading, LightPaths, build_mesh
from synthetic import aligned_box, scale, scene_of, translation

WIDTH, HEIGHT, HALF = 40, 30, 1.0  # an orthographic view 2 x 1.5 across, onto a quad filling it


def srgb_decode(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def cycles_lookup(pixels, uv, interpolation, extension, srgb):
    """(N, 3) colours of (H, W, 3) ``pixels`` (row 0 at v = 0) at (N, 2) ``uv``."""
    h, w, _ = pixels.shape

    def texel(i, j):
        if extension == "REPEAT":
            i, j = i % w, j % h
        elif extension == "EXTEND":
            i, j = np.clip(i, 0, w - 1), np.clip(j, 0, h - 1)
        elif extension == "MIRROR":  # period 2n: 0 .. n - 1, then n - 1 .. 0
            i, j = np.minimum(i % (2 * w), 2 * w - 1 - i % (2 * w)), np.minimum(j % (2 * h), 2 * h - 1 - j % (2 * h))
        inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        return np.where(inside[:, None], pixels[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)], 0.0)

    if interpolation == "Closest":
        c = texel(np.floor(uv[:, 0] * w).astype(int), np.floor(uv[:, 1] * h).astype(int))
    else:
        x, y = uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5
        i, j = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = (x - i)[:, None], (y - j)[:, None]
        c = ((1 - fy) * ((1 - fx) * texel(i, j) + fx * texel(i + 1, j))
             + fy * ((1 - fx) * texel(i, j + 1) + fx * texel(i + 1, j + 1)))
    return srgb_decode(c) if srgb else c


UV_LOW, UV_HIGH = np.array([-0.6, -0.3]), np.array([1.7, 1.4])  # beyond [0, 1]: the extension matters


def textured_quad(image: BaseColorImage, weight=1.0):
    """A quad at z = -2 filling an orthographic view, its corners' UVs spanning
    UV_LOW .. UV_HIGH linearly in x and y, coloured by ``image``."""
    corners = np.array([[-HALF, -0.75, 0], [HALF, -0.75, 0], [HALF, 0.75, 0], [-HALF, 0.75, 0]])
    uvs = UV_LOW + (corners[:, :2] - [-HALF, -0.75]) / [2 * HALF, 1.5] * (UV_HIGH - UV_LOW)
    mesh = build_mesh("quad", corners, np.arange(4), np.tile([0.0, 0.0, 1.0], (4, 1)),
                      np.array([[0, 1, 2], [0, 2, 3]]), corner_uvs=uvs)
    scene = scene_of([(mesh, translation(0, 0, -2))], resolution=(WIDTH, HEIGHT), projection="ORTHO",
                     ortho_scale=2 * HALF, clip_end=10.0)
    scene.images = [image]
    scene.instance_shading = InstanceShading(albedo=[[0.1, 0.2, 0.3]], emission=[[0, 0, 0]], glass_ior=[0],
                                             image=[0], image_weight=[weight])
    return scene


def pixel_uvs():
    """The UV each output pixel's centre sees (row 0 at the top of the image)."""
    x = (np.arange(WIDTH) + 0.5) / WIDTH
    y = 1.0 - (np.arange(HEIGHT) + 0.5) / HEIGHT
    gx, gy = np.meshgrid(x, y)
    return UV_LOW + np.stack([gx, gy], axis=-1).reshape(-1, 2) * (UV_HIGH - UV_LOW)


IMAGE_SIZE = (5, 7)  # (H, W) texels


def random_image(seed=1, size=IMAGE_SIZE):
    return np.random.default_rng(seed).uniform(0.0, 1.0, (*size, 3)).astype(np.float32)


# How far the shader's colour may be from the lookup at the exact UV: the tracer's
# float32 barycentrics are off by a few units in the last place (hit coordinates about 2
# from the camera, triangles about 2 across: say 4 ulp of 1), which moves the UV by that
# times the UV span across the quad, the texel coordinate by that times the texels per
# UV, the filtered (encoded) value by that times the largest step between neighbouring
# texels (1: the pixels are uniform in 0 .. 1), and the colour by that times the sRGB
# decoding's largest slope (at 1: 2.4 / 1.055). Closest and Clip jump by a whole texel
# at texel edges; no pixel centre of this view lies within this distance of one.
BARYCENTRIC_ERROR = 4 * np.finfo(np.float32).eps
ATOL = (BARYCENTRIC_ERROR * max(UV_HIGH - UV_LOW) * max(IMAGE_SIZE) * 1.0 * 2.4 / 1.055)


@pytest.mark.parametrize("interpolation, extension, srgb", [
    ("Linear", "REPEAT", True), ("Linear", "REPEAT", False), ("Closest", "REPEAT", True),
    ("Linear", "EXTEND", True), ("Linear", "CLIP", True), ("Closest", "CLIP", False),
    ("Linear", "MIRROR", True), ("Closest", "MIRROR", False)])
def test_the_diffuse_colour_is_the_image_as_cycles_samples_it_at_the_hits_uv(interpolation, extension, srgb):
    pixels = random_image()
    scene = textured_quad(BaseColorImage(pixels, srgb, interpolation, extension, "noise"), weight=0.75)
    colour = render_layers(scene, ["diffuse_color"], {"diffuse.samples": 1, "diffuse.denoise": "off"}
                           ).layers["diffuse_color"].reshape(-1, 3)
    expected = 0.75 * cycles_lookup(pixels.astype(np.float64), pixel_uvs(), interpolation, extension, srgb)
    np.testing.assert_allclose(colour, expected, atol=ATOL)


def test_without_images_the_shading_texture_is_the_instances_rows_alone():
    from gi_layers.core import gl
    from synthetic import quad

    scene = scene_of([(quad(), translation(0, 0, -2))])
    with gl.current():
        assert shading.ATLASES.get(scene).texture.size == (shading.ATLAS_WIDTH, 1)


def test_the_image_atlas_is_kept_while_the_images_are_the_same():
    from gi_layers.core import gl

    scene = textured_quad(BaseColorImage(random_image(), True, "Linear", "REPEAT", "noise"))
    with gl.current():
        first = shading.ATLASES.get(scene)
        scene.images = [BaseColorImage(random_image(), True, "Linear", "REPEAT", "noise")]  # equal, not the same
        assert shading.ATLASES.get(scene) is first
        scene.images = [BaseColorImage(random_image(), True, "Linear", "EXTEND", "noise")]
        assert shading.ATLASES.get(scene) is not first


def test_large_images_are_box_filtered_to_the_side_limit_in_linear_colour():
    big = np.full((10, 2 * box_filter.SIDE_LIMIT + 1, 3), 0.5, np.float32)
    pixels, srgb = shading.sampled_pixels(BaseColorImage(big, srgb=True))
    assert pixels.shape == (4, 1366, 3) and not srgb  # blocks of 3: ceil(4097 / 3), ceil(10 / 3)
    np.testing.assert_allclose(pixels, srgb_decode(0.5), rtol=1e-6)


def test_shelves_place_images_without_overlap():
    sizes = [(300, 20), (4000, 7), (100, 50), (3990, 3), (5, 5)]
    corners, height = shading.shelf_layout(sizes, 4096)
    boxes = [(x, y, x + w, y + h) for (x, y), (w, h) in zip(corners, sizes, strict=True)]
    assert all(b[2] <= 4096 and b[3] <= height for b in boxes)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]


def test_bounces_see_the_image_colour_of_the_surfaces_they_hit():
    """A closed room lit by emission alone with a uniform-coloured image on its walls:
    the geometric series of the image's (decoded) colour, not of the constant albedo."""
    room = aligned_box("room", (-2, -2, -2), (2, 2, 2))
    corners = room.corner_vertices.shape[0]
    uvs = np.random.default_rng(0).uniform(-3, 3, (corners, 2))  # anywhere: the image is uniform
    room = build_mesh("room", room.vertex_positions, room.corner_vertices, room.corner_normals,
                      room.triangles, corner_uvs=uvs)
    scene = scene_of([(room, translation())], resolution=(16, 12), lens_mm=20.0, clip_end=100.0)
    encoded = np.float32(0.7)
    scene.images = [BaseColorImage(np.full((3, 3, 3), encoded, np.float32), srgb=True)]
    scene.instance_shading = InstanceShading(albedo=[[0.9] * 3], emission=[[1.0] * 3], glass_ior=[0],
                                             image=[0], image_weight=[1.0])
    scene.light_paths = LightPaths(diffuse_bounces=2, clamp_indirect=0.0)
    out = render_layers(scene, ["diffuse_color", "diffuse_indirect"],
                        {"diffuse.samples": 64, "diffuse.denoise": "off"}).layers
    a = float(srgb_decode(encoded))
    np.testing.assert_allclose(out["diffuse_color"], a, rtol=1e-5)
    # Emission found by light samples and bounce rays, weighed against each other, and
    # Russian roulette are the noise: the image mean's standard error is the spread / sqrt(N).
    values = out["diffuse_indirect"].reshape(-1, 3)
    se = values.std(axis=0) / np.sqrt(values.shape[0]) + 1e-7
    assert np.all(np.abs(values.mean(axis=0) - (a + a * a)) <= 4 * se), (values.mean(axis=0), a + a * a, se)
    assert abs(0.9 + 0.81 - (a + a * a)) > 20 * se.max()  # the constant albedo would be told apart


def twin_quads(front_matrix, instancing):
    """The textured quad placed by ``front_matrix`` and again behind it (two instances of
    one mesh, so ``instancing`` "on" keeps it in object space); its diffuse colour and
    the report's count of instances traced in object space."""
    pixels = random_image(2)
    scene = textured_quad(BaseColorImage(pixels, True, "Linear", "REPEAT", "noise"))
    twin = scene_of([(scene.meshes[0], front_matrix), (scene.meshes[0], translation(0, 0, -5))],
                    resolution=(WIDTH, HEIGHT), projection="ORTHO", ortho_scale=2 * HALF, clip_end=10.0)
    twin.images = scene.images
    twin.instance_shading = InstanceShading(albedo=[[0.1] * 3] * 2, emission=[[0, 0, 0]] * 2, glass_ior=[0, 0],
                                            image=[0, 0])
    result = render_layers(twin, ["diffuse_color"], {"diffuse.samples": 1, "diffuse.denoise": "off",
                                                    "grid.instancing": instancing})
    return pixels, result.layers["diffuse_color"].reshape(-1, 3), result.report["scene"]["grid"]["instances"]


def test_an_instanced_mesh_reads_its_uvs_too():
    pixels, colour, instanced = twin_quads(translation(0, 0, -2), "on")
    assert instanced == 2
    expected = cycles_lookup(pixels.astype(np.float64), pixel_uvs(), "Linear", "REPEAT", True)
    np.testing.assert_allclose(colour, expected, atol=ATOL)


@pytest.mark.parametrize("instancing, instanced", [("on", 2), ("off", 0)])
def test_a_mirrored_copy_reads_its_uvs_mirrored(instancing, instanced):
    """Scaled by -1 in x, the quad's corner at x shows at -x: each pixel sees the UV of
    the pixel mirrored across the view's centre, flattened or instanced."""
    pixels, colour, count = twin_quads(translation(0, 0, -2) @ scale(-1, 1, 1), instancing)
    assert count == instanced
    uvs = pixel_uvs().reshape(HEIGHT, WIDTH, 2)[:, ::-1].reshape(-1, 2)
    expected = cycles_lookup(pixels.astype(np.float64), uvs, "Linear", "REPEAT", True)
    np.testing.assert_allclose(colour, expected, atol=ATOL)


def test_an_image_on_a_mesh_without_uvs_or_out_of_range_is_refused():
    scene = textured_quad(BaseColorImage(random_image()))
    mesh = scene.meshes[0]
    scene.meshes[0] = build_mesh("quad", mesh.vertex_positions, mesh.corner_vertices, mesh.corner_normals,
                                 mesh.triangles)
    with pytest.raises(SceneError, match="has no corner UVs"):
        render_layers(scene, ["diffuse_color"], {"diffuse.samples": 1})
    scene = textured_quad(BaseColorImage(random_image()))
    scene.instance_shading.image[:] = 1
    with pytest.raises(SceneError, match="refers to image 1, but the scene has 1"):
        render_layers(scene, ["diffuse_color"], {"diffuse.samples": 1})


@pytest.mark.parametrize("shape", [(4, 4, 4), (4, 4), (12,)])
def test_images_other_than_rgb_are_refused(shape):
    with pytest.raises(SceneError, match=r"not \(height, width, 3\) RGB"):
        BaseColorImage(np.zeros(shape, np.float32), name="odd")


def test_odd_corner_uvs_are_refused():
    mesh = textured_quad(BaseColorImage(random_image())).meshes[0]
    with pytest.raises(SceneError, match="corner UVs of shape"):
        build_mesh("quad", mesh.vertex_positions, mesh.corner_vertices, mesh.corner_normals, mesh.triangles,
                   np.zeros(7, np.float32))
    with pytest.raises(SceneError, match="corner UVs of shape"):
        build_mesh("quad", mesh.vertex_positions, mesh.corner_vertices, mesh.corner_normals, mesh.triangles,
                   np.zeros((4, 3), np.float32))
