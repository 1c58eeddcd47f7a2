"""Issue 10: a rho_min change re-solves the Tracker's kept compiled MILP instead of rebuilding it.

The box data of a kept problem are its margin-free numbers plus or minus one cvxpy Parameter (the
boxes' shrink), so a change of rho_min (or of Algorithm 1's margin) re-solves it under DPP while
the candidate boxes of every segment stay the same; where a larger rho_min changes them (a box
shrunk to nothing, another one offered) the problem is built anew. Either way the result must be
what a fresh Tracker computes, and as safe. Oracles: a fresh Tracker (no cache), the same MILP
solved to a 1e-6 gap, the ZOH arcs resampled densely in numpy and brute-force distances to every
wall cell and to the map's edge (tests/oracles.py).
"""

from __future__ import annotations

import dataclasses

import networkx as nx
import numpy as np
import pytest

from tlnav_lib import paper_scenario
from tlnav_lib.pipeline import preview, run
from tlnav_lib.tracking.milp import MilpSettings, Tracker
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings

from oracles import brute_force_wall_distance, dense_zoh, edge_distance


def random_task(seed: int, nx_: int = 20, ny_: int = 14, p: float = 0.08):
    """A random map (``p`` of the cells walls), the BFS path corner to corner, a goal at its end."""
    rng = np.random.default_rng(seed)
    occ = rng.random((nx_, ny_)) < p
    occ[:2, :2] = False
    occ[-2:, -2:] = False
    g = GridMap(occ)
    free = nx.grid_2d_graph(nx_, ny_)
    free.remove_nodes_from([tuple(c) for c in np.argwhere(occ)])
    ref = g.cell_centers(nx.shortest_path(free, (0, 0), (nx_ - 1, ny_ - 1)))
    c = ref[-1]
    return g, ref, [("goal", Box(c[0] - 0.5, c[0] + 0.5, c[1] - 0.5, c[1] + 0.5), len(ref) - 1)]


#: Generated tasks: many candidate boxes per step (small ones vanish as rho_min grows).
SETTINGS = MilpSettings(candidates_per_step=3, simulate=False, goal_margin_m=0.1)


def assert_safe(tr, grid_map, ctrl):
    """Every sample and every point of the densely resampled ZOH arcs >= rho_min from walls and edge."""
    pts, _ = dense_zoh(tr, float(ctrl.dt))
    d = np.minimum(brute_force_wall_distance(grid_map, pts), edge_distance(grid_map, pts))
    assert d.min() >= ctrl.rho_min - 1e-9


def kept_problems(tracker) -> set:
    return {id(b) for b in tracker._problems.values()}


def assert_same(a, b):
    """Two results of the same MILP data: HiGHS is deterministic, so the same trajectory."""
    assert a.J == pytest.approx(b.J, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-7)
    np.testing.assert_allclose(np.stack([a.ax, a.ay]), np.stack([b.ax, b.ay]), atol=1e-7)


@pytest.mark.parametrize("seed, rho0, rho1, rebuilt", [
    (4, 0.25, 0.3, False),  # the candidates stay: the kept problem, re-solved
    (4, 0.3, 0.25, False),  # and back down (a kept problem must not keep the larger rho_min's bounds)
    (4, 0.2, 0.25, True),   # they change: a new build
    (9, 0.25, 0.3, True),
])
def test_rho_change_on_a_generated_map_equals_a_fresh_tracker(seed, rho0, rho1, rebuilt):
    g, ref, goals = random_task(seed)
    ctrl0 = ControllerSettings(rho_min=rho0)
    ctrl1 = dataclasses.replace(ctrl0, rho_min=rho1)
    tr = Tracker(g, ref, goals=goals, start=tuple(ref[0]), settings=SETTINGS)
    tr.track(ctrl0)
    before = kept_problems(tr)
    again = tr.track(ctrl1)
    assert bool(kept_problems(tr) - before) == rebuilt  # the path this case is for was taken
    fresh = Tracker(g, ref, goals=goals, start=tuple(ref[0]), settings=SETTINGS).track(ctrl1)
    assert_same(again, fresh)
    assert_safe(again, g, ctrl1)
    # within the MIP gap of the optimum (the same MILP to a 1e-6 gap)
    tight = Tracker(g, ref, goals=goals, start=tuple(ref[0]),
                    settings=dataclasses.replace(SETTINGS, mip_gap=1e-6)).track(ctrl1)
    assert tight.J * (1 - 1e-6) - 1e-9 <= again.J <= tight.J * (1 + SETTINGS.mip_gap) + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name, rho1", [("simple", 0.8), ("simple", 1.3), ("complex", 1.2)])
