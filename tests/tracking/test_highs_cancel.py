"""Interruptible HiGHS solves (tlnav_lib.tracking.highs).

Oracles: cvxpy's own ``HIGHS.solve_via_data`` on the same problem data (the path every solve takes
outside a cancel scope), a brute-force enumeration of a small MILP's binaries, and HiGHS's own
model status (``kInterrupt``) for a solve stopped from another thread.
"""

from __future__ import annotations

import itertools
import threading
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

from tlnav_lib.errors import SolveCancelledError, TlnavError
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.pipeline import run
from tlnav_lib.tracking import highs
from tlnav_lib.tracking.milp import MilpSettings

SCENARIOS = Path(__file__).resolve().parents[2] / "data" / "scenarios"
OPTS = {"time_limit": 30.0, "threads": 1, "mip_rel_gap": 0.0}


def _knapsack():
    w = np.array([3.0, 4.0, 5.0, 7.0, 2.0, 6.0])
    v = np.array([4.0, 5.0, 7.0, 9.0, 2.5, 8.0])
    z = cp.Variable(6, boolean=True)
    y = cp.Variable(nonneg=True)  # a continuous column too, with an upper bound
    prob = cp.Problem(cp.Maximize(v @ z + 0.5 * y), [w @ z + y <= 14.0, y <= 1.5, z[0] + z[1] <= 1])
    return prob, z, y, w, v


def _lp():
    x = cp.Variable(3, bounds=[-2.0, 4.0])
    prob = cp.Problem(cp.Minimize(np.array([1.0, -2.0, 0.5]) @ x), [cp.sum(x) == 1.0, x[0] - x[1] <= 0.5])
    return prob


def _infeasible_lp():
    x = cp.Variable(2)
    return cp.Problem(cp.Minimize(cp.sum(x)), [x >= 1.0, cp.sum(x) <= 1.0])


def _infeasible_milp():
    z = cp.Variable(3, boolean=True)
    return cp.Problem(cp.Minimize(cp.sum(z)), [cp.sum(z) >= 1.5, cp.sum(z) <= 1.8])


def _both(prob, opts=OPTS, warm=None):
    """(cvxpy's results, the cancellable path's results) on the same problem data."""
    data, chain, _ = prob.get_problem_data(cp.HIGHS)
    out = []
    for scoped in (False, True):
        cache = None if warm is None else {chain.solver.name(): warm}
        if scoped:
            with highs.cancel_scope(highs.CancelToken()):
                out.append(highs.solve_via_data(chain.solver, dict(data), warm is not None, False, dict(opts), cache))
        else:
            out.append(chain.solver.solve_via_data(dict(data), warm is not None, False, dict(opts), solver_cache=cache))
    return out, data, chain


@pytest.mark.parametrize("make", [lambda: _knapsack()[0], _lp, _infeasible_lp, _infeasible_milp],
                         ids=["milp", "lp", "infeasible-lp", "infeasible-milp"])
def test_the_cancellable_solve_returns_what_cvxpys_returns(make):
    prob = make()
    (ref, got), data, chain = _both(prob)
    assert got["model_status"] == ref["model_status"]
    assert np.array_equal(np.asarray(got["solution"].col_value), np.asarray(ref["solution"].col_value))
    assert got["info"].objective_function_value == ref["info"].objective_function_value
    assert ("dual_ray" in got) == ("dual_ray" in ref)
    if "dual_ray" in ref:
        assert np.array_equal(np.asarray(got["dual_ray"][2]), np.asarray(ref["dual_ray"][2]))
    _, _, inverse = prob.get_problem_data(cp.HIGHS)
    prob.unpack_results(ref, chain, inverse)
    want = (prob.status, prob.value)
    prob.unpack_results(got, chain, inverse)
    assert (prob.status, prob.value) == want


def test_the_cancellable_milp_finds_the_brute_force_optimum():
    prob, z, y, w, v = _knapsack()
    data, chain, inverse = prob.get_problem_data(cp.HIGHS)
    with highs.cancel_scope(highs.CancelToken()):
        raw = highs.solve_via_data(chain.solver, data, False, False, dict(OPTS))
    prob.unpack_results(raw, chain, inverse)
    best = max(v @ zz + 0.5 * min(1.5, 14.0 - w @ zz) for zz in map(np.array, itertools.product((0, 1), repeat=6))
               if w @ zz <= 14.0 and zz[0] + zz[1] <= 1)
    assert prob.status == cp.OPTIMAL and prob.value == pytest.approx(best, abs=1e-6)


def test_a_warm_start_and_a_bad_option_behave_as_in_cvxpy():
    import highspy

    prob = _knapsack()[0]
    sol = highspy.HighsSolution()
    sol.col_value = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.5]
    sol.value_valid = True
    (ref, got), _, _ = _both(prob, warm=(None, None, {"model_status": "kOptimal", "solution": sol}))
    assert got["model_status"] == ref["model_status"] == "kOptimal"
    assert np.array_equal(np.asarray(got["solution"].col_value), np.asarray(ref["solution"].col_value))
    with pytest.raises(ValueError, match="no_such_option"):
        _both(prob, opts={"no_such_option": 1})


