"""Benchmark jobs: one (task, planner, settings) triple, and the one result row it gives.

:func:`make_jobs` pairs tasks with planners; :func:`run_job` runs one job and returns its row
(every error becomes a row); :func:`exact_clearance` re-measures ρ by brute force for every row.
Re-exported by :mod:`tlnav_lib.apps.bench`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..errors import InfeasibleError, TlnavError
from ..logic.stl import safety_robustness
from .bench_tasks import BenchError, Task, require_extra, task_scenario_doc

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..planning.baselines import RRTStarSettings
    from ..tracking.milp import MilpSettings, TrackingResult
    from ..tracking.stl_milp import StlMilpResult
    from ..world.maps import GridMap
    from ..world.scenario import Scenario

__all__ = ["PLANNERS", "MILP_PLANNERS", "RESULT_COLUMNS", "LEGACY_COLUMNS", "ARC_SAMPLES", "MAX_ROWS", "Job",
           "make_jobs", "check_row_count", "exact_clearance", "rrt_settings", "run_job"]

#: Planners a benchmark row can run. ``astar`` is A* alone (no tracking), for ``.scen`` problems;
#: ``stl-milp`` is the monolithic STL MILP (:mod:`tlnav_lib.tracking.stl_milp`), for small tasks only: its
#: horizon is the LTL reference's length and its J is the input part ``q1 Σ‖u‖₁`` only.
PLANNERS = ("ltl-milp", "astar-milp", "rrtstar-milp", "ltl", "stl-milp", "astar")
#: Planners whose motion is a MILP's ZOH trajectory (the others measure their own path).
MILP_PLANNERS = ("ltl-milp", "astar-milp", "rrtstar-milp", "stl-milp")

#: Columns of ``results.csv``, one row per (task, planner, setting).
RESULT_COLUMNS = (
    "map", "task_id", "planner", "setting", "kind", "goals", "success", "spec_satisfied", "error", "message",
    "rho_safety", "rho_margin", "rho_exact", "rho_min", "plan_s", "track_s", "total_s", "J", "path_length",
    "heading_changes", "horizon", "binaries", "mip_gap", "optimal_length", "inflate_radius", "dt", "q1", "q2",
    "worker",
)
#: Old names of result columns, read as the new ones (``results.csv`` files written before the rename).
LEGACY_COLUMNS = {"inflate": "inflate_radius"}

#: Most rows one ``tlnav bench`` or ``tlnav sweep`` run may have (``--max-rows``; a larger grid is
#: refused with its size before any work): every row is a plan of seconds, and every pending row a
#: Dask future. The committed runs have at most 800 rows; split a larger run, it resumes anyway.
MAX_ROWS = 10_000

#: Samples per ZOH arc (per MILP step) in :func:`exact_clearance`.
ARC_SAMPLES = 8


# ---------------------------------------------------------------------------------- jobs
@dataclass(frozen=True)
class Job:
    """One row to compute: a task, a planner and (for sweeps) controller overrides.

    Attributes
    ----------
    task : Task
    planner : str
        One of :data:`~tlnav_lib.apps.bench_jobs.PLANNERS`.
    setting : tuple of (str, float)
        Controller overrides (``rho_min``, ``q1``, ``q2``, ``dt``...); empty for a benchmark.
    time_limit_s : float or None
        Per-task limit: a row taking longer is recorded ``timeout``; also the HiGHS limit per solve
        unless ``milp_time_limit_s`` is given.
    milp_time_limit_s : float or None
        HiGHS limit per MILP solve, seconds (default ``time_limit_s``). Below ``time_limit_s`` a solve
        that reaches it returns HiGHS's incumbent (safe, spec-checked, ``mip_gap`` in the row) in time.
    """

    task: Task
    planner: str
    setting: tuple = ()
    time_limit_s: float | None = None
    milp_time_limit_s: float | None = None

    @property
    def setting_id(self) -> str:
        """``rho_min=0.5,q1=7`` (empty for no overrides)."""
        return ",".join(f"{k}={v:g}" for k, v in self.setting)

    @property
    def key(self) -> tuple:
        """``(task_id, planner, setting_id)``: what identifies a row in ``results.csv``."""
        return (self.task.task_id, self.planner, self.setting_id)


def check_row_count(rows: int, max_rows: int | None = MAX_ROWS, what: str = "the run") -> None:
    """Refuse a run of more than ``max_rows`` rows (None: no limit), naming its size.

    Parameters
    ----------
    rows : int
        Rows the run would have.
    max_rows : int, optional
        The limit (default :data:`~tlnav_lib.apps.bench_jobs.MAX_ROWS`).
    what : str
        What the rows are, for the message (``"the sweep: 1001 x 1001 values x 1 planner"``).

    Examples
    --------
    >>> check_row_count(10, 100)
    >>> check_row_count(1000, 100)
    Traceback (most recent call last):
    ...
    tlnav_lib.apps.bench_tasks.BenchError: the run would have 1,000 rows, more than the limit of 100 ...
    """
    if max_rows is not None and rows > max_rows:
        raise BenchError(f"{what} would have {rows:,} rows, more than the limit of {max_rows:,} rows "
                         "(--max-rows): make it smaller, or split it into runs")


def make_jobs(tasks: Iterable[Task], planners: Sequence[str], time_limit_s: float | None = None,
              milp_time_limit_s: float | None = None) -> list[Job]:
    """Every (task, planner) job; patrol tasks get the ``ltl`` planner only (their MILP is not flown).

    Parameters
    ----------
    tasks : iterable of Task
        The tasks.
    planners : sequence of str
        Planner names from :data:`~tlnav_lib.apps.bench_jobs.PLANNERS`.
    time_limit_s : float, optional
        Per-task time limit, seconds (default: the planners' own).
    milp_time_limit_s : float, optional
        HiGHS limit per MILP solve, seconds (default ``time_limit_s``; see :class:`Job`).
    """
    planners = _check_planners(planners)
    jobs = []
    for t in tasks:
        for p in planners:
            if t.kind == "patrol" and p != "ltl":
                continue
            jobs.append(Job(t, p, (), time_limit_s, milp_time_limit_s))
    return jobs


def _check_planners(planners: Sequence[str]) -> tuple:
    """The planner names, checked: known, and their optional dependency installed (RRT*: ompl)."""
    planners = tuple(p.strip() for p in planners if p.strip())
    if not planners:
        raise BenchError(f"no planner given; use some of {', '.join(PLANNERS)}")
    for p in planners:
        if p not in PLANNERS:
            raise BenchError(f"unknown planner {p!r}; use some of {', '.join(PLANNERS)}")
    if "rrtstar-milp" in planners:
        others = ",".join(p for p in planners if p != "rrtstar-milp")
        require_extra("baselines", "the planner rrtstar-milp (RRT*)",
                      f"run without it: --planners {others}" if others else None)
    return planners


# ---------------------------------------------------------------------------------- one row
def exact_clearance(grid_map: GridMap, points: ArrayLike) -> float:
    """Smallest Euclidean distance (m) from ``points`` (N, 2) to the wall squares and the map's edge.

    Brute force over the wall cells near each point (a k-d tree of wall-cell centres only narrows
    the candidates; the distance itself is the exact point-to-square distance). A point inside a
    wall or off the map counts as 0. Independent of :meth:`~tlnav_lib.world.maps.GridMap.signed_distance`.

    Parameters
    ----------
    grid_map : GridMap
        The raw map.
    points : array_like, shape (N, 2)
        Positions in metres.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(p):
        return math.inf
    s = float(grid_map.cell_size)
    w, h = grid_map.nx * s, grid_map.ny * s
    edge = np.minimum.reduce([p[:, 0], w - p[:, 0], p[:, 1], h - p[:, 1]])
    edge = np.maximum(edge, 0.0)
    walls = np.argwhere(grid_map.occupied)
    if not len(walls):
        return float(edge.min())
    tree = cKDTree((walls + 0.5) * s)
    d0, _ = tree.query(p)
    best = edge.copy()
    cand = tree.query_ball_point(p, d0 + s * math.sqrt(0.5) + 1e-9)
    for k, idx in enumerate(cand):
        lo = walls[idx] * s
        dx = np.maximum.reduce([lo[:, 0] - p[k, 0], np.zeros(len(idx)), p[k, 0] - (lo[:, 0] + s)])
        dy = np.maximum.reduce([lo[:, 1] - p[k, 1], np.zeros(len(idx)), p[k, 1] - (lo[:, 1] + s)])
        best[k] = min(best[k], float(np.hypot(dx, dy).min()))
    return float(best.min())


def _arc_points(tracking, dt: float, samples: int = ARC_SAMPLES) -> np.ndarray:
    """Points of the exact ZOH arcs ``p_k + v_k s + a_k s^2 / 2``, ``samples`` per step, ends included."""
    x, y, vx, vy = (np.asarray(getattr(tracking, k), float) for k in ("x", "y", "vx", "vy"))
    ax, ay = np.asarray(tracking.ax, float), np.asarray(tracking.ay, float)
    n = len(ax)
    if n == 0:
        return np.stack([x, y], axis=1)
    s = (np.arange(samples) / samples * dt)[None, :]
    px = x[:n, None] + vx[:n, None] * s + 0.5 * ax[:, None] * s ** 2
    py = y[:n, None] + vy[:n, None] * s + 0.5 * ay[:, None] * s ** 2
    pts = np.stack([px.ravel(), py.ravel()], axis=1)
    return np.vstack([pts, [[x[-1], y[-1]]]])


def _polyline_points(path, spacing: float = 0.05) -> np.ndarray:
    p = np.asarray(path, float).reshape(-1, 2)
    if len(p) < 2:
        return p
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        m = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
        out.append(a + (b - a) * (np.arange(1, m + 1) / m)[:, None])
    return np.vstack(out)


def _empty_row(job: Job) -> dict:
    t = job.task
    c = dict(t.controller)
    c.update(dict(job.setting))
    row: dict[str, Any] = {k: None for k in RESULT_COLUMNS}
    row.update(map=t.map_name, task_id=t.task_id, planner=job.planner, setting=job.setting_id, kind=t.kind,
               goals=len(t.regions), success=False, rho_min=c.get("rho_min"), inflate_radius=t.inflate_radius, dt=c.get("dt"),
               q1=c.get("q1"), q2=c.get("q2"), optimal_length=t.optimal_length, error="", message="")
    return row


def rrt_settings(time_limit_s: float | None, legs: int) -> RRTStarSettings:
    """RRT*'s settings in a benchmark row: the row's time limit shared among its legs.

    RRT*'s own cap (10 s per leg without a solution) was made for the paper's 30 m maps. With a
    0.5 m range a leg across a 256 m map can need more, and a wall-clock cap makes such a row fail
    or not depending on the machine's load. So a leg may run until ``time_limit_s / legs``
    (the row is a ``timeout`` past ``time_limit_s`` anyway); without a limit the default applies.

    Parameters
    ----------
    time_limit_s : float or None
        The row's time limit, seconds.
    legs : int
        Goals visited (one RRT* leg each).
    """
    from ..planning.baselines import RRTStarSettings

    base = RRTStarSettings()
    if not time_limit_s:
        return base
    return replace(base, max_time_s=max(base.max_time_s, float(time_limit_s) / max(1, int(legs))))


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def run_job(job: Job, grid_map: GridMap | None=None) -> dict:
    """Run one job and return its result row (a dict with the keys of :data:`~tlnav_lib.apps.bench_jobs.RESULT_COLUMNS`).

    Never raises for a failed plan: the row has ``success = False``, ``error`` = the exception's
    type name (``InfeasibleError``, ``NoPlanError``, ``SpecViolationError``, ``TimeLimitError``,
    or ``timeout`` when the row took longer than ``job.time_limit_s``, ``Unsafe`` when the exact
    clearance check finds a point closer than ``rho_min``) and ``message`` its text.

    Parameters
    ----------
    job : Job
    grid_map : GridMap, optional
        The task's raw map, already loaded (else read from ``job.task.map_path``).
    """
    row = _empty_row(job)
    row["worker"] = _worker_name()
    t0 = time.perf_counter()
    try:
        _run_into(row, job, grid_map)
    except TlnavError as e:
        row["error"], row["message"] = type(e).__name__, " ".join(str(e).split())
    except Exception as e:  # noqa: BLE001 - a benchmark records every failure as a row
        row["error"], row["message"] = type(e).__name__, " ".join(f"unexpected: {e}".split())
    if row["total_s"] is None:
        row["total_s"] = time.perf_counter() - t0
    if job.time_limit_s is not None and row["total_s"] > job.time_limit_s and not row["error"]:
        row["success"] = False
        row["error"], row["message"] = "timeout", f"took {row['total_s']:.1f} s > time limit {job.time_limit_s:g} s"
    if row["error"] in ("TimeLimitError",):
        row["error"] = "timeout"
    return row


def _run_into(row: dict, job: Job, grid_map) -> None:
    """Fill ``row`` for ``job``: build the scenario, run the planner, measure the path."""
    scenario = _job_scenario(job, grid_map)
    settings = _job_milp_settings(job)
    tracking: TrackingResult | StlMilpResult | None
    if job.planner in ("ltl", "ltl-milp"):
        path, tracking = _run_ltl(row, job, scenario, settings)
    elif job.planner == "stl-milp":
        path, tracking = _run_stl_milp(row, job, scenario)
    else:
        path, tracking = _run_baseline(row, job, scenario, settings)
    _measure(row, job, scenario, path, tracking)


def _job_scenario(job: Job, grid_map) -> Scenario:
    """The job's validated scenario (the task's, with the job's controller overrides)."""
    from ..io.scenario_toml import scenario_from_dict
    from ..world.maps import load_movingai_map

    task = job.task
    doc = task_scenario_doc(task)
    doc.setdefault("controller", {}).update(dict(job.setting))
    if task.scenario_file is not None:  # its own map file (an image, a text grid)
        return scenario_from_dict(doc, base_dir=Path(task.scenario_file).parent, source=task.scenario_file)
    gm = grid_map if grid_map is not None else load_movingai_map(task.map_path, task.cell_size)
    return scenario_from_dict(doc, source=f"task {task.task_id}", grid_map=gm)


def _job_milp_settings(job: Job) -> MilpSettings | None:
    """HiGHS's time limit per solve for a MILP planner (None: the defaults)."""
    highs_limit = job.milp_time_limit_s or job.time_limit_s
    if highs_limit and job.planner in MILP_PLANNERS:
        from ..tracking.milp import MilpSettings  # cvxpy is imported only for the MILP planners

        return MilpSettings(time_limit_s=float(highs_limit))
    return None


def _run_ltl(row: dict, job: Job, scenario: Scenario, settings: MilpSettings | None) -> tuple[Any, TrackingResult | None]:
    """``ltl`` / ``ltl-milp``: the pipeline (reference path, and the MILP for ``ltl-milp``)."""
    from .. import pipeline
    from ..planning.transition_system import build_transition_system

    ts = build_transition_system(scenario)
    res = pipeline.run(scenario, stage="full" if job.planner == "ltl-milp" else "ltl", ts=ts, milp_settings=settings)
    row["plan_s"] = float(res.timings["ltl_s"]) + float(ts.build_s)
    row["track_s"] = float(res.timings.get("milp_s", 0.0))
    row["spec_satisfied"] = res.spec_satisfied
    path = res.tracking.positions if res.tracking is not None else res.reference
    row["rho_safety"], row["rho_margin"] = float(res.rho.safety), float(res.rho.margin)
    if res.tracking is not None:
        row["horizon"], row["binaries"] = int(res.tracking.sizes.horizon), int(res.tracking.sizes.binaries)
    return path, res.tracking


def _run_stl_milp(row: dict, job: Job, scenario: Scenario) -> tuple[Any, StlMilpResult]:
    """``stl-milp``: the monolithic STL MILP over the LTL reference's horizon."""
    from .. import pipeline
    from ..planning.product import plan_reference
    from ..planning.transition_system import build_transition_system
    from ..tracking.stl_milp import StlMilpSettings, synthesize_scenario

    plan = plan_reference(build_transition_system(scenario), scenario.spec)
    t0 = time.perf_counter()
    mono = synthesize_scenario(scenario, StlMilpSettings(
        horizon=max(1, len(plan.path)), time_limit_s=float(job.time_limit_s or 60.0)))
    row["plan_s"], row["track_s"] = 0.0, float(mono.timings.get("total_s", time.perf_counter() - t0))
    if mono.status in ("infeasible", "no_solution"):
        raise InfeasibleError(f"the monolithic STL MILP reports {mono.status} "
                              f"(horizon {len(plan.path)} steps; {'; '.join(mono.warnings)})".replace("; )", ")"))
    path = np.stack([mono.x, mono.y], axis=1)
    v = pipeline.verify_result(scenario, scenario.spec, path, mono, None)
    row["spec_satisfied"] = bool(v.satisfied)
    row["rho_safety"], row["rho_margin"] = float(mono.rho["safety"]), float(mono.rho["margin"])
    row["horizon"], row["binaries"] = int(mono.sizes.get("horizon", len(mono.ax))), int(mono.sizes.get("binaries", 0))
    return path, mono


def _baseline_order(job: Job, scenario: Scenario) -> list[str]:
    """The goals in the order a baseline visits them."""
    task = job.task
    if job.planner == "astar" or task.kind == "ordered" or len(task.regions) == 1:
        return [n for n, _ in task.regions]
    # any order: the baselines visit the goals in the LTL plan's order (as in Table 1)
    from ..planning.product import plan_reference
    from ..planning.transition_system import build_transition_system

    plan = plan_reference(build_transition_system(scenario), scenario.spec)
    return [n for n, _ in plan.region_visits]


def _run_baseline(row: dict, job: Job, scenario: Scenario,
                  settings: MilpSettings | None) -> tuple[Any, TrackingResult | None]:
    """``astar`` (A* alone), ``astar-milp``, ``rrtstar-milp``: the baseline path, then the MILP tracking it."""
    from .. import pipeline
    from ..planning.baselines import plan_astar, rrt_star
    from .evaluate import track_baseline

    planner = job.planner
    order = _baseline_order(job, scenario)
    if planner in ("astar", "astar-milp"):
        base = plan_astar(scenario, order)
    else:
        base = rrt_star(scenario, order, settings=rrt_settings(job.time_limit_s, len(order)))
    row["plan_s"] = float(base.planning_s)
    if planner == "astar":
        row["track_s"] = 0.0
        sr = safety_robustness(scenario.grid_map, base.path, float(scenario.controller.rho_min))
        row["rho_safety"], row["rho_margin"] = float(sr.rho_safety), float(sr.margin)
        return base.path, None
    ref, tr = track_baseline(scenario, base, milp_settings=settings)
    row["track_s"] = float(tr.timings.milp_s)
    row["horizon"], row["binaries"] = int(tr.sizes.horizon), int(tr.sizes.binaries)
    v = pipeline.verify_result(scenario, scenario.spec, ref, tr, None)
    row["spec_satisfied"] = bool(v.satisfied)
    if not v.satisfied:
        row["message"] = " ".join(f"spec not satisfied: {v.describe()}".split())
    row["rho_safety"], row["rho_margin"] = float(tr.rho.safety), float(tr.rho.margin)
    return tr.positions, tr


def _measure(row: dict, job: Job, scenario: Scenario, path: Any,
             tracking: TrackingResult | StlMilpResult | None) -> None:
    """Time, length, heading changes, J, the exact clearance and the row's verdict."""
    from ..check.metrics import heading_changes
    from ..planning.baselines import path_length

    rho_min = float(scenario.controller.rho_min)
    dt = float(scenario.controller.dt)
    row["total_s"] = row["plan_s"] + row["track_s"]  # planning + tracking, as T in Table 1
    row["path_length"] = float(path_length(path))
    row["heading_changes"] = int(heading_changes(path))
    if tracking is not None:
        row["J"] = float(tracking.J)
        row["rho_exact"] = exact_clearance(scenario.grid_map, _arc_points(tracking, dt))
        bound = getattr(tracking, "mip_bound", None)
        if bound is not None and float(tracking.J) > 0:
            row["mip_gap"] = max(0.0, (float(tracking.J) - float(bound)) / float(tracking.J))
    elif job.planner == "ltl":
        row["horizon"] = int(len(path))
        row["rho_exact"] = exact_clearance(scenario.grid_map, _polyline_points(path))
    else:  # A* alone (.scen problems): its cells are free by construction; ρ from rho_safety only
        row["horizon"] = int(len(path))
    required = rho_min if tracking is not None else float(job.task.inflate_radius)
    if row["rho_exact"] is None:
        pass
    elif row["spec_satisfied"] is False:
        row["error"] = "SpecNotSatisfied"
    elif row["rho_exact"] < required - 1e-6:
        row["error"] = "Unsafe"
        row["message"] = (f"the exact clearance check finds a point {row['rho_exact']:.3f} m from a wall "
                          f"(< {required:g} m)")
    row["success"] = not row["error"]