def test_rho_change_on_the_paper_maps_re_solves_the_kept_problem(name, rho1):
    """The paper's maps keep their candidate boxes over this range: one compiled problem serves both
    values (its compile time a re-apply of parameters), with the trajectory of a run without cache."""
    sc = paper_scenario(name)
    exact = MilpSettings()
    trackers: dict = {}
    first = run(sc, trackers=trackers, milp_settings=exact)
    tracker = next(iter(trackers.values()))
    before = kept_problems(tracker)
    sc1 = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, rho_min=rho1))
    again = run(sc1, reference=first.plan, trackers=trackers, milp_settings=exact)
    assert kept_problems(tracker) == before  # no new build
    assert again.tracking.timings.compile_s < first.tracking.timings.compile_s
    fresh = run(sc1, reference=first.plan, milp_settings=exact)
    assert_same(again.tracking, fresh.tracking)
    assert again.spec_satisfied
    assert_safe(again.tracking, sc.grid_map, sc1.controller)


def test_preview_after_a_rho_change_that_changes_the_candidates():
    """Where the new rho_min changes the candidate boxes, the preview (the last boxes fixed) is safe
    for the new rho_min or there is none; the full solve after it equals a fresh Tracker's."""
    g, ref, goals = random_task(4)
    ctrl0 = ControllerSettings(rho_min=0.2)
    tr = Tracker(g, ref, goals=goals, start=tuple(ref[0]), settings=SETTINGS)
    tr.track(ctrl0)
    for rho1 in (0.25, 0.4):
        ctrl1 = dataclasses.replace(ctrl0, rho_min=rho1)
        pre = tr.preview(ctrl1)
        if pre is not None:
            assert pre.preview
            assert_safe(pre, g, ctrl1)
        full = tr.track(ctrl1)
        assert_same(full, Tracker(g, ref, goals=goals, start=tuple(ref[0]), settings=SETTINGS).track(ctrl1))


@pytest.mark.slow
def test_pipeline_preview_after_a_rho_change_uses_the_kept_problem():
    sc = paper_scenario("complex")
    trackers: dict = {}
    first = run(sc, trackers=trackers)
    tracker = next(iter(trackers.values()))
    before = kept_problems(tracker)
    sc1 = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, rho_min=1.15))
    pre = preview(sc1, reference=first.plan, trackers=trackers)
    assert pre is not None and pre.spec_satisfied
    assert kept_problems(tracker) == before
    assert pre.tracking.timings.compile_s < first.tracking.timings.compile_s
    assert_safe(pre.tracking, sc.grid_map, sc1.controller)


@pytest.mark.slow
@pytest.mark.parametrize("task, change", [
    ("random4", {"rho_min": 0.3}),  # the candidates stay: the previous boxes are the start
    ("random4", {"rho_min": 0.4}),  # they change: the previous boxes may not fit (then the LP relaxation)
    ("random9", {"q1": 9.0}),
    ("simple", {"q2": 0.3}),
    ("complex", {"rho_min": 1.2}),
])
@pytest.mark.parametrize("bnb", [False, True])
def test_warm_re_solve_is_safe_and_within_the_gap(task, change, bnb):
    """With ``warm_start`` (the playground's) a re-solve starts from the previous solution's boxes
    (with HiGHS's MILP, ``branch_and_bound=False``: no LP relaxation; our search always solves it, as
    its root): as safe, and within the MIP gap of the optimum (the same MILP to a 1e-6 gap)."""
    if task.startswith("random"):
        g, ref, goals = random_task(int(task[6:]))
        settings = dataclasses.replace(SETTINGS, warm_start=True, branch_and_bound=bnb)
        ctrl0 = ControllerSettings(rho_min=0.25)
        ctrl1 = dataclasses.replace(ctrl0, **change)
        tr = Tracker(g, ref, goals=goals, start=tuple(ref[0]), settings=settings)
        tr.track(ctrl0)
        again = tr.track(ctrl1)
        tight = Tracker(g, ref, goals=goals, start=tuple(ref[0]),
                        settings=dataclasses.replace(settings, mip_gap=1e-6)).track(ctrl1)
    else:  # the pipeline's Tracker (labels, re-timed reference), the oracle a run without cache
        sc = paper_scenario(task)
        settings, g = MilpSettings(warm_start=True, branch_and_bound=bnb), sc.grid_map
        trackers: dict = {}
        first = run(sc, trackers=trackers, milp_settings=settings)
        sc1 = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, **change))
        ctrl1 = sc1.controller
        again = next(iter(trackers.values())).track(ctrl1)
        tight = run(sc1, reference=first.plan, milp_settings=MilpSettings(mip_gap=1e-6)).tracking
    if bnb:  # the search's root is the relaxation: its bound is always there
        assert again.lp_bound is not None and again.lp_bound <= tight.J * (1 + 1e-6) + 1e-9
    else:
        warm = again.timings.lp_relaxation_s == 0.0
        assert warm or change.get("rho_min") == 0.4  # the warm path where the boxes fit
        assert warm == (again.lp_bound is None)
    assert_safe(again, g, ctrl1)
    gap = settings.mip_gap
    assert tight.J * (1 - 1e-6) - 1e-9 <= again.J <= tight.J / (1 - gap) + 1e-9
    assert again.mip_bound <= tight.J * (1 + 1e-6) + 1e-9
