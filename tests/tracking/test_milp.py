"""Tests of the safe tracking MILP against independent checks.

Every solution is verified without trusting the solver: the dynamics are recomputed with
scipy.linalg.expm (exact ZOH of the continuous double integrator), distances to walls by brute
force over every wall square (point-to-square distance), at the samples and along densely
resampled segments and ZOH arcs.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from scipy.linalg import expm

from tlnav_lib import build_transition_system, paper_scenario
from tlnav_lib.errors import InfeasibleError, TlnavError
from tlnav_lib.tracking.corridor import free_boxes_along
from tlnav_lib.tracking.milp import MilpSettings, track
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings

from oracles import brute_force_wall_distance as brute_wall_distance


# ---- independent oracles ---------------------------------------------------------------------
def zoh_expm(dt):
    """ZOH of x' = [[0, I], [0, 0]] x + [[0], [I]] u via the augmented matrix exponential."""
    M = np.zeros((6, 6))
    M[0:2, 2:4] = np.eye(2)
    M[2:4, 4:6] = np.eye(2)
    E = expm(M * dt)
    return E[:4, :4], E[:4, 4:6]


def bfs_reference(scenario, order):
    """Shortest 4-connected path on the inflated map through the goal cells, in order."""
    ts = build_transition_system(scenario)
    cells = [ts.start_cell]
    goals = []
    for name in order:
        path = nx.shortest_path(ts.graph, cells[-1], scenario.goal_cell(name))
        cells += list(path[1:])
        goals.append((name, scenario.regions[name].box, len(cells) - 1))
    return scenario.grid_map.cell_centers(cells), goals


def check_solution(res, grid_map, goals, start, ctrl, dense=20):
    X = np.stack([res.x, res.y, res.vx, res.vy], axis=1)
    U = np.stack([res.ax, res.ay], axis=1)
    A, B = zoh_expm(ctrl.dt)
    assert np.abs(X[1:] - (X[:-1] @ A.T + U @ B.T)).max() <= 1e-6
    assert np.abs(U).max() <= ctrl.u_max + 1e-7
    assert np.abs(X[:, 2:]).max() <= ctrl.v_max + 1e-7
    assert np.allclose(X[0], [start[0], start[1], 0, 0], atol=1e-7)
    assert np.abs(X[-1, 2:]).max() <= 1e-7  # at rest at the end
    # safety at the samples, on the chords and on the true ZOH arcs, brute force
    assert brute_wall_distance(grid_map, X[:, :2]).min() >= ctrl.rho_min
    s = np.linspace(0, 1, dense)[1:-1]
    chords = (X[:-1, None, :2] * (1 - s)[None, :, None] + X[1:, None, :2] * s[None, :, None]).reshape(-1, 2)
    assert brute_wall_distance(grid_map, chords).min() >= ctrl.rho_min
    tau = s * ctrl.dt
    arcs = (X[:-1, None, :2] + X[:-1, None, 2:] * tau[None, :, None] + 0.5 * U[:, None, :] * tau[None, :, None] ** 2)
    assert brute_wall_distance(grid_map, arcs.reshape(-1, 2)).min() >= ctrl.rho_min
    # goals: last one holds the final sample, the others are visited in order
    P = X[:, :2]
    assert goals[-1][1].contains(P[-1])[0]
    k = 0
    for _, box, _ in goals[:-1]:
        inside = np.flatnonzero(box.contains(P[k:]))
        assert len(inside) > 0
        k += int(inside[0])
    # reported cost matches the trajectory
    err = np.abs(P - res.reference).sum()
    assert math.isclose(res.J, ctrl.q1 * np.abs(U).sum() + ctrl.q2 * err, rel_tol=1e-9)


@pytest.fixture(scope="module")
def simple():
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    return sc, ref, goals


@pytest.fixture(scope="module")
def complex_():
    sc = paper_scenario("complex")
    ref, goals = bfs_reference(sc, ["g1", "g2", "g3"])
    return sc, ref, goals


@pytest.fixture(scope="module")
def simple_result(simple):
    sc, ref, goals = simple
    return track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
                 settings=MilpSettings(lp_bound=True))


def test_simple_solution_is_safe_and_feasible(simple, simple_result):
    sc, ref, goals = simple
    check_solution(simple_result, sc.grid_map, goals, sc.start, sc.controller)
    assert simple_result.rho.margin >= 0
    assert simple_result.rho.goal > 0
    b = goals[0][1]
    P = simple_result.positions
    depth = np.min([P[:, 0] - b.x_min, b.x_max - P[:, 0], P[:, 1] - b.y_min, b.y_max - P[:, 1]], axis=0)
    assert math.isclose(simple_result.rho.goal, depth.max(), abs_tol=1e-9)  # F g1: deepest sample


