"""Timed specs: the one syntax (stl.py's), the untimed abstraction, errors with line and column, the scenario key."""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.errors import ScenarioError, SpecSyntaxError
from tlnav_lib.io.scenario_toml import load_scenario, scenario_from_dict
from tlnav_lib.logic.ltl import parse_ltl
from tlnav_lib.logic.stl import parse_stl
from tlnav_lib.logic.timed import MAX_TIMED_STEPS, is_timed, labels_satisfy, parse_timed_spec
from tlnav_lib.planning.timed_route import axis_time, earliest_arrival_bound
from tlnav_lib.world.maps import Box

REGIONS = ("g1", "g2", "g3")


def test_is_timed_only_with_an_interval():
    assert is_timed("F[0,10] g1")
    assert is_timed("g1 U[2, 4] g2")
    assert is_timed("F g1 &\n  G[0,5] !g2   # keep out")
    assert not is_timed("F g1 & G !obstacle")
    assert not is_timed("F g1  # F[0,10] in a comment only")


def test_same_formula_as_stl_parser_with_bounds_in_seconds():
    t = parse_timed_spec("F[0,10] g1 & G[2,4] !g2", REGIONS, dt=0.5)
    assert t.formula == parse_stl("F[0,10] g1 & G[2,4] !g2", set(REGIONS) | {"obstacle"}, dt=0.5)
    assert [(o.kind, o.lo, o.hi, o.lo_s, o.hi_s) for o in t.operators] == [("F", 0, 20, 0, 10), ("G", 4, 8, 2, 4)]
    assert t.operators[0].text == "F[0,10] g1" and t.operators[1].text == "G[2,4] !g2"


@pytest.mark.parametrize("text, untimed", [
    ("F[0,60] g3 & F g1 & G !obstacle", "F g3 & F g1 & G !obstacle"),
    ("F[0,100] G[0,5] g1", "F g1"),
    ("G[0,30] !g2 & F g2", "F !g2 & F g2"),      # a keep-out asks only to be out once (its timing: the schedule)
    ("G[10,20] g1 & F g2", "F g1 & F g2"),       # a dwell implies a visit, not "always"
    ("!g2 U[10,40] g1", "!g2 U g1"),
    ("!F[0,5] g1 & F g2", "F !g1 & F g2"),        # = G[0,5] !g1: the route must leave g1 once
    ("F[0,9] (g1 & F[0,9] g2) & G !g3", "F(g1 & F g2) & G !g3"),
])
def test_untimed_abstraction(text, untimed):
    # compared by Spot, as LTL formulas (F F g1 is F g1)
    spot = pytest.importorskip("spot")
    got = parse_timed_spec(text, REGIONS, dt=1.0).untimed
    assert spot.are_equivalent(spot.formula(got), spot.formula(untimed)), got


def test_nested_operators_keep_their_positions_and_depth():
    text = "F g2 &\n  F[0,100] G[0,5] g1"
    t = parse_timed_spec(text, REGIONS, dt=1.0)
    assert [(o.text, o.line, o.column, o.depth) for o in t.operators] == [
        ("F[0,100] G[0,5] g1", 2, 3, 0), ("G[0,5] g1", 2, 12, 1)]
    assert t.horizon_steps == 105
    u = parse_timed_spec("g1 U[1,2] (g2 U[0,3] g3)", REGIONS, dt=1.0)
    assert [(o.kind, o.column) for o in u.operators] == [("U", 4), ("U", 15)]


@pytest.mark.parametrize("text, line, col, words", [
    ("F g1 &\n F[10,5] g2", 2, 7, "below the lower bound"),
    ("F[0,2.5] g1", 1, 5, "not a multiple"),
    (f"G[0,{MAX_TIMED_STEPS + 1}] !g1", 1, 1, "longer than any horizon"),
    ("F[0,1500] G[0,1500] g1", 1, 1, "longer than any horizon"),
    ("F[0,10] g1 & X g2", 1, 14, "X (next) cannot be used"),
    ("F[0,10] g1 & g1 W g2", 1, 17, "W (weak until)"),
    ("F[0,10] g4", 1, 9, "unknown signal"),
    ("F[5,inf] g1", 1, 1, "has no end"),
    ("F[0,10] (", 1, 10, "expected"),
])
def test_errors_name_line_column_and_why(text, line, col, words):
    with pytest.raises(SpecSyntaxError) as e:
        parse_timed_spec(text, REGIONS, dt=1.0)
    assert (e.value.line, e.value.column) == (line, col), str(e.value)
    assert words in str(e.value)


