"""Metrics of the paper's Table 1 for the four planners (RRT*, A*, LTL + MILP, LTL) on a scenario.

For each planner the path whose numbers are reported is:

* ``"LTL"``: the reference path of the symbolic planner itself (no tracking, no J);
* ``"LTL + MILP"``: the MILP's tracked trajectory of that reference;
* ``"A*"`` / ``"RRT*"``: the MILP's tracked trajectory of the baseline path resampled to one waypoint
  per time step ("MILP + A*", "MILP + RRT*"), as the authors reported them.

ρ is ``min_k d(p_k)``, the smallest distance (m) of the path's samples to the walls of the
**non-inflated** map: the ``safety`` of the :class:`~tlnav_lib.logic.stl.Robustness` that the MILP (or,
for ``"LTL"``, :func:`tlnav_lib.pipeline.run`) measured; T is planning + tracking time (s);
J the MILP cost ``q1 Σ‖u‖₁ + q2 Σ‖y − τ‖₁``. The heading changes are counted by
:func:`tlnav_lib.check.metrics.heading_changes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from .. import pipeline
from ..check.metrics import heading_changes
from ..io.paths import data_path
from ..planning.baselines import BaselinePath, RRTStarSettings, path_length, plan_astar, resample_path, rrt_star
from ..planning.transition_system import build_transition_system
from ..tracking.labels import Goal
from .bench_tasks import require_extra

if TYPE_CHECKING:
    from pathlib import Path

    import pandas as pd
    from numpy.typing import ArrayLike

    from ..logic.stl import Robustness
    from ..planning.transition_system import TransitionSystem
    from ..tracking.milp import MilpSettings, TrackingResult
    from ..world.scenario import Scenario

__all__ = ["PLANNERS", "PlannerRun", "track_baseline", "evaluate_planners", "table1"]

#: Row order of Table 1 (the paper's).
PLANNERS = ("RRT*", "A*", "LTL + MILP", "LTL")

@dataclass(frozen=True)
class PlannerRun:
    """One planner on one scenario, with the metrics of Table 1.

    Attributes
    ----------
    planner : str
        One of :data:`PLANNERS`.
    scenario : str
        Short scenario key (``"simple"``, ``"complex"``) or name.
    raw_path : ndarray, shape (M, 2)
        The planner's own path (metres): the figure's curve for A*, RRT* and LTL.
    path : ndarray, shape (N, 2)
        The path the metrics are measured on (tracked trajectory, or the LTL reference itself).
    distances : ndarray, shape (N,)
        ``d(p_k)`` distance (m) to the raw map's walls per sample (Figures 4 and 5).
    rho : float
        ``min(distances)`` in metres.
    rho_min : float
    planning_s, tracking_s, total_s : float
        Seconds (``tracking_s`` is 0 for ``"LTL"``).
    J : float
        MILP cost (NaN for ``"LTL"``).
    length : float
        Length of ``path`` in metres.
    heading_changes : int
        Number of heading changes of ``path`` (turns above
        :data:`~tlnav_lib.check.metrics.HEADING_TOL_DEG`, the function
        :func:`~tlnav_lib.check.metrics.heading_changes`); the paper's "smoothness" column. ``smoothness`` is kept as an
        alias.
    tracking : TrackingResult or None
    details : dict
        Extra numbers (planner iterations, ``sizes``: the MILP's
        :class:`~tlnav_lib.tracking.milp.TrackingSizes`...).
    """

    planner: str
    scenario: str
    raw_path: np.ndarray
    path: np.ndarray
    distances: np.ndarray
    rho: float
    rho_min: float
    planning_s: float
    tracking_s: float
    total_s: float
    J: float
    length: float
    heading_changes: int
    tracking: TrackingResult | None = None
    details: dict = field(default_factory=dict)

    @property
    def margin(self) -> float:
        """``rho - rho_min`` (m): robustness of ``alw(d > rho_min)``."""
        return self.rho - self.rho_min

    @property
    def smoothness(self) -> int:
        """The old name of :attr:`heading_changes` (a count of heading changes, not a smoothness)."""
        return self.heading_changes


def _run(planner: str, key: str, raw: ArrayLike, path: ArrayLike, rho: Robustness, planning_s: float,
         tracking: TrackingResult | None, details: dict) -> PlannerRun:
    """A PlannerRun of ``path`` with the robustness ``rho`` measured on it (no second measurement)."""
    tracking_s = float(tracking.timings.milp_s) if tracking is not None else 0.0
    return PlannerRun(
        planner=planner, scenario=key, raw_path=np.asarray(raw, float), path=np.asarray(path, float),
        distances=rho.distances, rho=rho.safety, rho_min=rho.rho_min, planning_s=float(planning_s),
        tracking_s=tracking_s, total_s=float(planning_s) + tracking_s,
        J=float(tracking.J) if tracking is not None else math.nan, length=path_length(path),
        heading_changes=heading_changes(path), tracking=tracking, details=details,
    )


def track_baseline(scenario: Scenario, base: BaselinePath, *, milp_settings: MilpSettings | None=None) -> tuple[np.ndarray, TrackingResult]:
    """Track a baseline path with the MILP ("MILP + A*", "MILP + RRT*").

    The path is resampled to one waypoint per time step with the LTL path's spacing (one cell
    per step) and the goals are required at the resampled goal points.

    Parameters
    ----------
    scenario : Scenario
        The scenario (maps, start, regions, controller settings).
    base : BaselinePath
        The A* or RRT* path with its goal indices.
    milp_settings : MilpSettings, optional
        Options of :func:`tlnav_lib.tracking.milp.track`.

    Returns
    -------
    reference : ndarray, shape (N, 2)
    tracking : TrackingResult
    """
    from ..tracking.milp import track  # cvxpy: only when a baseline is tracked

    ref, idx = resample_path(base.path, scenario.inflated_map.cell_size, base.goal_indices)
    goals = [Goal(n, scenario.regions[n].box, i) for n, i in zip(base.goals, idx)]
    tr = track(scenario.grid_map, ref, goals=goals, start=scenario.start, controller=scenario.controller,
               settings=milp_settings)
    return ref, tr


def evaluate_planners(scenario: Scenario, key: str | None = None, *, ts: TransitionSystem | None=None, milp_settings: MilpSettings | None=None,
                      rrt_settings: RRTStarSettings | None = None, progress: Callable[[str], None] | None=None) -> dict[str, PlannerRun]:
    """Run the four planners of Table 1 on ``scenario`` and measure them.

    Parameters
    ----------
    scenario : Scenario
    key : str, optional
        Label stored in the runs (default the scenario name).
    ts : TransitionSystem, optional
        Reuse a transition system built earlier.
    milp_settings : MilpSettings, optional
    rrt_settings : RRTStarSettings, optional
    progress : callable, optional
        Called with a short text before each step (e.g. a tqdm bar's ``set_postfix_str``).

    Returns
    -------
    dict planner -> PlannerRun, in :data:`PLANNERS` order.

    Raises
    ------
    MissingDependencyError
        ``ompl`` (the extra ``baselines``, for RRT*) is not installed.
    """
    require_extra("baselines", "the RRT* row of Table 1")  # before any work, not after three planners
    key = key or scenario.name
    note = progress or (lambda _text: None)
    note(f"{key}: LTL")
    # building the transition system is part of the LTL stage's time (NuSMV reads the model too)
    ts = ts if ts is not None else build_transition_system(scenario)
    ts_s = float(ts.build_s)
    ltl = pipeline.run(scenario, stage="ltl", ts=ts)
    plan = ltl.plan
    ltl_s = ltl.timings["ltl_s"] + ts_s
    note(f"{key}: LTL + MILP")
    full = pipeline.run(scenario, stage="full", reference=plan, milp_settings=milp_settings)
    tracking = full.tracking
    assert tracking is not None  # stage "full" always tracks
    order = [g.name for g in ltl.goals]
    runs = {
        "LTL": _run("LTL", key, ltl.reference, ltl.reference, ltl.rho, ltl_s, None,
                    {"cells": len(plan.cells), "product_states_explored": plan.product_states_explored}),
        "LTL + MILP": _run("LTL + MILP", key, ltl.reference, tracking.positions, tracking.rho,
                           ltl_s, tracking, {"sizes": tracking.sizes}),
    }
    note(f"{key}: A*")
    astar = plan_astar(scenario, order)
    _, tr = track_baseline(scenario, astar, milp_settings=milp_settings)
    runs["A*"] = _run("A*", key, astar.path, tr.positions, tr.rho, astar.planning_s, tr,
                      dict(astar.details, raw_length=astar.length, sizes=tr.sizes))
    note(f"{key}: RRT*")
    rrt = rrt_star(scenario, order, settings=rrt_settings)
    _, tr = track_baseline(scenario, rrt, milp_settings=milp_settings)
    runs["RRT*"] = _run("RRT*", key, rrt.path, tr.positions, tr.rho, rrt.planning_s, tr,
                        dict(rrt.details, raw_length=rrt.length, sizes=tr.sizes))
    return {p: runs[p] for p in PLANNERS}


def table1(runs: dict, paper_csv: str | Path | None=None) -> pd.DataFrame:
    """Table 1 as a pandas DataFrame: our numbers beside the paper's.

    Parameters
    ----------
    runs : dict
        ``{map_key: {planner: PlannerRun}}`` with map keys ``"simple"``, ``"complex"``.
    paper_csv : path, optional
        The paper's numbers (columns planner, map, rho, time_s, J); default ``data/paper_table1.csv``.

    Returns
    -------
    pandas.DataFrame
        Index (map, planner); columns ``rho`` (m), ``rho_paper``, ``T_plan_s``, ``T_track_s``,
        ``T_s`` (total), ``T_paper_s``, ``J``, ``J_paper``, ``length_m``, ``heading_changes``,
        ``margin`` (rho - rho_min).
    """
    import pandas as pd  # only for the table

    paper = pd.read_csv(paper_csv or data_path("paper_table1.csv"))
    ref = {(r.map, r.planner): r for r in paper.itertuples(index=False)}
    rows = []
    for key, by_planner in runs.items():
        for planner in PLANNERS:
            if planner not in by_planner:
                continue
            r = by_planner[planner]
            p = ref.get((key, planner))
            rows.append({
                "map": key, "planner": planner,
                "rho": r.rho, "rho_paper": getattr(p, "rho", math.nan),
                "T_plan_s": r.planning_s, "T_track_s": r.tracking_s, "T_s": r.total_s,
                "T_paper_s": getattr(p, "time_s", math.nan),
                "J": r.J, "J_paper": getattr(p, "J", math.nan),
                "length_m": r.length, "heading_changes": r.heading_changes, "margin": r.margin,
            })
    return pd.DataFrame(rows).set_index(["map", "planner"])
