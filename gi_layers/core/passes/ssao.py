"""``ao_ssao``: normal-oriented hemisphere SSAO (Crytek; Chapman 2013).

The cheapest method and the most approximate: it counts volume samples of the
hemisphere rather than integrating cosine-weighted visibility, so it converges to its
own definition of AO, not to Cycles'. Kept for its look and its cost; the error
against Cycles is measured like every other method's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..graph import Frame, Pass
from ..params import Param
from .ao_common import SCREEN_SPACE_NEEDS, SHARED_PARAMETERS, AOSettings, ao_layer_spec, camera_uniforms, evaluate, finish_ao

MAX_SAMPLES = 64


def hemisphere_kernel(count: int, seed: int = 7) -> np.ndarray:
    """Chapman's kernel: random points in the +Z unit hemisphere, scaled so that
    sample i lies at most lerp(0.1, 1, (i/N)^2) from the centre."""
    rng = np.random.default_rng(seed)
    points = []
    while len(points) < count:
        v = rng.uniform((-1, -1, 0), (1, 1, 1))
        length = np.linalg.norm(v)
        if 1e-3 < length <= 1:  # uniform in the hemisphere's volume: reject the cube's corners
            points.append(v)
    kernel = np.array(points)
    t = (np.arange(count) / count) ** 2
    return (kernel * (0.1 + 0.9 * t)[:, None]).astype(np.float32)


@dataclass(frozen=True)
class SSAOSettings(AOSettings):
    samples: int
    radius_scale: float
    bias: float
    noise_size: int


class SSAOPass(Pass):
    name = "ao_ssao"
    needs = SCREEN_SPACE_NEEDS
    makes = ("ao_ssao",)
    layers = (ao_layer_spec("ao_ssao", "normal-oriented hemisphere SSAO (Crytek/Chapman); 0 for background"),)
    parameters = {
        "samples": Param(16, 1, MAX_SAMPLES, "kernel points per pixel"),
        "radius_scale": Param(1.0, 1e-3, 100.0, "kernel radius as a multiple of the AO distance"),
        "bias": Param(0.025, 0.0, 1.0, "depth bias against self-occlusion, relative to the radius"),
        "noise_size": Param(4, 1, 64, "side of the tiled rotation pattern, in pixels"),
        **SHARED_PARAMETERS,
    }
    Settings = SSAOSettings
    # Tuned by scripts/tune_ao.py against Cycles (docs/measurements/tuning.md): each tier
    # is the cheapest measured setting within its tolerance of the best score.
    presets = {
        "low": {"radius_scale": 2.0, "bias": 0.00625, "blur_tolerance": 0.005, "samples": 8, "resolution": 0.5, "blur_radius": 0},
        "medium": {"radius_scale": 2.0, "bias": 0.00625, "blur_tolerance": 0.005, "samples": 12, "resolution": 0.5, "blur_radius": 0},
        "high": {"radius_scale": 2.0, "bias": 0.00625, "blur_tolerance": 0.005, "resolution": 0.5, "blur_radius": 3},
        "ultra": {"radius_scale": 2.0, "bias": 0.00625, "blur_radius": 4, "blur_tolerance": 0.005},
    }

    def run(self, frame: Frame) -> None:
        settings = self.settings(frame)
        kernel = np.zeros((MAX_SAMPLES, 3), dtype=np.float32)
        kernel[:settings.samples] = hemisphere_kernel(settings.samples)

        def inputs(full, source):
            return ({"u_normal": source.normal, "u_depth": source.depth},
                    {**camera_uniforms(frame, source.size, source.window), "u_kernel": kernel,
                     "u_samples": settings.samples, "u_radius": settings.radius_scale * frame.ao_distance,
                     "u_bias": settings.bias, "u_noise_size": settings.noise_size})

        (raw,) = evaluate(frame, self.name, "ao/ssao.frag", settings.resolution, inputs)
        frame.resources["ao_ssao"] = finish_ao(frame, raw, settings)
