"""The ``ao`` layer (``passes/ao_auto.py``, ``core/ao_choice.py``): it runs one method,
the one the measured error-vs-time model and the frame's unseen fraction call for, is
that method's layer bit for bit, says which and why, and can be told which."""

import json

import numpy as np
import pytest
from synthetic import aligned_box, quad
from synthetic_gtao import look_at, world_scene
from test_cli import gilayers
from test_screen_visibility import _Labels, closed_box_scene

from gi_layers.core import ao_choice
from gi_layers.core.ao_measured import MODEL
from gi_layers.core.errors import GILayersError
from gi_layers.core.params import validate
from gi_layers.core.passes import GRAPH, offscreen
from gi_layers.core.passes.ao_common import GUARD_GBUFFER
from gi_layers.core.render import render_layers
from gilayers_dev import ao_model

SCREEN_SPACE = ("ao_ssao", "ao_hbao", "ao_gtao")


def open_scene():
    """A box on a wide ground seen from above at a slant: nothing near the camera, so
    screen space sees nearly all of the AO hemisphere."""
    meshes = [quad(40.0), aligned_box("box", (-0.5, -0.5, 0), (0.5, 0.5, 0.7))]
    return world_scene(meshes, look_at((0, -4, 4), (0, 0, 0), up=(0, 0, 1)), 0.5, resolution=(96, 72))


def ran(result) -> list[str]:
    return [p["name"] for p in result.report["passes"]]


def test_the_model_is_what_the_published_measurements_give():
    assert ao_model.derive(ao_model.load(ao_model.TUNING), ao_model.load(ao_model.BENCH)) == MODEL
    for method, tiers in MODEL["methods"].items():
        pass_class = GRAPH.producer[method]
        for tier, entry in tiers.items():
            assert entry["screen_space"] == (GUARD_GBUFFER in pass_class.needs)
            values = {**{n: p.default for n, p in pass_class.parameters.items()}, **pass_class.presets[tier]}
            assert {k: values[k] for k in entry["settings"]} == entry["settings"], (method, tier)
            assert entry["mae"] > 0 and entry["seconds_per_pixel"] > 0
    # A higher tier never allows more error.
    budgets = [MODEL["budgets"][t]["mae"] for t in ("low", "medium", "high", "ultra")]
    assert budgets == sorted(budgets, reverse=True)


@pytest.mark.parametrize("preset", ["low", "medium"])
def test_a_closed_room_picks_ao_rt_and_is_its_layer_bit_for_bit(preset):
    scene = closed_box_scene()
    auto = render_layers(scene, ["ao"], {"preset": preset})
    choice = auto.report["choices"]["ao"]
    assert choice["method"] == "ao_rt" and choice["by"] == "auto"
    assert choice["unseen_fraction"] > offscreen.WARN_UNSEEN_FRACTION
    # Only the chosen method ran: no screen-space pass, no guard band.
    assert not set(ran(auto)) & {*SCREEN_SPACE, "guard_band"}
    assert {"grid", "surfaces", "ao_rt", "ao"} <= set(ran(auto))
    alone = render_layers(scene, ["ao_rt"], {"preset": preset})
    assert np.array_equal(auto.layers["ao"], alone.layers["ao_rt"])
    assert "warnings" not in auto.report  # ao_rt sees everything: nothing to warn about
    # Asked together, ao_rt is traced once and both layers are the same values.
    both = render_layers(scene, ["ao", "ao_rt"], {"preset": preset})
    assert sorted(ran(both)) == sorted(set(ran(both))) and ran(both).count("ao_rt") == 1
    assert np.array_equal(both.layers["ao"], both.layers["ao_rt"])
    assert np.array_equal(both.layers["ao"], alone.layers["ao_rt"])


def fastest_within_budget(choice: dict) -> str:
    """The rule, read off the report's own numbers."""
    within = [c for c in choice["candidates"] if "ruled_out" not in c and c["expected_mae"] <= choice["budget_mae"]]
    return min(within, key=lambda c: c["expected_seconds"])["method"]


@pytest.mark.parametrize("preset", ["low", "medium"])
def test_an_open_scene_picks_a_screen_space_method_at_low_tiers(preset):
    scene = open_scene()
    auto = render_layers(scene, ["ao"], {"preset": preset})
    choice = auto.report["choices"]["ao"]
    assert choice["method"] in SCREEN_SPACE
    assert choice["method"] == fastest_within_budget(choice)
    # ... and it is faster than ao_rt, which was within the budget too.
    rt = next(c for c in choice["candidates"] if c["method"] == "ao_rt")
    assert rt["expected_mae"] <= choice["budget_mae"]
    assert not {"grid", "surfaces", "ao_rt"} & set(ran(auto))
    others = set(SCREEN_SPACE) - {choice["method"]}
    assert not others & set(ran(auto)) and choice["method"] in ran(auto)
    skipped = {s["name"]: s["why"] for s in auto.report["skipped"]}
    assert all("did not pick" in skipped[name] for name in (*others, "ao_rt"))
    alone = render_layers(scene, [choice["method"]], {"preset": preset})
    assert np.array_equal(auto.layers["ao"], alone.layers[choice["method"]])


def test_a_high_tier_in_the_open_goes_to_the_ray_tracer():
    choice = render_layers(open_scene(), ["ao"], {"preset": "high"}).report["choices"]["ao"]
    assert choice["method"] == "ao_rt"


