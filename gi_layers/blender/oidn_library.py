"""Open Image Denoise called directly: the library Blender itself loaded, through its C API.

Blender gives Python no call into OIDN, but it ships the library (``lib/`` next to the
binary or inside the bpy wheel) and has it mapped in this process already, since its
compositor's Denoise node links it. Calling that same file with ctypes gives the node's
result bit for bit without the node's throwaway scene, render and EXR round trip, and
touches no datablock, so nothing constrains it inside a render. (It saves little time:
OIDN's network is nearly all of the cost, ``scripts/bench_oidn.py``.)

Which file: the one already mapped in this process (``/proc/self/maps``: the very
library the node runs), else the one in the running Blender's own library folder. Never
a system-wide copy or a download: another version could denoise differently from the
node. Only the OIDN 2 API is bound (the bpy 4.5 wheel ships 2.3.3, 5.3 ships 2.5.0); a
library without it counts as not found.

The settings are those ``oidn.py`` gives the node, as Blender's node applies them
(``node_composite_denoise.cc``): a CPU device with thread affinity off (Blender's
choice, its own threads share the cores), the ``RT`` filter, ``hdr`` as asked,
``cleanAux`` on (prefilter None: the guides are taken as noise-free) and quality High.
"""

from __future__ import annotations

import ctypes
import fnmatch
import sys
from pathlib import Path

import bpy
import numpy as np

from ..core.errors import GILayersError

# OIDN 2's C enums (include/OpenImageDenoise/oidn.h), checked by results in
# tests/test_oidn.py (the node's output equals ours only with these).
DEVICE_TYPE_CPU = 1  # OIDNDeviceType: 0 default, 1 CPU, 2 SYCL, 3 CUDA, 4 HIP, 5 Metal
FORMAT_FLOAT3 = 3  # OIDNFormat: FLOAT = 1, FLOAT2, FLOAT3, FLOAT4; HALF = 257 ...
QUALITY_HIGH = 6  # OIDNQuality: 0 default, 4 fast, 5 balanced, 6 high
ERRORS = {1: "unknown error", 2: "invalid argument", 3: "invalid operation", 4: "out of memory",
          5: "unsupported hardware", 6: "cancelled"}  # OIDNError; 0 is none

# The library's file name on each platform, as a glob pattern (the _core and _device_*
# files beside it are its own modules, which it loads itself). Only Linux is tested (the
# macOS and Windows names are Blender's release layout, unverified here); a Blender where
# none is found denoises through the compositor node (``oidn.py``).
NAMES = {"linux": "libOpenImageDenoise.so.2", "darwin": "libOpenImageDenoise.2*.dylib",
         "win32": "OpenImageDenoise.dll"}
# Blender's library folders, relative to its versioned resource folder's parent (the
# binary's or the bpy wheel's folder; macOS: Contents/Resources): lib/ on Linux and
# macOS, blender.shared/ on Windows.
LIBRARY_FOLDERS = ("lib", "blender.shared")

_vp, _sz, _b, _i, _s = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_bool, ctypes.c_int, ctypes.c_char_p
# name: (restype, argtypes) of the OIDN 2 functions used
SIGNATURES = {
    "oidnNewDevice": (_vp, [_i]),
    "oidnSetDeviceBool": (None, [_vp, _s, _b]),
    "oidnCommitDevice": (None, [_vp]),
    "oidnGetDeviceError": (_i, [_vp, ctypes.POINTER(_s)]),
    "oidnReleaseDevice": (None, [_vp]),
    "oidnNewFilter": (_vp, [_vp, _s]),
    "oidnSetSharedFilterImage": (None, [_vp, _s, _vp, _i, _sz, _sz, _sz, _sz, _sz]),
    "oidnSetFilterBool": (None, [_vp, _s, _b]),
    "oidnSetFilterInt": (None, [_vp, _s, _i]),
    "oidnCommitFilter": (None, [_vp]),
    "oidnExecuteFilter": (None, [_vp]),
    "oidnReleaseFilter": (None, [_vp]),
}

_found: tuple[ctypes.CDLL, Path] | None = None  # the library loaded and its file
_searched = False


def path() -> Path | None:
    """The OIDN library file this process uses (see the module), or None."""
    found = _load()
    return found[1] if found else None


