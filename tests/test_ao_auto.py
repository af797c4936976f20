"""The ``ao`` layer (``passes/ao_auto.py``, ``core/ao_choice.py``): it runs one method,
the one the measured error-vs-time model and the frame's unseen fraction call for, is
that method's layer bit for bit, says which and why, and can be told which."""

import json

import numpy as np
import pytest
from panel import drawn, registered, render_demo
from synthetic import aligned_box, quad
from synthetic_gtao import look_at, world_scene
from test_cli import gilayers
from test_screen_visibility import closed_box_scene

from gi_layers.core import ao_choice
from gi_layers.core.ao_measured import MODEL
from gi_layers.core.errors import GILayersError
from gi_layers.core.graph import Frame
from gi_layers.core.params import PRESET_NAMES, resolve, validate
from gi_layers.core.passes import GRAPH, ao_auto, offscreen
from gi_layers.core.passes.ao_common import GUARD_GBUFFER
from gi_layers.core.passes.raytrace import RAY_REACH
from gi_layers.core.render import render_layers
from gilayers_dev import ao_model, bench

SCREEN_SPACE = ("ao_ssao", "ao_hbao", "ao_gtao")
LIMIT = offscreen.WARN_UNSEEN_FRACTION


def open_scene():
    """A box on a wide ground seen from above at a slant: nothing near the camera, so
    screen space sees nearly all of the AO hemisphere."""
    meshes = [quad(40.0), aligned_box("box", (-0.5, -0.5, 0), (0.5, 0.5, 0.7))]
    return world_scene(meshes, look_at((0, -4, 4), (0, 0, 0), up=(0, 0, 1)), 0.5, resolution=(96, 72))


def ran(result) -> list[str]:
    return [p["name"] for p in result.report["passes"]]


def expected_pick(model: dict, tier: str, unseen: float, pinned: dict | None = None) -> tuple[str, str]:
    """The rule, straight from a model: every (method, tier) pair (a pinned method at its
    pin only); screen space gets the unseen fraction added and is out above the limit;
    the fastest within the requested tier's budget, else the lowest MAE."""
    budget = model["budgets"][tier]["mae"]
    rows = []
    for method, tiers in model["methods"].items():
        for t, entry in tiers.items():
            if (pinned or {}).get(method, t) != t or (entry["screen_space"] and unseen > LIMIT):
                continue
            mae = entry["mae"] + (unseen if entry["screen_space"] else 0.0)
            rows.append((mae, entry["seconds_per_pixel"], method, t))
    within = [r for r in rows if r[0] <= budget]
    best = min(within, key=lambda r: (r[1], r[0])) if within else min(rows)
    return best[2], best[3]


def preset_values(method: str, tier: str) -> dict:
    pass_class = GRAPH.producer[method]
    return resolve(method, pass_class.parameters, pass_class.presets, {"preset": tier})


def test_the_model_is_what_the_published_measurements_give():
    model = ao_model.derive(ao_model.load(ao_model.BENCH), ao_model.load_reruns())
    assert model == MODEL
    assert ao_model.OUT.read_text() == ao_model.module_text(model, ao_model.stale_note(model))
    for method, tiers in MODEL["methods"].items():
        pass_class = GRAPH.producer[method]
        assert set(tiers) == set(pass_class.presets)
        for tier, entry in tiers.items():
            assert entry["screen_space"] == (GUARD_GBUFFER in pass_class.needs)
            values = preset_values(method, tier)
            assert {k: values[k] for k in entry["settings"]} == entry["settings"], (method, tier)
            assert entry["mae"] > 0 and entry["seconds_per_pixel"] > 0
    # A higher tier never allows more error.
    budgets = [MODEL["budgets"][t]["mae"] for t in PRESET_NAMES]
    assert budgets == sorted(budgets, reverse=True)


