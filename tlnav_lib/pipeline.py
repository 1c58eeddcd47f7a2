"""The whole method as one call: LTL reference path, then the tracking MILP.

:func:`run` is what every front end calls (``tlnav plan``, the notebooks, ``tlnav reproduce``)::

    scenario -> transition system -> plan_reference (LTL) -> track (MILP) -> PipelineResult

A :class:`~tlnav_lib.planning.transition_system.TransitionSystem` built once can be passed in again to
re-plan other specs on the same map without rebuilding it (the paper's remark that re-planning
on a known map is cheaper).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, NotRequired, TypedDict, cast, overload

import numpy as np

from .errors import ConfigError, InfeasibleError, NoPlanError, SpecViolationError
from .tracking.labels import Goal, deepest_in_visit, labels_of
from .world.maps import Box, GridMap
from .world.scenario import OBSTACLE, ControllerSettings, Scenario
from .logic.stl import Robustness, phi_robustness
from .planning.transition_system import TransitionSystem, build_transition_system

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from .logic.ltl import Formula
    from .tracking.milp import MilpSettings, Tracker, TrackingResult
    from .planning.product import ReferencePlan
    from .check.spec_check import LabelWord, SpecVerdict
    from .tracking.stl_milp import StlMilpResult

__all__ = [
    "STAGES", "RHO_DEFINITIONS", "PipelineTimings", "PipelineResult", "spec_regions", "milp_goals", "reference_word",
    "rest_instead_of_cycle", "retime", "steps_per_move", "MAX_REROUTES", "run", "preview", "verify_result",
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
        Goal region visits (:class:`~tlnav_lib.tracking.labels.Goal`) with the reference step where each
        visit begins.
    rho : Robustness
        ``safety``, ``margin``, ``goal`` in metres (see :data:`RHO_DEFINITIONS`) of the tracked
        samples (``tracking.rho`` itself), or of the reference path for ``stage="ltl"``.
    rho_min : float
        Required clearance (m).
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
    rho_min: float
    timings: PipelineTimings = field(default_factory=lambda: PipelineTimings(ltl_s=0.0, milp_s=0.0, total_s=0.0))
    warnings: tuple[str, ...] = ()
    verdict: SpecVerdict | None = None
    loop_start: int | None = None
    timed: dict | None = None

    @property
    def spec_satisfied(self) -> bool | None:
        """The independent check's answer (None when not checked)."""
        return None if self.verdict is None else bool(self.verdict.satisfied)

    def to_json(self) -> dict:
        """Plain JSON-serialisable dictionary (the ``tlnav plan --json`` output)."""
        plan, tr = self.plan, self.tracking
        traj = uni = milp = None
        if tr is not None:
            traj = {k: _list(getattr(tr, k)) for k in ("t", "x", "y", "vx", "vy", "ax", "ay")}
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


def spec_regions(scenario: Scenario, spec: str) -> dict[str, Box]:
    """The scenario's regions that ``spec`` names (``{name: Box}``, scenario order; no ``obstacle``).

    Parameters
    ----------
    scenario : Scenario
        The scenario whose regions are looked up.
    spec : str
        An LTL spec in tlnav's syntax (:func:`tlnav_lib.logic.ltl.parse_ltl`); its propositions that are
        not regions of the scenario are left out.
    """
    from .logic.ltl import parse_ltl

    names = parse_ltl(spec).atoms()
    return {n: r.box for n, r in scenario.regions.items() if n in names and n != OBSTACLE}


def milp_goals(scenario: Scenario, plan: ReferencePlan,
               regions: dict[str, Box] | None = None) -> tuple[np.ndarray, tuple[Goal, ...], tuple[str, ...]]:
    """Reference waypoints and the goal visits (:class:`~tlnav_lib.tracking.labels.Goal`) for the MILP from a reference plan.

    Every visit counts, not only the first: each maximal run of waypoints inside a region the spec
    names (``regions``, default :func:`spec_regions`) is one visit, with the index where it begins,
    in path order. The MILP enters each visit ``goal_margin_m`` deep; the label-preserving bounds
    (:mod:`tlnav_lib.tracking.labels`) keep the whole motion in the reference's sequence of labels. The whole
    reference is tracked, a lasso's cycle included.

    Parameters
    ----------
    scenario : Scenario
        The scenario the plan was made on.
    plan : ReferencePlan
        The LTL stage's result (:class:`~tlnav_lib.planning.product.ReferencePlan`): its ``path`` (cell
        centres, metres) and ``spec`` are used.
    regions : dict, optional
        ``{name: Box}`` of the regions that count as goals; default: those ``plan.spec`` names
        (:func:`spec_regions`).

    Returns
    -------
    reference : ndarray, shape (N, 2)
    goals : tuple of Goal
    warnings : tuple of str
    """
    ref = np.asarray(plan.path, dtype=float).reshape(-1, 2)
    regions = spec_regions(scenario, plan.spec) if regions is None else regions
    goals = []
    if regions and len(ref):
        inside = labels_of(ref, regions)  # (N, R)
        starts = inside & ~np.vstack([np.zeros((1, inside.shape[1]), bool), inside[:-1]])
        for k, r in zip(*np.nonzero(starts)):
            name = list(regions)[r]
            goals.append(Goal(name, regions[name], int(k)))
    return ref, tuple(goals), ()


