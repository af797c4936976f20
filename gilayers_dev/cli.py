"""``scripts/gilayers bench``: the development subcommands the repository's entry adds
to the product's command line (``gi_layers/cli.py``).

``COMMANDS`` maps a subcommand's name to its help, a function adding its options to
its parser, and a function running it; ``scripts/gilayers.py`` hands it to
``gi_layers.cli.main``. The installed extension has no such entry: there ``bench`` is
refused with one line naming where it runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gi_layers.cli import _resolution
from gi_layers.core import gl


def bench_options(p: argparse.ArgumentParser) -> None:
    """``gilayers bench`` options (what they do: ``gilayers_dev/bench.py``)."""
    p.add_argument("--scenes", help="built-in scenes, comma-separated (default: the AO measurement scenes; '' for none)")
    p.add_argument("--blend", type=Path, action="append", default=[], help="a .blend file to add (repeatable)")
    p.add_argument("--methods", help="AO layers, comma-separated (default: every ao_* layer)")
    p.add_argument("--resolution", type=_resolution, default=(1920, 1080), help="WIDTHxHEIGHT (default 1920x1080)")
    p.add_argument("--repeat", type=int, default=5, help="timed runs per point; medians are reported (default 5)")
    p.add_argument("--reference-samples", type=int, default=512,
                   help="Cycles samples of each of the reference's two halves (default 512)")
    p.add_argument("--peer-samples", default="1,4,16,64,256,1024", help="Cycles sample counts run as peers ('' for none)")
    p.add_argument("--max-rays", type=int, default=256, help="most rays per pixel swept for ray-traced methods (default 256)")
    p.add_argument("--no-oidn-peers", dest="oidn_peers", action="store_false",
                   help="leave out Cycles + Open Image Denoise (Blender's Denoise node) at each peer sample count")
    p.add_argument("--scaling", action="store_true",
                   help="also measure time against pixels, samples, triangles and instances")
    p.add_argument("--scaling-axes", help="the scaling run's axes, comma-separated, of pixels, samples, triangles and "
                   "instances (default: every axis; triangles and instances alone need no --scenes)")
    p.add_argument("--scaling-triangles", default="10000,100000,1000000,4000000", help="triangle counts of the scaling run")
    p.add_argument("--scaling-instances", default="1,100,1000,10000",
                   help="instance counts of the instancing axis, a field of one rock as collection instances (default %(default)s)")
    p.add_argument("--scaling-instance-triangles", default="2048,131072",
                   help="triangles per instance of the instancing axis, each rounded up to 8 * 4^k (default %(default)s)")
    p.add_argument("--out-dir", type=Path, help="folder of bench.json, bench.md and the PNGs (default build/bench/WxH)")
    p.add_argument("--fresh", action="store_true", help="re-measure GI Layers' rows even where cached")
    p.add_argument("--publish", action="store_true", help="copy the results to docs/measurements/ and the README")
    p.add_argument("--tables-from", type=Path, metavar="JSON", help="print a saved bench.json's tables instead of measuring")


def run_bench(args) -> int:
    if args.tables_from:  # no Blender, no GL: the saved run's tables alone
        from .bench_report import tables_from

        return tables_from(args.tables_from, args.publish)
    gl.probe()
    from . import bench

    return bench.main(args)


COMMANDS = {
    "bench": ("every AO method and Cycles' AO against a high-sample Cycles reference: error and time, tables and plots",
              bench_options, run_bench),
}
