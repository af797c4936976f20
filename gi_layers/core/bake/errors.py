"""The one error a bake refuses with: every step (the arguments, the UV layout, the
denoiser's canvas, the image file) raises it, so the CLI and the bake panel report any
refusal in one line, before or instead of a long run."""

from __future__ import annotations

from ..errors import GILayersError


class BakeError(GILayersError):
    """A bake that cannot be done as asked (no UVs, overlapping UVs, ...)."""
