"""Timed specs through the two-stage pipeline, checked from the outside.

Oracles independent of tlnav's timed code: plain box tests on the samples at the exact times of
each window, densely resampled ZOH arcs for keep-outs and walls, brute-force wall distances,
``scipy.linalg.expm`` for the dynamics, rtamt for the robustness of the whole timed spec, and the
proven earliest-arrival bound written out in closed form for the deadline tests.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from tlnav_lib.apps import cli
from tlnav_lib.errors import TimingError
from tlnav_lib.logic.stl import Always, And, Eventually, Implies, Not, Or, Predicate, Until
from tlnav_lib.pipeline import run

from oracles import brute_force_wall_distance, dense_zoh, edge_distance, make_scenario

rtamt = pytest.importorskip("rtamt")

REGIONS = {"a": (3, 6, 7, 10), "b": (18, 21, 2, 5), "c": (16, 20, 7, 10), "d": (8, 10, 2, 4)}
START = (3.5, 2.5)
RHO_MIN = 0.3


def room(spec="F a"):
    """24 x 12 cells of 1 m, walls around and a wall at x = 12 m up to y = 8 m (the way east is over the top)."""
    occ = np.zeros((24, 12), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    occ[12, 0:8] = True
    return make_scenario(occ, START, REGIONS, spec, rho_min=RHO_MIN, inflate=0.5, dt=1.0, u_max=1.0, v_max=2.0)


def inside(xy, name, margin=0.0):
    x0, x1, y0, y1 = REGIONS[name]
    p = np.atleast_2d(xy)
    return ((p[:, 0] >= x0 + margin) & (p[:, 0] <= x1 - margin) & (p[:, 1] >= y0 + margin) & (p[:, 1] <= y1 - margin))


def margin_of(xy, name):
    x0, x1, y0, y1 = REGIONS[name]
    p = np.atleast_2d(xy)
    return np.minimum.reduce([p[:, 0] - x0, x1 - p[:, 0], p[:, 1] - y0, y1 - p[:, 1]])


def check_motion(s, tr):
    """Safety on the dense ZOH arcs (brute force), ZOH dynamics against expm, input and speed bounds."""
    c = s.controller
    pts, _ = dense_zoh(tr, c.dt, 20)
    d = np.minimum(brute_force_wall_distance(s.grid_map, pts), edge_distance(s.grid_map, pts))
    assert d.min() >= RHO_MIN - 1e-6
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = 1.0
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4:] = A, B
    E = expm(M * c.dt)
    X = np.stack([tr.x, tr.y, tr.vx, tr.vy], axis=1)
    U = np.stack([tr.ax, tr.ay], axis=1)
    np.testing.assert_allclose(X[1:], X[:-1] @ E[:4, :4].T + U @ E[:4, 4:].T, atol=1e-6)
    assert np.abs(U).max() <= c.u_max + 1e-6 and np.abs(X[:, 2:]).max() <= c.v_max + 1e-6
    np.testing.assert_allclose(X[0], [s.start[0], s.start[1], 0, 0], atol=1e-9)


def rtamt_text(f) -> str:
    """Our formula in rtamt's syntax, bounds in samples (dt = 1 s here), written independently of str()."""
    iv = lambda g: "" if g.hi is None else f"[{g.lo},{g.hi}]"  # noqa: E731
    if isinstance(f, Predicate):
        return f"({f.lhs.name} > 0)"
    if isinstance(f, Not):
        return f"not({rtamt_text(f.arg)})"
    if isinstance(f, (And, Or, Implies)):
        op = {And: "and", Or: "or", Implies: "->"}[type(f)]
        return f"(({rtamt_text(f.left)}) {op} ({rtamt_text(f.right)}))"
    if isinstance(f, (Always, Eventually)):
        return f"{'always' if isinstance(f, Always) else 'eventually'}{iv(f)}({rtamt_text(f.arg)})"
    if isinstance(f, Until):
        return f"(({rtamt_text(f.left)}) until{iv(f)} ({rtamt_text(f.right)}))"
    raise TypeError(f)


def rtamt_robustness(s, result) -> float:
    from tlnav_lib.logic.timed import parse_timed_spec

    tr = result.tracking
    xy = np.stack([tr.x, tr.y], axis=1)
    sig = {n: margin_of(xy, n) for n in REGIONS}
    sig["obstacle"] = RHO_MIN - np.minimum(brute_force_wall_distance(s.grid_map, xy), edge_distance(s.grid_map, xy))
    spec = rtamt.StlDiscreteTimeSpecification()
    for n in sig:
        spec.declare_var(n, "float")
    spec.spec = rtamt_text(parse_timed_spec(result.timed["spec"], tuple(REGIONS), 1.0).formula)
    spec.parse()
    data = {"time": list(range(len(xy)))} | {k: [float(v) for v in vals] for k, vals in sig.items()}
    return float(spec.evaluate(data)[0][1])


