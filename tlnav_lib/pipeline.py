"""The whole method as one call: LTL reference path, then the tracking MILP.

:func:`run` is what every front end calls (``tlnav plan``, the notebooks, ``tlnav reproduce``)::

    scenario -> transition system -> plan_reference (LTL) -> reference -> track (MILP) -> spec check -> PipelineResult

A timed spec (:mod:`tlnav_lib.logic.timed`) runs the same chain: its reference is the route and the
schedules :func:`~tlnav_lib.planning.timed_route.choose_route` picks for it, and the MILP gets its
timed conjuncts as extra rows (:class:`~tlnav_lib.tracking.timed_rows.TimedConstraints`); its evidence adds
the robustness of the whole timed spec and a witness per bounded operator.

A :class:`~tlnav_lib.planning.transition_system.TransitionSystem` built once can be passed in again to
re-plan other specs on the same map without rebuilding it (the paper's remark that re-planning
on a known map is cheaper).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, NamedTuple, NotRequired, TypedDict, cast

import numpy as np

from .errors import ConfigError, InfeasibleError, NoPlanError, SpecViolationError
from .logic.stl import Robustness, phi_robustness
from .planning.reference import (
    Goal,
    ReferencePlan,
    check_milp_estimate,
    hold_steps,
    labels_of,
    milp_goals,
    milp_reference,
    reference_word,
    rest_instead_of_cycle,
    spec_regions,
    steps_per_move,
)
from .planning.transition_system import TransitionSystem, build_transition_system
from .vehicle.trajectory import Trajectory
from .world.maps import Box, GridMap
from .world.scenario import Scenario

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from .check.spec_check import SpecVerdict
    from .logic.ltl import Formula
    from .logic.timed import TimedSpec
    from .planning.timed_route import RouteChoice, Schedule
    from .tracking.milp import MilpSettings, Tracker, TrackingResult
    from .tracking.stl_milp import StlMilpResult
    from .tracking.timed_rows import TimedConstraints

__all__ = [
    "STAGES", "RHO_DEFINITIONS", "PipelineTimings", "PipelineResult", "MAX_REROUTES", "run", "preview", "verify_result",
]

STAGES = ("full", "ltl")

#: What the ``rho`` numbers of :meth:`PipelineResult.to_json` mean.
RHO_DEFINITIONS = {
    "safety": "min_k d(p_k): smallest distance (m) from the tracked positions p_k (the reference "
              "path for stage 'ltl') to the walls of the NON-inflated map; the robustness of alw(d > 0)",
    "margin": "safety - rho_min (m): the robustness of the STL formula alw(d > rho_min); >= 0 means safe",
    "goal": "min over the goals, in the plan's order, of how deep (L-infinity, m) the path gets into each "
            "goal box (the last one at the final sample); > 0 means every goal is reached in order",
}


class PipelineTimings(TypedDict):
    """Where the time of one :func:`run` went, seconds (the ``timings`` of :meth:`PipelineResult.to_json`).

    A TypedDict, not a dataclass: these keys are the JSON output's ``timings`` object, and
    ``tlnav plan`` merges them with its own parts (imports, loading, transition system).
    """

    #: The LTL stage (the transition system's build too, if :func:`run` built it).
    ltl_s: float
    #: The MILP stage (0 for ``stage="ltl"``).
    milp_s: float
    #: The independent spec check (only when ``verify``).
    check_s: NotRequired[float]
    #: The whole call.
    total_s: float


@dataclass(frozen=True)
class PipelineResult:
    """Result of :func:`run`.

    Attributes
    ----------
    scenario : str
        Scenario name.
    plan : ReferencePlan
        The LTL stage's reference path.
    tracking : TrackingResult or None
        The MILP stage's result (None for ``stage="ltl"``).
    reference : ndarray, shape (N, 2)
        The waypoints given to the MILP (metres), one per time step.
    goals : tuple of Goal
        Goal region visits (:class:`~tlnav_lib.planning.reference.Goal`) with the reference step where each
        visit begins.
    rho : Robustness
        ``safety``, ``margin``, ``goal`` in metres (see :data:`RHO_DEFINITIONS`) of the tracked
        samples (``tracking.rho`` itself), or of the reference path for ``stage="ltl"``; its
        ``rho_min`` is the required clearance (m, also :attr:`rho_min`).
    timings : PipelineTimings
        Seconds: ``ltl_s`` (transition system build if done here + LTL stage), ``milp_s``,
        ``check_s`` (the independent spec check), ``total_s``.
    warnings : tuple of str
    verdict : SpecVerdict or None
        The independent check of the result against the spec (:mod:`tlnav_lib.check.spec_check`): the
        flown label word, whether it satisfies the spec, and a witness for each eventuality.
    loop_start : int or None
        Sample index where the tracked (or reference) motion's repeated cycle starts; None when
        the vehicle rests at the end for ever.
    timed : dict or None
        For a timed spec (:mod:`tlnav_lib.logic.timed`): ``spec``, ``untimed`` (the LTL the grid planner
        solved), ``robustness`` (m, of the whole timed spec on the samples, by :mod:`tlnav_lib.logic.stl`),
        ``min_robustness`` (m, required of every timed operator), ``operators`` (per bounded
        operator: its window, the sample where it is satisfied, its robustness; see
        :func:`tlnav_lib.logic.timed.witnesses`), ``route`` (which visiting order was chosen and why),
        ``candidates``, ``speed_fraction`` and ``horizon_s``.
    """

    scenario: str
    plan: ReferencePlan
    tracking: TrackingResult | None
    reference: np.ndarray
    goals: tuple[Goal, ...]
    rho: Robustness
    timings: PipelineTimings = field(default_factory=lambda: PipelineTimings(ltl_s=0.0, milp_s=0.0, total_s=0.0))
    warnings: tuple[str, ...] = ()
    verdict: SpecVerdict | None = None
    loop_start: int | None = None
    timed: dict | None = None

    @property
    def rho_min(self) -> float:
        """The required clearance to the walls (m): ``rho.rho_min``."""
        return self.rho.rho_min

    @property
    def trajectory(self) -> Trajectory | None:
        """The tracked samples (``tracking.trajectory``); None for ``stage="ltl"``."""
        return None if self.tracking is None else self.tracking.trajectory

    @property
    def spec_satisfied(self) -> bool | None:
        """The independent check's answer (None when not checked)."""
        return None if self.verdict is None else bool(self.verdict.satisfied)

    def to_json(self) -> dict:
        """Plain JSON-serialisable dictionary (the ``tlnav plan --json`` output)."""
        plan, tr = self.plan, self.tracking
        traj = uni = milp = None
        if tr is not None:
            traj = tr.trajectory.to_json()
            u = tr.unicycle
            if u is not None:
                uni = {k: _list(getattr(u, k)) for k in ("t", "x", "y", "theta", "v", "omega")}
            milp = {"variables": int(tr.sizes.variables), "binaries": int(tr.sizes.binaries),
                    "constraints": int(tr.sizes.constraints), "status": str(tr.status),
                    "iterations": int(tr.iterations)}
        return {
            "scenario": self.scenario,
            # a timed spec as written (its untimed abstraction, which the grid planner solved, is timed.untimed)
            "spec": plan.spec if self.timed is None else self.timed["spec"],
            "reference_path": _list(plan.path),
            "reference_cells": [list(map(int, c)) for c in plan.cells],
            "loop_start": plan.loop_start,
            "region_visits": [[n, int(i)] for n, i in plan.region_visits],
            "automaton_states": int(plan.automaton_states),
            "product_states_explored": int(plan.product_states_explored),
            "warnings": list(self.warnings),
            "trajectory": traj,
            "unicycle": uni,
            "rho": self.rho.to_json(),
            "rho_min": self.rho_min,
            "rho_definitions": dict(RHO_DEFINITIONS),
            "J": None if tr is None else _num(tr.J),
            "timings": {k: _num(v) for k, v in cast("Mapping[str, float]", self.timings).items()},
            "milp": milp,
            "spec_satisfied": self.spec_satisfied,
            "verdict": None if self.verdict is None else self.verdict.to_json(),
            "tracked_loop_start": self.loop_start,
            "timed": self.timed,
        }


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _list(a: ArrayLike) -> list:
    return np.asarray(a, dtype=float).tolist()


