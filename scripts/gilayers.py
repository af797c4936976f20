"""Entry point for ``scripts/gilayers`` and for ``blender -b [FILE] -P scripts/gilayers.py -- ARGS``."""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from gi_layers import cli  # noqa: E402
from gilayers_dev.cli import COMMANDS  # noqa: E402  (bench: a development tool, from the repository only)

if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(cli.main(argv, COMMANDS))