def solved(spec):
    s = room()
    r = run(s, spec=spec)
    assert r.spec_satisfied
    check_motion(s, r.tracking)
    assert r.timed["robustness"] == pytest.approx(rtamt_robustness(s, r), abs=1e-9)
    assert r.timed["robustness"] >= 0
    for o in r.timed["operators"]:
        if o["at_sample"] == 0:
            assert o["robustness"] >= r.timed["min_robustness"] - 1e-5, o
    tr = r.tracking
    return s, r, np.stack([tr.x, tr.y], axis=1), tr


def test_deadline_reach_at_a_sample_inside_the_window():
    s, r, xy, tr = solved("F[0,30] b & G !obstacle")
    ks = np.flatnonzero(inside(xy, "b", 0.05))
    assert len(ks) and ks.min() <= 30  # a sample 0.05 m deep in b at t <= 30 s
    (o,) = r.timed["operators"]
    assert o["sample"] <= 30 and inside(xy[o["sample"]], "b")[0]


def test_window_that_opens_late_makes_the_vehicle_wait():
    s, r, xy, tr = solved("F[20,30] a")
    # the untimed route reaches a after ~5 s; the window needs a sample in a between 20 and 30 s
    assert inside(xy[20:31], "a", 0.05).any()
    assert not inside(xy[:20], "a").all()  # (not vacuous: it is not simply in a from the start)


def test_dwell_is_inside_for_every_sample_of_the_window():
    s, r, xy, tr = solved("G[10,20] a & F b")
    assert inside(xy[10:21], "a", 0.05).all()
    assert inside(xy, "b").any()


def test_nested_dwell_within_a_deadline():
    s, r, xy, tr = solved("F[0,40] G[0,5] c & F a")
    starts = [t for t in range(0, 41) if t + 5 < len(xy) and inside(xy[t:t + 6], "c", 0.05).all()]
    assert starts, "no 6 consecutive samples in c starting by 40 s"
    outer = next(o for o in r.timed["operators"] if o["operator"] == "F[0,40] G[0,5] c")
    assert outer["sample"] in starts


def test_keep_out_holds_on_the_samples_and_on_the_arcs():
    s, r, xy, tr = solved("G[0,25] !a & F a & F b")
    assert not inside(xy[:26], "a").any()
    assert np.all(margin_of(xy[:26], "a") <= -0.05 + 1e-6)  # outside by the required margin
    pts, step = dense_zoh(tr, 1.0, 40)
    assert not inside(pts[step < 25], "a").any()  # every step wholly inside the keep-out window
    assert inside(xy, "a").any()  # and the visit comes after it


def test_bounded_until():
    s, r, xy, tr = solved("!c U[15,30] b")
    ks = [k for k in range(15, min(31, len(xy))) if inside(xy[k], "b")[0] and not inside(xy[:k], "c").any()]
    assert ks


def test_impossible_deadline_refused_with_the_proven_bound_and_just_possible_met():
    # the proven bound, in closed form: b's safe part (0.05 m deep) starts at x = 18.05; from
    # x = 3.5 at rest: 2 s to reach 2 m/s (2 m), then 12.55 m at 2 m/s; y: 2.5 is inside [2.05, 4.95]
    bound = 2.0 + (18.05 - 3.5 - 2.0) / 2.0
    with pytest.raises(TimingError) as e:
        run(room(), spec=f"F[0,{math.floor(bound)}] b")
    msg = str(e.value)
    assert f"deadline {math.floor(bound)} s" in msg and f"{bound:.2f} s" in msg and "F[0,8] b" in msg
    # just possible: the walls force the way over the top (about 25 m of grid moves, twice the
    # straight line); the pipeline meets a deadline 2.5 x the proven straight-line bound
    _, r, xy, _ = solved(f"F[0,{math.ceil(2.5 * bound)}] b")
    assert inside(xy[: math.ceil(2.5 * bound) + 1], "b").any()


def test_order_is_changed_when_the_shortest_route_misses_a_deadline():
    s = room()
    untimed = run(s, spec="F d & F b")
    assert [n for n, _ in untimed.plan.region_visits] == ["d", "b"]  # d is next to the start
    first_b = int(np.flatnonzero(inside(untimed.tracking.positions, "b"))[0])
    assert first_b > 20  # the untimed plan is too slow for the deadline ...
    r = run(s, spec="F d & F[0,20] b")
    xy = r.tracking.positions
    assert inside(xy[:21], "b", 0.05).any()  # ... the timed one makes it
    assert inside(xy, "d").any()
    assert r.timed["order"] == ["b", "d"] and "order b, d chosen" in r.timed["route"]
    assert r.spec_satisfied
    check_motion(s, r.tracking)


