"""Issue 10: tlnav's own branch and bound (:mod:`tlnav_lib.tracking.bnb`), a MILP whose start is proven
within the gap by its LP relaxation (not handed to HiGHS), and a window with no safe continuation
solved again with a longer look-ahead.

The oracles: brute-force enumeration of small binary programs, the same tracking MILP solved by
HiGHS to a 1e-6 gap, HiGHS's own answer (our search or shortcut switched off), the brute-force
safety and goal checks of ``check_solution``, and J recomputed from the returned trajectory.
"""

from __future__ import annotations

import dataclasses
import itertools

import cvxpy as cp
import numpy as np
import pytest
from test_milp import bfs_reference, check_solution

from tlnav_lib import paper_scenario
from tlnav_lib.errors import InfeasibleError, SolveCancelledError
from tlnav_lib.tracking import bnb, highs
from tlnav_lib.tracking import solve as milp_solve
from tlnav_lib.tracking import windows as milp_windows
from tlnav_lib.tracking.milp import MilpSettings, Tracker, track


@pytest.fixture(scope="module")
def complex_task():
    sc = paper_scenario("complex")
    ref, goals = bfs_reference(sc, ["g1", "g2"])
    return sc, ref, goals


def _solve(sc, ref, goals, **settings):
    return track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller,
                 settings=MilpSettings(**settings))


def _recomputed_J(res, ctrl):
    U = np.stack([res.ax, res.ay], axis=1)
    return ctrl.q1 * np.abs(U).sum() + ctrl.q2 * np.abs(res.positions - res.reference).sum()


def _spy_solves(monkeypatch) -> list:
    """Record what each HiGHS call solves: "relax" (LP relaxation), "fixed" (LP, binaries fixed), "milp"."""
    calls: list[str] = []
    real = milp_solve._Compiled.solve

    def spy(self, opts, start=None, relax=False, fix=None):
        calls.append("relax" if relax else "fixed" if fix else "milp")
        return real(self, opts, start, relax=relax, fix=fix)

    monkeypatch.setattr(milp_solve._Compiled, "solve", spy)
    real_run = bnb.Search.run

    def spy_run(self, *a, **k):
        calls.append("bnb")
        return real_run(self, *a, **k)

    monkeypatch.setattr(bnb.Search, "run", spy_run)
    return calls


@pytest.mark.slow
def test_a_start_proven_by_the_relaxation_is_the_answer(complex_task, monkeypatch):
    """On Complex the rounded relaxation's boxes are within 1 % of the LP relaxation: that start is
    returned with the relaxation as its bound and HiGHS's MILP is not run. The bound is a true lower
    bound (below the 1e-6-gap optimum), J is within 1 % of that optimum and of HiGHS's own answer
    (the shortcut switched off), and the trajectory is safe."""
    sc, ref, goals = complex_task
    calls = _spy_solves(monkeypatch)
    res = _solve(sc, ref, goals, lp_bound=True, branch_and_bound=False)
    assert calls == ["relax", "fixed"]  # no MILP solve
    assert res.mip_bound == pytest.approx(res.lp_bound, abs=1e-9)
    assert (res.J - res.mip_bound) <= 1e-2 * res.J
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False)
    assert res.mip_bound <= tight.J + 1e-6
    assert tight.J - 1e-6 <= res.J <= tight.J * (1 + 1e-2) + 1e-6
    assert abs(_recomputed_J(res, sc.controller) - res.J) <= 1e-9 * res.J
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)
    # the old path: HiGHS gets the start and proves it at its root node
    monkeypatch.setattr(milp_solve, "_complete_start", lambda ctx, built, comp, opts, start, lp: (False, start))
    calls.clear()
    highs = _solve(sc, ref, goals, branch_and_bound=False)
    assert calls == ["relax", "milp"]
    assert abs(highs.J - res.J) <= 1e-2 * min(highs.J, res.J)