def test_predicate_other_than_a_region_is_refused():
    with pytest.raises(SpecSyntaxError, match="not a region name") as e:
        parse_timed_spec("F[0,10] (g1 > 0.5)", REGIONS, dt=1.0)
    assert (e.value.line, e.value.column) == (1, 13)


def test_playground_spec_box_accepts_timed_specs():
    from tlnav_lib.apps.playground import PlaygroundController

    pg = PlaygroundController(load_scenario("data/scenarios/complex_deadline.toml"))
    fb = pg.check_spec("F g1 & F[0,90] g3", advice=False)
    assert fb.ok, fb.errors
    bad = pg.check_spec("F g1 &\n F[9,3] g3", advice=False)
    assert not bad.ok and (bad.line, bad.column) == (2, 6) and "below the lower bound" in bad.errors[0]
    assert pg.set_spec("F g1 & F g2 & F[0,90] g3").ok
    r = pg.plan(stage="ltl")  # the route and its schedule: g3 is reached first, within 90 s
    assert r.pipeline.timed["order"][0] == "g3"


def test_axis_time_and_earliest_arrival_against_closed_forms():
    # from rest, u = 1, v = 2: 2 s and 2 m to reach full speed
    assert axis_time(0.5, 1.0, 2.0) == pytest.approx(1.0)       # sqrt(2 * 0.5 / 1)
    assert axis_time(2.0, 1.0, 2.0) == pytest.approx(2.0)
    assert axis_time(10.0, 1.0, 2.0) == pytest.approx(2.0 + 8.0 / 2.0)

    class C:
        u_max, v_max = 1.0, 2.0

    box = Box(10.0, 12.0, 0.0, 4.0)
    # only x matters (the start's y is inside the box): 10 - 0.5 + 0.1 = 9.6 m in x
    assert earliest_arrival_bound((0.5, 2.0), box, C, margin=0.1) == pytest.approx(2.0 + 7.6 / 2.0)
    # brute force: simulate bang-bang at u_max up to v_max with a fine Euler step, first crossing
    dt, x, v, t = 1e-4, 0.0, 0.0, 0.0
    while x < 9.6:
        v = min(v + 1.0 * dt, 2.0)
        x += v * dt
        t += dt
    assert t == pytest.approx(earliest_arrival_bound((0.5, 2.0), box, C, margin=0.1), abs=1e-3)


def test_label_oracle_on_hand_made_words():
    t = parse_timed_spec("F[2,3] g1 & G[0,1] !g2", REGIONS, dt=1.0)
    lab = np.zeros((5, 3), bool)
    lab[3, 0] = True
    assert labels_satisfy(t, lab, REGIONS)
    lab[1, 1] = True  # in g2 during the keep-out
    assert not labels_satisfy(t, lab, REGIONS)
    lab[1, 1] = False
    lab[3, 0] = False
    lab[4, 0] = True  # too late
    assert not labels_satisfy(t, lab, REGIONS)


def _doc(spec, **extra):
    return {"name": "t", "map": {"inflate": 0.0}, "start": {"position": [1.5, 1.5]},
            "regions": {"g1": [3.0, 5.0, 3.0, 5.0]}, "spec": {"ltl": spec, **extra}}


def test_scenario_reads_a_timed_spec_and_its_margin():
    from tlnav_lib.world.maps import GridMap

    gm = GridMap(np.zeros((8, 8), bool), 1.0)
    s = scenario_from_dict(_doc("F[0,20] g1 & G !obstacle", min_robustness=0.1), grid_map=gm)
    assert s.spec == "F[0,20] g1 & G !obstacle" and s.min_robustness == 0.1
    with pytest.raises(ScenarioError, match=r"spec.ltl.*below the lower bound"):
        scenario_from_dict(_doc("F[20,10] g1"), grid_map=gm)
    with pytest.raises(ScenarioError, match=r"spec.min_robustness"):
        scenario_from_dict(_doc("F[0,20] g1", min_robustness=-1.0), grid_map=gm)