def test_the_report_says_which_and_why_with_the_numbers_compared():
    scene = closed_box_scene()
    result = render_layers(scene, ["ao"], {"preset": "low"})
    choice = result.report["choices"]["ao"]
    unseen = result.report["scene"]["screen_visibility"]["unseen_fraction"]
    assert choice["unseen_fraction"] == pytest.approx(unseen, abs=1e-4)
    assert choice["tier"] == "low" and choice["budget_mae"] == pytest.approx(MODEL["budgets"]["low"]["mae"], abs=1e-5)
    w, h = scene.camera.output_size()
    by_method = {c["method"]: c for c in choice["candidates"]}
    assert set(by_method) == set(MODEL["methods"])
    for method, c in by_method.items():
        measured = MODEL["methods"][method]["low"]
        added = unseen if measured["screen_space"] else 0.0
        assert c["expected_mae"] == pytest.approx(measured["mae"] + added, abs=1e-4)
        assert c["expected_seconds"] == pytest.approx(measured["seconds_per_pixel"] * w * h, rel=1e-3, abs=1e-4)
        assert ("ruled_out" in c) == measured["screen_space"]  # the room rules out every screen-space method
    assert choice["line"].startswith("ao: ao_rt (") and "ruled out" in choice["line"]


def test_the_unseen_fraction_adds_to_screen_space_error_and_rules_it_out():
    tiers = {m: "low" for m in MODEL["methods"]}
    limit = offscreen.WARN_UNSEEN_FRACTION
    pixels = 1920 * 1080
    open_choice = ao_choice.choose("low", tiers, pixels, 0.0, limit)
    assert MODEL["methods"][open_choice.method]["low"]["screen_space"]
    # As much unseen as the chosen method's margin to the budget: it no longer fits.
    margin = open_choice.budget - open_choice.candidates[[c.method for c in open_choice.candidates].index(
        open_choice.method)].mae
    nudged = ao_choice.choose("low", tiers, pixels, margin + 1e-4, limit)
    assert nudged.method != open_choice.method
    room = ao_choice.choose("low", tiers, pixels, limit + 0.01, limit)
    assert room.method == "ao_rt"
    assert all(c.ruled_out for c in room.candidates if c.screen_space)


def test_ao_method_names_the_method_and_bad_values_are_refused():
    scene = closed_box_scene()
    forced = render_layers(scene, ["ao"], {"preset": "low", "ao.method": "gtao"})
    choice = forced.report["choices"]["ao"]
    assert choice["method"] == "ao_gtao" and choice["by"] == "ao.method=gtao"
    assert "ao_rt" not in ran(forced) and "ao_gtao" in ran(forced)
    assert forced.report["warnings"] and "ao_gtao" in forced.report["warnings"][0]  # it is biased here, and says so
    alone = render_layers(scene, ["ao_gtao"], {"preset": "low"})
    assert np.array_equal(forced.layers["ao"], alone.layers["ao_gtao"])
    assert render_layers(open_scene(), ["ao"], {"ao.method": "rt"}).report["choices"]["ao"]["method"] == "ao_rt"
    with pytest.raises(GILayersError, match=r"ao\.method: fast is not one of auto, "):
        validate({"ao.method": "fast"}, GRAPH.passes)


def test_the_cli_prints_the_choice_in_one_line_and_refuses_a_bad_method(tmp_path):
    out = tmp_path / "room.exr"
    run = gilayers("render", "--demo", "closed_room", "--layers", "ao,depth", "--out", out,
                   "--resolution", "64x36", "--no-preview", "--preset", "low")
    assert run.returncode == 0, run.stderr
    report = json.loads(out.with_suffix(".json").read_text())
    line = report["choices"]["ao"]["line"]
    assert f"gilayers: {line}" in run.stdout.splitlines() and report["choices"]["ao"]["method"] == "ao_rt"
    assert "ViewLayer.AO.V" in report["layers"]["ao"]["channels"]
    bad = gilayers("render", "--demo", "closed_room", "--layers", "ao", "--out", tmp_path / "bad.exr",
                   "--set", "ao.method=fastest")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert bad.stderr.startswith("gilayers: error: ao.method: fastest is not one of auto, ")
    assert not (tmp_path / "bad.exr").exists()


def test_the_panel_shows_the_choice_and_the_node_gets_one_ao_socket(tmp_path):
    import bpy

    import gi_layers
    from gi_layers.blender import render_integration, scenes, ui

    gi_layers.register()
    try:
        scene = scenes.build("closed_room")
        scenes.set_resolution(scene, 48, 27)
        settings = bpy.context.view_layer.gi_layers
        settings.enabled, settings.use_ao, settings.ao_method, settings.preset = True, True, "ao", "LOW"
        assert bpy.ops.gi_layers.render(directory=str(tmp_path)) == {"FINISHED"}
        report = json.loads(next(tmp_path.glob("*.json")).read_text())
        line = report["choices"]["ao"]["line"]
        assert render_integration.choices(settings) == [line] and "ao_rt" in line
        layout = _Labels()
        ui.draw_choices(layout, render_integration.choices(settings))
        assert " ".join(text for text, _ in layout.labels) == line and layout.labels[0][1] == "INFO"
        group = bpy.data.node_groups[render_integration.group_name(bpy.context.view_layer)]
        outputs = [item.name for item in group.interface.items_tree if getattr(item, "in_out", None) == "OUTPUT"]
        assert outputs == ["AO"]
    finally:
        gi_layers.unregister()
