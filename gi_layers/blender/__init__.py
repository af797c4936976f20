"""The Blender side: everything here imports bpy (extraction, scenes, Cycles references).

Importing it also hands the core the one thing only Blender has for it: Open Image
Denoise, for the ray-traced layers' ``denoise=quality`` (``core.denoise.QUALITY_DENOISER``).
"""

import numpy as np

from ..core import denoise as _denoise


def _quality_denoiser(image: np.ndarray, normal: np.ndarray | None) -> tuple[np.ndarray, str]:
    """OIDN with the surface normal as guide (and so a white albedo where there is a
    surface: the layers are colour-free light fractions), HDR values allowed, the way
    ``oidn.route`` picks (the library where it is found); returns that way too."""
    from . import oidn

    via = oidn.route()
    return oidn.denoise(image, normal, hdr=True, via=via), via


_denoise.QUALITY_DENOISER = _quality_denoiser