def _has_next(f: str | Formula) -> bool:
    from .logic.ltl import parse_ltl

    stack = [parse_ltl(f) if isinstance(f, str) else f]
    while stack:
        g = stack.pop()
        if g.op == "X":
            return True
        stack.extend(g.children)
    return False


#: How many places :func:`run` blocks on the planning grid before giving up: passages too narrow
#: for rho_min, and places where the safe corridor cannot follow the reference's labels.
MAX_REROUTES = 5


def _passage_cell(err: InfeasibleError, plan: ReferencePlan) -> tuple[int, ...] | None:
    """The grid cell of the reference where the safe corridor broke (``err.kind == "passage"``), or None."""
    if err.kind != "passage" or err.step is None or not len(plan.cells):
        return None
    n = max(1, int(err.steps_per_move))
    of_step = err.waypoint_of_step
    step = int(err.step)
    k = (int(of_step[min(step, len(of_step) - 1)]) if of_step is not None else step) // n
    k = min(k, len(plan.cells) - 1)
    cell = tuple(int(v) for v in plan.cells[k])
    return None if cell == tuple(plan.cells[0]) else cell


def _tracker(trackers: dict, scenario: Scenario, ref: np.ndarray, goals: tuple[Goal, ...], loop_start: int | None,
             labels: np.ndarray | None, regions: dict[str, Box], milp_settings: MilpSettings | None,
             create: bool = True) -> Tracker | None:
    """The caller's :class:`~tlnav_lib.tracking.milp.Tracker` for this re-timed reference (a new one if none;
    None if none and not ``create``)."""
    from .tracking.milp import Tracker

    gm = scenario.grid_map
    key = (hash(gm.occupied.tobytes()), gm.occupied.shape, gm.cell_size, ref.tobytes(), repr(goals), loop_start,
           None if labels is None else labels.tobytes(), repr(sorted((regions or {}).items())),
           tuple(scenario.start), repr(milp_settings))
    tr = trackers.pop(key, None)
    if tr is None and not create:
        return None
    if tr is None:
        tr = Tracker(gm, ref, goals=goals, start=scenario.start, settings=milp_settings, regions=regions,
                     loop_start=loop_start, reference_labels=labels)
    trackers[key] = tr  # the most recent last
    while len(trackers) > 4:
        trackers.pop(next(iter(trackers)))
    return tr