def test_a_start_outside_the_gap_still_goes_to_highs():
    """Without our search, on Simple the relaxation is 3.5 % below the rounded start: HiGHS's branch
    and bound runs and its own dual bound (above the relaxation) certifies the gap."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    res = _solve(sc, ref, goals, lp_bound=True, branch_and_bound=False)
    assert res.mip_bound is not None and res.mip_bound > res.lp_bound + 1e-6
    assert res.J - res.mip_bound <= 1e-2 * res.J
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False)
    assert res.mip_bound <= tight.J + 1e-6 and res.J <= tight.J * (1 + 1e-2) + 1e-6
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)


@pytest.mark.slow
def test_a_preview_within_the_gap_ends_the_re_plan(complex_task, monkeypatch):
    """The playground's path (warm start): after a preview whose LP with the old boxes is within
    1 % of the LP relaxation (doubling q2 on Complex: 0.89 % measured), the full re-plan solves
    nothing more and returns that solution, which is within 1 % of the 1e-6-gap optimum for the
    new weights and safe."""
    sc, ref, goals = complex_task
    tr = Tracker(sc.grid_map, ref, goals=goals, start=sc.start, settings=MilpSettings(warm_start=True))
    tr.track(sc.controller)
    ctrl = dataclasses.replace(sc.controller, q2=2 * sc.controller.q2)
    pre = tr.preview(ctrl)
    assert pre is not None and pre.lp_gap is not None and pre.lp_gap <= 1e-2
    calls = _spy_solves(monkeypatch)
    again = tr.track(ctrl)
    assert calls == []
    assert again.J == pytest.approx(pre.J, rel=1e-9)
    assert again.mip_bound == pytest.approx(pre.lp_bound, abs=1e-9)
    assert not again.preview and again.status == "optimal"
    tight = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=ctrl,
                  settings=MilpSettings(mip_gap=1e-6, mip_start=False))
    assert again.mip_bound <= tight.J + 1e-6
    assert again.J <= tight.J * (1 + 1e-2) + 1e-6
    assert abs(_recomputed_J(again, ctrl) - again.J) <= 1e-9 * again.J
    check_solution(again, sc.grid_map, goals, sc.start, ctrl)


def test_a_preview_outside_the_gap_goes_on_to_the_milp(complex_task, monkeypatch):
    """Doubling q1 on Complex leaves the preview 1.02 % from its relaxation (measured): the MILP runs."""
    sc, ref, goals = complex_task
    tr = Tracker(sc.grid_map, ref, goals=goals, start=sc.start, settings=MilpSettings(warm_start=True))
    tr.track(sc.controller)
    ctrl = dataclasses.replace(sc.controller, q1=2 * sc.controller.q1)
    pre = tr.preview(ctrl)
    assert pre is not None and pre.lp_gap is not None
    calls = _spy_solves(monkeypatch)
    again = tr.track(ctrl)
    assert ("bnb" in calls) == (pre.lp_gap > 1e-2)
    assert again.mip_bound is not None and again.J - again.mip_bound <= 1e-2 * again.J + 1e-9
    check_solution(again, sc.grid_map, goals, sc.start, ctrl)


SHORT = dict(max_horizon_steps=30, window_steps_commit=10, lookahead_steps=0)


@pytest.mark.slow
def test_a_window_without_a_safe_continuation_is_solved_again_with_a_longer_look_ahead():
    """With no look-ahead, a window on Simple ends too fast before a turn and the next window has
    no safe motion; the window is solved again looking 50 steps ahead, and the stitched result
    is safe (brute force) and reaches the goal. The fallback is what makes it work: with a
    "fallback" look-ahead as short as the first, the same task is refused."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    res = _solve(sc, ref, goals, **SHORT)
    assert res.sizes.windows > 2
    assert any("solved again with a look-ahead of 50 steps" in w for w in res.warnings)
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)
    assert abs(_recomputed_J(res, sc.controller) - res.J) <= 1e-9 * res.J


def test_without_the_fallback_the_same_windows_are_refused(monkeypatch):
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    monkeypatch.setattr(milp_windows, "_FALLBACK_LOOKAHEAD_STEPS", 0)
    with pytest.raises(InfeasibleError, match="window of steps"):
        _solve(sc, ref, goals, **SHORT)


