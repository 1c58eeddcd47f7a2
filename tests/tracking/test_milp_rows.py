"""Issue 10: the safe boxes' big-M rows and the Bézier control points' hull are assembled as sparse
rows on ``vec(x)`` and ``z`` and given to cvxpy as one constraint (its compilation costs about
1.5 ms per constraint). The oracle: the same rows written as cvxpy expressions, one constraint per
point and side (as they were before), from the builder's own box numbers; the two problems must
have the same LP relaxation and the same MILP optimum, for a kept problem (its box sides move with
the margin Parameter) and for the windows of a long horizon (constant sides).
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import pytest
from cvxpy.constraints.nonpos import Inequality
from test_milp import bfs_reference

from tlnav_lib import paper_scenario
from tlnav_lib.tracking import bnb, highs, milp
from tlnav_lib.tracking import solve as milp_solve
from tlnav_lib.tracking.milp import MilpSettings, track


def _built_problems(sc, ref, goals, **settings) -> list:
    seen: list = []
    real = milp_solve._Compiled.__init__

    def spy(self, built):
        seen.append(built)
        real(self, built)

    mp = pytest.MonkeyPatch()
    mp.setattr(milp_solve._Compiled, "__init__", spy)
    try:
        track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
              settings=MilpSettings(**settings))
    finally:
        mp.undo()
    return seen


def _expression_rows(built, dt: float) -> list:
    """The big-M rows and the control point hull as cvxpy expressions, from ``built.kept``."""
    num, ps, cop, x, z = built.kept, built.pair_seg, built.choice_of_pair, built.x, built.z
    shrink = built.shrink if built.shrink is not None else 0.0
    P = len(ps)
    C = np.array([[1.0, 0.0], [0.0, 1.0], [dt / 2, 0.0], [0.0, dt / 2]])
    zm = np.zeros((P, z.size))
    zm[np.flatnonzero(cop >= 0), cop[cop >= 0]] = 1.0
    zpair = cp.reshape(zm @ z, (P, 1), order="F")
    keep = np.arange(P) if len(num["rhs_lo0"]) == P else np.flatnonzero(ps != 0)  # free start: not segment 0
    H = x.shape[0] - 1
    points = [(x[ps, 0:2], keep), (x[ps + 1, 0:2], np.arange(P)), (x[ps] @ C, keep)]
    cons = []
    for which, (pt, rows) in enumerate(points):
        lo = (pt - cp.multiply(num["m_lo"], zpair))[rows]
        hi = (pt + cp.multiply(num["m_hi"], zpair))[rows]
        cons += [lo >= num[f"rhs_lo{which}"] + shrink, hi <= num[f"rhs_hi{which}"] - shrink]
    first = H - len(num["ctl_lo"])
    q = x[:-1] @ C
    cons += [q[first:] >= num["ctl_lo"] + shrink, q[first:] <= num["ctl_hi"] - shrink]
    return cons


def _relaxation_and_optimum(problem) -> tuple[float, float]:
    data, _, inverse = problem.get_problem_data(cp.HIGHS)
    with highs.highs_session():
        search = bnb.Search(data, 60.0)
        st, _ = search.root()
        out = search.run(1e-9, float("inf"), 20_000)
    assert st == "optimal" and out.status == "optimal"
    return search.root_value, out.value


@pytest.mark.parametrize("case", ["simple, one kept problem", "simple in windows of 30 steps"])
def test_the_stacked_rows_are_the_rows_written_one_by_one(case):
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    windows = dict(max_horizon_steps=40, window_steps_commit=30, lookahead_steps=10)
    settings = {} if case.startswith("simple, one") else windows
    builts = _built_problems(sc, ref, goals, **settings)
    assert len(builts) == (1 if not settings else 3)
    assert (builts[0].shrink is not None) == (not settings)  # the kept problem moves its sides with the margin
    gaps = []
    for built in builts:
        stacked = [c for c in built.problem.constraints if isinstance(c, Inequality) and c.ndim == 1]
        assert len(stacked) == 1  # no labels, no goal windows: only the box rows are stacked
        others = [c for c in built.problem.constraints if c is not stacked[0]]
        oracle = cp.Problem(built.problem.objective, others + _expression_rows(built, float(sc.controller.dt)))
        ours = _relaxation_and_optimum(built.problem)
        theirs = _relaxation_and_optimum(oracle)
        assert ours[0] == pytest.approx(theirs[0], rel=1e-7, abs=1e-7)
        assert ours[1] == pytest.approx(theirs[1], rel=1e-7, abs=1e-7)
        gaps.append(ours[1] - ours[0])
    assert max(gaps) > 1e-3  # not a vacuous comparison: somewhere the relaxation cuts a corner


def test_a_kept_problem_re_solved_at_another_rho_min_matches_a_fresh_build():
    """The margin Parameter moves every stacked row: a Tracker's re-solve after a rho_min change
    (the kept problem, new Parameter value) gives the J of a problem built afresh for that rho_min."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    tr = milp.Tracker(sc.grid_map, ref, goals=goals, start=sc.start)
    tr.track(sc.controller)
    ctrl = dataclasses.replace(sc.controller, rho_min=1.15)
    compiled = []
    mp = pytest.MonkeyPatch()
    mp.setattr(milp_solve._Compiled, "__init__", lambda self, built: compiled.append(built))
    try:
        again = tr.track(ctrl)
    finally:
        mp.undo()
    assert compiled == []  # the kept problem was re-solved, not a new one built
    fresh = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=ctrl,
                  settings=MilpSettings(mip_gap=1e-9))
    assert again.rho.safety >= 1.15
    assert fresh.J - 1e-6 <= again.J <= fresh.J * (1 + 1e-2) + 1e-6