def _track_plan(scenario: Scenario, plan: ReferencePlan, regions: dict[str, Box], milp_settings: MilpSettings | None,
                trackers: dict | None = None, preview: bool = False
                ) -> tuple[TrackingResult, np.ndarray, tuple[Goal, ...], int | None, tuple[str, ...]] | None:
    """The MILP stage for one reference plan: returns (tracking, ref, goals, loop_start, notes).

    ``preview``: the kept Tracker's :meth:`~tlnav_lib.tracking.milp.Tracker.preview` instead (None if none)."""
    from .tracking.milp import track  # cvxpy is imported only when the MILP runs

    ref, goals, notes = milp_goals(scenario, plan, regions)
    loop_start = plan.loop_start
    if loop_start is not None and rest_instead_of_cycle(plan.spec, ref, regions, loop_start):
        ref = ref[: loop_start + 1]
        goals = tuple(g for g in goals if g.step <= loop_start)
        notes += (f"the lasso's cycle is not flown: staying at rest at {tuple(np.round(ref[-1], 3).tolist())} "
                  "after the prefix satisfies the spec as well",)
        loop_start = None
    c = scenario.controller
    hold = hold_steps(c)
    n = steps_per_move(ref, c)
    lab0 = labels_of(ref, regions) if regions else np.zeros((len(ref), 0), bool)
    for attempt in range(2):
        check_milp_estimate(c, scenario.grid_map.cell_size, len(ref) - 1, len(goals), loop_start is not None,
                            per_move=n, what=f"the reference of {len(ref) - 1} grid moves")
        tref, tlab, tgoals, tloop, idx = milp_reference(ref, goals, loop_start, lab0, n, hold)
        if preview:
            assert trackers is not None  # pipeline.preview requires them
            # the re-timing the last full run solved: the first, or the doubled one if the first failed
            tr = _tracker(trackers, scenario, tref, tgoals, tloop, tlab if regions else None, regions,
                          milp_settings, create=False)
            if tr is not None and tr.has_solution:
                shown = tr.preview(c)
                if shown is None:
                    return None
                tracking = shown
                break
            if attempt:
                return None
            n *= 2
            continue
        try:
            if trackers is None:
                tracking = track(scenario.grid_map, tref, goals=tgoals, start=scenario.start, controller=c,
                                 settings=milp_settings, regions=regions, loop_start=tloop,
                                 reference_labels=tlab if regions else None)
            else:
                kept = _tracker(trackers, scenario, tref, tgoals, tloop, tlab if regions else None, regions,
                                milp_settings)
                assert kept is not None  # created when missing
                tracking = kept.track(c)
            break
        except InfeasibleError as e:
            e.steps_per_move, e.waypoint_of_step = n, idx
            if getattr(e, "kind", "") != "dynamics" or attempt:
                raise
            n *= 2
    if n > 1:
        notes += (f"the reference was re-timed to {n} MILP steps per grid move (dt = {c.dt:g} s, "
                  f"v_max = {c.v_max:g} m/s)",)
    return tracking, tref, tgoals, tloop, notes + tuple(tracking.warnings)


def _verify_and_time(scenario: Scenario, spec: str, ref: np.ndarray, tracking: TrackingResult | None,
                     loop_start: int | None, verify: bool, t_ltl: float, t_milp: float,
                     t0: float) -> tuple[SpecVerdict | None, PipelineTimings]:
    """:func:`verify_result` when ``verify``, and the timings (the check's in ``check_s``, ``total_s`` since ``t0``)."""
    if not verify:
        return None, {"ltl_s": t_ltl, "milp_s": t_milp, "total_s": time.perf_counter() - t0}
    t2 = time.perf_counter()
    verdict = verify_result(scenario, spec, ref, tracking, loop_start)
    check_s = time.perf_counter() - t2
    return verdict, {"ltl_s": t_ltl, "milp_s": t_milp, "check_s": check_s, "total_s": time.perf_counter() - t0}


