"""The EXR fallback (gi_layers/core/openexr.py) writes what OpenImageIO and Blender read identically.

OpenImageIO is the reference on both sides: files the fallback writes are read back
through OIIO bit for bit, and files OIIO writes (single- and multi-part, as Blender
writes them) are read by the fallback bit for bit. Through ``output_files`` with OIIO made
unavailable, a GI Layers EXR loads in Blender as a multilayer image whose passes the
compositor passes on unchanged.
"""


import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from gi_layers.blender import scenes
from gi_layers.core import openexr, output_files, preview
from gi_layers.core.errors import GILayersError
from blender_compositor import composite_image_socket


def _channels(h, w, seed=0):
    rng = np.random.default_rng(seed)
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 1e-40, 65504.0, 1e10, -3.5], np.float32)
    return {
        "ViewLayer.Depth.Z": rng.random((h, w), dtype=np.float32) * 1e4,
        "ViewLayer.Normal.X": rng.standard_normal((h, w)).astype(np.float32),
        "ViewLayer.AO_GTAO.V": np.resize(special, (h, w)),
        "A_view_layer_with_a_long_name.BentNormal.Z": np.full((h, w), 0.5, np.float32),  # > 31 bytes
    }


def _oiio_read(path):
    """Every channel of every part, and the last part's attributes, through OIIO."""
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    channels, attributes, part = {}, {}, 0
    while inp.seek_subimage(part, 0):
        spec = inp.spec()
        pixels = np.asarray(inp.read_image(part, 0, 0, spec.nchannels, "float"), np.float32)
        pixels = pixels.reshape(spec.height, spec.width, spec.nchannels)
        channels.update({n: pixels[..., i].copy() for i, n in enumerate(spec.channelnames)})
        attributes = {a.name: a.value for a in spec.extra_attribs}
        part += 1
    inp.close()
    return channels, attributes


def _oiio_write(path, parts, compression="zip", pixel_type=oiio.FLOAT):
    """``parts``: ``[(part name, {channel: array})]``, one EXR part each, as Blender 5 writes."""
    specs = []
    for name, channels in parts:
        h, w = next(iter(channels.values())).shape
        spec = oiio.ImageSpec(w, h, len(channels), pixel_type)
        spec.channelnames = tuple(channels)
        spec.attribute("compression", compression)
        spec.attribute("oiio:subimagename", name)
        specs.append(spec)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), tuple(specs)), out.geterror()
    for i, (_, channels) in enumerate(parts):
        if i:
            assert out.open(str(path), specs[i], "AppendSubimage"), out.geterror()
        assert out.write_image(np.ascontiguousarray(np.stack(list(channels.values()), axis=-1)))
    out.close()


def _same(a, b):
    """Bit-identical float32 arrays (NaN included)."""
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


@pytest.mark.parametrize("pixel_type", ["float", "half"])
@pytest.mark.parametrize("compression", ["zip", "zips", "none"])
@pytest.mark.parametrize("size", [(1, 1), (17, 5), (64, 48)])  # stored raw; a partial last ZIP chunk; ZIP chunks
def test_files_the_fallback_writes_read_identically_through_openimageio(tmp_path, pixel_type, compression, size):
    channels = _channels(*size)
    path = tmp_path / "fallback.exr"
    openexr.write(path, channels, {"gilayers:scene": "Scène 1"}, pixel_type=pixel_type, compression=compression)
    back, attributes = _oiio_read(path)
    assert sorted(back) == sorted(channels)
    with np.errstate(over="ignore"):
        expected = {n: c.astype(np.float16).astype(np.float32) if pixel_type == "half" else c for n, c in channels.items()}
    if pixel_type == "float":
        assert all(_same(back[n], expected[n]) for n in channels)
    else:  # OIIO may canonicalise NaN payloads when widening half
        assert all(np.array_equal(back[n], expected[n], equal_nan=True) for n in channels)
    assert attributes["gilayers:scene"] == "Scène 1"
    assert attributes["compression"] == compression
    mine = openexr.read(path)
    assert len(mine) == 1 and all(np.array_equal(mine[0]["channels"][n], back[n], equal_nan=True) for n in channels)


@pytest.mark.parametrize("compression", ["zip", "zips", "none"])
def test_files_openimageio_writes_read_identically_through_the_fallback(tmp_path, compression):
    a, b = _channels(20, 9, seed=1), _channels(20, 9, seed=2)
    single, multi = tmp_path / "single.exr", tmp_path / "multi.exr"
    _oiio_write(single, [("ViewLayer", a)], compression)
    _oiio_write(multi, [("ViewLayer.Depth", {"ViewLayer.Depth.Z": a["ViewLayer.Depth.Z"]}),
                        ("ViewLayer.Normal", {"ViewLayer.Normal.X": b["ViewLayer.Normal.X"],
                                              "ViewLayer.Normal.Y": b["ViewLayer.Depth.Z"]})], compression)
    for path in (single, multi):
        reference, _ = _oiio_read(path)
        mine = {n: c for part in openexr.read(path) for n, c in part["channels"].items()}
        assert sorted(mine) == sorted(reference)
        assert all(_same(mine[n], reference[n]) for n in reference), path.name
    assert [p["name"] for p in openexr.read(multi)] == ["ViewLayer.Depth", "ViewLayer.Normal"]


