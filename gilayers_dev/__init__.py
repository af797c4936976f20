"""GI Layers' development tools: the benchmark, its reports and figures, the measures
of agreement the tests and benchmarks share, and the bake test scenes.

Not part of the extension: ``scripts/build-extension`` ships only ``gi_layers/``, and
nothing under ``gi_layers/`` imports this package. It runs from a checkout of the
repository (``scripts/gilayers bench``, ``scripts/*.py``, ``tests/``), with the
product imported as ``gi_layers``. ``bench`` and ``bake_scenes`` need bpy; ``compare``,
``figures`` and ``bench_report`` do not.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the repository this package lies in