def run(scenario: Scenario, *, stage: str = "full", ts: TransitionSystem | None = None,
        milp_settings: MilpSettings | None = None, reference: ReferencePlan | None = None, spec: str | None = None,
        verify: bool = True,
        trackers: dict | None = None, reroute: bool | None = None) -> PipelineResult:
    """Plan with the LTL stage, then (``stage="full"``) track the path with the safe MILP.

    The tracking is label-preserving (:mod:`tlnav_lib.tracking.labels`): the motion passes through the
    reference's sequence of region labels, revisits, avoided regions and lassos included. Every
    result is then checked independently (:mod:`tlnav_lib.check.spec_check`): the label word of the
    flown ZOH arcs (or of the reference, for ``stage="ltl"``) must satisfy the spec, and
    :attr:`PipelineResult.verdict` says so, with a witness for each eventuality.

    Parameters
    ----------
    scenario : Scenario
    stage : {"full", "ltl"}
        ``"ltl"`` stops after the reference path (no MILP).
    ts : TransitionSystem, optional
        A transition system of this scenario built earlier (reused, not timed again).
    milp_settings : MilpSettings, optional
        Options of :func:`tlnav_lib.tracking.milp.track`.
    reference : ReferencePlan, optional
        A reference plan computed earlier: skip the LTL stage.
    spec : str, optional
        LTL spec instead of ``scenario.spec``.
    verify : bool
        Check the result against the spec (default); a violation raises SpecViolationError.
    trackers : dict, optional
        A dict the caller keeps between calls (e.g. the playground): the MILP stage keeps a
        :class:`~tlnav_lib.tracking.milp.Tracker` per re-timed reference in it (the last four), so a re-plan
        after a change of ``q1``, ``q2`` or ``rho_min`` only re-solves (free boxes kept, problem
        compiled once per ``rho_min``). The result is the same as without it.
    reroute : bool, optional
        Where the safe corridor cannot follow the reference, block that cell on the planning grid
        and re-plan the LTL stage (at most :data:`MAX_REROUTES` times). Default: on when the LTL
        stage runs here, off for a given ``reference`` (pass ``True`` when that reference is this
        scenario's own LTL plan, computed earlier, e.g. by the playground between re-plans).

    Returns
    -------
    PipelineResult

    Raises
    ------
    SpecSyntaxError, UnknownPropositionError, NoPlanError
        From the LTL stage.
    InfeasibleError, SolverError
        From the MILP stage.
    SpecViolationError
        The independent check rejects the result: a bug in tlnav (the error carries the result).
    """
    result = _run(scenario, stage=stage, ts=ts, milp_settings=milp_settings, reference=reference, spec=spec,
                  verify=verify, trackers=trackers, reroute=reroute, preview=False)
    assert result is not None  # only a preview may be missing
    return result


def preview(scenario: Scenario, *, trackers: dict, ts: TransitionSystem | None = None,
            milp_settings: MilpSettings | None = None, reference: ReferencePlan | None = None, spec: str | None = None,
            verify: bool = True) -> PipelineResult | None:
    """A live preview of :func:`run` after a q1, q2 or rho_min change, or None when there is none.

    Instead of the MILP, :meth:`tlnav_lib.tracking.milp.Tracker.preview` of the Tracker that an earlier
    :func:`run` kept in ``trackers`` for this reference: the last solution's boxes with the new q1,
    q2 and rho_min, re-optimised as an LP. It is as safe and as spec-checked as any result, but not
    proven within the MIP gap: ``tracking.preview`` is True and ``tracking.lp_gap`` bounds how far
    from the optimum it can be. Never re-routes.

    Parameters
    ----------
    scenario : Scenario
    trackers : dict
        The dict given to an earlier :func:`run` (it holds the kept Trackers).
    ts, milp_settings, reference, spec, verify :
        As for :func:`run`.

    Returns
    -------
    PipelineResult or None
        None when there is no preview: no kept solution for this reference, a timed spec, changed
        dt, u_max or v_max, a windowed horizon, or the old boxes no longer fit the new rho_min.

    Raises
    ------
    As :func:`run`.
    """
    return _run(scenario, stage="full", ts=ts, milp_settings=milp_settings, reference=reference, spec=spec,
                verify=verify, trackers=trackers, reroute=False, preview=True)


