"""The monolithic STL MILP (tlnav_lib.tracking.stl_milp) against independent oracles.

* robustness: rtamt (and tlnav_lib.logic.stl) on the returned samples equal the MILP's robustness variable;
* safety: brute-force distance to every wall cell on the samples and on densely resampled ZOH arcs;
* dynamics: the continuous double integrator integrated with scipy's ``expm``;
* optimality: enumerating the obstacle-side choices of a tiny instance and solving each LP with
  scipy's ``linprog`` (shares no code with the big-M encoding).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog

from tlnav_lib.errors import SpecError, TlnavError
from tlnav_lib.logic.stl import parse_stl
from tlnav_lib.tracking.stl_milp import StlMilpSettings, ltl_to_stl, stl_signals, synthesize, wall_rectangles
from tlnav_lib.vehicle.dynamics import continuous_double_integrator
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings

from oracles import rtamt_robustness as _rtamt_robustness
from oracles import rtamt_text as _rtamt_text

CTRL = ControllerSettings(dt=1.0, u_max=1.0, v_max=2.0, rho_min=0.5, q1=7.0, q2=0.4)


def _exact_step(dt: float):
    """ZOH matrices from the matrix exponential of the augmented continuous system."""
    A, B = continuous_double_integrator()
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4:] = A, B
    E = expm(M * dt)
    return E[:4, :4], E[:4, 4:]


def _check_motion(r, ctrl, *, zoh=True, end_at_rest=True):
    X = np.stack([r.x, r.y, r.vx, r.vy], axis=1)
    U = np.stack([r.ax, r.ay], axis=1)
    if zoh:
        Ad, Bd = _exact_step(ctrl.dt)
    else:
        Ad, Bd = np.eye(4), np.zeros((4, 2))
        Ad[0, 2] = Ad[1, 3] = ctrl.dt
        Bd[2, 0] = Bd[3, 1] = ctrl.dt
    assert np.abs(X[1:] - X[:-1] @ Ad.T - U @ Bd.T).max() < 1e-6
    assert np.abs(U).max() <= ctrl.u_max + 1e-7
    assert np.abs(X[:, 2:]).max() <= ctrl.v_max + 1e-7
    assert np.abs(X[0, 2:]).max() < 1e-9
    if end_at_rest:
        assert np.abs(X[-1, 2:]).max() < 1e-7


def _brute_wall_distance(occ: np.ndarray, s: float, pts: np.ndarray) -> np.ndarray:
    """Euclidean distance from each point to the nearest wall cell or the map's edge (brute force)."""
    ii, jj = np.nonzero(occ)
    x0, x1, y0, y1 = ii * s, (ii + 1) * s, jj * s, (jj + 1) * s
    px, py = pts[:, 0:1], pts[:, 1:2]
    dx = np.maximum.reduce([x0 - px, np.zeros_like(x0 - px), px - x1])
    dy = np.maximum.reduce([y0 - py, np.zeros_like(y0 - py), py - y1])
    cells = np.hypot(dx, dy).min(axis=1)
    edge = np.minimum.reduce([pts[:, 0], occ.shape[0] * s - pts[:, 0], pts[:, 1], occ.shape[1] * s - pts[:, 1]])
    return np.minimum(cells, edge)


def _dense_arcs(r, dt, n=40):
    tau = np.linspace(0.0, dt, n)[None, :, None]
    p = np.stack([r.x, r.y], axis=1)[:-1, None, :]
    v = np.stack([r.vx, r.vy], axis=1)[:-1, None, :]
    a = np.stack([r.ax, r.ay], axis=1)[:, None, :]
    return (p + v * tau + 0.5 * a * tau ** 2).reshape(-1, 2)


