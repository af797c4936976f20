"""GI Layers' development tools: the benchmark, its reports and figures, the measures
of agreement the tests and benchmarks share, the bake test scenes and the rock field
the instancing benchmarks share.

Not part of the extension: ``scripts/build-extension`` ships only ``gi_layers/``, and
nothing under ``gi_layers/`` imports this package. It runs from a checkout of the
repository (``scripts/gilayers bench``, ``scripts/*.py``, ``tests/``), with the
product imported as ``gi_layers``. ``bench`` and ``bake_scenes`` need bpy; ``compare``,
``figures`` and ``bench_report`` do not, nor ``rock_field`` but for its ``build_field``.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the repository this package lies in
