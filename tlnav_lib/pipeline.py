"""The whole method as one call: LTL reference path, then the tracking MILP.

:func:`run` is what every front end calls (``tlnav plan``, the notebooks, ``tlnav reproduce``)::

    scenario -> transition system -> plan_reference (LTL) -> track (MILP) -> PipelineResult

A :class:`~tlnav_lib.transition_system.TransitionSystem` built once can be passed in again to
re-plan other specs on the same map without rebuilding it (the paper's remark that re-planning
on a known map is cheaper).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import TlnavError
from .scenario import OBSTACLE, Scenario
from .transition_system import TransitionSystem, build_transition_system

STAGES = ("full", "ltl")

#: What the ``rho`` numbers of :meth:`PipelineResult.to_json` mean.
RHO_DEFINITIONS = {
    "safety": "min_k d(p_k): smallest distance (m) from the tracked positions p_k (the reference "
              "path for stage 'ltl') to the walls of the NON-inflated map; the robustness of alw(d > 0)",
    "margin": "safety - rho_min (m): the robustness of the STL formula alw(d > rho_min); >= 0 means safe",
    "goal": "min over the goals, in the plan's order, of how deep (L-infinity, m) the path gets into each "
            "goal box (the last one at the final sample); > 0 means every goal is reached in order",
}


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
    goals : tuple of (str, Box, int)
        Goal regions with the reference index where the plan enters them.
    rho : dict
        ``safety``, ``margin``, ``goal`` in metres (see :data:`RHO_DEFINITIONS`).
    rho_min : float
        Required clearance (m).
    timings : dict
        Seconds: ``ltl_s`` (transition system build if done here + LTL stage), ``milp_s``, ``total_s``.
    warnings : tuple of str
    """

    scenario: str
    plan: object
    tracking: object | None
    reference: np.ndarray
    goals: tuple
    rho: dict
    rho_min: float
    timings: dict = field(default_factory=dict)
    warnings: tuple = ()

    def to_json(self) -> dict:
        """Plain JSON-serialisable dictionary (the ``tlnav plan --json`` output)."""
        plan, tr = self.plan, self.tracking
        traj = uni = milp = None
        if tr is not None:
            traj = {k: _list(getattr(tr, k)) for k in ("t", "x", "y", "vx", "vy", "ax", "ay")}
            u = tr.unicycle
            if u is not None:
                uni = {k: _list(getattr(u, k)) for k in ("t", "x", "y", "theta", "v", "omega")}
            milp = {"variables": int(tr.sizes.get("variables", 0)), "binaries": int(tr.sizes.get("binaries", 0)),
                    "constraints": int(tr.sizes.get("constraints", 0)), "status": str(tr.status),
                    "iterations": int(tr.iterations)}
        return {
            "scenario": self.scenario,
            "spec": plan.spec,
            "reference_path": _list(plan.path),
            "reference_cells": [list(map(int, c)) for c in plan.cells],
            "loop_start": plan.loop_start,
            "region_visits": [[n, int(i)] for n, i in plan.region_visits],
            "automaton_states": int(plan.automaton_states),
            "product_states_explored": int(plan.product_states_explored),
            "warnings": list(self.warnings),
            "trajectory": traj,
            "unicycle": uni,
            "rho": {k: _num(v) for k, v in self.rho.items()},
            "rho_min": self.rho_min,
            "rho_definitions": dict(RHO_DEFINITIONS),
            "J": None if tr is None else _num(tr.J),
            "timings": {k: _num(v) for k, v in self.timings.items()},
            "milp": milp,
        }


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _list(a):
    return np.asarray(a, dtype=float).tolist()


def milp_goals(scenario: Scenario, plan) -> tuple[np.ndarray, tuple, tuple]:
    """Reference waypoints and ``(name, Box, index)`` goals for the MILP from a reference plan.

    The goals are the plan's region visits (first entries, in order). The MILP requires the last
    goal to hold the end of the path: when a lasso plan ends elsewhere (its cycle runs on after the
    last first visit), the reference is cut at that visit and a warning says so.

    Returns
    -------
    reference : ndarray, shape (N, 2)
    goals : tuple of (str, Box, int)
    warnings : tuple of str
    """
    ref = np.asarray(plan.path, dtype=float)
    visits = [(n, i) for n, i in plan.region_visits if n in scenario.regions and n != OBSTACLE]
    notes = []
    if visits:
        name, last = visits[-1]
        if not scenario.regions[name].box.contains(ref[-1])[0]:
            ref = ref[: last + 1]
            notes.append(f"the reference path was cut after entering {name} (index {last}): the MILP "
                         "must end in the last goal, and the lasso's cycle runs on beyond it")
    goals = tuple((n, scenario.regions[n].box, int(i)) for n, i in visits)
    return ref, goals, tuple(notes)


def run(scenario: Scenario, *, stage: str = "full", ts: TransitionSystem | None = None,
        milp_settings=None, reference=None, spec: str | None = None) -> PipelineResult:
    """Plan with the LTL stage, then (``stage="full"``) track the path with the safe MILP.

    Parameters
    ----------
    scenario : Scenario
    stage : {"full", "ltl"}
        ``"ltl"`` stops after the reference path (no MILP).
    ts : TransitionSystem, optional
        A transition system of this scenario built earlier (reused, not timed again).
    milp_settings : MilpSettings, optional
        Options of :func:`tlnav_lib.milp.track`.
    reference : ReferencePlan, optional
        A reference plan computed earlier: skip the LTL stage.
    spec : str, optional
        LTL spec instead of ``scenario.spec``.

    Returns
    -------
    PipelineResult

    Raises
    ------
    SpecSyntaxError, UnknownPropositionError, NoPlanError
        From the LTL stage.
    InfeasibleError, SolverError
        From the MILP stage.
    """
    if stage not in STAGES:
        raise TlnavError(f"unknown pipeline stage {stage!r}; use one of {', '.join(STAGES)}")
    from .product import plan_reference

    t0 = time.perf_counter()
    if reference is None:
        if ts is None:
            ts = build_transition_system(scenario)
        plan = plan_reference(ts, spec if spec is not None else scenario.spec)
    else:
        plan = reference
    t_ltl = time.perf_counter() - t0
    ref, goals, notes = milp_goals(scenario, plan)
    rho_min = float(scenario.controller.rho_min)
    tracking = None
    t_milp = 0.0
    if stage == "full":
        from .milp import track  # cvxpy is imported only when the MILP runs

        t1 = time.perf_counter()
        tracking = track(scenario.grid_map, ref, goals=goals, start=scenario.start,
                         controller=scenario.controller, settings=milp_settings)
        t_milp = time.perf_counter() - t1
        notes += tuple(tracking.warnings)
        # the MILP already measured these on its samples, with the same definitions
        rho = {k: float(tracking.rho[k]) for k in ("safety", "margin", "goal")}
    else:
        from .stl import goal_robustness

        d = scenario.grid_map.signed_distance(ref)
        rho = {"safety": float(d.min()), "margin": float(d.min()) - rho_min,
               "goal": float(goal_robustness(ref, [b for _, b, _ in goals])) if goals else math.inf}
    timings = {"ltl_s": t_ltl, "milp_s": t_milp, "total_s": time.perf_counter() - t0}
    return PipelineResult(scenario=scenario.name, plan=plan, tracking=tracking, reference=ref, goals=goals,
                          rho=rho, rho_min=rho_min, timings=timings,
                          warnings=tuple(plan.warnings) + notes)