def _room_map():
    occ = np.zeros((12, 12), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[5:7, 0:8] = True  # a wall to go around
    occ[9, 6] = True  # a pillar
    return occ


# ------------------------------------------------------------------------------------ geometry


def test_wall_rectangles_partition_the_walls_and_keep_every_reachable_one():
    rng = np.random.default_rng(11)
    for _ in range(30):
        occ = rng.random((int(rng.integers(3, 15)), int(rng.integers(3, 15)))) < 0.45
        gm = GridMap(occ, 0.5)
        cover = np.zeros(occ.shape, int)
        for b in wall_rectangles(gm, reachable_only=False):
            cover[int(round(b.x_min / 0.5)):int(round(b.x_max / 0.5)), int(round(b.y_min / 0.5)):int(round(b.y_max / 0.5))] += 1
        np.testing.assert_array_equal(cover, occ.astype(int))  # exactly the walls, no overlaps
        kept = np.zeros(occ.shape, bool)
        for b in wall_rectangles(gm):
            kept[int(round(b.x_min / 0.5)):int(round(b.x_max / 0.5)), int(round(b.y_min / 0.5)):int(round(b.y_max / 0.5))] = True
        free = np.pad(~occ, 1)
        touches_free = np.zeros_like(occ)
        for di, dj in itertools.product((-1, 0, 1), repeat=2):
            touches_free |= free[1 + di:1 + di + occ.shape[0], 1 + dj:1 + dj + occ.shape[1]]
        assert not (occ & touches_free & ~kept).any()


# ------------------------------------------------------------------------------------ robustness


@pytest.mark.parametrize("spec", [
    "F[0,10] g1 & G !bad & F g2",
    "(!g2 U[0,14] g1) & G[2,14] (x <= 10.5)",
    "G[0,4] (y < 3) & (F g1 -> F[6,14] g2)",
])
def test_robustness_variable_equals_rtamt_and_stl_robustness(spec):
    regions = {"g1": Box(8, 10, 8, 10), "g2": Box(1, 3, 7, 9), "bad": Box(4, 6, 3, 6)}
    r = synthesize(spec, regions=regions, start=(1, 1), controller=CTRL,
                   settings=StlMilpSettings(horizon=14, objective="robustness", mip_gap=0.0), bounds=(0, 12, 0, 12))
    assert r.status == "optimal"
    assert r.robustness > 0
    formula = parse_stl(spec, set(regions) | {"x", "y"}, dt=CTRL.dt)
    signals = stl_signals(r.positions, regions)
    theirs = _rtamt_robustness(_rtamt_text(formula), signals)[0]
    assert r.robustness_check == pytest.approx(theirs, abs=1e-9)
    assert r.robustness == pytest.approx(theirs, abs=1e-5)
    _check_motion(r, CTRL)


def test_input_objective_keeps_the_robustness_bound_and_the_euler_model():
    regions = {"g1": Box(8, 10, 8, 10), "bad": Box(3, 7, 2, 7)}
    s = StlMilpSettings(horizon=12, objective="input", min_robustness=0.4, discretization="euler", mip_gap=0.0)
    r = synthesize("F g1 & G !bad", regions=regions, start=(1, 1), controller=CTRL, settings=s, bounds=(0, 12, 0, 12))
    assert r.status == "optimal" and r.robustness == pytest.approx(0.4)
    assert r.robustness_check >= 0.4 - 1e-6
    assert r.J == pytest.approx(CTRL.q1 * np.abs(np.c_[r.ax, r.ay]).sum())
    _check_motion(r, CTRL, zoh=False)


# ------------------------------------------------------------------------------------ safety


def test_grid_map_walls_kept_rho_min_away_on_samples_and_zoh_arcs():
    occ = _room_map()
    gm = GridMap(occ, 1.0)
    regions = {"g1": Box(8, 10, 2, 4)}
    r = synthesize(ltl_to_stl("F g1 & G !obstacle", regions), regions=regions, start=(2.5, 2.5), controller=CTRL,
                   settings=StlMilpSettings(horizon=18, objective="input", min_robustness=0.3), grid_map=gm)
    assert r.status == "optimal"
    assert r.sizes["wall_rectangles"] == len(wall_rectangles(gm)) and r.sizes["binaries"] > 0
    assert r.robustness_check >= 0.3 - 1e-6
    d_samples = _brute_wall_distance(occ, 1.0, r.positions)
    d_arcs = _brute_wall_distance(occ, 1.0, _dense_arcs(r, CTRL.dt))
    assert d_samples.min() >= CTRL.rho_min - 1e-6
    assert d_arcs.min() >= CTRL.rho_min - 1e-6
    assert r.rho["safety"] == pytest.approx(d_samples.min(), abs=1e-9)
    _check_motion(r, CTRL)
    assert r.unicycle is not None and len(r.unicycle.t) > 0
    js = r.to_json()
    assert js["status"] == "optimal" and js["milp"]["binaries"] == r.sizes["binaries"]
    # the independent check of the tracking MILP: exact label word of the ZOH arcs, LTL evaluated on it
    from tlnav_lib.check.spec_check import verify_trajectory

    verdict = verify_trajectory("F g1 & G !obstacle", r, regions, grid_map=gm, rho_min=CTRL.rho_min, dt=CTRL.dt)
    assert verdict.satisfied


# ------------------------------------------------------------------------------------ optimality


def _enumerated_optimum(H, start, goal: Box, bad: Box, ctrl, margin):
    """min q1 Σ|u| with x_H in goal (margin deep), every sample outside ``bad`` by ``margin``: one LP per side choice."""
    Ad, Bd = _exact_step(ctrl.dt)
    nx, nu = 4 * (H + 1), 2 * H
    n = nx + 2 * nu  # x, u, |u| epigraph
    c = np.zeros(n)
    c[nx + nu:] = ctrl.q1
    A_eq, b_eq = [], []
    for k in range(H):
        for i in range(4):
            row = np.zeros(n)
            row[4 * (k + 1) + i] = 1.0
            row[4 * k: 4 * k + 4] -= Ad[i]
            row[nx + 2 * k: nx + 2 * k + 2] -= Bd[i]
            A_eq.append(row)
            b_eq.append(0.0)
    A_ub, b_ub = [], []
    for j in range(nu):  # |u| <= t
        for sgn in (1, -1):
            row = np.zeros(n)
            row[nx + j], row[nx + nu + j] = sgn, -1.0
            A_ub.append(row)
            b_ub.append(0.0)
    bounds = [(None, None)] * n
    for k in range(H + 1):
        bounds[4 * k + 2] = bounds[4 * k + 3] = (-ctrl.v_max, ctrl.v_max)
    for j in range(nu):
        bounds[nx + j] = (-ctrl.u_max, ctrl.u_max)
        bounds[nx + nu + j] = (0, None)
    bounds[0:4] = [(start[0], start[0]), (start[1], start[1]), (0, 0), (0, 0)]
    bounds[4 * H + 2] = bounds[4 * H + 3] = (0, 0)
    bounds[4 * H] = (goal.x_min + margin, goal.x_max - margin)
    bounds[4 * H + 1] = (goal.y_min + margin, goal.y_max - margin)
    best = math.inf
    sides = ((0, -1, -(bad.x_min - margin)), (0, 1, bad.x_max + margin), (1, -1, -(bad.y_min - margin)), (1, 1, bad.y_max + margin))
    for choice in itertools.product(range(4), repeat=H - 1):  # samples 1..H-1 (H is in the goal)
        rows, rhs = list(A_ub), list(b_ub)
        for k, s in zip(range(1, H), choice):
            axis, sgn, bound = sides[s]
            row = np.zeros(n)
            row[4 * k + axis] = -sgn  # sgn * p >= bound  ->  -sgn * p <= -bound
            rows.append(row)
            rhs.append(-bound)
        res = linprog(c, A_ub=np.array(rows), b_ub=rhs, A_eq=np.array(A_eq), b_eq=b_eq, bounds=bounds, method="highs")
        if res.status == 0:
            best = min(best, res.fun)
    return best


def test_optimum_equals_the_enumeration_of_obstacle_sides():
    H, start = 5, (0.5, 0.5)
    goal, bad = Box(4, 6, 4, 6), Box(1.5, 3.5, 1.0, 4.0)
    margin = 0.25
    oracle = _enumerated_optimum(H, start, goal, bad, CTRL, margin)
    assert math.isfinite(oracle)
    r = synthesize("F[5,5] goal & G !bad", regions={"goal": goal, "bad": bad}, start=start, controller=CTRL,
                   settings=StlMilpSettings(horizon=H, objective="input", min_robustness=margin, mip_gap=0.0),
                   bounds=(0, 8, 0, 8))
    assert r.status == "optimal"
    assert r.J == pytest.approx(oracle, rel=1e-6, abs=1e-6)


# ------------------------------------------------------------------------------------ errors and statuses


def test_too_short_horizon_is_infeasible_before_solving():
    r = synthesize("F g1", regions={"g1": Box(10, 11, 10, 11)}, start=(0.5, 0.5), controller=CTRL,
                   settings=StlMilpSettings(horizon=3), bounds=(0, 12, 0, 12))
    assert r.status == "infeasible" and not r.solved and math.isnan(r.J)


def test_infeasible_status_from_the_solver():
    # the goal lies beyond a band wider than one step can jump (v_max dt = 2 m)
    regions = {"g1": Box(8, 10, 0, 10), "band": Box(3, 7, -1, 11)}
    r = synthesize("F g1 & G !band", regions=regions, start=(1, 5), controller=CTRL,
                   settings=StlMilpSettings(horizon=10), bounds=(0, 10, 0, 10))
    assert r.status == "infeasible"


@pytest.mark.parametrize("spec, word", [("G F g1", "G F"), ("F g1 & X g1", "'X'"), ("g1 R g1", "'R'")])
def test_ltl_shapes_without_an_encoding_name_the_operator(spec, word):
    with pytest.raises(SpecError, match=word):
        ltl_to_stl(spec, ["g1"])


def test_ltl_task_translation():
    f = ltl_to_stl("F(g1 & F g2) & G !obstacle", ["g1", "g2"])
    assert str(f) == "F ((g1 > 0) & F (g2 > 0))"
    assert str(ltl_to_stl("!g1 U g2", ["g1", "g2"])) == "(!(g1 > 0) U (g2 > 0))"


def test_bad_inputs_raise_errors_that_name_them():
    with pytest.raises(SpecError, match="not affine"):
        synthesize("x * y > 1", regions={}, start=(1, 1), controller=CTRL, bounds=(0, 5, 0, 5))
    with pytest.raises(SpecError, match="clashes"):
        synthesize("x > 1", regions={"x": Box(0, 1, 0, 1)}, start=(1, 1), controller=CTRL, bounds=(0, 5, 0, 5))
    with pytest.raises(TlnavError, match="grid_map or position bounds"):
        synthesize("x > 1", regions={}, start=(1, 1), controller=CTRL)
    with pytest.raises(TlnavError, match="objective"):
        StlMilpSettings(objective="fast")


# ------------------------------------------------------------------------------------ scenarios (issue 11)


def test_stlpy_reach_avoid_solves_and_passes_the_independent_checks():
    """stlpy's ReachAvoid (data/scenarios/stlpy_reach_avoid.toml): Euler double integrator, T = 10."""
    from tlnav_lib.io.scenario_toml import paper_scenario
    from tlnav_lib.tracking.stl_milp import scenario_formula, scenario_settings, synthesize_scenario

    sc = paper_scenario("stlpy_reach_avoid")
    s = scenario_settings(sc, formula=scenario_formula(sc))
    assert (s.horizon, s.objective, s.discretization, s.end_at_rest) == (10, "robustness", "euler", False)
    r = synthesize_scenario(sc)
    assert r.status == "optimal"
    # the goal is 1 m wide, so 0.5 m is the most robustness any trajectory can have; the MILP reaches it
    assert r.robustness == pytest.approx(0.5, abs=1e-5)
    # robustness by hand (no tlnav code): min over t of the outside-obstacle margin, max of the goal depth
    p = r.positions
    goal, obs = (sc.regions[n].box for n in ("goal", "obs"))
    depth = np.minimum.reduce([p[:, 0] - goal.x_min, goal.x_max - p[:, 0], p[:, 1] - goal.y_min, goal.y_max - p[:, 1]])
    out = np.maximum.reduce([obs.x_min - p[:, 0], p[:, 0] - obs.x_max, obs.y_min - p[:, 1], p[:, 1] - obs.y_max])
    by_hand = min(out.min(), depth.max())
    assert r.robustness_check == pytest.approx(by_hand, abs=1e-12)
    assert r.robustness == pytest.approx(by_hand, abs=1e-5)
    theirs = _rtamt_robustness(_rtamt_text(parse_stl(sc.stl, {"goal", "obs", "x", "y"}, dt=1.0)),
                               stl_signals(p, sc.regions))[0]
    assert theirs == pytest.approx(by_hand, abs=1e-9)
    # stlpy's model and bounds: x+ = x + v, v+ = v + u; |u| <= 0.5, |v| <= 1, positions in [0, 10]^2
    _check_motion(r, sc.controller, zoh=False, end_at_rest=False)
    assert np.allclose(p[0], sc.start) and p.min() >= -1e-7 and p.max() <= 10 + 1e-7
    js = r.to_json()
    assert js["status"] == "optimal" and js["milp"]["binaries"] == r.sizes["binaries"] > 0


def test_scenario_settings_precedence_and_stl_horizon():
    from tlnav_lib.io.scenario_toml import paper_scenario
    from tlnav_lib.tracking.stl_milp import scenario_settings, stl_horizon

    assert stl_horizon(parse_stl("F[0,4] (g1 > 0) & G[2,3] F[0,5] (x > 1)")) == 8
    assert stl_horizon(parse_stl("(x > 1) U[1,6] (y > 2)")) == 6
    assert stl_horizon(parse_stl("F (x > 1)")) is None
    sc = paper_scenario("stlpy_reach_avoid")
    assert scenario_settings(sc).horizon == 10  # [stl_milp] horizon
    s = scenario_settings(sc, horizon=7, time_limit_s=3.0)
    assert (s.horizon, s.time_limit_s, s.discretization) == (7, 3.0, "euler")
    simple = paper_scenario("simple")  # no [stl_milp] table, an unbounded LTL task: the default horizon
    assert scenario_settings(simple, formula=ltl_to_stl(simple.spec, simple.regions)).horizon == StlMilpSettings().horizon
    assert scenario_settings(simple, formula=parse_stl("F[0,12] (g1 > 0)")).horizon == 12