def denoise(images: dict[str, np.ndarray], hdr: bool) -> np.ndarray:
    """OIDN's ``RT`` filter on ``images`` by OIDN's names: ``color`` and optionally
    ``albedo`` and ``normal`` (OIDN refuses a normal without an albedo), each
    C-contiguous (H, W, 3) float32 in the row order to filter in. Returns the (H, W, 3)
    float32 output. An OIDN error raises one GILayersError line."""
    found = _load()
    if found is None:
        raise GILayersError("Open Image Denoise: this Blender's library was not found")
    library = found[0]
    color = images["color"]
    height, width = color.shape[:2]
    for name, pixels in images.items():
        if pixels.shape != (height, width, 3) or pixels.dtype != np.float32 or not pixels.flags.c_contiguous:
            raise GILayersError(f"Open Image Denoise: {name} must be C-contiguous float32 {(height, width, 3)}")
    output = np.empty_like(color)
    device = library.oidnNewDevice(DEVICE_TYPE_CPU)
    _check(library, device, "creating the CPU device")
    filter_ = None
    try:
        library.oidnSetDeviceBool(device, b"setAffinity", False)
        library.oidnCommitDevice(device)
        _check(library, device, "committing the device")
        filter_ = library.oidnNewFilter(device, b"RT")
        _check(library, device, "creating the RT filter")
        for name, pixels in (*images.items(), ("output", output)):
            # the arrays' own strides: 12-byte pixels in rows of width pixels (C order, checked above)
            library.oidnSetSharedFilterImage(filter_, name.encode(), pixels.ctypes.data, FORMAT_FLOAT3,
                                             width, height, 0, pixels.strides[1], pixels.strides[0])
        library.oidnSetFilterBool(filter_, b"hdr", bool(hdr))
        library.oidnSetFilterBool(filter_, b"cleanAux", True)
        library.oidnSetFilterInt(filter_, b"quality", QUALITY_HIGH)
        library.oidnCommitFilter(filter_)
        _check(library, device, "setting up the filter")
        library.oidnExecuteFilter(filter_)
        _check(library, device, "denoising")
    finally:
        if filter_:
            library.oidnReleaseFilter(filter_)
        library.oidnReleaseDevice(device)
    return output


def _check(library, device, doing: str) -> None:
    """One GILayersError line for the error OIDN holds for ``device`` (None where it
    could not be made: the thread's error says why), if any."""
    message = ctypes.c_char_p()
    code = library.oidnGetDeviceError(device, ctypes.byref(message))
    if code or not device:
        kind = ERRORS.get(code, f"error {code}") if code else "no device"
        text = (message.value or b"").decode(errors="replace").strip() or "no message"
        raise GILayersError(f"Open Image Denoise ({path().name}) failed {doing}: {kind}: {text}")


def _load() -> tuple[ctypes.CDLL, Path] | None:
    """The library and its file, loaded on first use and kept (a search that found
    none is not repeated)."""
    global _found, _searched
    if not _searched:
        _searched = True
        for candidate in _candidates():
            try:
                library = ctypes.CDLL(str(candidate))
            except OSError:
                continue
            if all(hasattr(library, name) for name in SIGNATURES):  # the OIDN 2 API
                for name, (restype, argtypes) in SIGNATURES.items():
                    function = getattr(library, name)
                    function.restype, function.argtypes = restype, argtypes
                _found = library, candidate
                break
    return _found


def _candidates() -> list[Path]:
    """Where the library may be, best first: mapped in this process already, then the
    running Blender's library folders."""
    pattern = NAMES.get(sys.platform)
    if pattern is None:
        return []
    found = [path for path in _mapped() if fnmatch.fnmatch(path.name, pattern)]
    resources = Path(bpy.utils.resource_path("LOCAL")).parent
    found += [path for folder in LIBRARY_FOLDERS for path in sorted((resources / folder).glob(pattern))]
    return [path for path in found if path.is_file()]


def _mapped() -> list[Path]:
    """The files mapped into this process (Linux's /proc; elsewhere none are listed)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            fields = [line.split(None, 5) for line in maps]
    except OSError:
        return []
    return [Path(f[5].strip()) for f in fields if len(f) == 6 and f[5].startswith("/")]
