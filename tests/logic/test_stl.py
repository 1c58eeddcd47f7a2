"""STL robustness against rtamt's discrete-time semantics, the text syntax, and the map predicates."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tlnav_lib.errors import SpecError, SpecSyntaxError
from tlnav_lib.logic.stl import (
    Always,
    And,
    Arith,
    Eventually,
    Implies,
    Not,
    Num,
    Or,
    Predicate,
    Until,
    Var,
    box_depth,
    goal_robustness,
    map_signals,
    parse_stl,
    phi_robustness,
    robustness,
    robustness_signal,
    safety_robustness,
    sequenced_reach_formula,
)
from tlnav_lib.world.maps import Box, GridMap

rtamt = pytest.importorskip("rtamt")

from oracles import rtamt_robustness as _rtamt_robustness  # noqa: E402
from oracles import rtamt_text as _rtamt_text  # noqa: E402

SIGNALS = ("x", "y", "z")


# ---------------------------------------------------------------------------- random formulas


def _random_predicate(rng):
    a = Var(str(rng.choice(SIGNALS)))
    c = Num(float(np.round(rng.uniform(-2, 2), 2)))
    if rng.random() < 0.3:
        lhs = Arith(str(rng.choice(["+", "-"])), a, Var(str(rng.choice(SIGNALS))))
    else:
        lhs = a
    return Predicate(lhs, str(rng.choice([">", ">=", "<", "<="])), c)


def _random_bounds(rng):
    if rng.random() < 0.25:
        return 0, None
    lo = int(rng.integers(0, 5))
    return lo, lo + int(rng.integers(0, 7))


def _random_formula(rng, depth):
    if depth == 0 or rng.random() < 0.2:
        return _random_predicate(rng)
    kind = rng.choice(["not", "and", "or", "implies", "G", "F", "U"])
    sub = lambda: _random_formula(rng, depth - 1)  # noqa: E731
    if kind == "not":
        return Not(sub())
    if kind in ("and", "or", "implies"):
        return {"and": And, "or": Or, "implies": Implies}[kind](sub(), sub())
    lo, hi = _random_bounds(rng)
    if kind == "G":
        return Always(sub(), lo, hi)
    if kind == "F":
        return Eventually(sub(), lo, hi)
    return Until(sub(), sub(), lo, hi)


@pytest.mark.slow
def test_random_formulas_match_rtamt():
    rng = np.random.default_rng(20240601)
    checked = 0
    for _ in range(300):
        f = _random_formula(rng, depth=int(rng.integers(1, 4)))
        n = int(rng.integers(2, 16))  # rtamt 0.4 crashes on one-sample signals
        signals = {s: np.round(rng.normal(0, 1.5, n), 2) for s in SIGNALS}
        ours = robustness_signal(f, signals)
        theirs = _rtamt_robustness(_rtamt_text(f), signals)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9, err_msg=str(f))
        assert robustness(f, signals, t=n - 1) == pytest.approx(theirs[-1]) or np.isinf(theirs[-1])
        checked += 1
    assert checked == 300


def test_random_formulas_print_and_parse_back():
    rng = np.random.default_rng(7)
    for _ in range(200):
        f = _random_formula(rng, depth=3)
        assert parse_stl(str(f), SIGNALS) == f, str(f)


@pytest.mark.parametrize("text, rt_text", [
    ("G[0,10](x > 1)", "always[0,10](x > 1)"),
    ("F[2,5] (x - 3 >= 0)", "eventually[2,5](x - 3 >= 0)"),
    ("x U[0,3] y", "(x > 0) until[0,3] (y > 0)"),
    ("alw (x > -1) -> ev[0,2] (y < 0.5)", "(always(x > 0 - 1)) -> (eventually[0,2](y < 0.5))"),
    ("always(eventually[1,3](x >= z)) and not (y <= 0)", "always(eventually[1,3](x >= z)) and not(y <= 0)"),
    ("(x - 3) >= 0 || (y*2 < z/4)", "(x - 3 >= 0) or (y * 2 < z / 4)"),
    ("x until y", "(x > 0) until (y > 0)"),
])
def test_text_syntax_matches_rtamt(text, rt_text):
    rng = np.random.default_rng(3)
    signals = {s: np.round(rng.normal(0, 2, 14), 2) for s in SIGNALS}
    np.testing.assert_allclose(robustness_signal(parse_stl(text, SIGNALS), signals),
                               _rtamt_robustness(rt_text, signals), atol=1e-9)


def test_signal_shorter_than_window_convention():
    # rtamt's convention: windows are cut at the end of the signal; empty min = +inf, max = -inf.
    signals = {"x": np.array([2.0, -1.0, 3.0])}
    assert robustness("G[0,10](x > 0)", signals) == -1.0
    assert robustness("F[0,10](x > 0)", signals) == 3.0
    assert robustness("G[5,9](x > 0)", signals) == np.inf
    assert robustness("F[5,9](x > 0)", signals) == -np.inf
    assert robustness("F[5,9](x > 0)", signals) == _rtamt_robustness("eventually[5,9](x > 0)", signals)[0]


def test_until_excludes_the_instant_psi_holds():
    # phi fails exactly where psi holds: rtamt's U needs phi on [t, t') only, so it holds.
    signals = {"a": np.array([1.0, -5.0]), "b": np.array([-1.0, 2.0])}
    assert robustness("a U[0,1] b", signals) == 1.0
    assert robustness("a U[0,1] b", signals) == _rtamt_robustness("(a > 0) until[0,1] (b > 0)", signals)[0]


def test_bounds_in_seconds_with_dt():
    assert parse_stl("G[0,1.0](x > 1)", dt=0.1) == Always(Predicate(Var("x"), ">", Num(1.0)), 0, 10)
    assert parse_stl("F[0.5, 2] x", dt=0.5) == Eventually(Predicate(Var("x"), ">", Num(0.0)), 1, 4)
    with pytest.raises(SpecSyntaxError, match="not a multiple of the sampling period"):
        parse_stl("G[0,0.25](x > 1)", dt=0.1)


# ---------------------------------------------------------------------------- syntax errors


@pytest.mark.parametrize("text, message, line, column", [
    ("G[0,10](d > )", "expected a signal, a number or '('", 1, 13),
    ("G[0,1.5](d > 1)", "whole number of samples", 1, 5),
    ("F[3,2] d", "upper bound 2 is below the lower bound 3", 1, 5),
    ("d U e f", "unexpected 'f' after a complete formula", 1, 7),
    ("G(d > 1)\n  & F(goal > 0)", "unknown signal 'goal'; defined signals: d, e, f", 2, 7),
    ("d > 1 &", "found the end of the text", 1, 8),
    ("G[0,2](d # 1)", "unexpected character '#'", 1, 10),
    ("G[0 2](d > 1)", "expected ',' between the interval bounds", 1, 5),
    ("(d - 1 > 0", "expected ')'", 1, 11),
    ("G(U > 1)", "expected a signal", 1, 3),
])
def test_syntax_errors_point_at_the_problem(text, message, line, column):
    with pytest.raises(SpecSyntaxError) as info:
        parse_stl(text, ["d", "e", "f"])
    err = info.value
    assert message in str(err)
    assert (err.line, err.column) == (line, column)
    caret_line = str(err).splitlines()[-1]
    assert caret_line.index("^") - 2 == column - 1  # the caret sits under the column


def test_missing_and_mismatched_signals():
    with pytest.raises(SpecError, match="signal.*y.*not given"):
        robustness(parse_stl("x > 0 & y > 0"), {"x": [1.0, 2.0]})
    with pytest.raises(SpecError, match="different lengths"):
        robustness(parse_stl("x > 0 & y > 0"), {"x": [1.0, 2.0], "y": [1.0]})


def test_derived_signal_callable():
    signals = {"x": np.array([0.0, 3.0, 1.0]), "x2": lambda s: s["x"] ** 2}
    assert robustness("F (x2 > 4)", signals) == 5.0


# ---------------------------------------------------------------------------- map predicates


def _brute_box_signed(box, p):
    """Independent oracle: depth inside = min edge distance, outside = -distance to a dense
    sampling of the box boundary."""
    inside = box.x_min <= p[0] <= box.x_max and box.y_min <= p[1] <= box.y_max
    if inside:
        return min(p[0] - box.x_min, box.x_max - p[0], p[1] - box.y_min, box.y_max - p[1])
    s = np.linspace(0, 1, 4001)
    edges = np.concatenate([
        np.column_stack([box.x_min + s * (box.x_max - box.x_min), np.full_like(s, box.y_min)]),
        np.column_stack([box.x_min + s * (box.x_max - box.x_min), np.full_like(s, box.y_max)]),
        np.column_stack([np.full_like(s, box.x_min), box.y_min + s * (box.y_max - box.y_min)]),
        np.column_stack([np.full_like(s, box.x_max), box.y_min + s * (box.y_max - box.y_min)]),
    ])
    return -np.min(np.hypot(*(edges - p).T))


def test_box_depth_against_brute_force():
    rng = np.random.default_rng(1)
    box = Box(2.0, 6.0, 1.0, 4.0)
    pts = rng.uniform(-2, 10, size=(200, 2))
    got = box_depth(box, pts)
    want = np.array([_brute_box_signed(box, p) for p in pts])
    np.testing.assert_allclose(got, want, atol=2e-3)
    assert box_depth(box, [[4.0, 2.5]])[0] == pytest.approx(1.5)


def _tiny_map():
    occ = np.zeros((8, 6), dtype=bool)
    occ[3, 0:4] = True  # a wall column at x in [3, 4), y in [0, 4)
    occ[6:8, 5] = True
    return GridMap(occ, 1.0)


def _brute_wall_distance(occ, p):
    """Distance (unit cells) to the nearest wall square or to the map's edge, which is a wall too."""
    nx, ny = occ.shape
    best = min(p[0], p[1], nx - p[0], ny - p[1])
    for i, j in zip(*np.nonzero(occ)):
        dx = max(i - p[0], 0.0, p[0] - (i + 1))
        dy = max(j - p[1], 0.0, p[1] - (j + 1))
        best = min(best, float(np.hypot(dx, dy)))
    return best