#: The note of a spec that uses X (next).
_NEXT_NOTE = ("the spec uses X (next): the plan is made and the trajectory checked on the label word with "
              "repeats removed, so X reads as 'at the next change of label', not 'one time step later'")


class _Timing(NamedTuple):
    """The timed variant of a reference (:mod:`tlnav_lib.logic.timed`): the route and schedules chosen for the
    spec, and what the MILP's extra rows (its timed conjuncts) and the timed evidence read."""

    #: The spec as written.
    text: str
    spec: TimedSpec
    choice: RouteChoice
    #: Required robustness (m) of every timed operator.
    min_robustness: float
    #: Every region of the scenario, by name.
    boxes: dict[str, Box]


class _Reference(NamedTuple):
    """The LTL stage's outcome as the rest of the chain reads it."""

    plan: ReferencePlan
    #: The regions the spec names (the reference's labels and goals).
    regions: dict[str, Box]
    #: Notes of the LTL stage beyond the plan's own warnings.
    notes: tuple[str, ...]
    uses_next: bool
    #: A timed spec's route, schedules and extra rows; None for an LTL spec.
    timing: _Timing | None = None

    @property
    def spec(self) -> str:
        """The LTL the result is checked on: the plan's, or a timed spec's untimed abstraction (the user's task,
        not the visiting order chosen for it)."""
        return self.plan.spec if self.timing is None else self.timing.spec.untimed


class _Tracked(NamedTuple):
    """The MILP stage's outcome (for ``stage="ltl"``: the reference's, untracked)."""

    #: The plan tracked (re-planned around the passages the safe corridor could not follow).
    plan: ReferencePlan
    tracking: TrackingResult | None
    #: The waypoints the MILP tracked, one per step (m).
    reference: np.ndarray
    goals: tuple[Goal, ...]
    loop_start: int | None
    notes: tuple[str, ...]
    #: A timed spec's schedule that was tracked.
    schedule: Schedule | None = None


def _run(scenario: Scenario, *, stage: str, ts: TransitionSystem | None, milp_settings: MilpSettings | None,
         reference: ReferencePlan | None, spec: str | None, verify: bool, trackers: dict | None, reroute: bool | None,
         preview: bool) -> PipelineResult | None:
    """:func:`run` (``preview=False``, never None) and :func:`preview`: one chain for LTL and timed specs.

    LTL stage (:func:`_plan_stage`; a timed spec's reference is the route and schedules chosen for it), MILP
    stage (:func:`_track_rerouted`; a timed spec's schedules with its timed conjuncts as extra rows,
    :func:`_track_timed`), evidence (the independent check; a timed spec's robustness, :func:`_timed_evidence`),
    then the result is judged (:func:`_judge`).
    """
    if stage not in STAGES:
        raise ConfigError(f"unknown pipeline stage {stage!r}; use one of {', '.join(STAGES)}")
    from .logic.timed import is_timed

    if preview and trackers is None:
        raise ConfigError("pipeline.preview needs the trackers kept by an earlier pipeline.run(trackers=...)")
    t0 = time.perf_counter()
    text = spec if spec is not None else scenario.spec
    if preview and is_timed(text):
        return None  # a timed spec's MILP is not kept between runs
    if stage == "full" or is_timed(text):  # the MILP's horizon (a timed spec's schedules) must fit: refused before
        check_milp_estimate(scenario.controller, scenario.grid_map.cell_size)  # anything is built
    r = _plan_stage(scenario, text, ts, reference, timed=reference is None and is_timed(text))
    t_ltl = time.perf_counter() - t0
    t1 = time.perf_counter()
    if stage != "full":
        tracked: _Tracked | None = _untracked(scenario, r)
    elif r.timing is not None:
        tracked = _track_timed(scenario, r, r.timing, milp_settings)
    else:
        tracked = _track_rerouted(scenario, r, milp_settings, trackers, preview,
                                  reference is None if reroute is None else reroute)
    if tracked is None:
        return None
    t_milp = time.perf_counter() - t1 if stage == "full" else 0.0
    r = r._replace(plan=tracked.plan)
    rho = tracked.tracking.rho if tracked.tracking is not None else phi_robustness(  # the MILP measured its samples
        scenario.grid_map, tracked.reference, tracked.goals, float(scenario.controller.rho_min))
    evidence = None if r.timing is None else _timed_evidence(scenario, r.timing, tracked)
    verdict, timings = _verify_and_time(scenario, r.spec, tracked.reference, tracked.tracking, tracked.loop_start,
                                        verify, t_ltl, t_milp, t0)
    result = PipelineResult(scenario=scenario.name, plan=r.plan, tracking=tracked.tracking,
                            reference=tracked.reference, goals=tracked.goals, rho=rho, timings=timings,
                            warnings=tuple(r.plan.warnings) + r.notes + tracked.notes, verdict=verdict,
                            loop_start=tracked.loop_start, timed=None if evidence is None else evidence[0])
    return _judge(result, r, milp_settings, evidence if verify and stage == "full" else None)


