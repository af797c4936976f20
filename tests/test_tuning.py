"""The AO methods' presets are the tuning run's result (docs/measurements/tuning.json),
not hand edits: change them by re-running scripts/tune_ao.py."""

import json
from pathlib import Path

import pytest

from gi_layers.core.passes import GRAPH

TUNING = json.loads((Path(__file__).resolve().parent.parent / "docs" / "measurements" / "tuning.json").read_text())


@pytest.mark.parametrize("layer", sorted(TUNING["methods"]))
def test_presets_are_the_tuned_ones(layer):
    pass_class = GRAPH.producer[layer]
    assert pass_class.presets == TUNING["methods"][layer]["presets"]
    for values in pass_class.presets.values():  # every tuned value is a legal setting
        for name, value in values.items():
            pass_class.parameters[name].parse(f"{layer}.{name}", value)
