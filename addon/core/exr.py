"""Multilayer EXR in and out, through OpenImageIO, written atomically.

Channel names follow Blender's multilayer convention ``ViewLayer.Pass.Channel``, so an
Image node in the compositor shows one socket per pass. Callers write into
temporary paths from ``atomic_paths`` which are renamed into place only when every
file of the set is complete: a failed or interrupted write leaves the previous files
(or none), never half of one.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Iterable

import numpy as np

from . import openexr
from .errors import GILayersError, OutputError


def _openimageio():
    """OpenImageIO from the environment, or the copy bundled inside Blender.

    Blender ships OIIO's Python module outside ``sys.path``; when running inside
    Blender (``bpy`` already imported) that copy is used rather than failing. Where
    there is none, ``_openimageio_or_none`` lets EXRs go through ``openexr`` instead.
    """
    try:
        import OpenImageIO
        return OpenImageIO
    except ImportError:
        pass
    bpy = sys.modules.get("bpy")
    if bpy is not None:
        root = Path(bpy.utils.resource_path("LOCAL")) / "python" / "lib"
        version = f"python{sys.version_info.major}.{sys.version_info.minor}"
        for site in (root / version / "site-packages", root / "site-packages"):
            if (site / "OpenImageIO").exists():
                sys.path.append(str(site))
                import OpenImageIO
                return OpenImageIO
    raise GILayersError("OpenImageIO is not importable; run scripts/setup (pip package 'OpenImageIO')")


def _openimageio_or_none():
    """OpenImageIO where it can be had, else None (the EXR functions then use ``openexr``)."""
    try:
        return _openimageio()
    except (GILayersError, ImportError):  # ImportError: a copy that is there but broken
        return None


def check_output_path(path: str | os.PathLike, suffixes: Iterable[str] = (".exr",)) -> Path:
    """Fail before any work if ``path`` cannot be written."""
    path = Path(path)
    suffixes = tuple(suffixes)
    if path.suffix.lower() not in suffixes:
        raise OutputError(f"output {path} must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise OutputError(f"output {path} is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"output folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {parent} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"output {path} exists and is not writable")
    return path


def _default_file_mode() -> int:
    """0666 less the process umask: the mode ``open()`` would have given the file."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike):
    """Yield temporary paths beside ``paths``; rename them all into place on success.

    Files that belong together (an EXR, its report, its preview) appear together or
    not at all: any exception while writing removes every temporary file.
    """
    temporaries = []
    try:
        for path in map(Path, paths):
            # The real suffix stays last: OpenImageIO picks the format from it.
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.partial-", suffix=path.suffix, dir=path.parent)
            os.close(fd)
            temporaries.append(Path(tmp))
        yield temporaries
        mode = _default_file_mode()
        for tmp, path in zip(temporaries, paths):
            os.chmod(tmp, mode)  # mkstemp makes 0600 files; results get the usual mode
            os.replace(tmp, path)
    except BaseException:
        for tmp in temporaries:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """``atomic_paths`` for one file."""
    with atomic_paths(path) as (tmp,):
        yield tmp


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write ``data`` as indented JSON to ``path`` (not atomic: see ``atomic_paths``)."""
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


def write_multilayer(path: str | os.PathLike, channels: dict[str, np.ndarray], metadata: dict | None = None) -> None:
    """Write float32 channels ``{'ViewLayer.Pass.Channel': (H, W) array}`` to ``path``.

    All channels must share one size; row 0 is the top of the image. Not atomic by
    itself: write into a path from ``atomic_paths``. Without OpenImageIO the same file
    (ZIP-compressed float channels, ``gilayers:`` string attributes) comes from
    ``openexr``.
    """
    if not channels:
        raise OutputError("nothing to write: no channels")
    names = list(channels)
    planes = [np.asarray(channels[n], dtype=np.float32) for n in names]
    h, w = planes[0].shape
    if any(p.shape != (h, w) for p in planes):
        raise OutputError("all channels of one EXR must have the same size")
    oiio = _openimageio_or_none()
    if oiio is None:
        openexr.write(path, dict(zip(names, planes)), {f"gilayers:{k}": v for k, v in (metadata or {}).items()})
        return
    pixels = np.ascontiguousarray(np.stack(planes, axis=-1))
    spec = oiio.ImageSpec(w, h, len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    spec.attribute("compression", "zip")
    for key, value in (metadata or {}).items():
        spec.attribute(f"gilayers:{key}", str(value))
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise OutputError(f"cannot write {path}: {oiio.geterror()}")
    ok = out.write_image(pixels)
    error = out.geterror()
    out.close()
    if not ok:
        raise OutputError(f"cannot write {path}: {error}")


def layer_channels(layers: dict[str, np.ndarray], specs, view_layer: str) -> dict[str, np.ndarray]:
    """Name each layer's channels the Blender way, in the specs' order."""
    channels = {}
    for spec in specs:
        data = layers[spec.name]
        for i, suffix in enumerate(spec.channels):
            channels[f"{view_layer}.{spec.exr_pass}.{suffix}"] = data[..., i]
    return channels


def read_channels(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every channel of every part of an EXR, by name, as (H, W) float32 (row 0 on top).

    Blender 5 writes one part per pass; older versions one part with all channels.
    """
    if not Path(path).is_file():
        raise GILayersError(f"{path} does not exist")
    oiio = _openimageio_or_none()
    if oiio is None:
        return {name: data for part in openexr.read(path) for name, data in part["channels"].items()}
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise GILayersError(f"cannot read {path}: {oiio.geterror()}")
    channels = {}
    try:
        part = 0
        while inp.seek_subimage(part, 0):
            spec = inp.spec()
            pixels = inp.read_image(part, 0, 0, spec.nchannels, "float")
            pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
            for i, name in enumerate(spec.channelnames):
                channels[name] = pixels[..., i].copy()
            part += 1
    finally:
        inp.close()
    return channels