def test_extrapolating_takes_the_reference_noise_out_and_puts_it_back():
    # Against a noiseless reference the error scales as 1/sqrt(n); the reference's
    # own noise stays whatever the samples.
    assert ao_model._rescaled(0.02, 0.0, 0.5) == pytest.approx(0.01)
    assert ao_model._rescaled(0.005, 0.003, 0.0) == pytest.approx(0.003)
    assert ao_model._rescaled(0.005, 0.003, 0.5) == pytest.approx(np.hypot(0.002, 0.003))


def test_a_tier_is_met_by_the_cheapest_setting_of_any_method(monkeypatch):
    # A made-up model in which the ray tracer's low tier meets the high budget faster
    # than any method's own high tier: the pick is that lower tier.
    entry = lambda mae, spp, ss: {"mae": mae, "seconds_per_pixel": spp, "screen_space": ss}  # noqa: E731
    model = {"budgets": {"low": {"mae": 0.05}, "high": {"mae": 0.01}},
             "methods": {"ss": {"low": entry(0.04, 1e-7, True), "high": entry(0.02, 4e-7, True)},
                         "rt": {"low": entry(0.008, 2e-6, False), "high": entry(0.009, 3e-5, False)}}}
    monkeypatch.setattr(ao_choice, "MODEL", model)
    high = ao_choice.choose("high", 1000, 0.0, LIMIT)
    assert (high.method, high.method_tier) == ("rt", "low") == expected_pick(model, "high", 0.0)
    assert "runs at its low preset" in high.line()
    verdicts = {(c["method"], c["tier"]): c.get("not_chosen") for c in high.report()["candidates"]}
    assert verdicts == {("ss", "low"): "over the budget 0.0100", ("ss", "high"): "over the budget 0.0100",
                        ("rt", "low"): None, ("rt", "high"): "dominated by rt low: no lower MAE, no faster"}
    low = ao_choice.choose("low", 1000, 0.0, LIMIT)
    assert (low.method, low.method_tier) == ("ss", "low")
    # A pinned tier is the method's only candidate.
    pinned = ao_choice.choose("high", 1000, 0.0, LIMIT, pinned={"rt": "high"})
    assert (pinned.method, pinned.method_tier) == ("rt", "high") == expected_pick(model, "high", 0.0, {"rt": "high"})
    assert {(c.method, c.tier) for c in pinned.candidates} == {("ss", "low"), ("ss", "high"), ("rt", "high")}


@pytest.mark.parametrize("unseen", [0.0, 0.01, LIMIT + 0.01])
def test_the_pick_follows_the_rule_on_the_measured_model(unseen):
    for tier in PRESET_NAMES:
        choice = ao_choice.choose(tier, 1920 * 1080, unseen, LIMIT)
        assert (choice.method, choice.method_tier) == expected_pick(MODEL, tier, unseen), tier
        pick = choice.pick
        assert not [c for c in choice.candidates if not c.ruled_out and c.mae <= choice.budget
                    and c.seconds < pick.seconds]
        assert {(c.method, c.tier) for c in choice.candidates} == {
            (m, t) for m, tiers in MODEL["methods"].items() for t in tiers}


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_an_open_scene_runs_the_rules_pick_at_its_tier_and_is_its_layer_bit_for_bit(preset):
    scene = open_scene()
    auto = render_layers(scene, ["ao"], {"preset": preset})
    choice = auto.report["choices"]["ao"]
    method, tier = expected_pick(MODEL, preset, choice["unseen_fraction"])
    assert (choice["method"], choice["method_tier"]) == (method, tier) and choice["by"] == "auto"
    # It really ran at that tier, and only it ran.
    assert auto.report["settings"][method] == preset_values(method, tier)
    assert (f"runs at its {tier} preset" in choice["line"]) == (tier != preset)
    others = set(ao_auto.METHODS) - {method}
    assert not others & set(ran(auto)) and method in ran(auto)
    if method in SCREEN_SPACE:
        assert not {"grid", "surfaces"} & set(ran(auto))
    skipped = {s["name"]: s["why"] for s in auto.report["skipped"]}
    assert all("did not pick" in skipped[name] for name in others)
    alone = render_layers(scene, [method], {"preset": tier})
    assert np.array_equal(auto.layers["ao"], alone.layers[method])