def _plan_stage(scenario: Scenario, text: str, ts: TransitionSystem | None, reference: ReferencePlan | None,
                timed: bool) -> _Reference:
    """The LTL stage: the plan of ``text`` (or the given ``reference``); for a timed spec, the route and the
    schedules that meet its windows (:func:`~tlnav_lib.planning.timed_route.choose_route`)."""
    from .planning.product import plan_reference

    if timed:
        from .logic.timed import DEFAULT_MIN_ROBUSTNESS, parse_timed_spec
        from .planning.timed_route import choose_route

        c = scenario.controller
        m = getattr(scenario, "min_robustness", None)
        m = DEFAULT_MIN_ROBUSTNESS if m is None else float(m)
        tspec = parse_timed_spec(text, tuple(scenario.regions), float(c.dt))
        if ts is None:
            ts = build_transition_system(scenario)
        boxes = {n: r.box for n, r in scenario.regions.items()}
        # (a lasso whose loop point can be a resting place is cut there by choose_route; a real recurrence is
        # refused)
        choice = choose_route(ts, tspec, boxes, c, scenario.start, margin=m)
        return _Reference(choice.plan, spec_regions(scenario, tspec.untimed), (choice.note,), False,
                          _Timing(text, tspec, choice, m, boxes))
    if reference is None:
        if ts is None:
            ts = build_transition_system(scenario)
        plan = plan_reference(ts, text)
    else:
        plan = reference
    uses_next = _has_next(plan.spec)
    return _Reference(plan, spec_regions(scenario, plan.spec), (_NEXT_NOTE,) if uses_next else (), uses_next)


def _untracked(scenario: Scenario, r: _Reference) -> _Tracked:
    """``stage="ltl"``: the reference itself (a timed spec's first, slowest schedule) instead of a tracked motion."""
    if r.timing is not None:
        sc = r.timing.choice.schedules[0]
        return _Tracked(r.plan, None, sc.reference, _schedule_goals(sc, r.regions), None, (), sc)
    ref, goals, notes = milp_goals(scenario, r.plan, r.regions)
    return _Tracked(r.plan, None, ref, goals, r.plan.loop_start, notes)


def _track_rerouted(scenario: Scenario, r: _Reference, milp_settings: MilpSettings | None, trackers: dict | None,
                    preview: bool, reroute: bool) -> _Tracked | None:
    """The MILP stage of an LTL spec (:func:`_track_plan`); where the safe corridor cannot follow the reference,
    that cell is blocked on the planning grid and the LTL stage re-plans (at most :data:`MAX_REROUTES` times)."""
    from .planning.product import plan_reference

    plan = r.plan
    blocked: list[tuple[int, ...]] = []
    while True:
        try:
            out = _track_plan(scenario, plan, r.regions, milp_settings, trackers, preview)
            if out is None:
                return None
            break
        except InfeasibleError as e:
            cell = _passage_cell(e, plan)
            if cell is None or not reroute or len(blocked) >= MAX_REROUTES:
                if blocked:
                    e.args = (f"{e.args[0]} (after blocking {len(blocked)} place(s) the safe corridor could not "
                              f"follow, at cells {', '.join(map(str, blocked))}, and re-planning)",)
                raise
            blocked.append(cell)
            occ = np.array(scenario.inflated_map.occupied, copy=True)
            occ[tuple(np.array(blocked).T)] = True
            ts2 = build_transition_system(scenario, grid_map=GridMap(occ, scenario.inflated_map.cell_size))
            try:
                plan = plan_reference(ts2, plan.spec)
            except NoPlanError as no:
                raise InfeasibleError(f"{e.args[0]}; blocking that passage on the planning grid leaves no other "
                                      f"route ({no})") from None
    tracking, ref, goals, loop_start, notes = out
    if blocked:
        notes += (f"re-planned {len(blocked)} time(s): at cells {', '.join(map(str, blocked))} the safe corridor "
                  f"(rho_min = {float(scenario.controller.rho_min):g} m) could not follow the reference (a passage "
                  "too narrow, or a region edge too close to a wall), so they were blocked on the planning grid",)
    return _Tracked(plan, tracking, ref, goals, loop_start, notes)


def _schedule_goals(sc: Schedule, regions: dict[str, Box]) -> tuple[Goal, ...]:
    """A schedule's region visits among ``regions`` (the spec's), as the MILP's goals."""
    return tuple(g._replace(box=regions[g.name]) for g in sc.goals if g.name in regions)