def _srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1), decoded."""
    return np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _colour_channels(names: list[str]) -> list[int]:
    """Indices of R, G, B (and A) in a channel list: plain ``R G B A``, else the first
    ``<layer>.<pass>.R/G/B`` group, ``Combined`` first (a Blender multilayer render)."""
    groups: dict[str, dict[str, int]] = {}
    for i, name in enumerate(names):
        prefix, _, suffix = name.rpartition(".")
        groups.setdefault(prefix, {})[suffix.upper()] = i
    candidates = sorted((p for p, g in groups.items() if {"R", "G", "B"} <= set(g)),
                        key=lambda p: (p != "", not p.endswith("Combined")))
    if candidates:
        group = groups[candidates[0]]
        return [group[c] for c in ("R", "G", "B", "A") if c in group]
    if len(names) in (3, 4):
        return list(range(len(names)))
    raise GILayersError(f"no R, G, B channels among {', '.join(names)}")


def read_image(path: str | os.PathLike) -> np.ndarray:
    """An image file (EXR, PNG, anything OpenImageIO reads) as (H, W, C) float32, row 0
    at the top: linear colour with associated (premultiplied) alpha, as Blender renders
    and EXR stores it.

    Float files are taken as they are. 8- and 16-bit files (PNG) hold sRGB-encoded,
    straight-alpha colour: decoded with the sRGB curve, then premultiplied, unless the
    file says it is linear. Of a multichannel EXR, the R, G, B(, A) channels are read
    (a Blender multilayer render: its Combined pass). Without OpenImageIO only EXRs
    can be read (through ``openexr``), from their first part as OIIO does.
    """
    path = Path(path)
    if not path.is_file():
        raise GILayersError(f"image {path} does not exist")
    oiio = _openimageio_or_none()
    if oiio is None:
        if path.suffix.lower() != ".exr":
            raise GILayersError(f"image {path}: this Blender has no OpenImageIO, so only EXR images can be "
                                "read; save the image as OpenEXR")
        channels = openexr.read(path)[0]["channels"]
        try:
            picked = _colour_channels(list(channels))
        except GILayersError as exc:
            raise GILayersError(f"image {path}: {exc}") from None
        return np.ascontiguousarray(np.stack([list(channels.values())[i] for i in picked], axis=-1))
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # decode sRGB before premultiplying
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise GILayersError(f"cannot read image {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise GILayersError(f"cannot read image {path}: {inp.geterror()}")
        names = list(spec.channelnames)
        colour_space = str(spec.getattribute("oiio:ColorSpace") or "").lower()
        integer = spec.format.basetype not in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        straight = bool(spec.getattribute("oiio:UnassociatedAlpha"))
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    try:
        picked = _colour_channels(names)
    except GILayersError as exc:
        raise GILayersError(f"image {path}: {exc}") from None
    image = np.ascontiguousarray(pixels[..., picked])
    if integer and "lin" not in colour_space:
        image[..., :3] = _srgb_to_linear(np.clip(image[..., :3], 0.0, 1.0))
    if image.shape[2] == 4 and straight:
        image[..., :3] *= image[..., 3:]
    return image