@pytest.mark.parametrize("preset", ["low", "medium"])
def test_a_closed_room_picks_the_ray_tracer_and_is_its_layer_bit_for_bit(preset):
    scene = closed_box_scene()
    auto = render_layers(scene, ["ao"], {"preset": preset})
    choice = auto.report["choices"]["ao"]
    assert choice["unseen_fraction"] > LIMIT
    method, tier = expected_pick(MODEL, preset, choice["unseen_fraction"])
    assert (choice["method"], choice["method_tier"]) == (method, tier) and method == "ao_rt"
    # Only the chosen method ran: no screen-space pass, no guard band.
    assert not set(ran(auto)) & {*SCREEN_SPACE, "guard_band"}
    assert {"grid", "surfaces", "ao_rt", "ao"} <= set(ran(auto))
    alone = render_layers(scene, ["ao_rt"], {"preset": tier})
    assert np.array_equal(auto.layers["ao"], alone.layers["ao_rt"])
    assert "warnings" not in auto.report  # ao_rt sees everything: nothing to warn about
    # Asked together, ao_rt runs at its own preset, is traced once and both layers are the same values.
    both = render_layers(scene, ["ao", "ao_rt"], {"preset": preset})
    assert both.report["choices"]["ao"]["method_tier"] == preset
    assert sorted(ran(both)) == sorted(set(ran(both))) and ran(both).count("ao_rt") == 1
    assert np.array_equal(both.layers["ao"], both.layers["ao_rt"])
    assert np.array_equal(both.layers["ao_rt"], render_layers(scene, ["ao_rt"], {"preset": preset}).layers["ao_rt"])


def test_the_report_says_which_and_why_with_the_numbers_compared():
    scene = closed_box_scene()
    result = render_layers(scene, ["ao"], {"preset": "low"})
    choice = result.report["choices"]["ao"]
    unseen = result.report["scene"]["screen_visibility"]["unseen_fraction"]
    assert choice["unseen_fraction"] == pytest.approx(unseen, abs=1e-4)
    assert choice["tier"] == "low" and choice["budget_mae"] == pytest.approx(MODEL["budgets"]["low"]["mae"], abs=1e-5)
    w, h = scene.camera.output_size()
    by_pair = {(c["method"], c["tier"]): c for c in choice["candidates"]}
    assert set(by_pair) == {(m, t) for m, tiers in MODEL["methods"].items() for t in tiers}
    for (method, tier), c in by_pair.items():
        measured = MODEL["methods"][method][tier]
        added = unseen if measured["screen_space"] else 0.0
        assert c["expected_mae"] == pytest.approx(measured["mae"] + added, abs=1e-4)
        assert c["expected_seconds"] == pytest.approx(measured["seconds_per_pixel"] * w * h, rel=1e-3, abs=1e-4)
        assert ("ruled_out" in c) == measured["screen_space"]  # the room rules out every screen-space method
        chosen = (method, tier) == (choice["method"], choice["method_tier"])
        assert chosen == ("ruled_out" not in c and "not_chosen" not in c)
    assert choice["line"].startswith(f"ao: ao_rt {choice['method_tier']} (") and "ruled out" in choice["line"]


def test_the_unseen_fraction_adds_to_screen_space_error_and_rules_it_out():
    pixels = 1920 * 1080
    open_choices = [ao_choice.choose(t, pixels, 0.0, LIMIT) for t in PRESET_NAMES]
    screen = [c for c in open_choices if c.pick.screen_space]
    if not screen:
        pytest.skip("the measured model picks no screen-space setting in the open")
    open_choice = screen[0]
    # As much unseen as the chosen setting's margin to the budget: it no longer fits.
    margin = open_choice.budget - open_choice.pick.mae
    nudged = ao_choice.choose(open_choice.tier, pixels, margin + 1e-4, LIMIT)
    assert (nudged.method, nudged.method_tier) != (open_choice.method, open_choice.method_tier)
    room = ao_choice.choose(open_choice.tier, pixels, LIMIT + 0.01, LIMIT)
    assert room.method == "ao_rt"
    assert all(c.ruled_out for c in room.candidates if c.screen_space)


