"""Issue 10 (speed) without loss: the re-usable Tracker, the LP relaxation solved from the compiled
MILP, against independent oracles (a fresh solve, a tight-gap solve, brute-force safety checks)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_milp import bfs_reference, brute_wall_distance, check_solution, snake_map

from tlnav_lib import paper_scenario
from tlnav_lib.tracking.milp import MilpSettings, Tracker, track
from tlnav_lib.world.scenario import ControllerSettings


@pytest.fixture(scope="module")
def simple():
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    return sc, ref, goals


def test_default_gap_is_kept_against_a_tight_gap_oracle(simple):
    """J with the default 1 % gap is within 1 % of the same MILP solved to a 1e-6 gap (the oracle),
    and HiGHS's bounds are consistent: LP bound <= oracle J, MIP bound <= oracle J."""
    sc, ref, goals = simple
    res = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller)
    tight = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
                  settings=MilpSettings(mip_gap=1e-6, mip_start=False))
    assert res.J <= tight.J * (1 + 1e-2) + 1e-6
    assert res.lp_bound <= tight.J + 1e-6
    assert res.mip_bound is not None and res.mip_bound <= tight.J + 1e-6
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)


@pytest.mark.slow
@pytest.mark.parametrize("budget", [0, 4])
def test_windows_against_one_window_on_a_generated_snake(budget):
    """A generated long corridor tracked in windows is as safe as the one-window MILP and its J
    is within a few per cent of it (windows are not provably optimal, see _track_windows), also
    when the windows are shortened to hold few segments with a choice of box (budget 4)."""
    g, ref, goals = snake_map(lanes=4, lane=20)
    ctrl = ControllerSettings()
    start = tuple(ref[0])
    short = MilpSettings(max_horizon_steps=40, window_steps_commit=40, lookahead_steps=15, simulate=False,
                         window_max_choices=budget)
    win = track(g, ref, goals=goals, start=start, controller=ctrl, settings=short)
    if budget:
        plain = track(g, ref, goals=goals, start=start, controller=ctrl,
                      settings=dataclasses.replace(short, window_max_choices=0))
        assert win.sizes.windows > plain.sizes.windows  # the budget did shorten windows
    one = track(g, ref, goals=goals, start=start, controller=ctrl,
                settings=MilpSettings(simulate=False, max_horizon_steps=10_000))
    assert win.sizes.windows > 1 and one.sizes.windows == 1
    check_solution(win, g, goals, start, ctrl)
    check_solution(one, g, goals, start, ctrl)
    assert win.J <= one.J * 1.05


@pytest.mark.slow
@pytest.mark.parametrize("change", [{"q1": 14.0}, {"q2": 0.8}, {"rho_min": 1.2}])
def test_tracker_resolve_equals_a_fresh_solve(simple, change):
    """A Tracker re-solve after a change of q1, q2 or rho_min (re-using the boxes and the compiled
    problem) gives the trajectory of a fresh track() with the new controller, and is safe."""
    sc, ref, goals = simple
    tr = Tracker(sc.grid_map, ref, goals=goals, start=sc.start)
    first = tr.track(sc.controller)
    ctrl = dataclasses.replace(sc.controller, **change)
    again = tr.track(ctrl)
    fresh = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=ctrl)
    assert abs(again.J - fresh.J) <= 1e-2 * fresh.J
    # J is what the controller's weights say of the returned trajectory
    U = np.stack([again.ax, again.ay], axis=1)
    J = ctrl.q1 * np.abs(U).sum() + ctrl.q2 * np.abs(again.positions - ref).sum()
    assert abs(J - again.J) <= 1e-9 * max(1.0, J)
    check_solution(again, sc.grid_map, goals, sc.start, ctrl)
    if "rho_min" not in change:
        assert again.timings.compile_s < first.timings.compile_s  # the compiled problem was re-used
    back = tr.track(sc.controller)  # and back: the first problem again
    assert abs(back.J - first.J) <= 1e-2 * first.J
    assert brute_wall_distance(sc.grid_map, back.positions).min() >= sc.controller.rho_min


def test_tracker_rebuilds_when_the_dynamics_change(simple):
    sc, ref, goals = simple
    tr = Tracker(sc.grid_map, ref, goals=goals, start=sc.start)
    tr.track(sc.controller)
    ctrl = dataclasses.replace(sc.controller, v_max=1.5)
    again = tr.track(ctrl)
    assert np.abs(np.stack([again.vx, again.vy])).max() <= 1.5 + 1e-7
    check_solution(again, sc.grid_map, goals, sc.start, ctrl)


