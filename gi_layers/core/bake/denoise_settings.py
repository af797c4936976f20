"""A bake's denoise settings (``denoise="fast"``, ``denoise_iterations``), in one place
for the UV denoiser and the vertex smoothing that run them and for the CLI and the bake
panel that offer them: the modes, the iteration limit and the UV filter's reach.
"""

from __future__ import annotations

import numpy as np

from .. import denoise
from .errors import BakeError

MODES = ("off", "fast")
# Every island is filtered with room of the filter's reach around it, 126 texels at 6
# levels (a quarter of a 512^2 image); 7 and 8 levels would make it 254 and 510.
MAX_ITERATIONS = 6
# The luminance stop per a-trous level (``denoise.LUMINANCE_STOPS``' form). A bake's
# guides hold the baked object alone, so the AO edges other objects make (the ground
# cutting through the scan, a cube beside another) are in the signal only, as in
# ``denoise.IMAGE_LUMINANCE_STOPS``' images, but the first level's stop on a few-ray
# estimate mostly keeps noise. Measured at 512^2, 4 and 16 samples, MAE against 1024:
# from the second level 0.0062 / 0.0049 on the scan, 0.0060 / 0.0031 lowpoly, 0.0082 /
# 0.0042 occluders, 0.0139 / 0.0073 Smart UV Suzanne; from the third (the layers'
# default) 0.0088 / 0.0078, 0.0056 / 0.0028, 0.0076 / 0.0040, 0.0136 / 0.0077 (p99 on
# the scan 0.217 against 0.112); on every level 0.0075 / 0.0048, 0.0087 / 0.0037,
# 0.0116 / 0.0050, 0.0171 / 0.0080.
LUMINANCE_STOPS = (0.0, 4.0)


def reach(iterations: int) -> int:
    """The bake filter's reach in texels (``denoise.reach`` with the bakes' stops)."""
    return denoise.reach(iterations, LUMINANCE_STOPS)


def check_denoise(mode, iterations) -> None:
    """One-line refusals of a bake's denoise settings (``MODES``, ``MAX_ITERATIONS``)."""
    if mode == "quality":
        raise BakeError("denoise=quality (Open Image Denoise) is not available for bakes yet: use off or fast")
    if mode not in MODES:
        raise BakeError(f"denoise must be one of {', '.join(MODES)}, got {mode!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or \
            not 1 <= iterations <= MAX_ITERATIONS:
        raise BakeError(f"denoise iterations must be a whole number 1..{MAX_ITERATIONS}, got {iterations!r}")
