"""OpenEXR scanline files in pure numpy + zlib: GI Layers' EXRs where OpenImageIO is missing.

Blender's own builds carry OpenImageIO's Python module, and ``output_files.py`` uses it. Some
Blenders (Linux distribution packages, custom builds) do not, and an extension cannot
bundle it (a large native wheel per platform and Python). This module writes and reads
the files GI Layers needs without it: single-part scanline images of FLOAT or HALF
channels, uncompressed or zlib-compressed (ZIPS, ZIP), and reads the single- or
multi-part scanline files Blender writes with those compressions (Blender 5 writes one
part per pass). Anything else (tiled or deep files, PIZ/DWA/B44/RLE compression, UINT
channels) is refused with a message that names what is missing, never misread.

The layout follows "OpenEXR File Layout" (https://openexr.com/en/latest/OpenEXRFileLayout.html);
all numbers are little-endian:

- Magic number 20000630 (bytes ``76 2f 31 01``), then a 4-byte version field: the
  version (2) in its low byte and flag bits 0x200 tiled, 0x400 long names (names up to
  255 bytes instead of 31), 0x800 deep data, 0x1000 multi-part.
- A header: attributes, each ``name\\0 type\\0`` then an int32 byte count and the
  value; a zero byte ends it. A multi-part file has one header per part and one more
  zero byte after the last.
- Required attributes: ``channels`` (chlist), ``compression``, ``dataWindow`` and
  ``displayWindow`` (box2i: xMin, yMin, xMax, yMax, inclusive), ``lineOrder``,
  ``pixelAspectRatio`` (float), ``screenWindowCenter`` (v2f), ``screenWindowWidth``
  (float); parts of a multi-part file also have ``name``, ``type`` and ``chunkCount``.
- chlist: per channel ``name\\0``, int32 pixel type (0 UINT, 1 HALF, 2 FLOAT), a
  pLinear byte, three reserved zero bytes, int32 x and y sampling; a zero byte ends
  the list, which is sorted by name (byte order).
- The offset table: a uint64 file position per chunk (per part, in part order). A
  chunk holds one scanline (uncompressed, ZIPS) or 16 (ZIP); there are
  ceil(data-window height / lines per chunk) of them.
- A chunk: [int32 part number, multi-part files only], int32 y of its first line,
  int32 byte count, the bytes. Uncompressed, they are its lines top to bottom; within
  a line, each channel's samples for the whole width, channels in chlist order.
- ZIP and ZIPS, as OpenEXR implements them: the chunk's bytes are reordered, bytes at
  even positions first, then odd ones; each byte after the first is replaced by its
  difference from its predecessor plus 128, modulo 256; the result is zlib-compressed.
  When that would not be smaller the bytes are stored as they are, which a reader
  knows by the byte count equalling the uncompressed size.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import GILayersError, OutputError

MAGIC = 20000630
VERSION = 2
TILED, LONG_NAMES, DEEP, MULTI_PART = 0x200, 0x400, 0x800, 0x1000
COMPRESSIONS = {"none": 0, "zips": 2, "zip": 3}  # name -> OpenEXR compression code
LINES_PER_CHUNK = {0: 1, 2: 1, 3: 16}
COMPRESSION_NAMES = {0: "none", 1: "RLE", 2: "ZIPS", 3: "ZIP", 4: "PIZ", 5: "PXR24", 6: "B44", 7: "B44A",
                     8: "DWAA", 9: "DWAB", 10: "HTJ2K256", 11: "HTJ2K32"}
PIXEL_TYPES = {"half": (1, np.dtype("<f2")), "float": (2, np.dtype("<f4"))}
DTYPES = {1: np.dtype("<f2"), 2: np.dtype("<f4")}
REQUIRED_ATTRIBUTES = ("channels", "compression", "dataWindow", "displayWindow", "lineOrder",
                       "pixelAspectRatio", "screenWindowCenter", "screenWindowWidth")


# -- ZIP's byte reordering and predictor -------------------------------------------

def _zip_encode(raw: bytes) -> bytes:
    data = np.frombuffer(raw, dtype=np.uint8)
    reordered = np.concatenate([data[0::2], data[1::2]])
    predicted = reordered.copy()
    predicted[1:] = reordered[1:] - reordered[:-1] + np.uint8(128)  # uint8 arithmetic wraps mod 256
    packed = zlib.compress(predicted.tobytes(), 6)
    return packed if len(packed) < len(raw) else raw


def _zip_decode(packed: bytes, size: int) -> bytes:
    if len(packed) == size:  # stored uncompressed: compressing would not have saved anything
        return packed
    try:
        predicted = np.frombuffer(zlib.decompress(packed), dtype=np.uint8)
    except zlib.error as exc:
        raise GILayersError(f"corrupt ZIP chunk in EXR ({exc})") from None
    if predicted.size != size:
        raise GILayersError(f"corrupt ZIP chunk in EXR: {predicted.size} bytes, expected {size}")
    deltas = predicted - np.uint8(128)
    deltas[0] = predicted[0]
    reordered = np.cumsum(deltas, dtype=np.uint8)  # undoes the predictor (sums wrap mod 256)
    half = (size + 1) // 2
    raw = np.empty(size, dtype=np.uint8)
    raw[0::2], raw[1::2] = reordered[:half], reordered[half:]
    return raw.tobytes()


# -- writing -----------------------------------------------------------------------

def _attribute(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _box(xmin: int, ymin: int, xmax: int, ymax: int) -> bytes:
    return struct.pack("<4i", xmin, ymin, xmax, ymax)


def write(path: str | os.PathLike, channels: dict[str, np.ndarray], attributes: dict[str, str] | None = None,
          pixel_type: str = "float", compression: str = "zip") -> None:
    """Write ``{name: (H, W) array}`` as a single-part scanline EXR, row 0 at the top.

    ``attributes`` become string attributes of the header (names and values as given);
    ``pixel_type`` is ``float`` or ``half``; ``compression`` ``zip``, ``zips`` or ``none``.
    Not atomic by itself: write into a path from ``output_files.atomic_paths``.
    """
    if not channels:
        raise OutputError("nothing to write: no channels")
    if pixel_type not in PIXEL_TYPES:
        raise OutputError(f"pixel type {pixel_type!r} is not one of {', '.join(PIXEL_TYPES)}")
    if compression not in COMPRESSIONS:
        raise OutputError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
    type_code, dtype = PIXEL_TYPES[pixel_type]
    names = sorted(channels, key=lambda n: n.encode())  # OpenEXR keeps channels in byte order
    planes = [np.asarray(channels[n]) for n in names]
    h, w = planes[0].shape if planes[0].ndim == 2 else (0, 0)
    if h == 0 or w == 0 or any(p.shape != (h, w) for p in planes):
        raise OutputError("all channels of one EXR must be 2-D, non-empty and of the same size")
    attributes = {str(k): str(v) for k, v in (attributes or {}).items()}
    reserved = sorted(set(attributes) & set(REQUIRED_ATTRIBUTES))
    if reserved:
        raise OutputError(f"attribute names {', '.join(reserved)} are OpenEXR's own")
    longest = max(len(n.encode()) for n in [*names, *attributes])
    if longest > 255:
        raise OutputError("EXR channel and attribute names are limited to 255 bytes")
    long_names = longest > 31

    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", type_code, 0, 1, 1) for n in names) + b"\0"
    header = b"".join([
        _attribute("channels", "chlist", chlist),
        _attribute("compression", "compression", bytes([COMPRESSIONS[compression]])),
        _attribute("dataWindow", "box2i", _box(0, 0, w - 1, h - 1)),
        _attribute("displayWindow", "box2i", _box(0, 0, w - 1, h - 1)),
        _attribute("lineOrder", "lineOrder", b"\0"),  # INCREASING_Y
        _attribute("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
        _attribute("screenWindowCenter", "v2f", struct.pack("<2f", 0.0, 0.0)),
        _attribute("screenWindowWidth", "float", struct.pack("<f", 1.0)),
        *(_attribute(k, "string", v.encode()) for k, v in sorted(attributes.items())),
    ]) + b"\0"
    version = VERSION | (LONG_NAMES if long_names else 0)

    # (H, C, W): each line is every channel's samples in turn, as the file stores them.
    with np.errstate(over="ignore"):  # beyond HALF's range is +-inf, as OpenEXR converts it
        pixels = np.ascontiguousarray(np.stack(planes, axis=1).astype(dtype))
    lines = LINES_PER_CHUNK[COMPRESSIONS[compression]]
    chunks = []
    for y in range(0, h, lines):
        raw = pixels[y:y + lines].tobytes()
        data = raw if compression == "none" else _zip_encode(raw)
        chunks.append(struct.pack("<ii", y, len(data)) + data)
    start = 8 + len(header) + 8 * len(chunks)
    offsets, position = [], start
    for chunk in chunks:
        offsets.append(position)
        position += len(chunk)
    try:
        with open(path, "wb") as fh:
            fh.write(struct.pack("<ii", MAGIC, version))
            fh.write(header)
            fh.write(struct.pack(f"<{len(offsets)}Q", *offsets))
            for chunk in chunks:
                fh.write(chunk)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None


# -- reading -----------------------------------------------------------------------

class _Reader:
    """Bounds-checked reads from a file's bytes, so a truncated file fails clearly."""

    def __init__(self, data: bytes, path):
        self.data, self.pos, self.path = data, 0, path

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise GILayersError(f"{self.path} is truncated or not an OpenEXR file")
        chunk = self.data[self.pos:self.pos + n]
        self.pos += n
        return chunk

    def unpack(self, fmt: str):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))

    def name(self) -> str:
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise GILayersError(f"{self.path} is truncated or not an OpenEXR file")
        text = self.data[self.pos:end].decode("utf-8", "replace")
        self.pos = end + 1
        return text