@pytest.mark.slow
def test_the_default_windows_match_one_window_on_complex(complex_task):
    """The default windows (120 committed steps, 20 of look-ahead) over Complex's reference forced
    into windows give J within 2 % of the one-window MILP, safely."""
    sc, ref, goals = complex_task
    one = _solve(sc, ref, goals)
    win = _solve(sc, ref, goals, max_horizon_steps=len(ref) // 2)
    assert win.sizes.windows >= 2 and one.sizes.windows == 1
    check_solution(win, sc.grid_map, goals, sc.start, sc.controller)
    assert win.J <= one.J * 1.02


# ---- tlnav's own branch and bound ---------------------------------------------------------------
def _brute_force(c, A, b, n):
    """min c @ z over z in {0,1}^n with A z <= b, by enumeration (None if infeasible)."""
    best = None
    for z in itertools.product((0.0, 1.0), repeat=n):
        z = np.array(z)
        if np.all(A @ z <= b + 1e-9) and (best is None or c @ z < best):
            best = c @ z
    return best


@pytest.mark.parametrize("seed", range(6))
def test_search_against_enumeration_on_random_binary_programs(seed):
    """Random binary programs with a continuous part: the search's optimum is within its gap of the
    enumerated optimum, its bound is below it, and its solution is integral and feasible."""
    rng = np.random.default_rng(seed)
    n, m = 10, 6
    c = rng.uniform(-5, 5, n)
    A = rng.uniform(0, 4, (m, n))
    b = A.sum(axis=1) * rng.uniform(0.3, 0.6, m)
    z = cp.Variable(n, boolean=True)
    y = cp.Variable(nonneg=True)  # a continuous column: y >= 0.5 * sum(z) - 2, paid for in the cost
    prob = cp.Problem(cp.Minimize(c @ z + 3 * y), [A @ z <= b, y >= 0.5 * cp.sum(z) - 2])
    data, chain, inverse = prob.get_problem_data(cp.HIGHS)
    truth = min(c @ np.array(zz) + 3 * max(0.0, 0.5 * sum(zz) - 2)
                for zz in itertools.product((0.0, 1.0), repeat=n) if np.all(A @ np.array(zz) <= b + 1e-9))
    search = bnb.Search(data, 30.0)
    st, _ = search.root()
    assert st == "optimal" and search.root_value <= truth + 1e-7  # the relaxation is a lower bound
    out = search.run(1e-6, float("inf"), 10_000)
    assert out.status == "optimal"
    offset = float(inverse[-1][cp.settings.OFFSET]) if cp.settings.OFFSET in inverse[-1] else 0.0
    assert out.bound + offset <= truth + 1e-7
    assert abs(out.value + offset - truth) <= 1e-6 * max(1.0, abs(truth))
    zb = out.x[search.bools]
    assert set(np.unique(zb)) <= {0.0, 1.0}


def test_search_proves_an_integer_infeasible_program_infeasible():
    """z1 + z2 = 1.5 (x binary) has LP solutions but no integral one: "infeasible", as enumeration says."""
    z = cp.Variable(2, boolean=True)
    prob = cp.Problem(cp.Minimize(cp.sum(z)), [cp.sum(z) == 1.5])
    data, _, _ = prob.get_problem_data(cp.HIGHS)
    assert _brute_force(np.ones(2), np.array([[1.0, 1.0], [-1.0, -1.0]]), np.array([1.5, -1.5]), 2) is None
    search = bnb.Search(data, 30.0)
    assert search.root()[0] == "optimal"
    assert search.run(1e-2, float("inf"), 100).status == "infeasible"


@pytest.mark.slow
@pytest.mark.parametrize("name, order", [("simple", ["g1"]), ("complex", ["g1", "g2"])])
def test_our_search_against_highs_on_the_paper_maps(name, order, monkeypatch):
    """The tracking MILP solved by our search: within 1 % of HiGHS's 1e-6-gap optimum, its bound
    below that optimum, within the gap of HiGHS's default answer, and safe (brute force)."""
    sc = paper_scenario(name)
    ref, goals = bfs_reference(sc, order)
    calls = _spy_solves(monkeypatch)
    ours = _solve(sc, ref, goals)
    assert "bnb" in calls and "milp" not in calls
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False, branch_and_bound=False)
    highs = _solve(sc, ref, goals, branch_and_bound=False)
    assert ours.mip_bound is not None and ours.mip_bound <= tight.J + 1e-6
    assert ours.J - ours.mip_bound <= 1e-2 * ours.J + 1e-9
    assert tight.J - 1e-6 <= ours.J <= tight.J * (1 + 1e-2) + 1e-6
    assert ours.J <= highs.J * (1 + 1e-2) + 1e-6
    assert abs(_recomputed_J(ours, sc.controller) - ours.J) <= 1e-9 * ours.J
    check_solution(ours, sc.grid_map, goals, sc.start, sc.controller)


