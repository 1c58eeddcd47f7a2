"""The playground's Plan button and automatic re-plan in a worker thread.

A real worker thread runs the pipeline; what it posts back to the widgets' thread is queued here
and run by the test, the way the kernel's event loop would. Oracle: :func:`tlnav_lib.pipeline.run`
on the final scenario, from scratch.
"""

from __future__ import annotations

import threading

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from tlnav_lib.pipeline import run
from tlnav_lib.tracking.milp import MilpSettings

pytestmark = pytest.mark.slow  # every test waits for real pipeline runs in a worker thread


class Posted:
    """Stands in for ``loop.call_soon_threadsafe``: the worker queues, :meth:`run_next` runs on this thread."""

    def __init__(self):
        self.queue = []
        self._cond = threading.Condition()

    def __call__(self, fn):
        with self._cond:
            self.queue.append(fn)
            self._cond.notify_all()

    def run_next(self, timeout: float = 120.0) -> None:
        with self._cond:  # woken by the worker's post, not by polling
            assert self._cond.wait_for(lambda: self.queue, timeout), "the worker posted nothing"
            fn = self.queue.pop(0)
        fn()


class ManualLoop:
    """``call_later`` that only runs when told (the debounced auto re-plan)."""

    def __init__(self):
        self.due = []

    def call_later(self, delay, fn):
        class H:
            cancelled = False

            def cancel(self):
                self.cancelled = True

        h = H()
        self.due.append((h, fn))
        return h

    def fire(self):
        due, self.due = self.due, []
        for h, fn in due:
            if not h.cancelled:
                fn()