def _letters(ref: np.ndarray, regions: dict[str, Box]) -> list[frozenset[str]]:
    names = list(regions)
    inside = labels_of(ref, regions) if names else np.zeros((len(ref), 0), bool)
    return [frozenset(n for n, b in zip(names, row) if b) for row in inside]


def reference_word(ref: np.ndarray, regions: dict[str, Box], loop_start: int | None) -> LabelWord:
    """The reference's label word (a :class:`~tlnav_lib.check.spec_check.LabelWord`); it rests at its end if not a lasso.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres (N >= 1), one letter each.
    regions : dict
        ``{name: Box}``: the propositions of the letters (a waypoint's letter is the set of regions
        it lies in).
    loop_start : int or None
        Index into ``ref`` where a lasso's cycle starts (``ref[loop_start]`` equals ``ref[-1]``,
        which is not repeated in the loop); None: the word ends with its last letter for ever.
    """
    from .check.spec_check import LabelWord

    letters = _letters(ref, regions)
    if loop_start is None:
        return LabelWord(prefix=tuple(letters[:-1]), loop=(letters[-1],))
    return LabelWord(prefix=tuple(letters[:loop_start]), loop=tuple(letters[loop_start:-1]) or (letters[-1],))


def rest_instead_of_cycle(spec: str, ref: np.ndarray, regions: dict[str, Box], loop_start: int | None) -> bool:
    """Whether stopping at the lasso's loop point for ever satisfies ``spec`` as well as its cycle does.

    The grid has no self-loops, so a reach-avoid lasso closes with a 2-cycle; a vehicle can stay.
    Checked with the independent evaluator of :mod:`tlnav_lib.check.spec_check` on the reference's labels.

    Parameters
    ----------
    spec : str
        The LTL spec in tlnav's syntax.
    ref : ndarray, shape (N, 2)
        The lasso's waypoints in metres.
    regions : dict
        ``{name: Box}`` giving the waypoints' labels.
    loop_start : int or None
        Index into ``ref`` where the cycle starts; None (no cycle) returns False.
    """
    from .check.spec_check import LabelWord, holds

    if loop_start is None:
        return False
    letters = _letters(ref, regions)
    return holds(spec, LabelWord(prefix=tuple(letters[:loop_start]), loop=(letters[loop_start],)))


