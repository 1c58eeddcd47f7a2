"""Issue 10: a MILP whose start is proven within the gap by its LP relaxation is not handed to
HiGHS, and a window with no safe continuation is solved again with a longer look-ahead.

The oracles: the same MILP solved by HiGHS to a 1e-6 gap, HiGHS's own answer with the shortcut
switched off, the brute-force safety and goal checks of ``check_solution``, and the tracking
problem's definition of J recomputed from the returned trajectory.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_milp import bfs_reference, check_solution

from tlnav_lib import milp, paper_scenario
from tlnav_lib.errors import InfeasibleError
from tlnav_lib.milp import MilpSettings, Tracker, track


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
    real = milp._Compiled.solve

    def spy(self, opts, start=None, relax=False, fix=None):
        calls.append("relax" if relax else "fixed" if fix else "milp")
        return real(self, opts, start, relax=relax, fix=fix)

    monkeypatch.setattr(milp._Compiled, "solve", spy)
    return calls


def test_a_start_proven_by_the_relaxation_is_the_answer(complex_task, monkeypatch):
    """On Complex the rounded relaxation's boxes are within 1 % of the LP relaxation: that start is
    returned with the relaxation as its bound and HiGHS's MILP is not run. The bound is a true lower
    bound (below the 1e-6-gap optimum), J is within 1 % of that optimum and of HiGHS's own answer
    (the shortcut switched off), and the trajectory is safe."""
    sc, ref, goals = complex_task
    calls = _spy_solves(monkeypatch)
    res = _solve(sc, ref, goals, lp_bound=True)
    assert calls == ["relax", "fixed"]  # no MILP solve
    assert res.mip_bound == pytest.approx(res.lp_bound, abs=1e-9)
    assert (res.J - res.mip_bound) <= 1e-2 * res.J
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False)
    assert res.mip_bound <= tight.J + 1e-6
    assert tight.J - 1e-6 <= res.J <= tight.J * (1 + 1e-2) + 1e-6
    assert abs(_recomputed_J(res, sc.controller) - res.J) <= 1e-9 * res.J
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)
    # the old path: HiGHS gets the start and proves it at its root node
    monkeypatch.setattr(milp, "_complete_start", lambda ctx, built, comp, opts, start, lp: (False, start))
    calls.clear()
    highs = _solve(sc, ref, goals)
    assert calls == ["relax", "milp"]
    assert abs(highs.J - res.J) <= 1e-2 * min(highs.J, res.J)


def test_a_start_outside_the_gap_still_goes_to_highs():
    """On Simple the relaxation is 3.5 % below the rounded start: HiGHS's branch and bound runs and
    its own dual bound (above the relaxation) certifies the gap."""
    sc = paper_scenario("simple")
    ref, goals = bfs_reference(sc, ["g1"])
    res = _solve(sc, ref, goals, lp_bound=True)
    assert res.mip_bound is not None and res.mip_bound > res.lp_bound + 1e-6
    assert res.J - res.mip_bound <= 1e-2 * res.J
    tight = _solve(sc, ref, goals, mip_gap=1e-6, mip_start=False)
    assert res.mip_bound <= tight.J + 1e-6 and res.J <= tight.J * (1 + 1e-2) + 1e-6
    check_solution(res, sc.grid_map, goals, sc.start, sc.controller)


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
    assert ("milp" in calls) == (pre.lp_gap > 1e-2)
    assert again.mip_bound is not None and again.J - again.mip_bound <= 1e-2 * again.J + 1e-9
    check_solution(again, sc.grid_map, goals, sc.start, ctrl)


SHORT = dict(max_horizon_steps=30, window_steps_commit=10, lookahead_steps=0)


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
    monkeypatch.setattr(milp, "_FALLBACK_LOOKAHEAD_STEPS", 0)
    with pytest.raises(InfeasibleError, match="window of steps"):
        _solve(sc, ref, goals, **SHORT)


def test_the_default_windows_match_one_window_on_complex(complex_task):
    """The default windows (120 committed steps, 20 of look-ahead) over Complex's reference forced
    into windows give J within 2 % of the one-window MILP, safely."""
    sc, ref, goals = complex_task
    one = _solve(sc, ref, goals)
    win = _solve(sc, ref, goals, max_horizon_steps=len(ref) // 2)
    assert win.sizes.windows >= 2 and one.sizes.windows == 1
    check_solution(win, sc.grid_map, goals, sc.start, sc.controller)
    assert win.J <= one.J * 1.02