@pytest.fixture
def app(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    posted, loop = Posted(), ManualLoop()
    a = PlaygroundApp(stage="milp", out_dir=tmp_path, background=True, post=posted,
                      call_later=loop.call_later)
    a.posted, a.loop = posted, loop
    yield a
    if a._executor is not None:
        a._executor.shutdown(wait=True)


def within_gap(got, want):
    """A re-plan (the playground's MILP starts from the previous solution, MilpSettings.warm_start)
    and a run without cache: each J above the other's proven bound, each bound within the MIP gap
    of its own J, so both are within the gap of the optimum."""
    gap = MilpSettings().mip_gap
    for a, b in ((got, want), (want, got)):
        assert a.J >= b.mip_bound - 1e-6 * a.J and a.J * (1 - gap) <= a.mip_bound + 1e-6 * a.J


def test_plan_button_runs_in_a_worker_and_shows_busy(app):
    app.plan_button.click()
    # the click returned at once: the plan is running, the button is off, the spinner is shown
    assert app.busy and app.plan_button.disabled and app.ctl.last_result is None
    assert "tlnav-spinner" in app.busy_indicator.value and "tlnav-spinner" in app.status.value
    app.posted.run_next()
    res = app.ctl.last_result
    assert res is not None and not app.busy and not app.plan_button.disabled
    assert app.busy_indicator.value == "" and "plan #1 (LTL + MILP) done" in app.status.value
    want = run(app.ctl.scenario())
    assert res.tracking.J == pytest.approx(want.tracking.J, rel=1e-6)
    np.testing.assert_allclose(res.tracking.positions, want.tracking.positions, atol=1e-6)
    assert app.ax_rho.get_title() == "safety robustness"


def test_setting_changes_during_a_plan_supersede_it(app):
    app.interrupt = False  # the running plan finishes first (its MILP solution then gives the preview)
    app.auto_replan.value = True  # plans at once (nothing shown yet) ...
    app.loop.fire()
    assert app.busy
    for v in (1.5, 2.0, 2.5):  # ... and three slider steps arrive while it runs
        app.sliders["q1"].value = v
    app.loop.fire()  # the debounced request: coalesced behind the running plan
    assert app._replan_pending and "queued" in app.busy_indicator.value
    app.posted.run_next()  # the first plan ends: its settings are old, so it is dropped ...
    assert app.plans_superseded == 1 and app.ctl.last_result is None and app.ctl.plans_done == 0
    assert app.busy  # ... and the latest settings are planned: first a preview, then the full MILP
    app.posted.run_next()
    assert app.ctl.last_result.preview and app.previews_shown == 1 and app.busy
    app.posted.run_next()
    res = app.ctl.last_result
    assert res is not None and res.scenario.controller.q1 == 2.5 and not app.ctl.is_stale
    assert app.ctl.plans_done == 1 and not app.busy and not app.posted.queue
    within_gap(res.tracking, run(app.ctl.scenario()).tracking)


def test_a_plan_for_a_map_no_longer_shown_is_dropped(app):
    app.plan_button.click()
    app.map_choice.value = "complex"  # while the Simple map is planned
    app.posted.run_next()
    assert app.ctl.last_result is None and app.plans_superseded == 1 and not app.busy
    assert app.ctl.name.startswith("Complex") and not app.plan_button.disabled


def test_without_auto_replan_a_late_result_is_shown_as_out_of_date(app):
    app.plan_button.click()
    app.sliders["rho_min"].value = 1.3  # auto re-plan is off
    app.posted.run_next()
    res = app.ctl.last_result
    assert res is not None and res.scenario.controller.rho_min == 1.0
    assert app.ctl.is_stale and "ρ_min 1 → 1.3 m" in app.stale_badge.value
    assert "out of date" in app.ax_rho.get_title()


def test_errors_from_the_worker_reach_the_status_line(app):
    app.map_choice.value = "empty"  # 30 x 20, g1 near the upper-right corner
    for j in range(app.ctl.grid_map.ny):  # a wall from bottom to top: g1 is cut off
        app.ctl.paint((15, j))
    app.plan_button.click()
    app.posted.run_next()
    assert app.ctl.last_result is None and app.ctl.status.kind == "error" and not app.busy
    assert "unreachable" in app.ctl.status.text or "no plan" in app.ctl.status.text
    assert "tlnav-status-error" in app.status.value and not app.plan_button.disabled


def test_a_slider_move_shows_a_preview_then_the_refined_plan(app):
    app.plan_button.click()
    app.posted.run_next()  # the first plan: nothing to preview from yet
    assert app.previews_shown == 0 and app.ctl.plans_done == 1
    app.sliders["q2"].value = 0.6
    app.plan_button.click()
    app.posted.run_next()  # the preview: drawn while the MILP refines it
    pre = app.ctl.last_result
    assert pre.preview and app.previews_shown == 1 and app.busy and app.ctl.plans_done == 1
    assert "preview (J within" in app.status.value and "tlnav-spinner" in app.busy_indicator.value
    assert pre.spec_satisfied and not app.ctl.is_stale
    app.posted.run_next()  # the refinement replaces it
    res = app.ctl.last_result
    assert not res.preview and not app.busy and app.ctl.plans_done == 2 and "plan #2" in app.status.value
    want = run(app.ctl.scenario())
    within_gap(res.tracking, want.tracking)
    assert pre.tracking.J >= want.tracking.mip_bound - 1e-6 * want.tracking.J
    app.plan_button.click()  # Plan again on the same settings: nothing to preview, the MILP at once
    app.posted.run_next()
    assert not app.ctl.last_result.preview and app.previews_shown == 1 and not app.busy and not app.posted.queue


def test_a_newer_move_supersedes_the_refinement_of_a_preview(app):
    # without interrupt the q1 = 3 preview runs to its end whenever the move lands (with it, the move
    # may stop that preview: test_a_superseding_move_stops_the_running_solve_and_plans_the_new_settings)
    app.interrupt = False
    app.plan_button.click()
    app.posted.run_next()
    real, gate, full_runs = app.ctl.run_plan, threading.Event(), []

    def run_plan(job, preview=False):
        out = real(job, preview=preview)
        if preview and not gate.is_set():
            gate.wait(60)  # hold the worker until the newer move has arrived
        if not preview:
            full_runs.append(job.state["q1"])
        return out

    app.ctl.run_plan = run_plan
    app.sliders["q1"].value = 3.0
    app.plan_button.click()
    app.sliders["q1"].value = 4.0
    app.plan_button.click()  # queued behind the running job
    assert app._replan_pending
    gate.set()
    app.posted.run_next()  # the q1 = 3 preview: out of date, not drawn
    assert app.previews_shown == 0 and app.ctl.last_result.scenario.controller.q1 != 3.0
    app.posted.run_next()  # its refinement was skipped; the latest settings are planned
    assert app.plans_superseded == 1 and app.busy
    app.posted.run_next()  # the q1 = 4 preview
    assert app.ctl.last_result.preview and app.ctl.last_result.scenario.controller.q1 == 4.0
    app.posted.run_next()
    res = app.ctl.last_result
    assert not res.preview and res.scenario.controller.q1 == 4.0 and not app.busy and not app.posted.queue
    assert full_runs == [4.0]  # no MILP ran for q1 = 3
    within_gap(res.tracking, run(app.ctl.scenario()).tracking)


def test_a_superseding_move_stops_the_running_solve_and_plans_the_new_settings(app, monkeypatch):
    """With ``interrupt`` (the default) the running MILP solve (our branch and bound) is stopped
    (kInterrupt), its plan is dropped without an error, and the latest settings are planned at
    once. The move lands inside the search whatever the machine's load: the worker is held at the
    search's first LP after the root (the search is running, registered with the plan's token)
    until the move has cancelled it; no sleeps, no polling."""
    from tlnav_lib.errors import SolveCancelledError
    from tlnav_lib.tracking import bnb

    real_lp = bnb.Search._solve
    in_search, moved = threading.Event(), threading.Event()

    def held(self, lo, up, basis=None):
        if self.nodes >= 1 and not in_search.is_set():  # the first plan's search, past its root
            in_search.set()
            assert moved.wait(120), "the test never moved the slider"
        return real_lp(self, lo, up, basis)

    monkeypatch.setattr(bnb.Search, "_solve", held)

    app.map_choice.value = "complex"
    real, outcomes = app.ctl.run_plan, []

    def run_plan(job, preview=False):
        out = real(job, preview=preview)
        outcomes.append((job.state["q1"], preview, out))
        return out

    app.ctl.run_plan = run_plan
    q1_old = app.ctl.get_param("q1")
    app.plan_button.click()
    token = app._cancel
    assert in_search.wait(120), "the plan's MILP search never started"
    assert token.started >= 1 and token._running and not app.posted.queue
    app.sliders["q1"].value = q1_old + 2.0
    app.plan_button.click()  # supersedes the running plan: its solve is stopped
    assert token.cancelled and app._replan_pending and token.interrupted == 1
    moved.set()  # the held LP goes on: it finds the token cancelled and stops the search
    app.posted.run_next()  # the stopped plan ends: dropped, and the new settings start at once
    assert app.plans_superseded == 1 and app.solves_interrupted == 1 and app.busy
    assert app.ctl.last_result is None and app.ctl.status.kind == "busy" and app.ctl.plans_done == 0
    (first,) = [out for q1, pre, out in outcomes if q1 == q1_old and not pre]
    assert isinstance(first.error, SolveCancelledError) and first.result is None
    assert app._job is not None and app._job.state["q1"] == q1_old + 2.0 and not app._cancel.cancelled
    app.posted.run_next()
    res = app.ctl.last_result
    assert res is not None and not res.preview and res.scenario.controller.q1 == q1_old + 2.0
    assert app.ctl.status.kind == "ok" and not app.busy and not app.posted.queue and app.ctl.plans_done == 1
    want = run(app.ctl.scenario())
    assert res.tracking.J == pytest.approx(want.tracking.J, rel=1e-6)
    np.testing.assert_allclose(res.tracking.positions, want.tracking.positions, atol=1e-6)


def test_a_move_that_changes_nothing_does_not_stop_the_running_plan(app):
    app.plan_button.click()
    token = app._cancel
    app.plan_button.click()  # Plan again on the same settings: coalesced, nothing is cancelled
    assert app._replan_pending and not token.cancelled
    app.posted.run_next()
    assert app.ctl.last_result is not None and app.plans_superseded == 0 and app.solves_interrupted == 0
    assert not app.busy and app.ctl.plans_done == 1


def _fire(loop, debouncer):
    """Run only ``debouncer``'s waiting call from the manual loop."""
    for h, fn in list(loop.due):
        if getattr(fn, "__self__", None) is debouncer and not h.cancelled:
            loop.due.remove((h, fn))
            fn()


def test_with_auto_replan_a_slider_move_dims_the_plot_only_if_no_result_comes_first(app):
    app.auto_replan.value = True
    app.loop.fire()
    app.posted.run_next()
    assert app.ctl.last_result is not None and "out of date" not in app.ax_rho.get_title()
    app.sliders["q1"].value = 3.0
    # the badge says it at once; the plot keeps the old result undimmed while the re-plan starts
    assert app.ctl.is_stale and app.stale_badge.value and "out of date" not in app.ax_rho.get_title()
    assert app.stale_redraw.pending and app.replan_debounce.pending
    _fire(app.loop, app.replan_debounce)
    assert app.busy
    app.posted.run_next()  # the preview comes first: drawn, and the dimmed frame is dropped
    assert app.ctl.last_result.preview and not app.stale_redraw.pending
    assert "out of date" not in app.ax_rho.get_title()
    app.posted.run_next()
    assert not app.busy and not app.ctl.last_result.preview
    app.sliders["q1"].value = 4.0
    _fire(app.loop, app.replan_debounce)
    _fire(app.loop, app.stale_redraw)  # no result within stale_delay_s: the old one is dimmed
    assert "out of date" in app.ax_rho.get_title() and app.busy
    app.posted.run_next()
    app.posted.run_next()
    res = app.ctl.last_result
    assert res.scenario.controller.q1 == 4.0 and not res.preview and "out of date" not in app.ax_rho.get_title()