def test_the_grid_covers_aos_rays_only_when_its_pick_traces_them():
    assert RAY_REACH["ao"] is ao_auto.reach
    visible = (np.zeros(3), np.ones(3))
    frame = Frame(scene=open_scene(), settings={})
    grown = ao_auto.reach(frame, visible)  # not chosen yet: it may pick ao_rt
    assert np.allclose(grown[0], -frame.ao_distance) and np.allclose(grown[1], 1 + frame.ao_distance)
    frame.choices["ao"] = {"method": "ao_gtao"}
    assert ao_auto.reach(frame, visible) is visible
    frame.choices["ao"] = {"method": "ao_rt"}
    assert np.allclose(ao_auto.reach(frame, visible)[1], 1 + frame.ao_distance)
    forced = Frame(scene=open_scene(), settings={"ao.method": "hbao"})
    assert ao_auto.reach(forced, visible) is visible


def test_a_pass_asking_for_its_pick_outside_the_runner_gets_one_clear_line():
    frame = Frame(scene=open_scene(), settings={})
    with pytest.raises(GILayersError, match="not being rendered by render_layers") as error:
        frame.need("ao_rt")
    assert "\n" not in str(error.value)


def test_work_the_asking_pass_queued_is_finished_before_its_pick_runs(monkeypatch):
    # GPU work is timed after glFinish: what the asking pass queued must finish in its
    # own time, not in the first producer's.
    from gi_layers.core import render

    events = []
    runner = render._Runner(Frame(scene=open_scene(), settings={}))
    monkeypatch.setattr(render.gl, "finish", lambda: events.append("finish"))
    monkeypatch.setattr(runner, "run", lambda pass_class: events.append(pass_class.name))
    runner.frame.resources["depth"] = "made"
    assert runner.need("depth") == "made"
    assert events == ["finish", *(p.name for p in GRAPH.producers("depth"))]


def test_the_bench_measures_methods_not_the_layer_that_picks_one():
    # ``ao``'s EXR pass is ViewLayer.AO.V, the name of Cycles' AO pass the references
    # are read by: the bench never renders it as a method of its own.
    assert "ao" not in bench.ao_methods() and set(ao_auto.METHODS) <= set(bench.ao_methods())
    with pytest.raises(GILayersError, match="unknown AO method"):
        bench.checked_arguments(type("Args", (), {"methods": "ao"})())


def test_ao_method_names_the_method_and_bad_values_are_refused():
    scene = closed_box_scene()
    forced = render_layers(scene, ["ao"], {"preset": "low", "ao.method": "gtao"})
    choice = forced.report["choices"]["ao"]
    assert choice["method"] == "ao_gtao" and choice["method_tier"] == "low" and choice["by"] == "ao.method=gtao"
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

    from gi_layers.blender import render_integration, ui

    with registered():
        _, settings, report = render_demo(tmp_path, "closed_room", "ao")
        line = report["choices"]["ao"]["line"]
        assert render_integration.choices(settings) == [line] and "ao_rt" in line
        layout = drawn(ui.draw_choices, render_integration.choices(settings))
        assert layout.text == line and layout.labels[0][1] == "INFO"
        assert drawn(ui.draw_choices, []).columns == 0
        group = bpy.data.node_groups[render_integration.group_name(bpy.context.view_layer)]
        outputs = [item.name for item in group.interface.items_tree if getattr(item, "in_out", None) == "OUTPUT"]
        assert outputs == ["AO"]