@overload
def retime(ref: np.ndarray, steps_per_move: int, labels: None = None) -> np.ndarray: ...
@overload
def retime(ref: np.ndarray, steps_per_move: int, labels: ArrayLike) -> tuple[np.ndarray, np.ndarray]: ...
def retime(ref: np.ndarray, steps_per_move: int,
           labels: ArrayLike | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The reference with every move split into ``steps_per_move`` equal steps (m, one per MILP step).

    With ``labels`` ((N, R) bool, one row per waypoint) also returns the re-timed waypoints'
    labels: each takes the label of the nearer of its move's two cells (the later one at the
    midpoint), so a waypoint on a region's edge is not read as in both regions.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres.
    steps_per_move : int
        Steps per move (see :func:`steps_per_move`); 1 or less, or fewer than two waypoints,
        returns ``ref`` unchanged.
    labels : array_like of bool, shape (N, R), optional
        ``labels[k, r]``: waypoint ``k`` lies in region ``r``.

    Returns
    -------
    ndarray, shape ((N - 1) * steps_per_move + 1, 2)
        The re-timed waypoints, metres; with ``labels``, the pair ``(waypoints, labels)``, the
        labels of shape ``((N - 1) * steps_per_move + 1, R)``.
    """
    n = int(steps_per_move)
    if n <= 1 or len(ref) < 2:
        return ref if labels is None else (ref, np.asarray(labels, bool))
    j = np.arange(n) / n
    seg = ref[:-1, None, :] + j[None, :, None] * (ref[1:] - ref[:-1])[:, None, :]
    out = np.vstack([seg.reshape(-1, 2), ref[-1:]])
    if labels is None:
        return out
    lab = np.asarray(labels, bool)
    src = np.arange(len(ref) - 1)[:, None] + (j[None, :] >= 0.5)
    return out, np.vstack([lab[src.ravel()], lab[-1:]])


def steps_per_move(ref: np.ndarray, controller: ControllerSettings) -> int:
    """MILP steps per reference move so that the reference asks for at most half of ``v_max``.

    One waypoint per step (the paper's setting) moves one cell per ``dt``: 1 m/s on a 1 m grid
    at dt = 1 s. A shorter ``dt`` or a coarser grid would ask for more than the vehicle can do,
    so each move is split into equal steps.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres; the longest move (L-infinity, per axis) decides.
    controller : ControllerSettings
        Uses ``v_max`` (m/s) and ``dt`` (s).

    Returns
    -------
    int
        At least 1 (also for fewer than two waypoints).
    """
    if len(ref) < 2:
        return 1
    move = float(np.max(np.abs(np.diff(ref, axis=0))))
    speed = 0.5 * float(controller.v_max)
    return max(1, int(math.ceil(move / (speed * float(controller.dt)) - 1e-9)))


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
    # Time to speed up and to brake: the reference moves at v_max / 2 from its first waypoint on,
    # but the vehicle starts at rest, and the last move may end at rest in the goal, goal_margin
    # deep. So the first waypoint is held for this many steps, and so is the last (lasso: its loop
    # point is held instead of the end, which must come back to it at rest).
    hold = int(math.ceil(float(c.v_max) / (float(c.u_max) * float(c.dt)) - 1e-9))
    n = steps_per_move(ref, c)
    lab0 = labels_of(ref, regions) if regions else np.zeros((len(ref), 0), bool)
    for attempt in range(2):
        tref, tlab = retime(ref, n, lab0)
        # extra copies of some waypoints: the first (speed up), each goal visit's deepest one (go
        # goal_margin deep and come out again) and, without a cycle, the last (brake)
        extra = np.zeros(len(tref), dtype=int)
        if len(tref) > 1:
            extra[0] += hold
            for g in goals:
                extra[deepest_in_visit(ref, g.box, g.step) * n] += hold
            if loop_start is None:
                extra[-1] += hold
        idx = np.repeat(np.arange(len(tref)), 1 + extra)
        first = np.concatenate([[0], np.cumsum(1 + extra)[:-1]])  # new index of each waypoint's first copy
        last = first + extra  # ... and of its last copy
        tref, tlab = tref[idx], tlab[idx]
        tgoals = tuple(g._replace(step=int(first[g.step * n])) for g in goals)
        tloop = None if loop_start is None else int(last[loop_start * n])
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


def _run(scenario: Scenario, *, stage: str, ts: TransitionSystem | None, milp_settings: MilpSettings | None,
         reference: ReferencePlan | None, spec: str | None, verify: bool, trackers: dict | None, reroute: bool | None,
         preview: bool) -> PipelineResult | None:
    """:func:`run` (``preview=False``, never None) and :func:`preview`."""
    if stage not in STAGES:
        raise ConfigError(f"unknown pipeline stage {stage!r}; use one of {', '.join(STAGES)}")
    from .planning.product import plan_reference
    from .logic.timed import is_timed

    if preview and trackers is None:
        raise ConfigError("pipeline.preview needs the trackers kept by an earlier pipeline.run(trackers=...)")
    t0 = time.perf_counter()
    text = spec if spec is not None else scenario.spec
    if preview and is_timed(text):
        return None  # a timed spec's MILP is not kept between runs
    if reference is None and is_timed(text):
        return _run_timed(scenario, text, stage=stage, ts=ts, milp_settings=milp_settings, verify=verify, t0=t0)
    if reroute is None:
        reroute = reference is None
    if reference is None:
        if ts is None:
            ts = build_transition_system(scenario)
        plan = plan_reference(ts, spec if spec is not None else scenario.spec)
    else:
        plan = reference
    t_ltl = time.perf_counter() - t0
    regions = spec_regions(scenario, plan.spec)
    notes: tuple[str, ...] = ()
    uses_next = _has_next(plan.spec)
    if uses_next:
        notes += ("the spec uses X (next): the trajectory is checked on its label word with repeats removed, "
                  "so X reads as 'at the next change of label', not 'one time step later'",)
    rho_min = float(scenario.controller.rho_min)
    tracking = None
    t_milp = 0.0
    if stage == "full":
        t1 = time.perf_counter()
        blocked: list[tuple[int, ...]] = []
        while True:
            try:
                out = _track_plan(scenario, plan, regions, milp_settings, trackers, preview)
                if out is None:
                    return None
                tracking, ref, goals, loop_start, more = out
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
        notes += more
        if blocked:
            notes += (f"re-planned {len(blocked)} time(s): at cells {', '.join(map(str, blocked))} the safe corridor "
                      f"(rho_min = {rho_min:g} m) could not follow the reference (a passage too narrow, or a region "
                      "edge too close to a wall), so they were blocked on the planning grid",)
        t_milp = time.perf_counter() - t1
        rho = tracking.rho  # measured by the MILP stage on its samples (stl.phi_robustness)
    else:
        ref, goals, more = milp_goals(scenario, plan, regions)
        loop_start = plan.loop_start
        notes += more
        rho = phi_robustness(scenario.grid_map, ref, goals, rho_min)
    verdict, timings = _verify_and_time(scenario, plan.spec, ref, tracking, loop_start, verify, t_ltl, t_milp, t0)
    result = PipelineResult(scenario=scenario.name, plan=plan, tracking=tracking, reference=ref, goals=goals,
                            rho=rho, rho_min=rho_min, timings=timings,
                            warnings=tuple(plan.warnings) + notes, verdict=verdict, loop_start=loop_start)
    if verdict is not None and not verdict.satisfied and milp_settings is not None and not milp_settings.safety:
        # the user asked for the authors' tracking LP without wall constraints: a violation is
        # the expected finding, not a bug
        return replace(result, warnings=result.warnings + (
            f"safety is off (MilpSettings.safety=False, the authors' LP): the trajectory does not satisfy the spec: "
            f"{verdict.describe()}",))
    if verdict is not None and not verdict.satisfied:
        what = "tracked trajectory" if tracking is not None else "reference path"
        if uses_next:
            raise SpecViolationError(
                f"the {what} does not satisfy the spec '{plan.spec}' read on its label word with repeats removed: "
                f"{verdict.describe()}; the spec uses X (next), which label-preserving tracking keeps only up to "
                "repeated labels (write the spec without X, e.g. with F/U)", result)
        raise SpecViolationError(
            f"internal error (please report): the {what} does not satisfy the spec '{plan.spec}': {verdict.describe()}",
            result)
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

    regions = {n: r.box for n, r in scenario.regions.items()}
    if tracking is not None:
        return verify_trajectory(spec, tracking, regions, grid_map=scenario.grid_map,
                                 rho_min=float(scenario.controller.rho_min), dt=float(scenario.controller.dt),
                                 loop_start=loop_start)
    return check_spec(spec, reference_word(ref, regions, loop_start))


def _run_timed(scenario: Scenario, text: str, *, stage: str, ts: TransitionSystem | None,
               milp_settings: MilpSettings | None, verify: bool, t0: float) -> PipelineResult:
    """:func:`run` for a timed spec (:mod:`tlnav_lib.logic.timed`): route, schedule, MILP with the timing, evidence."""
    from .errors import TimingError
    from .tracking.labels import label_bounds, labels_of
    from .tracking.milp import MilpSettings
    from .logic.timed import DEFAULT_MIN_ROBUSTNESS, choose_route, parse_timed_spec, timed_signals, witnesses
    from .tracking.timed_rows import TimedConstraints

    c = scenario.controller
    dt, rho_min = float(c.dt), float(c.rho_min)
    m = getattr(scenario, "min_robustness", None)
    m = DEFAULT_MIN_ROBUSTNESS if m is None else float(m)
    tspec = parse_timed_spec(text, tuple(scenario.regions), dt)
    if ts is None:
        ts = build_transition_system(scenario)
    all_boxes = {n: r.box for n, r in scenario.regions.items()}
    choice = choose_route(ts, tspec, all_boxes, c, scenario.start, margin=m)
    plan = choice.plan
    regions = spec_regions(scenario, tspec.untimed)
    # (a lasso whose loop point can be a resting place was cut there by choose_route; a real
    # recurrence was refused)
    t_ltl = time.perf_counter() - t0
    notes: tuple[str, ...] = (choice.note,)
    settings = milp_settings or MilpSettings()
    path = np.asarray(plan.path, float)
    lab_path = labels_of(path, regions) if regions else np.zeros((len(path), 0), bool)
    tracking = None
    t1 = time.perf_counter()
    errors: list[str] = []
    sc = choice.schedules[0]
    if stage == "full":
        from .tracking.milp import track

        for sc in choice.schedules:
            tref, tlab = sc.reference, lab_path[sc.source]
            H = len(tref) - 1
            tgoals = tuple(g._replace(box=regions[g.name]) for g in sc.goals if g.name in regions)
            # one MILP over the whole horizon: the windows are absolute times (no receding windows)
            st = replace(settings, max_horizon_steps=max(settings.max_horizon_steps, H))
            bounds = label_bounds(tref, regions, tol=st.tolerance_m * 1e-3, labels=tlab).sample.copy() if regions \
                else np.tile([-np.inf, np.inf, -np.inf, np.inf], (len(tref), 1))
            edge = rho_min if st.safety else 0.0
            gm = scenario.grid_map
            bounds[:, 0] = np.maximum(bounds[:, 0], edge)
            bounds[:, 2] = np.maximum(bounds[:, 2], edge)
            bounds[:, 1] = np.minimum(bounds[:, 1], gm.width - edge)
            bounds[:, 3] = np.minimum(bounds[:, 3], gm.height - edge)
            timing = TimedConstraints(tspec, all_boxes, bounds, m)
            try:
                tracking = track(gm, tref, goals=tgoals, start=scenario.start, controller=c, settings=st,
                                 regions=regions, reference_labels=tlab if regions else None, timing=timing)
                break
            except TimingError as e:
                errors.append(f"at {sc.speed_fraction:g} v_max: {e}")
            except InfeasibleError as e:
                errors.append(f"at {sc.speed_fraction:g} v_max: {str(e).splitlines()[0]}")
        if tracking is None:
            raise TimingError(f"the tracking MILP cannot meet the timing of '{text}' along the route ({choice.note}): "
                              + "; ".join(errors))
        if H > settings.max_horizon_steps:
            notes += (f"the timed reference ({H} steps) was tracked in one MILP horizon, not in windows of "
                      f"{settings.max_horizon_steps} steps: the windows are absolute times",)
        notes += tuple(tracking.warnings)
        if errors:
            notes += (f"slower schedules could not be tracked ({'; '.join(errors)})",)
        ref = tref
        pos = tracking.positions
        rho = tracking.rho
    else:
        ref = pos = sc.reference
        tgoals = tuple(g._replace(box=regions[g.name]) for g in sc.goals if g.name in regions)
        rho = phi_robustness(scenario.grid_map, ref, tgoals, rho_min)
    t_milp = time.perf_counter() - t1
    sig = timed_signals(pos, all_boxes, scenario.grid_map, rho_min)
    from .logic.stl import robustness

    rho_spec = float(robustness(tspec.formula, sig))
    ops = witnesses(tspec, sig)
    timed = dict(spec=text, untimed=tspec.untimed, robustness=_num(rho_spec), min_robustness=m,
                 operators=[{k: (_num(v) if k == "robustness" else v) for k, v in o.items()} for o in ops],
                 route=choice.note, order=list(choice.order), candidates=[dict(x) for x in choice.candidates],
                 speed_fraction=sc.speed_fraction, horizon_s=(len(ref) - 1) * dt)
    # the user's task (its untimed abstraction), not the visiting order chosen for it
    verdict, timings = _verify_and_time(scenario, tspec.untimed, ref, tracking, None, verify, t_ltl, t_milp, t0)
    result = PipelineResult(scenario=scenario.name, plan=plan, tracking=tracking, reference=ref, goals=tgoals,
                            rho=rho, rho_min=rho_min, timings=timings, warnings=tuple(plan.warnings) + notes,
                            verdict=verdict, loop_start=None, timed=timed)
    if verify and stage == "full":
        # every top-level timed conjunct that is a bounded operator was encoded with margin m
        top = {id(cj) for cj in tspec.timed_conjuncts()}
        at = {(q.line, q.column) for q in tspec.operators if id(q.formula) in top}
        weak = [o for o in ops if (o["line"], o["column"]) in at and o["robustness"] < m - 1e-5]
        if not settings.safety and (rho_spec < 0 or (verdict is not None and not verdict.satisfied)):
            return replace(result, warnings=result.warnings + (
                f"safety is off (MilpSettings.safety=False, the authors' LP): robustness of the timed spec "
                f"{rho_spec:.4g} m",))
        if (verdict is not None and not verdict.satisfied) or rho_spec < 0 or weak:
            why = verdict.describe() if verdict is not None and not verdict.satisfied else (
                f"robustness {rho_spec:.4g} m of the whole timed spec" if rho_spec < 0 else
                ", ".join(f"{o['operator']} has robustness {o['robustness']:.4g} m < {m:g} m" for o in weak))
            raise SpecViolationError(f"internal error (please report): the tracked trajectory does not satisfy the timed "
                                     f"spec '{text}': {why}", result)
    return result
