"""The playground's plan jobs: taking a job from the state, running it (in a worker thread), cancelling.

:class:`PlanRunner` is the part of :class:`~tlnav_lib.apps.playground.PlaygroundController` that
plans: the cached LTL reference (:meth:`PlanRunner.reference_plan`), a job taken from the state
(:meth:`PlanRunner.start_plan`) and run without touching it (:meth:`PlanRunner.run_plan`, safe in
a worker thread; its HiGHS solves stop when their :class:`~tlnav_lib.tracking.highs.CancelToken`
is cancelled). :class:`Debouncer` coalesces bursts of requests. Re-exported by
:mod:`tlnav_lib.apps.playground`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

from ..errors import SolveCancelledError, SpecViolationError
from .playground_state import PlanJob, PlanOutcome, PlaygroundResult, ScenarioEditor

if TYPE_CHECKING:
    from ..pipeline import PipelineResult
    from ..planning.product import ReferencePlan
    from ..planning.transition_system import TransitionSystem
    from ..tracking.milp import MilpSettings, TrackingResult

__all__ = ["CURVE_SAMPLES", "PlanRunner", "Debouncer"]

#: Most samples of the unicycle's robustness curve kept for the plot (``PlaygroundResult.unicycle_curve``).
CURVE_SAMPLES = 400


def _tracking_metrics(tr: TrackingResult) -> dict[str, float | int | str]:
    """The MILP result's numbers for the metrics table."""
    out: dict[str, float | int | str] = {"J": tr.J, "Σ‖u‖₁ [m/s²]": tr.sum_u1, "Σ‖y−τ‖₁ [m]": tr.tracking_error}
    if tr.preview and tr.lp_gap is not None:
        out["preview gap [%]"] = 100 * tr.lp_gap
    out["ρ unicycle [m]"] = tr.rho.unicycle_safety
    out["ρ goal [m]"] = tr.rho.goal
    out["MILP status"] = tr.status
    out["Algorithm 1 rounds"] = tr.iterations
    size = tr.sizes
    out.update({"MILP variables": size.variables, "MILP binaries": size.binaries,
                "MILP constraints": size.constraints, "MILP horizon": size.horizon})
    t = tr.timings
    out.update({"compile time [s]": t.compile_s, "solve time [s]": t.solve_s, "milp time [s]": t.milp_s})
    return out