def test_half_files_openimageio_writes_read_identically(tmp_path):
    path = tmp_path / "half.exr"
    channels = {"ViewLayer.Normal.X": np.linspace(-2, 2, 60, dtype=np.float32).reshape(6, 10)}
    _oiio_write(path, [("ViewLayer", channels)], "zip", oiio.HALF)
    reference, _ = _oiio_read(path)
    assert _same(openexr.read(path)[0]["channels"]["ViewLayer.Normal.X"], reference["ViewLayer.Normal.X"])


def test_what_the_fallback_cannot_read_is_refused_by_name(tmp_path):
    piz = tmp_path / "piz.exr"
    _oiio_write(piz, [("ViewLayer", _channels(4, 4))], "piz")
    with pytest.raises(GILayersError, match="PIZ compression is not supported without OpenImageIO"):
        openexr.read(piz)
    good = tmp_path / "good.exr"
    openexr.write(good, _channels(40, 8))
    truncated = tmp_path / "truncated.exr"
    truncated.write_bytes(good.read_bytes()[:-100])
    with pytest.raises(GILayersError, match="truncated|incomplete"):
        openexr.read(truncated)
    (tmp_path / "text.exr").write_text("not an image")
    with pytest.raises(GILayersError, match="not an OpenEXR file"):
        openexr.read(tmp_path / "text.exr")
    with pytest.raises(GILayersError, match="OpenEXR's own"):
        openexr.write(tmp_path / "x.exr", _channels(2, 2), {"compression": "none"})


@pytest.fixture
def no_openimageio(monkeypatch):
    """output_files as it runs in a Blender without OpenImageIO."""
    def missing():
        raise GILayersError("OpenImageIO is not importable")
    monkeypatch.setattr(output_files, "openimageio", missing)


def test_without_openimageio_the_output_files_are_multilayer_exrs_blender_reads(tmp_path, no_openimageio):
    h, w = 24, 32
    depth = np.linspace(0.5, 40, h * w, dtype=np.float32).reshape(h, w)
    normal = np.stack([*np.meshgrid(np.linspace(-1, 1, w), np.linspace(1, -1, h)), np.full((h, w), 0.25)], -1)
    channels = {"ViewLayer.Depth.Z": depth, **{f"ViewLayer.Normal.{c}": normal[..., i].astype(np.float32)
                                               for i, c in enumerate("XYZ")}}
    path = tmp_path / "layers.exr"
    with output_files.atomic_path(path) as tmp:
        output_files.write_multilayer(tmp, channels, {"scene": "Scene"})
    assert all(_same(output_files.read_channels(path)[n], c) for n, c in channels.items())
    reference, attributes = _oiio_read(path)
    assert all(_same(reference[n], c) for n, c in channels.items()) and attributes["gilayers:scene"] == "Scene"

    scene = scenes.empty_file()
    image = bpy.data.images.load(str(path))
    image.size[0]  # loading is lazy: the type is known once the file is read
    assert image.type == "MULTILAYER"
    node, written = composite_image_socket(scene, image, "Depth", tmp_path / "composited", (w, h))
    sockets = {s.name: s.type for s in node.outputs if s.enabled}
    assert sockets.get("Depth") == "VALUE" and sockets.get("Normal") == "VECTOR"
    through_blender = openexr.read(written)[0]["channels"]  # Blender's own file, read by the fallback
    assert _same(through_blender["R"], depth)


def test_without_openimageio_images_and_previews_still_work(tmp_path, no_openimageio):
    rgba = np.random.default_rng(3).random((5, 6, 4), dtype=np.float32)
    path = tmp_path / "colour.exr"
    output_files.write_multilayer(path, {c: rgba[..., i] for i, c in enumerate("RGBA")})
    assert _same(output_files.read_image(path), rgba)
    png = tmp_path / "preview.png"
    rgb = np.random.default_rng(4).random((7, 9, 3))
    preview.write_png(png, rgb)
    inp = oiio.ImageInput.open(str(png))
    pixels = np.asarray(inp.read_image(0, 0, 0, 3, "uint8")).reshape(7, 9, 3)
    inp.close()
    np.testing.assert_array_equal(pixels, (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8))
    with pytest.raises(GILayersError, match="only EXR images can be read"):
        output_files.read_image(png)
