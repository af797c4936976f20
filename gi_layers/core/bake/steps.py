"""A bake runs as a generator of progress fractions, so the bake panel's modal operator
can advance it one step per timer tick (the UI stays responsive, Esc stops it between
steps) and a script or the CLI can run it to the end. Here a bake's generator is given
GI Layers' GL context for each step, and run to its result.
"""

from __future__ import annotations

from typing import Callable, Iterator

from .. import gl
from ..errors import GILayersError


class BakeCancelled(GILayersError):
    """The caller's progress callback asked to stop."""


def gl_steps(generator):
    """Run a bake generator's GL work with GI Layers' context current (``gl.current``),
    released at every yield: between steps (a modal operator's timer ticks) Blender's
    own context must be current again. Closing it releases the bake's textures under
    the context too."""
    try:
        while True:
            with gl.current():
                try:
                    value = next(generator)
                except StopIteration as stop:
                    return stop.value
            yield value
    finally:
        with gl.current():
            generator.close()


def run(generator: Iterator[float], progress: Callable[[float], object] | None = None):
    """Exhaust a bake generator; ``progress(fraction)`` returning True cancels."""
    while True:
        try:
            fraction = next(generator)
        except StopIteration as stop:
            return stop.value
        if progress is not None and progress(fraction):
            generator.close()
            raise BakeCancelled("bake cancelled")
