"""The quality denoiser's two ways against each other: Blender's OIDN library called
directly and the compositor's Denoise node, on the same image in the same run.

    source scripts/lib/env.sh && ensure_venv 5.3 && $VENV/bin/python scripts/bench_oidn.py \
        [--resolution 1920x1080] [--repeat 3]

The image is what ``ao_rt`` at one ray hands the quality denoiser: one 0/1 sample per
pixel of a smooth AO field, with a normal guide (and so ``oidn.denoise``'s white
albedo) and a fifth of the frame background. OIDN's network costs the same whatever
the pixels hold, so a synthetic frame times it as a rendered one would. Three ways run
alternately, ``--repeat`` times each, after one untimed call of each (the node's probe
render, the library's loading and OIDN's first weights): the library, the node, and
the node muted (``MUTED``: the same scene, image upload, render and EXR round trip with
the Denoise node passing its image through, i.e. what the node path costs beyond
OIDN). Each time is the whole ``oidn.denoise`` call, guides and copies included, as
wall-clock seconds and as the process's CPU seconds (all its threads: what the work
costs whatever else shares the cores). Prints one JSON line: both for every run, their
medians and whether the library and the node gave the same bits.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def noisy_ao(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 1) 0/1 samples of a smooth field and its (H, W, 3) normal guide, 0 on the
    background (the top fifth)."""
    y, x = np.mgrid[0:height, 0:width]
    truth = (0.5 + 0.4 * np.sin(x / 97.0) * np.cos(y / 61.0))[..., None]
    normal = np.zeros((height, width, 3), np.float32)
    normal[..., 2] = 1.0
    truth[: height // 5], normal[: height // 5] = 0.0, 0.0
    noisy = (np.random.default_rng(1).random(truth.shape) < truth).astype(np.float32)
    return noisy, normal


MUTED = "compositor node, Denoise muted"


@contextlib.contextmanager
def denoise_node_muted(oidn):
    """The node path with its Denoise node muted: ``oidn._set``, where the node path
    configures that node, is wrapped to mute it as well."""
    configure = oidn._set

    def muted(node, *args):
        node.mute = True
        configure(node, *args)

    oidn._set = muted
    try:
        yield
    finally:
        oidn._set = configure


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--resolution", default="1920x1080")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))

    import bpy

    from gi_layers.blender import oidn, oidn_library

    noisy, normal = noisy_ao(width, height)

    def run(way: str) -> np.ndarray:
        if way == MUTED:
            with denoise_node_muted(oidn):
                return oidn.denoise(noisy, normal, via=oidn.NODE)
        return oidn.denoise(noisy, normal, via=way)

    ways = (oidn.LIBRARY, oidn.NODE, MUTED)
    outputs = {way: run(way) for way in ways}  # untimed: loading, probes, first weights
    if not np.array_equal(outputs[MUTED], noisy):
        raise SystemExit("the muted Denoise node did not pass its image through")
    seconds = {way: [] for way in ways}
    cpu_seconds = {way: [] for way in ways}
    for _ in range(args.repeat):
        for way in ways:
            started, cpu_started = time.perf_counter(), time.process_time()
            run(way)
            seconds[way].append(round(time.perf_counter() - started, 3))
            cpu_seconds[way].append(round(time.process_time() - cpu_started, 3))
    print(json.dumps({"blender": bpy.app.version_string, "library": str(oidn_library.path()),
                      "resolution": [width, height], "seconds": seconds, "cpu_seconds": cpu_seconds,
                      "median": {via: statistics.median(s) for via, s in seconds.items()},
                      "cpu_median": {via: statistics.median(s) for via, s in cpu_seconds.items()},
                      "same_bits": bool(np.array_equal(outputs[oidn.LIBRARY], outputs[oidn.NODE]))}))


if __name__ == "__main__":
    main()