@pytest.mark.slow
def test_complex_solution_is_safe_and_feasible(complex_):
    sc, ref, goals = complex_
    res = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller)
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)
    assert res.sizes.horizon == len(ref) - 1
    # rho["goal"] = robustness of F(g1 & F(g2 & F g3)) with box-depth predicates, by brute force:
    # the best split i <= j <= l of the samples, depth = distance to the nearest box edge
    P = res.positions
    d = [np.min([P[:, 0] - b.x_min, b.x_max - P[:, 0], P[:, 1] - b.y_min, b.y_max - P[:, 1]], axis=0) for _, b, _ in goals]
    best = max(min(d[0][: j + 1].max(), d[1][j], d[2][j:].max()) for j in range(len(P)))
    assert best > 0
    assert math.isclose(res.rho.goal, best, abs_tol=1e-9)


def test_lp_bound_below_milp(simple_result):
    assert simple_result.lp_bound is not None
    assert simple_result.lp_bound <= simple_result.J + 1e-6


def test_unsafe_lp_is_cheaper_but_the_milp_keeps_distance(simple, simple_result):
    sc, ref, goals = simple
    lp = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
               settings=MilpSettings(safety=False, simulate=False))
    assert lp.sizes.binaries == 0
    assert lp.J <= simple_result.J + 1e-6
    # brute-force distance of the authors' LP trajectory: it does touch the rho_min band
    assert brute_wall_distance(sc.grid_map, lp.positions).min() < sc.controller.rho_min


def test_rho_reported_matches_brute_force(simple, simple_result):
    sc, _, _ = simple
    d = brute_wall_distance(sc.grid_map, simple_result.positions)
    assert math.isclose(simple_result.rho.safety, d.min(), abs_tol=1e-9)
    uni = simple_result.unicycle
    assert uni is not None
    du = brute_wall_distance(sc.grid_map, np.stack([uni.x, uni.y], axis=1)[::5])
    assert simple_result.rho.unicycle_safety <= du.min() + 1e-9


def test_boxes_are_free_and_chosen_boxes_hold_segments(simple, simple_result):
    sc, _, _ = simple
    occ = sc.grid_map.occupied
    margin = simple_result.margin_m
    for b in simple_result.boxes:
        # grow back by the margin: the raw box covers whole free cells only
        i0, i1 = round(b.x_min - margin), round(b.x_max + margin)
        j0, j1 = round(b.y_min - margin), round(b.y_max + margin)
        assert not occ[i0:i1, j0:j1].any()
    P = simple_result.positions
    for k, bi in enumerate(simple_result.box_of_segment):
        box = simple_result.boxes[bi]
        assert Box(box.x_min - 1e-6, box.x_max + 1e-6, box.y_min - 1e-6, box.y_max + 1e-6).contains(P[k : k + 2]).all()


def test_free_boxes_are_maximal_and_free():
    rng = np.random.default_rng(3)
    occ = rng.random((30, 25)) < 0.15
    g = GridMap(occ)
    free = np.argwhere(~occ)[:40]
    fb = free_boxes_along(g, g.cell_centers(free))
    assert len(fb) > 0
    for i0, i1, j0, j1 in fb.cells:
        assert not occ[i0 : i1 + 1, j0 : j1 + 1].any()
        assert i0 == 0 or occ[i0 - 1, j0 : j1 + 1].any()
        assert i1 == 29 or occ[i1 + 1, j0 : j1 + 1].any()
        assert j0 == 0 or occ[i0 : i1 + 1, j0 - 1].any()
        assert j1 == 24 or occ[i0 : i1 + 1, j1 + 1].any()


@pytest.mark.slow
def test_large_rho_min_is_kept_or_the_place_is_named(complex_):
    sc, ref, goals = complex_
    # rho_min = 3 m still fits the Complex map's corridors (8 m wide): a verified safe trajectory
    ctrl3 = ControllerSettings(**{**sc.controller.__dict__, "rho_min": 3.0})
    res = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=ctrl3, settings=MilpSettings(simulate=False))
    check_solution(res, sc.grid_map, goals, sc.start, ctrl3)
    # rho_min = 4 m does not: named by the geometric check before any solve
    ctrl4 = ControllerSettings(**{**sc.controller.__dict__, "rho_min": 4.0})
    with pytest.raises(InfeasibleError, match=r"rho_min = 4 m leaves no free corridor near \(\d+\.\d, \d+\.\d\)"):
        track(sc.grid_map, ref, goals=goals, start=sc.start, controller=ctrl4)