def _timed_rows(scenario: Scenario, tm: _Timing, tref: np.ndarray, tlab: np.ndarray, regions: dict[str, Box],
                settings: MilpSettings) -> TimedConstraints:
    """A timed spec's extra rows for the MILP tracking one schedule: its timed conjuncts, with the schedule's
    label bounds (within the map, ``rho_min`` from its edge when safe) to fold predicates and bound big-M."""
    from .tracking.labels import label_bounds
    from .tracking.timed_rows import TimedConstraints

    bounds = label_bounds(tref, regions, tol=settings.tolerance_m * 1e-3, labels=tlab).sample.copy() if regions \
        else np.tile([-np.inf, np.inf, -np.inf, np.inf], (len(tref), 1))
    edge = float(scenario.controller.rho_min) if settings.safety else 0.0
    gm = scenario.grid_map
    bounds[:, 0] = np.maximum(bounds[:, 0], edge)
    bounds[:, 2] = np.maximum(bounds[:, 2], edge)
    bounds[:, 1] = np.minimum(bounds[:, 1], gm.width - edge)
    bounds[:, 3] = np.minimum(bounds[:, 3], gm.height - edge)
    return TimedConstraints(tm.spec, tm.boxes, bounds, tm.min_robustness)


def _track_timed(scenario: Scenario, r: _Reference, tm: _Timing, milp_settings: MilpSettings | None) -> _Tracked:
    """The MILP stage of a timed spec: each schedule of the route in turn (slowest first), tracked in one MILP
    over its whole horizon (the windows are absolute times) with the timed conjuncts as extra rows."""
    from .errors import TimingError
    from .tracking.milp import MilpSettings, track

    settings = milp_settings or MilpSettings()
    path = np.asarray(r.plan.path, float)
    lab_path = labels_of(path, r.regions) if r.regions else np.zeros((len(path), 0), bool)
    tracking = None
    errors: list[str] = []
    for sc in tm.choice.schedules:
        tref, tlab = sc.reference, lab_path[sc.source]
        H = len(tref) - 1
        tgoals = _schedule_goals(sc, r.regions)
        st = replace(settings, max_horizon_steps=max(settings.max_horizon_steps, H))
        timing = _timed_rows(scenario, tm, tref, tlab, r.regions, st)
        try:
            tracking = track(scenario.grid_map, tref, goals=tgoals, start=scenario.start, controller=scenario.controller,
                             settings=st, regions=r.regions, reference_labels=tlab if r.regions else None,
                             timing=timing)
            break
        except TimingError as e:
            errors.append(f"at {sc.speed_fraction:g} v_max: {e}")
        except InfeasibleError as e:
            errors.append(f"at {sc.speed_fraction:g} v_max: {str(e).splitlines()[0]}")
    if tracking is None:
        raise TimingError(f"the tracking MILP cannot meet the timing of '{tm.text}' along the route "
                          f"({tm.choice.note}): " + "; ".join(errors))
    notes: tuple[str, ...] = ()
    if H > settings.max_horizon_steps:
        notes += (f"the timed reference ({H} steps) was tracked in one MILP horizon, not in windows of "
                  f"{settings.max_horizon_steps} steps: the windows are absolute times",)
    notes += tuple(tracking.warnings)
    if errors:
        notes += (f"slower schedules could not be tracked ({'; '.join(errors)})",)
    return _Tracked(r.plan, tracking, tref, tgoals, None, notes, sc)


def _timed_evidence(scenario: Scenario, tm: _Timing, tracked: _Tracked) -> tuple[dict, float, list[dict]]:
    """A timed spec's evidence on the tracked samples (the schedule's, for ``stage="ltl"``): the result's ``timed``
    dict, the robustness (m) of the whole timed spec and the witness of each bounded operator."""
    from .logic.stl import robustness
    from .logic.timed import timed_signals, witnesses

    assert tracked.schedule is not None  # a timed spec's reference is a schedule
    pos = tracked.tracking.positions if tracked.tracking is not None else tracked.reference
    sig = timed_signals(pos, tm.boxes, scenario.grid_map, float(scenario.controller.rho_min))
    rho_spec = float(robustness(tm.spec.formula, sig))
    ops = witnesses(tm.spec, sig)
    choice = tm.choice
    timed = dict(spec=tm.text, untimed=tm.spec.untimed, robustness=_num(rho_spec), min_robustness=tm.min_robustness,
                 operators=[{k: (_num(v) if k == "robustness" else v) for k, v in o.items()} for o in ops],
                 route=choice.note, order=list(choice.order), candidates=[dict(x) for x in choice.candidates],
                 speed_fraction=tracked.schedule.speed_fraction,
                 horizon_s=(len(tracked.reference) - 1) * float(scenario.controller.dt))
    return timed, rho_spec, ops