class PlanRunner(ScenarioEditor):
    """Plans of the edited scenario (the planning part of :class:`~tlnav_lib.apps.playground.PlaygroundController`)."""

    _reference_cache: dict
    _trackers: dict  # milp.Tracker per re-timed reference (pipeline.run keeps the last four)

    def reference_plan(self, ts: TransitionSystem | None = None, spec: str | None = None) -> ReferencePlan:
        """The LTL stage's reference plan of ``spec`` on ``ts`` (default: the current ones), cached.

        The reference depends only on the transition system (inflated map, start cell, regions)
        and the spec, not on the controller settings (q1, q2, ρ_min, dt, ...): a re-plan after a
        slider move reuses it. The cache is dropped when the transition system changes.

        Parameters
        ----------
        ts : TransitionSystem, optional
            The transition system to plan on; default ``transition_system``.
        spec : str, optional
            The LTL spec; default the controller's ``spec``.

        Raises
        ------
        SpecSyntaxError, UnknownPropositionError, NoPlanError
        """
        from ..planning.product import plan_reference

        system = self.transition_system() if ts is None else ts
        spec = self.spec if spec is None else spec
        cache = self._reference_cache
        if cache.get("ts") is not system:
            cache.clear()
            cache["ts"] = system
        plans = cache.setdefault("plans", {})
        if spec not in plans:
            plans[spec] = plan_reference(system, spec)
        return plans[spec]

    def start_plan(self, stage: str | None = None, milp_settings: MilpSettings | None = None) -> PlanJob:
        """Take what a plan needs from the current state (call from the thread that edits it).

        The returned :class:`PlanJob` holds immutable values only (the validated scenario, the
        cached transition system, the state it was taken from), so :meth:`run_plan` may run it
        in another thread while the user keeps editing.

        Parameters
        ----------
        stage : {"ltl", "full"}, optional
            What the plan runs (as ``set_stage``); default the current stage.
        milp_settings : MilpSettings, optional
            Options of the tracking MILP, passed to :func:`tlnav_lib.pipeline.run`; default
            ``MilpSettings(warm_start=True)``: a re-plan starts from the previous solution (J within
            the MIP gap as always; the trajectory may differ from a fresh run's within it).

        Raises
        ------
        ScenarioError
            The start is inside a (possibly inflated) wall, a region is off the map or walled in.
        """
        if milp_settings is None:
            from ..tracking.milp import MilpSettings

            milp_settings = MilpSettings(warm_start=True)
        if stage is not None:
            self.set_stage(stage)
        t0 = time.perf_counter()
        state = self.state()
        try:
            scen = self.scenario()
            ts = self.transition_system()
        except Exception:
            self._failed_state = state
            raise
        return PlanJob(self.stage, scen, ts, state, milp_settings, t0, time.perf_counter() - t0)

    def run_plan(self, job: PlanJob, preview: bool = False) -> PlanOutcome | None:
        """Run ``job`` through :func:`tlnav_lib.pipeline.run`; never raises (errors are in the outcome).

        Safe to call from a worker thread: it reads only ``job``, the reference cache and the
        MILP trackers (plans run one at a time).

        Parameters
        ----------
        job : PlanJob
            What :meth:`start_plan` took from the state.
        preview : bool
            Only the quick preview after a change of q1, q2 or ρ_min
            (:func:`tlnav_lib.pipeline.preview`: the last MILP solution's boxes
            re-optimised as an LP, safe and spec-checked, not proven optimal). Returns None when
            there is no preview (nothing solved before for this reference, another change, an
            LTL-only stage, a timed spec, the old boxes do not fit, or its solve was cancelled:
            :mod:`tlnav_lib.tracking.highs`); the caller then runs the full plan, as it does after a preview.
            A cancelled full plan's outcome carries :class:`~tlnav_lib.errors.SolveCancelledError`.
        """
        from .. import pipeline
        from ..errors import TlnavError
        from ..logic.timed import is_timed

        if preview:
            if job.stage == "ltl" or not self._trackers or is_timed(job.scenario.spec):
                return None
            t_ref = time.perf_counter()
            try:
                ref = self.reference_plan(job.ts, job.scenario.spec)
                ref_s = time.perf_counter() - t_ref
                pr = pipeline.preview(job.scenario, ts=job.ts, milp_settings=job.milp_settings, reference=ref,
                                      trackers=self._trackers)
            except SpecViolationError as exc:  # the preview failed its independent check: show it
                res = None if exc.result is None else self._result(job, exc.result, True, ref_s)
                return PlanOutcome(res, exc)
            except (TlnavError, SolveCancelledError):  # the full plan reports it (or is cancelled too)
                return None
            return None if pr is None else PlanOutcome(self._result(job, pr, True, ref_s), None)

        t_ref = time.perf_counter()
        stage = "ltl" if job.stage == "ltl" else "full"
        try:
            scen = job.scenario
            timed = is_timed(scen.spec)  # a timed spec's route depends on the speeds: not cached
            cached = not timed and "plans" in self._reference_cache and self._reference_cache.get("ts") is job.ts \
                and scen.spec in self._reference_cache["plans"]
            known = None if timed else self.reference_plan(job.ts, scen.spec)
            ref_s = time.perf_counter() - t_ref
            try:
                # the MILP stage keeps its compiled problems in self._trackers: a q1, q2 or rho_min
                # change re-solves them instead of building and compiling again
                pr = pipeline.run(scen, stage=stage, ts=job.ts, milp_settings=job.milp_settings, reference=known,
                                  reroute=True, trackers=self._trackers)
            except SpecViolationError as exc:
                res = None if exc.result is None else self._result(job, exc.result, cached, ref_s)
                return PlanOutcome(res, exc)
        except Exception as exc:  # noqa: BLE001 - the outcome carries it to finish_plan / plan
            return PlanOutcome(None, exc)
        return PlanOutcome(self._result(job, pr, cached, ref_s), None)

    def _result(self, job: PlanJob, pr: PipelineResult, cached: bool = False, ref_s: float = 0.0) -> PlaygroundResult:
        stage, scen, ts = job.stage, job.scenario, job.ts
        reference, tracking = pr.plan, pr.tracking
        xy = tracking.positions if tracking is not None else np.asarray(pr.reference, dtype=float)
        d = pr.rho.distances  # of xy, measured once by the pipeline (stl.phi_robustness)
        uni = getattr(tracking, "unicycle", None)
        curve = None
        if uni is not None and len(uni.t):
            # the plot is a few hundred pixels wide: exact distances, but not of all ~10 samples per step
            k = np.unique(np.r_[np.arange(0, len(uni.t), max(1, -(-len(uni.t) // CURVE_SAMPLES))), len(uni.t) - 1])
            curve = (np.asarray(uni.t, float)[k],
                     scen.grid_map.signed_distance(np.column_stack([np.asarray(uni.x)[k], np.asarray(uni.y)[k]])))
        metrics: dict[str, float | int | str | bool | None] = {"ρ [m]": float(pr.rho.safety), "ρ_min [m]": float(scen.controller.rho_min),
                   "spec satisfied": pr.spec_satisfied,
                   "path length [m]": float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0,
                   "path moves": reference.num_moves, "automaton states": reference.automaton_states,
                   "TS states": ts.num_states, "TS build [s]": job.ts_s,
                   "LTL time [s]": ref_s + float(pr.timings.get("ltl_s", 0.0)),
                   "reference reused": bool(cached)}
        if "check_s" in pr.timings:
            metrics["spec check time [s]"] = pr.timings["check_s"]
        if tracking is not None:
            metrics.update(_tracking_metrics(tracking))
        metrics["total time [s]"] = time.perf_counter() - job.t0
        return PlaygroundResult(stage, scen, reference, tracking, xy, d, float(pr.rho.safety), metrics,
                                pipeline=pr, state=job.state, unicycle_curve=curve)


class _Cancellable(Protocol):
    """What a scheduler's ``call_later`` returns (e.g. an ``asyncio.TimerHandle``)."""

    def cancel(self) -> object: ...


class Debouncer:
    """Coalesce bursts of requests into one call of the last one, ``delay_s`` after the burst.

    The spec box uses it so a fast burst of keystrokes is checked once, and auto re-plan so three
    slider steps plan once, with the last value. ``call_later(delay, fn)`` schedules ``fn`` and
    returns a handle with ``cancel()`` (the kernel's asyncio loop in a notebook); without one
    (no running event loop: scripts, tests) or with ``delay_s = 0`` the call runs at once.

    Parameters
    ----------
    delay_s : float
        Seconds of quiet before the call.
    call_later : callable, optional
        ``call_later(delay_s, fn) -> handle``; default: the running asyncio loop's, if any.

    Examples
    --------
    >>> calls = []
    >>> d = Debouncer(0.0)
    >>> d.request(lambda: calls.append(1)); calls
    [1]
    """

    def __init__(self, delay_s: float, call_later: Callable[[float, Callable[[], None]], _Cancellable] | None = None):
        self.delay_s = float(delay_s)
        self._call_later = call_later
        self._handle: _Cancellable | None = None  # what the scheduler returned (an asyncio.TimerHandle)
        self._fn: Callable[[], object] | None = None
        self.calls = 0  # calls actually run, for tests and the UI

    def _scheduler(self) -> Callable[[float, Callable[[], None]], _Cancellable] | None:
        if self._call_later is not None:
            return self._call_later
        import asyncio

        try:
            return asyncio.get_running_loop().call_later
        except RuntimeError:
            return None

    @property
    def pending(self) -> bool:
        """Whether a call is waiting."""
        return self._fn is not None

    def request(self, fn: Callable[[], object]) -> None:
        """Ask for ``fn()``: it replaces any waiting call and runs after ``delay_s`` of quiet.

        Parameters
        ----------
        fn : callable
            Called with no arguments; at once when ``delay_s`` is 0 or no scheduler is running.
        """
        self.cancel()
        sched = self._scheduler() if self.delay_s > 0 else None
        self._fn = fn
        if sched is None:
            self.flush()
        else:
            self._handle = sched(self.delay_s, self.flush)

    def cancel(self) -> None:
        """Drop the waiting call, if any."""
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self._fn = None

    def flush(self) -> None:
        """Run the waiting call now (nothing if none is waiting)."""
        fn = self._fn
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self._fn = None
        if fn is not None:
            self.calls += 1
            fn()