def test_min_wall_distance_equals_the_unpruned_minimum_on_random_curves():
    """The pruned minimum (milp._min_wall_distance) equals the minimum of the exact signed distance
    over every point (itself checked against brute force in test_maps), on random wiggly curves
    through a generated map with anchors every 10 points, as the unicycle's samples; where a
    curve stays in free space, also against brute force over every wall square."""
    from tlnav_lib.tracking.geometry import _min_wall_distance
    from tlnav_lib.world.maps import GridMap

    rng = np.random.default_rng(7)
    g = GridMap(rng.random((30, 20)) < 0.02)
    free_curves = 0
    for _ in range(30):
        k = 4
        anchors = rng.uniform([0.5, 0.5], [29.5, 19.5], size=(k, 2))
        t = np.linspace(0, 1, 11)[:-1]
        pts = np.vstack([anchors[i] * (1 - t)[:, None] + anchors[i + 1] * t[:, None]
                         + rng.normal(0, 0.3, (len(t), 2)) * np.sin(np.pi * t)[:, None] for i in range(k - 1)]
                        + [anchors[-1:]])
        idx = np.arange(0, len(pts), 10)
        d = g.signed_distance(pts)
        got = _min_wall_distance(g, pts, idx)
        assert abs(got - d.min()) <= 1e-12
        if d.min() > 0:
            free_curves += 1
            edge = np.minimum.reduce([pts[:, 0], pts[:, 1], 30 - pts[:, 0], 20 - pts[:, 1]])
            assert abs(got - np.minimum(brute_wall_distance(g, pts), edge).min()) <= 1e-9
    assert free_curves >= 3


@pytest.mark.slow
def test_pipeline_with_a_tracker_cache_gives_the_results_of_a_fresh_run():
    """pipeline.run(trackers=...) (the playground's wiring): after a change of q1 the MILP stage
    re-uses its Tracker (no new compilation) and returns what a run without the cache returns."""
    from tlnav_lib import pipeline

    sc = paper_scenario("simple")
    cache: dict = {}
    first = pipeline.run(sc, trackers=cache)
    assert len(cache) == 1
    sc2 = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, q1=2 * sc.controller.q1))
    again = pipeline.run(sc2, trackers=cache, reference=first.plan)
    fresh = pipeline.run(sc2, reference=first.plan)
    assert len(cache) == 1
    assert again.tracking.timings.compile_s < first.tracking.timings.compile_s
    assert abs(again.tracking.J - fresh.tracking.J) <= 1e-2 * fresh.tracking.J
    assert again.spec_satisfied and fresh.spec_satisfied
    assert brute_wall_distance(sc.grid_map, again.tracking.positions).min() >= sc.controller.rho_min


def _grow_cell_by_cell(grid_map, seeds, orders):
    """Oracle: grow each rectangle one cell at a time, round robin over each phase's directions,
    testing each grown rectangle for walls by brute force."""
    from tlnav_lib.tracking.corridor import GROWTH_ORDERS

    occ = grid_map.occupied
    nx, ny = occ.shape
    out = []
    for name in orders:
        for seed in seeds:
            i0, i1, j0, j1 = (int(v) for v in seed)
            for phase in GROWTH_ORDERS[name]:
                grew = True
                while grew:
                    grew = False
                    for d in phase:
                        c = [i0 - (d == 0), i1 + (d == 1), j0 - (d == 2), j1 + (d == 3)]
                        if c[0] < 0 or c[1] >= nx or c[2] < 0 or c[3] >= ny:
                            continue
                        if not occ[c[0] : c[1] + 1, c[2] : c[3] + 1].any():
                            i0, i1, j0, j1 = c
                            grew = True
            out.append((i0, i1, j0, j1))
    return np.array(out, dtype=np.int64).reshape(-1, 4)


@pytest.mark.slow
def test_free_box_growth_equals_cell_by_cell_growth_on_random_maps():
    """corridor.grow_free_boxes (bisection along one axis per phase) grows the same rectangles as
    the cell-by-cell definition, for every growth order, on 150 random maps."""
    from tlnav_lib.tracking.corridor import GROWTH_ORDERS, grow_free_boxes
    from tlnav_lib.world.maps import GridMap

    rng = np.random.default_rng(3)
    for _ in range(150):
        nx, ny = (int(v) for v in rng.integers(1, 25, 2))
        occ = rng.random((nx, ny)) < rng.uniform(0.0, 0.5)
        free = np.argwhere(~occ)
        if len(free) == 0:
            continue
        cells = free[rng.integers(0, len(free), 6)]
        seeds = np.stack([cells[:, 0], cells[:, 0], cells[:, 1], cells[:, 1]], axis=1)
        g = GridMap(occ)
        orders = tuple(GROWTH_ORDERS)
        assert (grow_free_boxes(g, seeds, orders) == _grow_cell_by_cell(g, seeds, orders)).all()