@pytest.mark.slow
def test_highs_takes_over_when_the_search_runs_out_of_nodes(monkeypatch):
    """With a budget of one node the search stops, and HiGHS's MILP finishes from its incumbent:
    the answer is still within 1 % of the 1e-6-gap optimum, with HiGHS's bound."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    monkeypatch.setattr(milp_solve, "_BNB_MAX_NODES", 1)
    calls = _spy_solves(monkeypatch)
    res = _solve(sc, ref, goals)
    assert calls[-2:] == ["bnb", "milp"]
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False, branch_and_bound=False)
    assert res.mip_bound is not None and res.mip_bound <= tight.J + 1e-6
    assert res.J <= tight.J * (1 + 1e-2) + 1e-6
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)


def test_a_token_cancelled_during_the_search_stops_it(monkeypatch):
    """The token is cancelled after the search's root LP (as the playground's newer slider move
    does): its next LP raises SolveCancelledError instead of the search going on."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    token = highs.CancelToken()
    real = bnb.Search.try_incumbent
    seen = []

    def cancel_then_try(self, zb):
        seen.append(self.nodes)
        token.cancel()
        return real(self, zb)

    monkeypatch.setattr(bnb.Search, "try_incumbent", cancel_then_try)
    with highs.cancel_scope(token), pytest.raises(SolveCancelledError):
        _solve(sc, ref, goals)
    assert seen == [1]  # the root had been solved, under the same token


@pytest.mark.slow
def test_a_milp_above_the_binary_limit_goes_to_highs(monkeypatch):
    """Above ``_BNB_MAX_BINARIES`` HiGHS's MILP solves it from the rounded relaxation, as before our
    search (here the limit is lowered below Simple's 32 binaries)."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    monkeypatch.setattr(milp_solve, "_BNB_MAX_BINARIES", 10)
    calls = _spy_solves(monkeypatch)
    res = _solve(sc, ref, goals)
    assert "bnb" not in calls and calls[0] == "relax" and calls[-1] == "milp"
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False, branch_and_bound=False)
    assert res.mip_bound is not None and res.mip_bound <= tight.J + 1e-6
    assert res.J <= tight.J * (1 + 1e-2) + 1e-6


# ---- the search's branching rule and its row-to-bound presolve ------------------------------------
def _box_choice_program(seed: int, k: int = 4, relax: bool = False):
    """``k`` points, each in one of 3 boxes (big-M, one "choose one" row per point), each drawn to a
    target outside the boxes (cost |y - target|_1), with a chain y_{i+1} - y_i in [-3, 3]^2 and
    plain per-coordinate bounds written as constraints (rows with one coefficient). ``relax``: its
    LP relaxation (z continuous in [0, 1]), on the same data."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 6, (k, 3, 2))
    hi = lo + rng.uniform(1, 3, (k, 3, 2))
    M = 20.0
    y = cp.Variable((k, 2))
    z = cp.Variable((k, 3), boolean=not relax)
    target = rng.uniform(-2, 10, (k, 2))
    cons = [cp.sum(z, axis=1) == 1, y >= -1, y <= 11, cp.abs(y[1:] - y[:-1]) <= 3]
    if relax:
        cons += [z >= 0, z <= 1]
    for j in range(3):
        zj = cp.reshape(z[:, j], (k, 1), order="F")
        cons += [y >= lo[:, j] - M * (1 - zj), y <= hi[:, j] + M * (1 - zj)]
    prob = cp.Problem(cp.Minimize(cp.sum(cp.abs(y - target))), cons)
    return prob, y, z, (lo, hi, target)