def test_narrow_passage_is_named_before_solving():
    # a 3-cell-wide corridor cannot hold rho_min = 2 m: the geometric check names the place
    occ = np.ones((20, 9), bool)
    occ[1:19, 3:6] = False
    occ[1:6, 1:8] = False  # a room around the start
    g = GridMap(occ)
    ref = g.cell_centers([(i, 4) for i in range(3, 18)])
    ctrl = ControllerSettings(rho_min=2.0)
    with pytest.raises(InfeasibleError, match=r"rho_min = 2 m leaves no free corridor near \(1?\d\.5, 4\.5\).*3 m across"):
        track(g, ref, goals=[("g", Box(16, 18, 3, 6), len(ref) - 1)], start=tuple(ref[0]), controller=ctrl)


def test_start_next_to_a_wall_is_named(simple):
    sc, ref, goals = simple
    occ = sc.grid_map.occupied
    # a free cell touching a wall: its centre is 0.5 m from the wall < rho_min = 1 m
    i, j = next((i, j) for i, j in np.argwhere(~occ) if occ[i - 1, j] and 3 < j < sc.grid_map.ny - 3)
    start = sc.grid_map.cell_center(i, j)
    with pytest.raises(InfeasibleError, match=r"the start \(.*\) is 0\.50 m from the nearest wall"):
        track(sc.grid_map, np.vstack([start, ref]), goals=[(n, b, k + 1) for n, b, k in goals],
              start=start, controller=sc.controller)


def test_too_short_horizon_is_diagnosed():
    # an empty 20 x 20 room; the reference jumps 15 m in 3 steps: the dynamics cannot follow
    g = GridMap(np.pad(np.zeros((18, 18), bool), 1, constant_values=True))
    ref = np.array([[2.5, 2.5], [7.5, 2.5], [12.5, 2.5], [17.5, 2.5]])
    goal = Box(16.0, 18.0, 2.0, 4.0)
    with pytest.raises(InfeasibleError, match=r"goal 'g' .* cannot be reached|cannot stay rho_min"):
        track(g, ref, goals=[("g", goal, 3)], start=(2.5, 2.5), controller=ControllerSettings())


def test_bad_inputs_raise_our_errors(simple):
    sc, ref, goals = simple
    with pytest.raises(TlnavError, match="reference must be"):
        track(sc.grid_map, ref[:0], goals=goals, controller=sc.controller)
    with pytest.raises(TlnavError, match="reference must be"):
        track(sc.grid_map, np.full((3, 2), np.nan), controller=sc.controller)
    with pytest.raises(TlnavError, match="path index"):
        track(sc.grid_map, ref, goals=[("g1", sc.regions["g1"].box, 10_000)], controller=sc.controller)
    with pytest.raises(TlnavError, match="candidates_per_step"):
        MilpSettings(candidates_per_step=0)