def test_the_deadline_scenario_loads():
    s = load_scenario("data/scenarios/complex_deadline.toml")
    t = parse_timed_spec(s.spec, tuple(s.regions), s.controller.dt)
    assert [o.text for o in t.operators] == ["F[0,90] g3"]
    assert parse_ltl(t.untimed) == parse_ltl(s.alt_specs["untimed"])


def test_robustness_plot_marks_the_time_windows():
    from matplotlib.figure import Figure

    from tlnav_lib.apps.plotting import plot_timed_robustness

    ops = [dict(operator="F[0,10] g1", window_s=[0.0, 10.0], time_s=7.0, satisfied=True),
           dict(operator="G[5,8] g2", window_s=[12.0, 15.0], time_s=14.0, satisfied=False)]
    ax = Figure().subplots()
    t = np.arange(20.0)
    plot_timed_robustness(ax, t, {"g1": np.sin(t), "obstacle": -np.ones(20)}, ops, 0.05)
    spans = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax.patches)
    assert spans == [(0.0, 10.0), (12.0, 15.0)]
    xs = sorted(float(line.get_xdata()[0]) for line in ax.lines if len(set(line.get_xdata())) == 1)
    assert {0.0, 7.0, 10.0, 12.0, 14.0, 15.0} <= set(xs)
    assert [text.get_text() for text in ax.texts] == ["F[0,10] g1", "G[5,8] g2"]


def test_latest_window_start_against_brute_force_padding():
    # the robustness on the samples equals that of the motion resting at its end for ever (padded
    # with its last sample) once the samples reach the latest window start
    from tlnav_lib.logic.stl import robustness
    from tlnav_lib.logic.timed import _latest_window_start

    rng = np.random.default_rng(5)
    for text in ("F[0,9] g1", "F[3,9] G[0,4] g1", "G[2,6] !g2 & F[0,3] g1", "g1 U[2,5] (g2 | F[1,3] g3)",
                 "F g1 & G[0,4] F[0,2] g2"):
        t = parse_timed_spec(text, REGIONS, dt=1.0)
        end = int(_latest_window_start(t.formula))
        for _ in range(30):
            n = end + 1 + int(rng.integers(0, 3))
            sig = {g: rng.normal(0, 1, n) for g in REGIONS} | {"obstacle": -np.ones(n)}
            pad = {k: np.concatenate([v, np.repeat(v[-1:], 40)]) for k, v in sig.items()}
            assert robustness(t.formula, sig) == robustness(t.formula, pad), text


@pytest.mark.slow
def test_playground_robustness_plot_marks_the_time_windows(tmp_path):
    # issue 15: the playground's robustness plot shades each timed operator's window and marks the
    # sample where it holds. Oracles: the window from the spec text (F[0,90] g3 at the top level is
    # [0, 90] s), and the marked time is a sample time whose position lies inside g3's box.
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    from tlnav_lib.apps.playground import PlaygroundController
    from tlnav_lib.apps.widgets import PlaygroundApp

    scen = load_scenario("data/scenarios/complex_deadline.toml")
    app = PlaygroundApp(PlaygroundController(scen), stage="full", out_dir=tmp_path)
    assert app.ctl.set_spec("F g1 & F g2 & F[0,90] g3").ok
    res = app.plan()
    assert res is not None and res.tracking is not None, app.status.value
    spans = [a for a in app._window_artists if isinstance(a, Rectangle)]
    assert [(s.get_x(), s.get_x() + s.get_width()) for s in spans] == [pytest.approx((0.0, 90.0))]
    x0, x1, y0, y1 = 89.0, 93.0, 42.0, 46.0  # g3 as the scenario file writes it
    t = np.asarray(res.tracking.t, float)
    inside = (np.asarray(res.tracking.x) >= x0) & (np.asarray(res.tracking.x) <= x1) \
        & (np.asarray(res.tracking.y) >= y0) & (np.asarray(res.tracking.y) <= y1)
    marks = [a.get_xdata()[0] for a in app._window_artists
             if isinstance(a, Line2D) and a.get_color() == "green"]
    assert len(marks) == 1 and marks[0] <= 90.0
    assert inside[np.argmin(abs(t - marks[0]))] and np.min(abs(t - marks[0])) < 1e-9
    # a new plan replaces the marks instead of piling them up; an untimed spec has none
    assert app.ctl.set_spec("F g1 & F g2 & F g3").ok
    app.plan()
    assert app._window_artists == []