def test_safety_robustness_against_brute_force():
    gm = _tiny_map()
    xy = np.array([[0.5, 0.5], [1.5, 2.0], [2.5, 4.5], [5.0, 4.2], [7.5, 3.0]])
    res = safety_robustness(gm, xy, rho_min=0.4)
    want = np.array([_brute_wall_distance(gm.occupied, p) for p in xy])
    np.testing.assert_allclose(res.distances, want, atol=1e-9)
    assert res.rho_safety == pytest.approx(want.min())
    assert res.margin == pytest.approx(want.min() - 0.4)
    assert res.satisfied == (want.min() >= 0.4)
    # margin is the robustness of Breach's alw(d > rho_min), evaluated by rtamt
    rt = _rtamt_robustness("always(d > 0.4)", {"d": res.distances})[0]
    assert res.margin == pytest.approx(rt)


def _brute_sequenced_reach(depths):
    n = depths.shape[1]
    best = -np.inf
    for times in itertools.combinations_with_replacement(range(n), depths.shape[0]):
        best = max(best, min(depths[k, t] for k, t in enumerate(times)))
    return best


def test_goal_robustness_ordered_and_unordered():
    rng = np.random.default_rng(5)
    boxes = [Box(0, 2, 0, 2), Box(4, 6, 0, 2), Box(4, 6, 4, 6)]
    for _ in range(20):
        xy = rng.uniform(-1, 7, size=(7, 2))
        depths = np.array([box_depth(b, xy) for b in boxes])
        assert goal_robustness(xy, boxes) == pytest.approx(_brute_sequenced_reach(depths))
        assert goal_robustness(xy, boxes, ordered=False) == pytest.approx(depths.max(axis=1).min())
    # the sequenced formula agrees with rtamt too
    xy = rng.uniform(-1, 7, size=(9, 2))
    sig = {f"g{k + 1}": box_depth(b, xy) for k, b in enumerate(boxes)}
    rt = _rtamt_robustness("eventually((g1 > 0) and eventually((g2 > 0) and eventually(g3 > 0)))", sig)[0]
    assert robustness(sequenced_reach_formula(["g1", "g2", "g3"]), sig) == pytest.approx(rt)