@pytest.mark.slow
def test_cli_exit_1_and_json(tmp_path):
    doc = tmp_path / "room.toml"
    from tlnav_lib.world.maps import save_text_map

    s = room()
    save_text_map(s.grid_map, tmp_path / "room.txt")
    doc.write_text(f"""name = "room"
[map]
grid = "room.txt"
cell_size = 1.0
inflate = 0.5
[start]
position = [{START[0]}, {START[1]}]
[regions]
a = [3.0, 6.0, 7.0, 10.0]
b = [18.0, 21.0, 2.0, 5.0]
[spec]
ltl = "F[0,30] b & G !obstacle"
[controller]
rho_min = {RHO_MIN}
""")
    out = tmp_path / "r.json"
    assert cli.main(["plan", str(doc), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["spec_satisfied"] is True and d["timed"]["robustness"] > 0
    (o,) = d["timed"]["operators"]
    k = o["sample"]
    assert o["window_s"] == [0.0, 30.0] and k <= 30 and inside([d["trajectory"]["x"][k], d["trajectory"]["y"][k]], "b")[0]
    assert cli.main(["plan", str(doc), "--spec", "F[0,5] b", "--out", str(tmp_path / "no.json")]) == 1
    assert cli.main(["plan", str(doc), "--spec", "F[5,2] b"]) == 2
    assert cli.main(["plan", str(doc), "--stage", "ltl", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["timed"]["operators"][0]["sample"] <= 30
    # the same timed spec, solved by the monolithic STL MILP
    assert cli.main(["plan", str(doc), "--planner", "stl-milp", "--horizon", "31", "--out", str(out)]) == 0
    m = json.loads(out.read_text())
    xy = np.stack([m["trajectory"]["x"], m["trajectory"]["y"]], axis=1)
    assert inside(xy[:31], "b").any() and m["robustness"] >= 0


@pytest.mark.slow
def test_monolithic_stl_milp_solves_the_same_timed_task():
    from tlnav_lib.logic.stl import robustness
    from tlnav_lib.tracking.stl_milp import StlMilpSettings, stl_signals, synthesize

    s = room()
    spec = "F[0,30] b & F[5,15] d"  # visit d between 5 s and 15 s, reach b by 30 s
    two = run(s, spec=spec)
    check_motion(s, two.tracking)
    mono = synthesize(spec, regions=s.regions, start=s.start, controller=s.controller, grid_map=s.grid_map,
                      settings=StlMilpSettings(horizon=31, objective="input", min_robustness=0.05, time_limit_s=60))
    assert mono.solved
    for xy in (two.tracking.positions, mono.positions):
        sig = stl_signals(xy, s.regions)
        assert robustness(spec, sig) >= 0.05 - 1e-5  # same spec, same signals, both trajectories
    mono_d = np.minimum(brute_force_wall_distance(s.grid_map, mono.positions), edge_distance(s.grid_map, mono.positions))
    assert mono_d.min() >= RHO_MIN - 1e-6


def test_a_shape_the_schedule_cannot_meet_is_refused_by_name():
    with pytest.raises(TimingError, match=r"does not meet G\[0,10\] \(a \| d\) \(line 1, column 1\)"):
        run(room(), spec="G[0,10] (a | d) & F b")


def test_recurrence_in_the_untimed_part_is_refused():
    with pytest.raises(TimingError, match="repeated cycle"):
        run(room(), spec="G F a & G F b & F[0,60] d")


def test_long_timed_reference_is_tracked_in_one_horizon():
    from tlnav_lib.tracking.milp import MilpSettings

    s = room()
    r = run(s, spec="F[0,40] b & F d", milp_settings=MilpSettings(max_horizon_steps=20, window_steps_commit=10,
                                                                  lookahead_steps=5))
    assert r.tracking.sizes.windows == 1 and r.tracking.sizes.horizon > 20
    assert any("one MILP horizon" in w for w in r.warnings)
    assert inside(r.tracking.positions[:41], "b", 0.05).any()
    check_motion(s, r.tracking)


def test_just_possible_deadline_in_an_open_corridor():
    # 34 x 6 m, no wall in the way: the straight line is the route. Proven bound to 0.05 m inside
    # x >= 28: from x = 2.5 at rest, 2 s to reach 2 m/s (2 m), then 23.55 m at 2 m/s.
    occ = np.zeros((34, 6), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    s = make_scenario(occ, (2.5, 2.5), {"g": (28, 31, 1, 5)}, "F g", rho_min=RHO_MIN, inflate=0.5,
                      dt=1.0, u_max=1.0, v_max=2.0)
    bound = 2.0 + (28.05 - 2.5 - 2.0) / 2.0
    with pytest.raises(TimingError, match=f"{bound:.2f} s"):
        run(s, spec=f"F[0,{math.ceil(bound) - 1}] g")
    deadline = math.ceil(1.5 * bound)  # within 1.5 x the proven earliest arrival
    r = run(s, spec=f"F[0,{deadline}] g")
    xy = r.tracking.positions
    assert (xy[: deadline + 1, 0] >= 28.05 - 1e-6).any() and r.spec_satisfied
    check_motion(s, r.tracking)


def test_start_inside_a_keep_out_from_time_zero_is_refused():
    s = room().with_changes(start=(9.5, 3.5))  # inside d
    with pytest.raises(TimingError, match=r"start \(9.5, 3.5\) is inside d, which G\[0,10\] !d \(line 1, column 1\)"):
        run(s, spec="G[0,10] !d & F b")