def _enumerated_optimum(lo, hi, target) -> float:
    """The optimum by enumeration of the 3^k box choices: one LP each (HiGHS through cvxpy)."""
    k = len(target)
    best = np.inf
    for pick in itertools.product(range(3), repeat=k):
        y = cp.Variable((k, 2))
        blo = np.array([lo[i, p] for i, p in enumerate(pick)])
        bhi = np.array([hi[i, p] for i, p in enumerate(pick)])
        p = cp.Problem(cp.Minimize(cp.sum(cp.abs(y - target))),
                       [y >= blo, y <= bhi, y >= -1, y <= 11, cp.abs(y[1:] - y[:-1]) <= 3])
        p.solve(solver=cp.HIGHS)
        if p.status == cp.OPTIMAL:
            best = min(best, float(p.value))
    return best


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_search_against_enumeration_on_random_box_choices(seed):
    """Disjunctive programs shaped like the tracking MILP (a box choice per point, chained points):
    the search finds the enumerated optimum (gap 1e-6) and its bound is below it; it sees one
    group per point; the rows with one coefficient went into column bounds (fewer rows) and the
    root is the LP relaxation that cvxpy's own HiGHS solve of all the rows gives."""
    prob, y, z, (lo, hi, target) = _box_choice_program(seed)
    data, chain, inverse = prob.get_problem_data(cp.HIGHS)
    truth = _enumerated_optimum(lo, hi, target)
    lp = _box_choice_program(seed, relax=True)[0]
    lp.solve(solver=cp.HIGHS)
    with highs.highs_session():  # HiGHS's thread pool as the tracker leaves it (cvxpy's solves above set it)
        search = bnb.Search(data, 30.0)
        st, _ = search.root()
        out = search.run(1e-6, float("inf"), 10_000)
    assert len(np.unique(search._group)) == len(target)
    assert search.h.getNumRow() < data[cp.settings.A].shape[0]
    assert st == "optimal" and search.root_value == pytest.approx(lp.value, abs=1e-6)
    assert out.status == "optimal"
    assert out.bound <= truth + 1e-6
    assert out.value == pytest.approx(truth, abs=1e-5)
    zb = out.x[search.bools]
    assert set(np.unique(zb)) <= {0.0, 1.0}
    assert np.all(zb.reshape(3, -1).sum(axis=0) == 1)  # one box per point (cvxpy's column order: F)


def test_branching_goes_where_the_fractional_choice_matters():
    """Two points with a half-and-half box choice each: the first lies in the overlap of its boxes
    (its choice costs nothing), the second between its boxes, 1 m outside either. The search
    branches on the second point's choice, where most-fractional branching sees a tie; with the
    second point also in an overlap it falls back to the most fractional binary."""
    y = cp.Variable((2, 2))
    z = cp.Variable((2, 2), boolean=True)
    lo = np.array([[[0, 0], [1, 0]], [[0, 0], [3, 0]]], float)  # [point, box, coordinate]
    hi = np.array([[[2, 1], [3, 1]], [[1, 1], [4, 1]]], float)
    cons = [cp.sum(z, axis=1) == 1]
    for j in range(2):
        zj = cp.reshape(z[:, j], (2, 1), order="F")
        cons += [y >= lo[:, j] - 10 * (1 - zj), y <= hi[:, j] + 10 * (1 - zj)]
    prob = cp.Problem(cp.Minimize(cp.sum(y)), cons)
    data, _, _ = prob.get_problem_data(cp.HIGHS)
    col = data[cp.settings.PARAM_PROB].var_id_to_col
    search = bnb.Search(data, 30.0)

    def branch(points, frac):
        x = np.zeros(data[cp.settings.A].shape[1])
        x[col[y.id] : col[y.id] + 4] = np.ravel(points, order="F")
        x[col[z.id] : col[z.id] + 4] = np.ravel(frac, order="F")
        j = search.bools[search.branch_on(x)]
        return (j - col[z.id]) % 2  # the point (row of z, F order) whose binary it is

    half = np.full((2, 2), 0.5)
    assert branch([[1.5, 0.5], [2.0, 0.5]], half) == 1  # point 2 is 1 m from both its boxes
    assert branch([[2.0, 0.5], [0.5, 0.5]], [[0.5, 0.5], [0.9, 0.1]]) == 0  # no cost anywhere: most fractional
