"""The pass graph runs exactly what a request depends on."""

from dataclasses import FrozenInstanceError, dataclass

import pytest

from gi_layers.core.errors import GILayersError
from gi_layers.core.graph import Frame, LayerSpec, Pass, PassGraph
from gi_layers.core.params import Param, PassSettings
from gi_layers.core.passes import GRAPH


def test_depth_alone_runs_gbuffer_and_depth_and_skips_normal():
    plan = GRAPH.plan(["depth"])
    assert [p.name for p in plan.passes] == ["gbuffer", "depth"]
    assert ("normal", "no requested layer depends on it") in plan.skipped


def test_dependencies_come_first_and_once():
    plan = GRAPH.plan(["normal", "depth", "normal"])
    names = [p.name for p in plan.passes]
    assert names[0] == "gbuffer" and sorted(names[1:]) == ["depth", "normal"]
    assert [s.name for s in plan.layers] == ["normal", "depth"]


@pytest.mark.parametrize("request_", [["depht"], [], ["gbuffer"]])
def test_unknown_or_internal_names_are_refused_listing_the_layers(request_):
    with pytest.raises(GILayersError, match="depth"):
        GRAPH.plan(request_)


def _pass(name, needs=(), makes=(), layers=()):
    return type(name, (Pass,), {"name": name, "needs": needs, "makes": makes, "layers": layers})


def test_a_resource_with_two_producers_is_a_definition_error():
    with pytest.raises(ValueError, match="both"):
        PassGraph([_pass("a", makes=("x",)), _pass("b", makes=("x",))])


def test_cycles_are_detected():
    spec = LayerSpec("x", "X", ("V",), "")
    graph = PassGraph([_pass("a", needs=("y",), makes=("x",), layers=(spec,)), _pass("b", needs=("x",), makes=("y",))])
    with pytest.raises(ValueError, match="cycle"):
        graph.plan(["x"])


@dataclass(frozen=True)
class _StepSettings(PassSettings):
    steps: int
    radius: float


def test_settings_are_typed_as_their_parameters_whatever_the_preset_wrote():
    # A preset may write 2 for a float parameter; the settings field is still a float.
    step = type("step", (Pass,), {"name": "step", "parameters": {"steps": Param(4, 1, 8), "radius": Param(1.0)},
                                  "presets": {"medium": {"radius": 2}}, "Settings": _StepSettings})
    settings = step.settings(Frame(scene=None, settings={"step.steps": "6"}))
    assert settings == _StepSettings(steps=6, radius=2.0) and type(settings.radius) is float
    with pytest.raises(FrozenInstanceError):
        settings.steps = 7


@pytest.mark.parametrize("parameters", [{"steps": Param(4)}, {"steps": Param(4.0), "radius": Param(1.0)},
                                        {"steps": Param(4), "radius": Param(1.0), "seed": Param(0)}])
def test_a_settings_class_that_disagrees_with_the_parameters_is_a_definition_error(parameters):
    with pytest.raises(ValueError, match="_StepSettings"):
        PassGraph([type("step", (Pass,), {"name": "step", "parameters": parameters, "Settings": _StepSettings})])
