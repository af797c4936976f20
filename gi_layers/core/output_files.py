"""The files a render or a bake writes, and reading them back: multilayer EXRs, images
and JSON reports, never half-written.

A render's EXR, its preview and its report belong together, and whoever reads them
(a compositor, a script, the next run) must never find a half-written file or files
of two runs side by side. Callers therefore write into temporary paths from
``atomic_paths``, which are renamed into place only when every file of the set is
complete, the set's JSON report last: a report stands only beside the files written
with it, and a failed or interrupted write leaves the previous set (or none), never a
mix of two.

EXR channels are named as Blender's multilayer files name them,
``ViewLayer.Pass.Channel``, so an Image node in the compositor shows one socket per
pass. They go through OpenImageIO (``openimageio``), or ``openexr`` in a Blender that
has none.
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
from .scene import srgb_to_linear


def openimageio():
    """OpenImageIO from the environment, or the copy bundled inside Blender.

    Blender ships OIIO's Python module outside ``sys.path``; when running inside
    Blender (``bpy`` already imported) that copy is used rather than failing. Where
    there is none, ``openimageio_or_none`` lets EXRs go through ``openexr`` instead.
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
    raise GILayersError(
        "OpenImageIO is not importable: install the pip package OpenImageIO into the Python that runs "
        f"GI Layers ({sys.executable} -m pip install OpenImageIO; scripts/gilayers installs the version "
        "pinned in requirements/), or use a Blender that bundles it, as blender.org's builds do")


def openimageio_or_none():
    """OpenImageIO where it can be had, else None (the EXR functions then use ``openexr``)."""
    try:
        return openimageio()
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


def _commit_order(paths: list[Path]) -> list[int]:
    """Indices of ``paths`` in the order they are renamed into place: the data files as
    given, then the set's report (its last ``.json`` file; with none, the last path)."""
    reports = [i for i, path in enumerate(paths) if path.suffix.lower() == ".json"]
    last = reports[-1] if reports else len(paths) - 1
    return [i for i in range(len(paths)) if i != last] + [last]


def _sibling(path: Path, kind: str) -> Path:
    """A new, empty file with a unique hidden name beside ``path``, ending in its suffix
    (OpenImageIO picks the format from it)."""
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.{kind}-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return Path(name)


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike):
    """Yield temporary paths beside ``paths``, one each; move them all into place on success.

    Files that belong together (an EXR, its preview, its JSON report) appear together
    or not at all. The set's report, its last ``.json`` path (the last path where there
    is none), is the committing file: it is renamed into place last, after every other
    file of the set, so wherever a report stands, the files beside it are the ones
    written with it, at every instant. Readers decide that a set exists by its report.

    Committing goes in three steps. A previous set at ``paths`` is first moved aside
    to hidden names, its report first (from then on the destination holds no set);
    the new files are renamed into place, the report last; the previous files are
    removed. If anything fails, while writing or at any of these renames, the new
    files already in place are removed and the previous set is renamed back, report
    last, and the exception goes on: the destination holds the previous set (or, if
    there was none, nothing) and no temporary file. Hidden ``.NAME.partial-*`` /
    ``.NAME.previous-*`` files can stay behind only where no Python runs to clean up
    (SIGKILL, power loss) or where putting the previous set back fails as well (the
    previous report then stays hidden, with its files, rather than stand beside files
    of another run); in every case no report stands beside files that are not its own.
    A folder at one of ``paths`` makes the commit fail.
    """
    targets = [Path(p) for p in paths]
    order = _commit_order(targets) if targets else []
    temporaries: list[Path] = []
    previous: dict[int, Path] = {}  # index -> the hidden name the previous file waits under
    installed: list[int] = []
    try:
        for path in targets:
            temporaries.append(_sibling(path, "partial"))
        yield temporaries
        mode = _default_file_mode()
        for tmp in temporaries:
            os.chmod(tmp, mode)  # mkstemp makes 0600 files; results get the usual mode
        for i in order[-1:] + order[:-1]:  # the previous report goes first: no set stands from here
            if os.path.lexists(targets[i]):
                aside = _sibling(targets[i], "previous")
                try:
                    os.replace(targets[i], aside)
                except BaseException:
                    os.unlink(aside)
                    raise
                previous[i] = aside
        for i in order:
            installed.append(i)  # before the rename: its target is free (moved aside) until then
            os.replace(temporaries[i], targets[i])
    except BaseException:
        _roll_back(targets, order, installed, previous)
        for tmp in temporaries:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    # The new set stands; a previous file that cannot be removed stays hidden beside it.
    for aside in previous.values():
        with contextlib.suppress(OSError):
            os.unlink(aside)


def _roll_back(targets: list[Path], order: list[int], installed: list[int], previous: dict[int, Path]) -> None:
    """Undo a commit that failed part way: remove the new files already in place, then
    put the previous set back, its report last. Where a step of that fails too, the
    previous report stays hidden rather than stand beside files that are not its own."""
    whole = True
    for i in installed:
        try:
            os.unlink(targets[i])
        except FileNotFoundError:
            pass
        except OSError:
            whole = False
    for i in order:
        if i not in previous:
            continue
        if i == order[-1] and not whole:
            break
        try:
            os.replace(previous[i], targets[i])
        except OSError:
            whole = False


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
    oiio = openimageio_or_none()
    if oiio is None:
        openexr.write(path, dict(zip(names, planes, strict=True)), {f"gilayers:{k}": v for k, v in (metadata or {}).items()})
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


def layer_channels(layers: dict[str, np.ndarray], specs, view_layer: str,
                   blender_version: tuple | None = None) -> dict[str, np.ndarray]:
    """Name each layer's channels the Blender way (that version's pass names), in the
    specs' order."""
    channels = {}
    for spec in specs:
        data = layers[spec.name]
        exr_pass = spec.exr_pass_in(blender_version)
        for i, suffix in enumerate(spec.channels):
            channels[f"{view_layer}.{exr_pass}.{suffix}"] = data[..., i]
    return channels


def read_channels(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every channel of every part of an EXR, by name, as (H, W) float32 (row 0 on top).

    Blender 5 writes one part per pass; older versions one part with all channels.
    """
    if not Path(path).is_file():
        raise GILayersError(f"{path} does not exist")
    oiio = openimageio_or_none()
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
    oiio = openimageio_or_none()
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
        image[..., :3] = srgb_to_linear(np.clip(image[..., :3], 0.0, 1.0))
    if image.shape[2] == 4 and straight:
        image[..., :3] *= image[..., 3:]
    return image
