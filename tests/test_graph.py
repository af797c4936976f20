"""The pass graph runs exactly what a request depends on."""

import pytest

from gi_layers.core.errors import GILayersError
from gi_layers.core.graph import LayerSpec, Pass, PassGraph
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
