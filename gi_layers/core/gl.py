"""One OpenGL context per process, and the shader files that run on it.

The context is made on first use (importing the core costs nothing): with a display
the platform default is tried first, without one EGL (headless Mesa llvmpipe or a GPU
driver). Shaders are GLSL 410 core, the newest version macOS offers, loaded from
``gi_layers/shaders`` at run time and compiled once per context.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from pathlib import Path

import numpy as np

from . import gpu_layout
from .errors import GLContextError

SHADER_DIR = Path(__file__).resolve().parent.parent / "shaders"
REQUIRED_GL = 410
MESA_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri"

_lock = threading.Lock()
_context = None
_programs: dict[tuple[str, ...], object] = {}
_fullscreen_vaos: dict[str, object] = {}


def _backends() -> list[str | None]:
    """Context backends to try, best first. ``None`` is moderngl's platform default."""
    forced = os.environ.get("GILAYERS_GL_BACKEND")
    if forced:
        return [None if forced == "default" else forced]
    if sys.platform in ("darwin", "win32"):
        return [None]
    headless = not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
    # Inside a Blender with a window, a GLX context made beside Blender's own crashes
    # Blender when it quits (measured: Blender 5.2 LTS under Xvfb with Mesa, a
    # segmentation fault at exit after one render of the layers; none with EGL).
    bpy = sys.modules.get("bpy")
    in_blender_window = bpy is not None and not getattr(getattr(bpy, "app", None), "background", True)
    return ["egl", None] if headless or in_blender_window else [None, "egl"]


def context():
    """The process' moderngl context, created on first call."""
    global _context
    with _lock:
        if _context is not None:
            return _context
        try:
            import moderngl
        except ImportError as exc:  # the extension ships moderngl as a wheel
            raise GLContextError(
                f"moderngl is not importable ({exc}): inside Blender, install the GI Layers extension, "
                "which bundles it (scripts/build-extension builds the zip); in another Python, install it "
                f"there ({sys.executable} -m pip install moderngl; scripts/gilayers installs the version "
                "pinned in requirements/)") from exc
        failures = []
        for backend in _backends():
            kwargs = {"require": REQUIRED_GL}
            if backend:
                kwargs["backend"] = backend
            try:
                ctx = moderngl.create_standalone_context(**kwargs)
            except Exception as exc:  # glcontext raises bare Exceptions
                failures.append(f"{backend or 'default'}: {exc}")
                continue
            if ctx.version_code < REQUIRED_GL:
                failures.append(f"{backend or 'default'}: only OpenGL {ctx.version_code}")
                ctx.release()
                continue
            _context = ctx
            return ctx
        raise GLContextError(
            "no OpenGL 4.1+ context could be created ("
            + "; ".join(failures)
            + f"). On Debian/Ubuntu install Mesa's EGL driver: apt-get install {MESA_PACKAGES}"
        )


def probe() -> None:
    """Make the process' context now, or fail with ``GLContextError`` saying why: run
    before any slow work (loading a scene), so that a machine without a usable OpenGL
    4.1+ context is refused at once. The context made is the one later work uses."""
    context()


_release_hooks: list = []


def on_release(hook) -> None:
    """Call ``hook()`` in ``release()`` before the context goes: caches of GL objects
    made on it (the G-buffer's mesh uploads) free them there."""
    if hook not in _release_hooks:
        _release_hooks.append(hook)


def release() -> None:
    """Destroy the context and its programs; the next ``context()`` makes a new one."""
    global _context
    with _lock:
        for hook in _release_hooks:
            hook()
        for vao in _fullscreen_vaos.values():
            vao.release()
        _fullscreen_vaos.clear()
        for prog in _programs.values():
            prog.release()
        _programs.clear()
        if _context is not None:
            _context.release()
            _context = None


_current = threading.local()


@contextlib.contextmanager
def current():
    """Make the context current for a block of GL work; blocks nest freely.

    moderngl's ``with ctx`` does not nest: leaving an inner block makes *no* context
    current. Inside Blender another context (Blender's own) must be current again
    when we are done, so GI Layers never leaves its context current between calls;
    every entry point that touches GL runs inside ``with gl.current():``, and only the
    outermost block switches contexts.
    """
    ctx = context()
    depth = getattr(_current, "depth", 0)
    if depth == 0:
        ctx.__enter__()
    _current.depth = depth + 1
    try:
        yield ctx
    finally:
        _current.depth = depth
        if depth == 0:
            ctx.__exit__(None, None, None)


