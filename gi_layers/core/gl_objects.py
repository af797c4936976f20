"""GL objects that live and die together, and the render target most passes draw into.

GPU memory is not reclaimed by Python's garbage collector, so every texture and
framebuffer needs an owner that releases it. A frame owns what its passes make for
each other (``Frame.gpu``); a pass or a helper owns what it needs only while it runs
(``with GLObjects() as scratch:``). Whatever happens in between, an exception included,
the owner releases each object once, newest first, so a framebuffer goes before the
textures attached to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

from . import gl

Owned = TypeVar("Owned")


@dataclass(frozen=True)
class RenderTarget:
    """A float texture and the framebuffer that draws into it."""

    texture: object
    fbo: object
    size: tuple[int, int]

    def release(self) -> None:
        self.fbo.release()
        self.texture.release()


class GLObjects:
    """The owner of a set of GL objects (anything with ``release()``), freed together."""

    def __init__(self):
        self._objects: list = []

    def own(self, obj: Owned) -> Owned:
        """Take ``obj`` over: it is released with the others."""
        self._objects.append(obj)
        return obj

    def texture(self, size: tuple[int, int], components: int, data: bytes | None = None, dtype: str = "f4"):
        """A texture of per-texel data: a texel is one sample (a surface point, an AO
        estimate) never blended with its neighbours (``gl.data_texture``)."""
        return self.own(gl.data_texture(size, components, data, dtype))

    def framebuffer(self, color_attachments: list, depth_attachment=None):
        return self.own(gl.context().framebuffer(color_attachments=color_attachments, depth_attachment=depth_attachment))

    def target(self, size: tuple[int, int], components: int = 1) -> RenderTarget:
        """A float32 render target, one channel unless asked."""
        tex = gl.data_texture(size, components)
        return self.own(RenderTarget(tex, gl.context().framebuffer(color_attachments=[tex]), size))

    def release(self) -> None:
        while self._objects:
            self._objects.pop().release()

    def __enter__(self) -> GLObjects:
        return self

    def __exit__(self, *exc_info) -> None:
        self.release()