def _judge(result: PipelineResult, r: _Reference, milp_settings: MilpSettings | None,
           evidence: tuple[dict, float, list[dict]] | None) -> PipelineResult:
    """The result, or SpecViolationError when the independent check (and, for a timed spec's tracked result,
    ``evidence``: its robustness and witnesses) rejects it; with safety off a violation is only a warning."""
    verdict = result.verdict
    failed = verdict is not None and not verdict.satisfied
    safety_off = milp_settings is not None and not milp_settings.safety
    if r.timing is not None:
        return result if evidence is None else _judge_timed(result, r.timing, evidence, failed, safety_off)
    if verdict is None or verdict.satisfied:
        return result
    if safety_off:
        # the user asked for the authors' tracking LP without wall constraints: a violation is
        # the expected finding, not a bug
        return replace(result, warnings=result.warnings + (
            f"safety is off (MilpSettings.safety=False, the authors' LP): the trajectory does not satisfy the spec: "
            f"{verdict.describe()}",))
    what = "tracked trajectory" if result.tracking is not None else "reference path"
    if r.uses_next:
        raise SpecViolationError(
            f"the {what} does not satisfy the spec '{r.plan.spec}' read on its label word with repeats removed: "
            f"{verdict.describe()}; the spec uses X (next), which label-preserving tracking keeps only up to "
            "repeated labels (write the spec without X, e.g. with F/U)", result)
    raise SpecViolationError(
        f"internal error (please report): the {what} does not satisfy the spec '{r.plan.spec}': "
        f"{verdict.describe()}", result)


def _judge_timed(result: PipelineResult, tm: _Timing, evidence: tuple[dict, float, list[dict]], failed: bool,
                 safety_off: bool) -> PipelineResult:
    """:func:`_judge` of a timed spec's tracked result: every top-level timed conjunct that is a bounded operator
    was encoded with margin ``min_robustness``, and the whole timed spec must hold."""
    _, rho_spec, ops = evidence
    m = tm.min_robustness
    top = {id(cj) for cj in tm.spec.timed_conjuncts()}
    at = {(q.line, q.column) for q in tm.spec.operators if id(q.formula) in top}
    weak = [o for o in ops if (o["line"], o["column"]) in at and o["robustness"] < m - 1e-5]
    if safety_off and (rho_spec < 0 or failed):
        return replace(result, warnings=result.warnings + (
            f"safety is off (MilpSettings.safety=False, the authors' LP): robustness of the timed spec "
            f"{rho_spec:.4g} m",))
    if failed or rho_spec < 0 or weak:
        why = result.verdict.describe() if failed and result.verdict is not None else (
            f"robustness {rho_spec:.4g} m of the whole timed spec" if rho_spec < 0 else
            ", ".join(f"{o['operator']} has robustness {o['robustness']:.4g} m < {m:g} m" for o in weak))
        raise SpecViolationError(f"internal error (please report): the tracked trajectory does not satisfy the timed "
                                 f"spec '{tm.text}': {why}", result)
    return result


def verify_result(scenario: Scenario, spec: str, ref: np.ndarray, tracking: TrackingResult | StlMilpResult | None,
                  loop_start: int | None) -> SpecVerdict:
    """The independent verdict on a result: the spec evaluated on the flown label word.

    With a tracking result, the word of its exact ZOH arcs (``obstacle`` where the motion comes
    closer than ``rho_min`` to a wall, on the raw map); for the LTL stage, the reference path's
    own word (it never meets the inflated walls by construction).

    Parameters
    ----------
    scenario : Scenario
        Gives the regions, the raw map and the controller's ``rho_min`` (m) and ``dt`` (s).
    spec : str
        The LTL spec to check.
    ref : ndarray, shape (N, 2)
        The reference waypoints in metres (used only when ``tracking`` is None).
    tracking : TrackingResult, StlMilpResult or None
        The MILP's result (its ``x, y, vx, vy, ax, ay``, see
        :func:`tlnav_lib.check.spec_check.verify_trajectory`), or None for the LTL stage.
    loop_start : int or None
        Where the repeated cycle starts: a sample index of ``tracking``, or an index into ``ref``
        without tracking; None when the motion rests at its end for ever.

    Returns
    -------
    SpecVerdict
    """
    from .check.spec_check import check_spec, verify_trajectory

    # The word over the spec's own propositions, as the planner reads it: a region the spec does
    # not name changes no letter (with X, "the next change of label" would otherwise depend on it).
    regions = spec_regions(scenario, spec)
    if tracking is not None:
        return verify_trajectory(spec, tracking.trajectory, regions, grid_map=scenario.grid_map,
                                 rho_min=float(scenario.controller.rho_min), dt=float(scenario.controller.dt),
                                 loop_start=loop_start)
    return check_spec(spec, reference_word(ref, regions, loop_start))