def test_goal_order_matters():
    boxes = [Box(0, 2, 0, 2), Box(4, 6, 0, 2)]
    backwards = np.array([[5.0, 1.0], [3.0, 1.0], [1.0, 1.0]])  # visits box 2 first
    assert goal_robustness(backwards, boxes, ordered=False) == pytest.approx(1.0)
    assert goal_robustness(backwards, boxes, ordered=True) < 0


def test_phi_robustness_and_map_signals():
    gm = _tiny_map()
    goal = Box(5.0, 7.0, 1.0, 3.0)
    xy = np.array([[1.0, 1.0], [2.0, 5.0], [5.0, 4.5], [6.0, 2.0]])
    comps = phi_robustness(gm, xy, [goal], rho_min=0.5)
    brute = np.array([_brute_wall_distance(gm.occupied, p) for p in xy])
    np.testing.assert_allclose(comps.distances, brute, atol=1e-12)
    assert comps.safety == pytest.approx(brute.min(), abs=1e-12)
    assert comps.goal == pytest.approx(1.0)  # (6, 2) is 1 m deep in the goal box
    assert comps.margin == pytest.approx(comps.safety - 0.5)
    assert comps.rho_min == 0.5 and math.isnan(comps.unicycle_safety) and math.isnan(comps.unicycle_margin)
    signals = map_signals(gm, xy, {"g1": goal})
    assert robustness("alw (d > 0.5) & ev g1", signals) == pytest.approx(min(comps.margin, comps.goal))
    # the JSON "rho" object: the three numbers, None where not finite (no goal: +inf)
    assert comps.to_json() == {"safety": comps.safety, "margin": comps.margin, "goal": comps.goal}
    assert phi_robustness(gm, xy, [], rho_min=0.5).to_json()["goal"] is None
    assert phi_robustness(gm, xy, [], rho_min=0.5, unicycle_safety=0.7).unicycle_margin == pytest.approx(0.2)


# ---------------------------------------------------------------------------- box margin (the MILP's box robustness)


def test_box_margin_is_the_min_of_the_four_sides_and_box_depth_inside():
    from tlnav_lib.logic.stl import box_margin

    rng = np.random.default_rng(5)
    box = Box(1.0, 4.0, -2.0, 0.5)
    p = rng.uniform(-3, 7, size=(500, 2))
    brute = np.array([min(x - 1.0, 4.0 - x, y + 2.0, 0.5 - y) for x, y in p])
    np.testing.assert_allclose(box_margin(box, p), brute, atol=1e-12)
    inside = (brute >= 0)
    np.testing.assert_allclose(box_margin(box, p)[inside], box_depth(box, p)[inside], atol=1e-12)
    # outside: minus the larger axis distance (L-infinity), never less than minus the Euclidean one
    out = ~inside
    assert (box_margin(box, p)[out] >= box_depth(box, p)[out] - 1e-12).all()
    theirs = _rtamt_robustness("always((g > 0))", {"g": box_margin(box, p[:20])})
    assert robustness("G (g > 0)", {"g": box_margin(box, p[:20])}) == pytest.approx(theirs[0])