def _parse_value(kind: str, value: bytes, path):
    if kind == "chlist":
        channels, r = [], _Reader(value, path)
        while r.data[r.pos:r.pos + 1] not in (b"\0", b""):
            name = r.name()
            pixel_type, _plinear, xs, ys = r.unpack("<iB3xii")
            channels.append((name, pixel_type, xs, ys))
        return channels
    if kind in ("compression", "lineOrder"):
        return value[0]
    if kind == "box2i":
        return struct.unpack("<4i", value)
    if kind == "string":
        return value.decode("utf-8", "replace")
    if kind in ("int", "float", "double", "v2f", "v2i", "v3f", "v3i"):
        fmt = {"int": "<i", "float": "<f", "double": "<d", "v2f": "<2f", "v2i": "<2i", "v3f": "<3f", "v3i": "<3i"}[kind]
        parsed = struct.unpack(fmt, value)
        return parsed[0] if len(parsed) == 1 else parsed
    return value  # kept as bytes: GI Layers does not interpret it


def _header(r: _Reader) -> dict:
    header = {}
    while True:
        name = r.name()
        if not name:
            return header
        kind = r.name()
        (size,) = r.unpack("<i")
        header[name] = _parse_value(kind, r.take(size), r.path)


def read(path: str | os.PathLike) -> list[dict]:
    """Every part of an EXR: ``[{"name", "channels": {name: (H, W) float32}, "attributes"}]``.

    Channels come as the file names them, row 0 at the top of the data window, HALF
    widened to float32 exactly.
    """
    path = Path(path)
    if not path.is_file():
        raise GILayersError(f"{path} does not exist")
    r = _Reader(path.read_bytes(), path)
    magic, version = r.unpack("<ii")
    if magic != MAGIC:
        raise GILayersError(f"{path} is not an OpenEXR file")
    if version & 0xFF != VERSION:
        raise GILayersError(f"{path}: OpenEXR version {version & 0xFF} is not supported")
    if version & DEEP:
        raise GILayersError(f"{path} holds deep data, which reading without OpenImageIO does not support")
    multi_part = bool(version & MULTI_PART)
    headers = []
    while True:
        headers.append(_header(r))
        if not multi_part or r.data[r.pos:r.pos + 1] == b"\0":
            break
    if multi_part:
        r.take(1)
    parts = []
    for index, header in enumerate(headers):
        if (version & TILED and not multi_part) or header.get("type", "scanlineimage") != "scanlineimage":
            raise GILayersError(f"{path}: part {index} is not a scanline image (tiled or deep); "
                                "reading it needs OpenImageIO")
        code = header.get("compression")
        if code not in LINES_PER_CHUNK:
            raise GILayersError(f"{path}: {COMPRESSION_NAMES.get(code, code)} compression is not supported without "
                                "OpenImageIO (only none, ZIPS, ZIP)")
        xmin, ymin, xmax, ymax = header["dataWindow"]
        lines = LINES_PER_CHUNK[code]
        count = header.get("chunkCount", -(-(ymax - ymin + 1) // lines))
        parts.append({"header": header, "offsets": r.unpack(f"<{count}Q")})
    return [_read_part(r, index, part, multi_part) for index, part in enumerate(parts)]


def _read_part(r: _Reader, index: int, part: dict, multi_part: bool) -> dict:
    header = part["header"]
    channels = header["channels"]
    for name, pixel_type, xs, ys in channels:
        if pixel_type not in DTYPES:
            raise GILayersError(f"{r.path}: channel {name} is UINT; reading it needs OpenImageIO")
        if (xs, ys) != (1, 1):
            raise GILayersError(f"{r.path}: channel {name} is subsampled; reading it needs OpenImageIO")
    xmin, ymin, xmax, ymax = header["dataWindow"]
    w, h = xmax - xmin + 1, ymax - ymin + 1
    code = header["compression"]
    lines = LINES_PER_CHUNK[code]
    line_dtype = np.dtype([(str(i), DTYPES[t], (w,)) for i, (_, t, _, _) in enumerate(channels)])
    planes = np.zeros((h, len(channels), w), dtype=np.float32)
    filled = np.zeros(h, dtype=bool)
    for offset in part["offsets"]:
        r.pos = offset
        if multi_part:
            (number,) = r.unpack("<i")
            if number != index:
                raise GILayersError(f"{r.path}: chunk of part {number} in the offset table of part {index}")
        y, size = r.unpack("<ii")
        row = y - ymin
        n = min(lines, h - row)
        if row < 0 or n <= 0:
            raise GILayersError(f"{r.path}: chunk for line {y} lies outside the data window")
        raw_size = n * line_dtype.itemsize
        data = r.take(size)
        raw = data if code == 0 else _zip_decode(data, raw_size)
        if len(raw) != raw_size:
            raise GILayersError(f"{r.path}: chunk for line {y} has {len(raw)} bytes, expected {raw_size}")
        block = np.frombuffer(raw, dtype=line_dtype)
        for c in range(len(channels)):
            planes[row:row + n, c] = block[str(c)]
        filled[row:row + n] = True
    if not filled.all():
        raise GILayersError(f"{r.path} is incomplete: {int((~filled).sum())} lines of part {index} are missing")
    return {
        "name": header.get("name"),
        "channels": {name: np.ascontiguousarray(planes[:, c]) for c, (name, *_) in enumerate(channels)},
        "attributes": {k: v for k, v in header.items() if k != "channels"},
    }