# ---- corridors with connectors (regression: the connector box must be offered) -------------
def snake_map(lanes=3, lane=14, width=4):
    """Horizontal lanes joined by short vertical connectors at alternating ends; (map, ref, goals)."""
    pitch = width + 1
    nx_, ny_ = lane + 2, lanes * pitch + 1
    occ = np.ones((nx_, ny_), bool)
    for r in range(lanes):
        y0 = 1 + r * pitch
        occ[1 : nx_ - 1, y0 : y0 + width] = False
        if r:
            xs = slice(nx_ - 1 - width, nx_ - 1) if r % 2 else slice(1, 1 + width)
            occ[xs, y0 - 1] = False  # the connector row through the wall between the lanes
    g = GridMap(occ)
    free = nx.grid_2d_graph(nx_, ny_)
    free.remove_nodes_from([tuple(c) for c in np.argwhere(occ)])
    a = (1 + width // 2, 1 + width // 2)
    b = (1 + width // 2 if lanes % 2 else nx_ - 2 - width // 2, 1 + (lanes - 1) * pitch + width // 2)
    cells = nx.shortest_path(free, a, b)  # BFS on the free grid: an independent reference
    ref = g.cell_centers(cells)
    c = ref[-1]
    return g, ref, [("goal", Box(c[0] - 1.0, c[0] + 1.0, c[1] - 1.0, c[1] + 1.0), len(ref) - 1)]


def test_snake_corridor_through_connectors_is_tracked_safely():
    g, ref, goals = snake_map()
    ctrl = ControllerSettings()
    res = track(g, ref, goals=goals, start=tuple(ref[0]), controller=ctrl, settings=MilpSettings(simulate=False))
    check_solution(res, g, goals, tuple(ref[0]), ctrl)
    # the wall rows between lanes are only crossed through the connectors
    wall_rows = [5.5, 10.5]
    for yw in wall_rows:
        assert ((res.y > yw - 0.5) & (res.y < yw + 0.5)).any()


def test_long_horizon_in_windows_is_continuous_and_safe():
    g, ref, goals = snake_map(lanes=3, lane=14)
    ctrl = ControllerSettings()
    st = MilpSettings(simulate=False, max_horizon_steps=10, window_steps_commit=6, lookahead_steps=4, lp_bound=True)
    res = track(g, ref, goals=goals, start=tuple(ref[0]), controller=ctrl, settings=st)
    assert res.sizes.windows >= 3
    check_solution(res, g, goals, tuple(ref[0]), ctrl)  # dynamics hold across window seams
    assert res.lp_bound <= res.J + 1e-6
    assert len(res.box_of_segment) == len(ref) - 1


def test_narrow_doorway_between_two_rooms_is_named():
    # two 6 x 6 rooms meeting along a 2-cell doorway: each room fits rho_min = 1.5 m, the door does not
    occ = np.ones((14, 12), bool)
    occ[1:7, 1:7] = False
    occ[7:13, 5:11] = False
    g = GridMap(occ)
    free = nx.grid_2d_graph(14, 12)
    free.remove_nodes_from([tuple(c) for c in np.argwhere(occ)])
    cells = nx.shortest_path(free, (3, 3), (10, 8))
    ref = g.cell_centers(cells)
    ctrl = ControllerSettings(rho_min=1.5)
    goal = [("g", Box(9.0, 12.0, 7.0, 10.0), len(ref) - 1)]
    with pytest.raises(InfeasibleError, match=r"rho_min = 1\.5 m leaves no free corridor near \(\d+\.5, [56]\.5\).*passage there is 2 m wide"):
        track(g, ref, goals=goal, start=tuple(ref[0]), controller=ctrl)
    # with rho_min = 0.9 m the doorway (2 m) is wide enough: solved, verified by brute force
    ctrl = ControllerSettings(rho_min=0.9)
    res = track(g, ref, goals=goal, start=tuple(ref[0]), controller=ctrl, settings=MilpSettings(simulate=False))
    check_solution(res, g, goal, tuple(ref[0]), ctrl)


def test_solves_print_nothing_and_thread_count_can_change(simple, capfd):
    """Regression: HiGHS printed its banner to fd 1, and a second solve with another thread count
    failed ('Solver HIGHS failed') because HiGHS keeps the first solve's thread pool."""
    sc, ref, goals = simple
    results = [track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
                     settings=MilpSettings(threads=n, simulate=False)) for n in (2, 1)]
    out, _ = capfd.readouterr()
    assert out == ""
    assert all(r.status == "optimal" for r in results), [r.status for r in results]
    assert math.isclose(results[0].J, results[1].J, rel_tol=2e-2)


def test_goals_are_entered_by_the_goal_margin(simple, simple_result):
    """Every goal is held by a sample at least goal_margin_m deep (not grazing the box edge), so
    the goal part of phi has robustness >= that margin (box depth computed here by hand)."""
    sc, _, goals = simple
    margin = MilpSettings().goal_margin_m
    P = simple_result.positions
    for _, box, _ in goals:
        depth = np.minimum.reduce([P[:, 0] - box.x_min, box.x_max - P[:, 0], P[:, 1] - box.y_min, box.y_max - P[:, 1]])
        assert depth.max() >= margin - 1e-6
    last = goals[-1][1]
    x, y = P[-1]
    assert min(x - last.x_min, last.x_max - x, y - last.y_min, last.y_max - y) >= margin - 1e-6
    assert simple_result.rho.goal >= margin - 1e-6


def test_algorithm_1_tightens_when_the_simulated_unicycle_comes_too_close(simple):
    """Algorithm 1's loop: if the simulated unicycle's rho falls below rho_min, the boxes are
    tightened by the violation and the MILP is solved again. The first simulation (a simulator
    passed to track) is made to pass 0.6 m from the left wall (x = 2 m); the second solve must then
    keep rho_min + 0.4 m."""
    import dataclasses

    from tlnav_lib.vehicle.dynamics import simulate_unicycle

    calls = []

    def fake(*args, **kwargs):
        uni = simulate_unicycle(*args, **kwargs)
        calls.append(1)
        if len(calls) == 1:
            return dataclasses.replace(uni, x=np.append(uni.x, 2.6), y=np.append(uni.y, 10.5))
        return uni

    sc, ref, goals = simple
    assert math.isclose(brute_wall_distance(sc.grid_map, np.array([[2.6, 10.5]]))[0], 0.6)
    res = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
                settings=MilpSettings(max_rounds=3), simulator=fake)
    assert len(calls) == 2 and res.iterations == 2
    d = brute_wall_distance(sc.grid_map, res.positions[1:])  # the start is given, not chosen
    assert d.min() >= sc.controller.rho_min + 0.4 - 1e-6
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)