def renderer_info() -> dict:
    with current() as ctx:
        return {k: ctx.info[k] for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")}


def shader_source(name: str, _seen: tuple[str, ...] = ()) -> str:
    """A shader file with its ``#include "file.glsl"`` lines replaced by those files.

    GLSL has no includes; this keeps shared math (camera, sampling) in one file. A file
    may not define a name that ``gpu_layout`` injects: that number has one source.
    """
    if name in _seen:
        raise ValueError(f"shader include cycle: {' -> '.join(_seen + (name,))}")
    lines = []
    for number, line in enumerate((SHADER_DIR / name).read_text().splitlines(), 1):
        stripped = line.strip()
        if stripped.startswith("#include"):
            included = stripped.split('"')[1]
            lines.append(shader_source(included, _seen + (name,)))
            continue
        if stripped.startswith("#define") and stripped.split()[1] in gpu_layout.SHADER_DEFINES:
            raise ValueError(f"{name}:{number}: {stripped.split()[1]} is defined in gpu_layout.py, "
                             "which injects it into every shader: remove the shader's own #define")
        lines.append(line)
    return "\n".join(lines) + "\n"


def program_source(name: str) -> str:
    """What is compiled for the shader file ``name``: its source with includes expanded
    and ``gpu_layout``'s defines put right after its ``#version`` line."""
    version, _, body = shader_source(name).partition("\n")
    if not version.startswith("#version"):
        raise ValueError(f"{name}: the first line must be the #version directive")
    return f"{version}\n{gpu_layout.define_block()}{body}"


def program(vertex: str, fragment: str):
    """Compile (once) the program made of two files in ``gi_layers/shaders``."""
    key = (vertex, fragment)
    prog = _programs.get(key)
    if prog is None:
        ctx = context()
        prog = ctx.program(vertex_shader=program_source(vertex), fragment_shader=program_source(fragment))
        _programs[key] = prog
    return prog


def data_texture(size: tuple[int, ...], components: int, data: bytes | None = None, dtype: str = "f4"):
    """A 2D or 3D (``size`` of three) texture that holds data rather than an image: read
    with ``texelFetch`` or at texel centres, never blended between neighbours."""
    ctx = context()
    make = ctx.texture3d if len(size) == 3 else ctx.texture
    tex = make(size, components, data, dtype=dtype)
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


def fullscreen(fragment: str, target, textures: dict | None = None, uniforms: dict | None = None,
               region: tuple[int, int, int, int] | None = None) -> None:
    """Run ``fragment`` once per pixel of framebuffer ``target``, or only for the pixels
    of ``region`` (x, y, width, height; the scissor box: pixel coordinates stay the
    target's).

    ``textures`` maps sampler names to textures (bound to units 0, 1, ...);
    ``uniforms`` maps uniform names to values (numbers, tuples, numpy matrices, which
    are written column-major as GLSL expects, or numpy arrays for uniform arrays,
    which must fill the whole array). Names a shader optimised away are
    skipped, so optional inputs need no special cases.
    """
    ctx = context()
    prog = program("common/fullscreen.vert", fragment)
    for unit, (name, tex) in enumerate((textures or {}).items()):
        tex.use(location=unit)
        if name in prog:
            prog[name].value = unit
    for name, value in (uniforms or {}).items():
        if name not in prog:
            continue
        if hasattr(value, "dtype") and prog[name].array_length > 1:  # a uniform array, element by element
            prog[name].write(np.ascontiguousarray(value, dtype="f4").tobytes())
        elif hasattr(value, "dtype") and getattr(value, "ndim", 0) == 2:
            prog[name].write(np.ascontiguousarray(value.T, dtype="f4").tobytes())
        else:
            prog[name].value = value
    vao = _fullscreen_vaos.get(fragment)
    if vao is None:
        vao = _fullscreen_vaos[fragment] = ctx.vertex_array(prog, [])
    target.use()
    ctx.viewport = (0, 0, *target.size)
    if region is None:
        vao.render(ctx.TRIANGLES, vertices=3)
        return
    ctx.scissor = region
    try:
        vao.render(ctx.TRIANGLES, vertices=3)
    finally:
        ctx.scissor = None


def rows_for(count: int, row_bits: int) -> int:
    """Rows of a data texture holding ``count`` items, ``1 << row_bits`` to a row."""
    return max(1, -(-count // (1 << row_bits)))


def row_texture(items: np.ndarray, row_bits: int, dtype: str):
    """Per-item data (N, texels per item, components) as a texture of ``1 << row_bits``
    items per row, padded with zeros, read texel by texel (the shaders' ``row_texel``):
    large arrays fit the texture size limit that one row of N items would not."""
    count, per, components = items.shape
    rows = rows_for(count, row_bits)
    padded = np.zeros((rows << row_bits, per, components), items.dtype)
    padded[:count] = items
    return data_texture((per << row_bits, rows), components, padded.tobytes(), dtype)


def finish() -> None:
    """Wait for the GPU, so that timings measure work done rather than work queued."""
    context().finish()