def test_a_token_cancelled_before_the_solve_stops_it_before_highs_runs():
    prob = _knapsack()[0]
    data, chain, _ = prob.get_problem_data(cp.HIGHS)
    token = highs.CancelToken()
    token.cancel()
    with highs.cancel_scope(token), pytest.raises(SolveCancelledError, match="before it started") as exc:
        highs.solve_via_data(chain.solver, data, False, False, dict(OPTS))
    assert exc.value.model_status is None and token.started == 0
    assert not isinstance(exc.value, TlnavError)  # never an infeasibility or a bad input
    # outside the scope the same data solves as usual
    assert highs.solve_via_data(chain.solver, data, False, False, dict(OPTS))["model_status"] == "kOptimal"


@pytest.mark.slow
def test_a_plan_under_a_token_never_cancelled_equals_the_plain_plan():
    sc = load_scenario(SCENARIOS / "complex.toml")
    plain = run(sc)
    token = highs.CancelToken()
    with highs.cancel_scope(token):
        scoped = run(sc)
    assert token.started >= 2 and token.interrupted == 0
    assert scoped.tracking.J == plain.tracking.J
    assert np.array_equal(scoped.tracking.positions, plain.tracking.positions)


def _cancel_berlin(settings, token, held, cancelled):
    """Plan Berlin (three goals, windows) in a thread under ``token``; once the worker signals
    ``held`` (it is held inside a running solve, see the tests), cancel from this thread and set
    ``cancelled`` to let it go on. Returns (out, started at cancel). Events, not sleeps: the
    cancel lands inside the solve however loaded the machine is."""
    sc = load_scenario(SCENARIOS / "berlin_3goals.toml")
    out = {}

    def plan():
        try:
            with highs.cancel_scope(token):
                out["result"] = run(sc, milp_settings=settings)
        except BaseException as exc:  # noqa: BLE001 - looked at below
            out["error"] = exc
        finally:
            held.set()  # never leave the main thread waiting

    worker = threading.Thread(target=plan)
    worker.start()
    assert held.wait(300)
    assert worker.is_alive() and "error" not in out and "result" not in out, f"the plan ended first: {out}"
    started = token.started
    token.cancel()
    cancelled.set()
    worker.join(120)
    assert not worker.is_alive()
    return out, started


@pytest.mark.slow
def test_cancel_from_another_thread_stops_a_running_berlin_milp():
    """HiGHS's own MILP (``branch_and_bound=False``): each window solves the LP relaxation, the
    start's LP, then the MILP; the second window's MILP (the 6th solve) is held at its first MIP
    interrupt callback, inside ``Highs.run``, until it is cancelled from the main thread."""
    token, held, cancelled = highs.CancelToken(), threading.Event(), threading.Event()

    def hold(e):  # after highspy's own interrupt handler (subscribed first), which reads cancelSolve()
        if not held.is_set():
            held.set()
            assert cancelled.wait(120)

    def on_start(h, n):
        if n == 6:
            h.cbMipInterrupt += hold

    token.on_solve_start = on_start
    out, started = _cancel_berlin(MilpSettings(branch_and_bound=False), token, held, cancelled)
    err = out.get("error")
    assert isinstance(err, SolveCancelledError), out
    assert err.model_status == "kInterrupt"  # HiGHS says it stopped mid-solve
    assert started == 6 and token.interrupted == 1 and token.started == started  # none started after it
    assert "result" not in out


def test_cancel_from_another_thread_stops_our_branch_and_bound(monkeypatch):
    """Our search (the default): a search is cancelled while it runs. Its first LP after the root,
    once two solves have started, is held until the main thread has cancelled; that LP then does
    not start, the search stops (kInterrupt), and no later solve starts."""
    from tlnav_lib.tracking import bnb

    real = bnb.Search._solve
    token, held, cancelled = highs.CancelToken(), threading.Event(), threading.Event()

    def hold(self, lo, up, basis=None):
        if self.nodes >= 1 and token.started >= 2 and not held.is_set():
            held.set()
            assert cancelled.wait(120)
        return real(self, lo, up, basis)

    monkeypatch.setattr(bnb.Search, "_solve", hold)
    out, started = _cancel_berlin(MilpSettings(), token, held, cancelled)
    err = out.get("error")
    assert isinstance(err, SolveCancelledError), out
    assert err.model_status == "kInterrupt"  # the search was stopped in the middle
    assert token.interrupted == 1 and token.started == started
    assert "result" not in out


@pytest.mark.slow
def test_a_cancelled_track_keeps_the_last_solution_for_the_preview():
    from tlnav_lib.apps.playground import PlaygroundController
    from tlnav_lib.io.scenario_toml import paper_scenario

    ctl = PlaygroundController(paper_scenario("complex"), stage="full")
    ctl.plan()
    ctl.set_param("q1", ctl.get_param("q1") + 2.0)
    job = ctl.start_plan()
    want = ctl.run_plan(job, preview=True)  # the preview from the last solution's boxes
    assert want is not None and want.result.preview
    token = highs.CancelToken()
    token.cancel()
    with highs.cancel_scope(token):
        cancelled = ctl.run_plan(job)  # the full plan, stopped before its first solve
    assert isinstance(cancelled.error, SolveCancelledError) and cancelled.result is None
    again = ctl.run_plan(job, preview=True)  # still there: the cancelled track did not drop the boxes
    assert again is not None and again.result.tracking.J == want.result.tracking.J
    assert np.array_equal(again.result.tracking.positions, want.result.tracking.positions)
