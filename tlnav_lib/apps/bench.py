"""Benchmarks on real maps and parameter sweeps, run on Dask (``tlnav bench``, ``tlnav sweep``).

The pieces, in the order a run uses them:

* **Tasks** (:class:`Task`): plain data, a start, ``k`` goal boxes and a spec on one map file.
  :func:`generate_tasks` draws them seeded from any map (all in the start's connected component of
  the inflated map); :func:`scen_tasks` reads the single-goal problems of a MovingAI ``.scen`` file.
  :func:`write_task_files` saves each as ``DIR/tasks/TASK_ID.toml`` (the map referenced by a
  relative path), so any row can be re-run alone with ``tlnav plan``.
* **Jobs** (:class:`Job`): one (task, planner, settings) triple; :func:`run_job` runs it and
  returns one result row (a dict of :data:`RESULT_COLUMNS`). Every error becomes a row: the error
  type and its message.
* **The runner** (:func:`run_jobs`): submits the jobs to a Dask ``distributed`` cluster
  (:func:`open_client`: a ``LocalCluster`` with one single-threaded worker process per core, or an
  existing scheduler) and appends each row to ``DIR/results.csv`` as soon as it arrives, so an
  interrupted run resumes where it stopped (:func:`done_keys`). A worker that dies mid-task is
  replaced and its task retried by Dask; a task that keeps killing workers is recorded as a
  ``KilledWorker`` row.
* **Summary and plots**: :func:`summarize` (per map x planner, or per setting for sweeps),
  :func:`plot_bench`, :func:`plot_sweep`.

ρ is re-measured for every row by :func:`exact_clearance`, a brute-force distance from densely
sampled points of the flown ZOH arcs to the wall squares and the map's edge, which uses neither
the MILP's numbers nor :meth:`~tlnav_lib.world.maps.GridMap.signed_distance`.

The library never prints; ``progress`` callbacks let the command line show a bar.
"""

from __future__ import annotations

import csv
import itertools
import logging
import math
import os
import re
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, InfeasibleError, TlnavError
from ..logic.stl import safety_robustness

if TYPE_CHECKING:
    import pandas as pd
    from numpy.typing import ArrayLike
    from ..planning.baselines import RRTStarSettings
    from ..world.maps import GridMap
    from ..tracking.milp import TrackingResult
    from ..tracking.stl_milp import StlMilpResult

__all__ = [
    "PLANNERS", "SPEC_KINDS", "RESULT_COLUMNS", "SUMMARY_COLUMNS", "Task", "Job", "BenchError",
    "generate_tasks", "scen_tasks", "read_scen", "task_scenario_doc", "task_to_toml", "write_task_files",
    "make_jobs", "sweep_jobs", "parse_grid", "run_job", "exact_clearance", "open_client", "run_jobs",
    "done_keys", "read_results", "results_frame", "task_from_scenario_file", "summarize", "write_summary",
    "plot_bench", "plot_sweep", "RunReport", "MILP_PLANNERS", "rrt_settings", "LEGACY_COLUMNS",
]

#: Planners a benchmark row can run. ``astar`` is A* alone (no tracking), for ``.scen`` problems;
#: ``stl-milp`` is the monolithic STL MILP (:mod:`tlnav_lib.tracking.stl_milp`), for small tasks only: its
#: horizon is the LTL reference's length and its J is the input part ``q1 Σ‖u‖₁`` only.
PLANNERS = ("ltl-milp", "astar-milp", "rrtstar-milp", "ltl", "stl-milp", "astar")
#: Planners whose motion is a MILP's ZOH trajectory (the others measure their own path).
MILP_PLANNERS = ("ltl-milp", "astar-milp", "rrtstar-milp", "stl-milp")
#: Spec kinds of generated tasks: any order ``F g1 & ... & F gk``, ordered ``F(g1 & F(g2 & ...))``,
#: patrol ``G F g1 & ... & G F gk`` (the LTL stage only: a lasso).
SPEC_KINDS = ("any", "ordered", "patrol")

#: Columns of ``results.csv``, one row per (task, planner, setting).
RESULT_COLUMNS = (
    "map", "task_id", "planner", "setting", "kind", "goals", "success", "spec_satisfied", "error", "message",
    "rho_safety", "rho_margin", "rho_exact", "rho_min", "plan_s", "track_s", "total_s", "J", "path_length",
    "heading_changes", "horizon", "binaries", "mip_gap", "optimal_length", "inflate_radius", "dt", "q1", "q2",
    "worker",
)
#: Old names of result columns, read as the new ones (``results.csv`` files written before the rename).
LEGACY_COLUMNS = {"inflate": "inflate_radius"}
#: Columns of ``summary.csv``.
SUMMARY_COLUMNS = ("map", "planner", "setting", "tasks", "successes", "success_rate", "time_median_s",
                   "time_q25_s", "time_q75_s", "time_iqr_s", "rho_min_m", "rho_median_m", "J_median",
                   "errors")

#: Samples per ZOH arc (per MILP step) in :func:`exact_clearance`.
ARC_SAMPLES = 8


class BenchError(ConfigError):
    """A benchmark or sweep was asked for with bad arguments (the message names which)."""


# ---------------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    """One planning task on a map file: plain data, picklable, written as a scenario TOML.

    Attributes
    ----------
    task_id : str
        Unique name (``MAP-sSEED-INDEX`` for generated tasks, ``MAP-scen-INDEX`` for ``.scen`` rows).
    map_path : str
        Path of the MovingAI ``.map`` file (absolute).
    start : (float, float)
        Start position, metres.
    regions : tuple of (str, (x_min, x_max, y_min, y_max))
        Goal boxes in metres, in the order ``g1..gk``.
    spec : str
        LTL spec.
    kind : str
        One of :data:`SPEC_KINDS`.
    inflate_radius : float
        Wall inflation for the symbolic planner (the scenario's ``[map] inflate``), metres.
    controller : tuple of (str, float)
        ``[controller]`` settings of the scenario (``rho_min``, ``q1``...).
    cell_size : float
        Metres per cell.
    optimal_length : float or None
        The ``.scen`` file's optimal 8-connected length (cells), when the task comes from one.
    scenario_file : str or None
        A scenario TOML file (absolute) whose ``[map]`` is not a MovingAI file (an image or a text
        grid, as the paper's maps): the task is that file, ``map_path`` is its map file, and the
        other fields are read from it. None for generated and ``.scen`` tasks.
    """

    task_id: str
    map_path: str
    start: tuple
    regions: tuple
    spec: str
    kind: str = "any"
    inflate_radius: float = 1.0
    controller: tuple = ()
    cell_size: float = 1.0
    optimal_length: float | None = None
    scenario_file: str | None = None

    @property
    def map_name(self) -> str:
        """The map file's stem (``den520d``)."""
        return Path(self.map_path).stem


def _spec(kind: str, names: Sequence[str]) -> str:
    if kind == "any":
        body = " & ".join(f"F {n}" for n in names)
    elif kind == "ordered":
        body = f"F {names[-1]}"
        for n in reversed(names[:-1]):
            body = f"F({n} & {body})"
    elif kind == "patrol":
        body = " & ".join(f"G F {n}" for n in names)
    else:
        raise BenchError(f"unknown spec kind {kind!r}; use one of {', '.join(SPEC_KINDS)}")
    return f"{body} & G !obstacle"


def _controller_items(rho_min: float, controller: dict | None) -> tuple:
    c = {"dt": 1.0, "u_max": 1.0, "rho_min": float(rho_min), "q1": 7.0, "q2": 0.4, "v_max": 2.0}
    c.update({k: float(v) for k, v in (controller or {}).items()})
    return tuple(sorted(c.items()))


def generate_tasks(map_path: str | Path, n: int, *, goals: int = 3, seed: int = 0, kind: str = "any",
                   region_size: float = 4.0, min_spacing: float = 40.0, inflate_radius: float = 1.0,
                   rho_min: float = 0.5, controller: dict | None = None, cell_size: float = 1.0,
                   max_distance: float | None = None) -> list[Task]:
    """``n`` seeded random tasks on a MovingAI map: a start and ``goals`` goal boxes.

    Task ``i`` depends only on ``(seed, i)`` and the map, so a larger ``n`` extends a run with the
    same first tasks. The start is a free cell of the map inflated by ``inflate_radius``; each goal is a
    ``region_size`` x ``region_size`` metre box aligned to the cells whose cells are all free on
    the inflated map and in the start's 4-connected component (the transition system's moves), so
    every task has a plan. Goal centres are at least ``min_spacing`` metres from each other and from
    the start (relaxed by halves, down to ``2 * region_size``, on maps too small for it).

    Parameters
    ----------
    map_path : path
        MovingAI ``.map`` file.
    n : int
        Number of tasks.
    goals : int
        Goal boxes per task (``k``).
    seed : int
    kind : {"any", "ordered", "patrol"}
        The spec (see :data:`SPEC_KINDS`).
    region_size : float
        Side of each goal box, metres.
    min_spacing : float
        Smallest distance between goal centres (and from the start), metres.
    inflate_radius : float
        Wall inflation of the symbolic planner, metres.
    rho_min : float
        Required clearance of the MILP, metres.
    controller : dict, optional
        Other ``[controller]`` settings (``dt``, ``q1``, ``q2``, ``u_max``, ``v_max``).
    cell_size : float
        Metres per cell.
    max_distance : float, optional
        Goal centres at most this far from the start (straight line, metres): short tasks.

    Returns
    -------
    list of Task

    Raises
    ------
    BenchError
        Bad arguments, or a map with no room for such tasks (the message says which).
    """
    from scipy import ndimage

    from ..world.maps import load_movingai_map

    if kind not in SPEC_KINDS:
        raise BenchError(f"unknown spec kind {kind!r}; use one of {', '.join(SPEC_KINDS)}")
    if int(n) < 0 or int(goals) < 1:
        raise BenchError(f"need tasks >= 0 and goals >= 1, got tasks={n}, goals={goals}")
    if region_size <= 0 or min_spacing < 0 or inflate_radius < 0 or rho_min < 0:
        raise BenchError("region size must be positive; spacing, inflation and rho_min must not be negative")
    path = Path(map_path).resolve()
    gm = load_movingai_map(path, cell_size)
    inf = gm.inflate(float(inflate_radius))
    free = ~inf.occupied
    labels, _ = ndimage.label(free)  # 4-connected, as the transition system
    side = max(1, int(round(region_size / cell_size)))
    # boxes of side x side cells (lower-left cell (i, j)) whose cells are all free: integral image
    csum = np.zeros((gm.nx + 1, gm.ny + 1))
    csum[1:, 1:] = free.cumsum(0).cumsum(1)
    win = csum[side:, side:] - csum[:-side, side:] - csum[side:, :-side] + csum[:-side, :-side]
    corners = np.argwhere(win > side * side - 0.5)
    names = [f"g{k + 1}" for k in range(int(goals))]
    spec = _spec(kind, names)
    ctrl = _controller_items(rho_min, controller)
    tasks = []
    free_cells = np.argwhere(free)
    if len(free_cells) == 0:
        raise BenchError(f"{path.name}: no free cell after inflating the walls by {inflate_radius:g} m")
    for idx in range(int(n)):
        rng = np.random.default_rng([int(seed), idx])
        for _attempt in range(200):
            si, sj = free_cells[rng.integers(len(free_cells))]
            comp = labels[si, sj]
            # corners whose whole box lies in the start's component
            c = corners[labels[corners[:, 0], corners[:, 1]] == comp]
            if len(c):
                c = c[_box_in_component(labels, c, side, comp)]
            if len(c) < goals:
                continue
            centres = (c + side / 2.0) * cell_size
            start = ((si + 0.5) * cell_size, (sj + 0.5) * cell_size)
            if max_distance is not None:
                near = np.hypot(*(centres - np.asarray(start)).T) <= max_distance
                c, centres = c[near], centres[near]
            picked = _pick_spaced(rng, centres, start, int(goals), float(min_spacing), 2.0 * region_size)
            if picked is None:
                continue
            regions = tuple(
                (names[k], (float(c[p, 0] * cell_size), float((c[p, 0] + side) * cell_size),
                            float(c[p, 1] * cell_size), float((c[p, 1] + side) * cell_size)))
                for k, p in enumerate(picked))
            tasks.append(Task(f"{path.stem}-s{seed}-{idx:04d}", str(path), (float(start[0]), float(start[1])),
                              regions, spec, kind, float(inflate_radius), ctrl, float(cell_size)))
            break
        else:
            raise BenchError(f"{path.name}: found no start with {goals} free {region_size:g} m goal boxes in its "
                             f"component after 200 draws (task {idx}); use fewer or smaller goals")
    return tasks


def _box_in_component(labels: np.ndarray, corners: np.ndarray, side: int, comp: int) -> np.ndarray:
    ok = np.ones(len(corners), bool)
    for di in range(side):
        for dj in range(side):
            ok &= labels[corners[:, 0] + di, corners[:, 1] + dj] == comp
    return ok


def _pick_spaced(rng, centres: np.ndarray, start, k: int, spacing: float, floor: float):
    """Indices of ``k`` centres pairwise (and from ``start``) at least ``spacing`` apart, drawn one
    by one uniformly among those still allowed (``spacing`` halved down to ``floor`` when
    impossible), or None."""
    while True:
        for _ in range(10):
            allowed = np.hypot(*(centres - np.asarray(start, float)).T) >= spacing
            chosen: list[int] = []
            while len(chosen) < k and allowed.any():
                p = int(rng.choice(np.flatnonzero(allowed)))
                chosen.append(p)
                allowed &= np.hypot(*(centres - centres[p]).T) >= spacing
            if len(chosen) == k:
                return chosen
        if spacing <= floor:
            return None
        spacing = max(floor, spacing / 2)


def read_scen(path: str | Path) -> list[dict]:
    """Rows of a MovingAI ``.scen`` file (version 1): ``bucket, map, width, height, start_x, start_y,
    goal_x, goal_y, optimal_length``; coordinates 0-based, y from the top row.

    Parameters
    ----------
    path : str or Path
        The ``.scen`` file.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise BenchError(f"{path}: cannot read the scenario file ({e.strerror or e})") from None
    if not lines or not lines[0].strip().lower().startswith("version"):
        raise BenchError(f"{path}: line 1: expected 'version 1', got {lines[0] if lines else 'an empty file'!r}")
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        if len(parts) != 9:
            raise BenchError(f"{path}: line {k}: expected 9 tab-separated fields, got {len(parts)}")
        try:
            rows.append({"bucket": int(parts[0]), "map": parts[1], "width": int(parts[2]), "height": int(parts[3]),
                         "start_x": int(parts[4]), "start_y": int(parts[5]), "goal_x": int(parts[6]),
                         "goal_y": int(parts[7]), "optimal_length": float(parts[8])})
        except ValueError:
            raise BenchError(f"{path}: line {k}: not a number in {line!r}") from None
    return rows


def scen_tasks(scen_path: str | Path, *, limit: int | None = None, map_path: str | Path | None=None, inflate_radius: float = 0.0,
               rho_min: float = 0.5, controller: dict | None = None) -> list[Task]:
    """Single-goal tasks from a MovingAI ``.scen`` file (the goal is its one cell, ``F g1``).

    Parameters
    ----------
    scen_path : path
    limit : int, optional
        Only the first ``limit`` problems.
    map_path : path, optional
        The map file; default the ``.scen`` row's map name beside the ``.scen`` file.
    inflate_radius : float
        Wall inflation (default 0: the ``.scen`` optimal lengths are on the raw map).
    rho_min : float
    controller : dict, optional

    Returns
    -------
    list of Task
        ``optimal_length`` holds the file's optimal length (cells).
    """
    scen_path = Path(scen_path).resolve()
    rows = read_scen(scen_path)[: None if limit is None else int(limit)]
    ctrl = _controller_items(rho_min, controller)
    tasks = []
    for k, r in enumerate(rows):
        mp = Path(map_path).resolve() if map_path is not None else scen_path.parent / r["map"]
        if not mp.is_file():
            raise BenchError(f"{scen_path}: the map {r['map']} of line {k + 2} is not at {mp}")
        h = r["height"]
        si, sj = r["start_x"], h - 1 - r["start_y"]
        gi, gj = r["goal_x"], h - 1 - r["goal_y"]
        tasks.append(Task(f"{mp.stem}-scen-{k:04d}", str(mp), (si + 0.5, sj + 0.5),
                          (("g1", (float(gi), gi + 1.0, float(gj), gj + 1.0)),), "F g1 & G !obstacle", "any",
                          float(inflate_radius), ctrl, 1.0, r["optimal_length"]))
    return tasks


def task_scenario_doc(task: Task, map_ref: str | None = None) -> dict:
    """The scenario TOML document of ``task`` (the map as ``movingai = map_ref``, default its path).

    Parameters
    ----------
    task : Task
        The benchmark task.
    map_ref : str, optional
        How the document names the map file (default ``task.map_path``).
    """
    if task.scenario_file is not None:
        doc = tomllib.loads(Path(task.scenario_file).read_text(encoding="utf-8"))
        doc["map"][_map_kind(doc)] = map_ref or task.map_path
        return doc
    return {
        "name": task.task_id,
        "map": {"movingai": map_ref or task.map_path, "cell_size": float(task.cell_size),
                "inflate": float(task.inflate_radius)},
        "start": {"position": [float(task.start[0]), float(task.start[1])]},
        "regions": {name: [float(v) for v in box] for name, box in task.regions},
        "spec": {"ltl": task.spec},
        "controller": dict(task.controller),
    }


def _map_kind(doc: dict) -> str:
    """Which ``[map]`` key names the map file (``image``, ``grid`` or ``movingai``)."""
    return next(k for k in ("image", "grid", "movingai") if k in doc.get("map", {}))


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(a) for a in v) + "]"
    return repr(float(v))


def task_to_toml(task: Task, map_ref: str | None = None) -> str:
    """Scenario TOML text of ``task``, readable by :func:`tlnav_lib.world.scenario.load_scenario`.

    Parameters
    ----------
    task : Task
        The benchmark task.
    map_ref : str, optional
        How the file names the map (default ``task.map_path``).
    """
    if task.scenario_file is not None:  # the file itself, its map named by map_ref
        text = Path(task.scenario_file).read_text(encoding="utf-8")
        kind = _map_kind(tomllib.loads(text))
        return re.sub(rf'(?m)^(\s*{kind}\s*=\s*)"[^"\n]*"', lambda m: m.group(1) + _toml_value(map_ref or task.map_path),
                      text, count=1)
    doc = task_scenario_doc(task, map_ref)
    lines = [f"name = {_toml_value(doc['name'])}"]
    if task.optimal_length is not None:
        lines.insert(0, f"# MovingAI .scen problem; optimal 8-connected length {task.optimal_length!r} cells")
    for table in ("map", "start", "regions", "spec", "controller"):
        lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in doc[table].items()]
    return "\n".join(lines) + "\n"


def write_task_files(tasks: Iterable[Task], out_dir: str | Path) -> list[Path]:
    """Write ``out_dir/tasks/TASK_ID.toml`` for every task (map referenced by a relative path).

    Parameters
    ----------
    tasks : iterable of Task
        The tasks to write.
    out_dir : str or Path
        The run's output folder.
    """
    d = Path(out_dir) / "tasks"
    d.mkdir(parents=True, exist_ok=True)
    files = []
    for t in tasks:
        f = d / f"{t.task_id}.toml"
        ref = os.path.relpath(t.map_path, d.resolve())
        text = task_to_toml(t, ref)
        if not f.exists() or f.read_text(encoding="utf-8") != text:
            f.write_text(text, encoding="utf-8")
        files.append(f)
    return files


# ---------------------------------------------------------------------------------- jobs
@dataclass(frozen=True)
class Job:
    """One row to compute: a task, a planner and (for sweeps) controller overrides.

    Attributes
    ----------
    task : Task
    planner : str
        One of :data:`PLANNERS`.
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


def make_jobs(tasks: Iterable[Task], planners: Sequence[str], time_limit_s: float | None = None,
              milp_time_limit_s: float | None = None) -> list[Job]:
    """Every (task, planner) job; patrol tasks get the ``ltl`` planner only (their MILP is not flown).

    Parameters
    ----------
    tasks : iterable of Task
        The tasks.
    planners : sequence of str
        Planner names from :data:`PLANNERS`.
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
    planners = tuple(p.strip() for p in planners if p.strip())
    if not planners:
        raise BenchError(f"no planner given; use some of {', '.join(PLANNERS)}")
    for p in planners:
        if p not in PLANNERS:
            raise BenchError(f"unknown planner {p!r}; use some of {', '.join(PLANNERS)}")
    return planners


def parse_grid(text: str, name: str) -> list[float]:
    """Values of a sweep option: ``a:b:step`` (``b`` included) or ``v1,v2,...``.

    Parameters
    ----------
    text : str
        The option's value.
    name : str
        The option's name (for the error message).
    """
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            a, b, s = parts
            m = int(math.floor((b - a) / s + 1e-9))
            vals = [round(a + k * s, 12) for k in range(m + 1)]
        else:
            vals = [float(p) for p in text.split(",") if p.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
    except ValueError:
        raise BenchError(f"--{name.replace('_', '-')} {text!r}: expected START:STOP:STEP (STEP > 0, STOP >= START) "
                         "or a comma-separated list of numbers") from None
    return vals


def sweep_jobs(task: Task, grid: dict, planners: Sequence[str] = ("ltl-milp",),
               time_limit_s: float | None = None, milp_time_limit_s: float | None = None) -> list[Job]:
    """One job per point of the grid ``{setting: [values]}`` (e.g. ``rho_min``, ``q1``, ``q2``, ``dt``) and planner.

    Parameters
    ----------
    task : Task
        The one task swept.
    grid : dict str -> list of float
        Values of each swept setting.
    planners : sequence of str
        Planner names from :data:`PLANNERS`.
    time_limit_s : float, optional
        Per-job time limit, seconds.
    milp_time_limit_s : float, optional
        HiGHS limit per MILP solve, seconds (default ``time_limit_s``; see :class:`Job`).
    """
    planners = _check_planners(planners)
    known = {"rho_min", "q1", "q2", "dt", "u_max", "v_max"}
    for k in grid:
        if k not in known:
            raise BenchError(f"cannot sweep {k!r}; sweepable settings: {', '.join(sorted(known))}")
    names = [k for k in grid if grid[k]]
    jobs = []
    for values in itertools.product(*(grid[k] for k in names)):
        setting = tuple(zip(names, (float(v) for v in values)))
        for p in planners:
            jobs.append(Job(task, p, setting, time_limit_s, milp_time_limit_s))
    return jobs


def task_from_scenario_file(path: str | Path) -> Task:
    """A :class:`Task` from a scenario TOML file whose map is a MovingAI file (for ``tlnav sweep``).

    Parameters
    ----------
    path : str or Path
        The scenario TOML file.
    """
    from ..world.scenario import load_scenario  # scipy (maps): not on the command line's start-up path

    path = Path(path)
    s = load_scenario(path)  # validates it
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    m = doc.get("map", {})
    if not s.has_grid:
        raise BenchError(f"{path}: tlnav sweep needs a scenario with a [map] (a grid), not a [world]")
    kind = _map_kind(doc)
    c = s.controller
    ctrl = tuple(sorted({k: float(getattr(c, k)) for k in ("dt", "u_max", "rho_min", "q1", "q2", "v_max")}.items()))
    return Task(path.stem, str((path.parent / m[kind]).resolve()), tuple(map(float, s.start)),
                tuple((n, tuple(r.box.as_list())) for n, r in s.regions.items()), s.spec, "any",
                float(s.inflate_radius), ctrl, float(s.grid_map.cell_size),
                scenario_file=None if kind == "movingai" else str(path.resolve()))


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
    """Run one job and return its result row (a dict with the keys of :data:`RESULT_COLUMNS`).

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
    from .. import pipeline
    from ..planning.baselines import path_length, plan_astar, rrt_star
    from ..world.maps import load_movingai_map
    from ..check.metrics import heading_changes
    from .evaluate import track_baseline
    from ..world.scenario import scenario_from_dict
    from ..planning.transition_system import build_transition_system

    task = job.task
    doc = task_scenario_doc(task)
    doc.setdefault("controller", {}).update(dict(job.setting))
    if task.scenario_file is not None:  # its own map file (an image, a text grid)
        scenario = scenario_from_dict(doc, base_dir=Path(task.scenario_file).parent, source=task.scenario_file)
    else:
        gm = grid_map if grid_map is not None else load_movingai_map(task.map_path, task.cell_size)
        scenario = scenario_from_dict(doc, source=f"task {task.task_id}", grid_map=gm)
    settings = None
    highs_limit = job.milp_time_limit_s or job.time_limit_s
    if highs_limit and job.planner in MILP_PLANNERS:
        from ..tracking.milp import MilpSettings  # cvxpy is imported only for the MILP planners

        settings = MilpSettings(time_limit_s=float(highs_limit))
    rho_min = float(scenario.controller.rho_min)
    dt = float(scenario.controller.dt)
    t0 = time.perf_counter()
    planner = job.planner
    tracking: TrackingResult | StlMilpResult | None = None
    if planner in ("ltl", "ltl-milp"):
        ts = build_transition_system(scenario)
        res = pipeline.run(scenario, stage="full" if planner == "ltl-milp" else "ltl", ts=ts, milp_settings=settings)
        row["plan_s"] = float(res.timings["ltl_s"]) + float(ts.build_s)
        row["track_s"] = float(res.timings.get("milp_s", 0.0))
        row["spec_satisfied"] = res.spec_satisfied
        tracking = res.tracking
        path = res.tracking.positions if res.tracking is not None else res.reference
        row["rho_safety"], row["rho_margin"] = float(res.rho.safety), float(res.rho.margin)
        if res.tracking is not None:
            row["horizon"], row["binaries"] = int(res.tracking.sizes.horizon), int(res.tracking.sizes.binaries)
    elif planner == "stl-milp":
        from ..planning.product import plan_reference
        from ..tracking.stl_milp import StlMilpSettings, synthesize_scenario

        plan = plan_reference(build_transition_system(scenario), scenario.spec)
        t0 = time.perf_counter()
        mono = synthesize_scenario(scenario, StlMilpSettings(
            horizon=max(1, len(plan.path)), time_limit_s=float(job.time_limit_s or 60.0)))
        row["plan_s"], row["track_s"] = 0.0, float(mono.timings.get("total_s", time.perf_counter() - t0))
        if mono.status in ("infeasible", "no_solution"):
            raise InfeasibleError(f"the monolithic STL MILP reports {mono.status} "
                                  f"(horizon {len(plan.path)} steps; {'; '.join(mono.warnings)})".replace("; )", ")"))
        tracking = mono
        path = np.stack([mono.x, mono.y], axis=1)
        v = pipeline.verify_result(scenario, scenario.spec, path, mono, None)
        row["spec_satisfied"] = bool(v.satisfied)
        row["rho_safety"], row["rho_margin"] = float(mono.rho["safety"]), float(mono.rho["margin"])
        row["horizon"], row["binaries"] = int(mono.sizes.get("horizon", len(mono.ax))), int(mono.sizes.get("binaries", 0))
    else:
        if planner == "astar" or task.kind == "ordered" or len(task.regions) == 1:
            order = [n for n, _ in task.regions]
        else:  # any order: the baselines visit the goals in the LTL plan's order (as in Table 1)
            from ..planning.product import plan_reference

            plan = plan_reference(build_transition_system(scenario), scenario.spec)
            order = [n for n, _ in plan.region_visits]
        t0 = time.perf_counter()
        if planner in ("astar", "astar-milp"):
            base = plan_astar(scenario, order)
        else:
            base = rrt_star(scenario, order, settings=rrt_settings(job.time_limit_s, len(order)))
        row["plan_s"] = float(base.planning_s)
        if planner == "astar":
            path = base.path
            row["track_s"] = 0.0
            sr = safety_robustness(scenario.grid_map, path, rho_min)
            row["rho_safety"], row["rho_margin"] = float(sr.rho_safety), float(sr.margin)
        else:
            ref, tr = track_baseline(scenario, base, milp_settings=settings)
            tracking = tr
            row["track_s"] = float(tr.timings.milp_s)
            row["horizon"], row["binaries"] = int(tr.sizes.horizon), int(tr.sizes.binaries)
            path = tr.positions
            v = pipeline.verify_result(scenario, scenario.spec, ref, tr, None)
            row["spec_satisfied"] = bool(v.satisfied)
            if not v.satisfied:
                row["message"] = " ".join(f"spec not satisfied: {v.describe()}".split())
            row["rho_safety"], row["rho_margin"] = float(tr.rho.safety), float(tr.rho.margin)
    row["total_s"] = row["plan_s"] + row["track_s"]  # planning + tracking, as T in Table 1
    row["path_length"] = float(path_length(path))
    row["heading_changes"] = int(heading_changes(path))
    if tracking is not None:
        row["J"] = float(tracking.J)
        row["rho_exact"] = exact_clearance(scenario.grid_map, _arc_points(tracking, dt))
        bound = getattr(tracking, "mip_bound", None)
        if bound is not None and float(tracking.J) > 0:
            row["mip_gap"] = max(0.0, (float(tracking.J) - float(bound)) / float(tracking.J))
    elif planner == "ltl":
        row["horizon"] = int(len(path))
        row["rho_exact"] = exact_clearance(scenario.grid_map, _polyline_points(path))
    else:  # A* alone (.scen problems): its cells are free by construction; ρ from rho_safety only
        row["horizon"] = int(len(path))
    required = rho_min if tracking is not None else float(task.inflate_radius)
    if row["rho_exact"] is None:
        pass
    elif row["spec_satisfied"] is False:
        row["error"] = "SpecNotSatisfied"
    elif row["rho_exact"] < required - 1e-6:
        row["error"] = "Unsafe"
        row["message"] = (f"the exact clearance check finds a point {row['rho_exact']:.3f} m from a wall "
                          f"(< {required:g} m)")
    row["success"] = not row["error"]


# ---------------------------------------------------------------------------------- runner
@contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A Dask ``distributed.Client``: to ``scheduler`` (an address such as ``tcp://host:8786``) or to
    a new ``LocalCluster`` with ``workers`` worker processes (default one per core) of one thread
    each, closed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running Dask scheduler.
    workers : int, optional
        Worker processes of the new LocalCluster (default one per core).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BenchError("the benchmark runner needs Dask: pip install dask distributed "
                         "(or the project's extra: pip install -e '.[bench]')") from None

    if scheduler:
        client = Client(scheduler, timeout="30s")
        try:
            yield client
        finally:
            client.close()
        return
    n = int(workers) if workers else (os.cpu_count() or 1)
    if n < 1:
        raise BenchError(f"--workers must be at least 1, got {workers}")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR, scheduler_port=0)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def read_results(path: str | Path) -> list[dict]:
    """Rows of a ``results.csv`` (strings as written; an incomplete last line is ignored).

    Parameters
    ----------
    path : str or Path
        The ``results.csv`` file.
    """
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(text.splitlines()))
    return [{LEGACY_COLUMNS.get(k, k): v for k, v in r.items()} for r in rows if r.get("worker") is not None]


def done_keys(path: str | Path) -> set:
    """``(task_id, planner, setting)`` of the rows already in ``results.csv``.

    Parameters
    ----------
    path : str or Path
        The ``results.csv`` file (missing: no rows).
    """
    return {(r["task_id"], r["planner"], r["setting"]) for r in read_results(path)}


def _open_results(path: Path):
    """``results.csv`` opened for appending (header written if new, a torn last line cut off)."""
    if path.is_file():
        text = path.read_bytes()
        if text and not text.endswith(b"\n"):
            with open(path, "r+b") as f:
                f.truncate(text.rfind(b"\n") + 1)
    if path.is_file() and path.stat().st_size:
        with open(path, encoding="utf-8") as f:
            header = f.readline().rstrip("\r\n").split(",")
        if header != list(RESULT_COLUMNS):  # written by an older version (LEGACY_COLUMNS): new header
            _rewrite(path, read_results(path))
    new = not path.is_file() or path.stat().st_size == 0
    out = open(path, "a", newline="", encoding="utf-8")
    w = csv.DictWriter(out, fieldnames=RESULT_COLUMNS, extrasaction="ignore")
    if new:
        w.writeheader()
        out.flush()
    return out, w


def _drop_failed(results: Path, keys: set) -> None:
    """Rewrite ``results.csv`` without the failed rows whose key is in ``keys`` (atomically)."""
    rows = [r for r in read_results(results)
            if r["success"] == "True" or (r["task_id"], r["planner"], r["setting"]) not in keys]
    _rewrite(results, rows)


def _rewrite(results: Path, rows: list) -> None:
    """Write ``rows`` (dicts as read) as ``results.csv`` with today's header (atomically)."""
    tmp = results.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=RESULT_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, results)


def _csv_value(v):
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return "" if v is None else v


@dataclass
class RunReport:
    """What :func:`run_jobs` did.

    Attributes
    ----------
    results : Path
        The ``results.csv`` file.
    submitted, skipped : int
        Jobs run now, and jobs skipped because their rows were already there.
    failed : int
        Rows written now whose ``success`` is False.
    wall_s : float
        Seconds from the first submission to the last row.
    workers : int
        Workers of the cluster when the run started.
    """

    results: Path
    submitted: int = 0
    skipped: int = 0
    failed: int = 0
    wall_s: float = 0.0
    workers: int = 0
    rows: list = field(default_factory=list)


def run_jobs(jobs: Sequence[Job], out_dir: str | Path, *, client: Any=None, scheduler: str | None = None,
             workers: int | None = None, progress: Callable | None = None, retry_failed: bool = False) -> RunReport:
    """Run ``jobs`` on Dask, appending each row to ``out_dir/results.csv`` as soon as it finishes.

    Jobs whose rows are already in the file are skipped (resume). A job that fails with an
    exception on the worker side (``KilledWorker`` after Dask's retries, a lost connection) is
    written as a failed row with that error, so the run always ends with one row per job.

    Parameters
    ----------
    jobs : sequence of Job
    out_dir : path
        Folder of ``results.csv`` (created).
    client : distributed.Client, optional
        Use this client; else :func:`open_client` with ``scheduler`` and ``workers``.
    scheduler : str, optional
    workers : int, optional
    progress : callable, optional
        ``progress(done, total, row)`` after each row (``row`` None once at the start).
    retry_failed : bool
        Drop the failed rows of these jobs from ``results.csv`` first, so they run again.

    Returns
    -------
    RunReport
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.csv"
    keys = set()
    unique = []
    for j in jobs:
        if j.key not in keys:
            keys.add(j.key)
            unique.append(j)
    if retry_failed and results.is_file():
        _drop_failed(results, keys)
    done = done_keys(results)
    todo = [j for j in unique if j.key not in done]
    report = RunReport(results=results, skipped=len(unique) - len(todo), submitted=len(todo))
    note = progress or (lambda *_: None)
    note(0, len(todo), None)
    if not todo:
        return report
    if client is None:
        with open_client(scheduler, workers) as c:
            return _run_on(c, todo, results, report, note)
    return _run_on(client, todo, results, report, note)


def _run_on(client, todo, results: Path, report: RunReport, note) -> RunReport:
    from distributed import as_completed
    from ..world.maps import load_movingai_map

    report.workers = len(client.scheduler_info().get("workers", {}))
    maps: dict = {}
    for j in todo:
        k = (j.task.map_path, j.task.cell_size)
        if k not in maps:
            maps[k] = load_movingai_map(*k) if j.task.scenario_file is None else None
    t0 = time.perf_counter()
    futures = {}
    for j in todo:
        fut = client.submit(run_job, j, maps[(j.task.map_path, j.task.cell_size)], pure=False,
                            key=f"tlnav-{j.task.task_id}-{j.planner}-{j.setting_id}-{time.time_ns()}")
        futures[fut] = j
    f, w = _open_results(results)
    try:
        for n, fut in enumerate(as_completed(futures), start=1):
            j = futures[fut]
            try:
                row = fut.result()
            except Exception as e:  # noqa: BLE001 - the worker died, or the task could not run
                row = _empty_row(j)
                row["error"], row["message"] = type(e).__name__, " ".join(str(e).split())[:500]
                row["worker"] = ""
            w.writerow({k: _csv_value(row.get(k)) for k in RESULT_COLUMNS})
            f.flush()
            os.fsync(f.fileno())
            report.rows.append(row)
            report.failed += not row["success"]
            fut.release()
            note(n, len(todo), row)
    finally:
        f.close()
    report.wall_s = time.perf_counter() - t0
    return report


# ---------------------------------------------------------------------------------- summary
def results_frame(rows: Any) -> pd.DataFrame:
    """Result rows (dicts as read from ``results.csv``, or a DataFrame) as a typed pandas DataFrame:
    numbers as floats (NaN where empty), ``success`` as bool, text columns as strings.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows.
    """
    import pandas as pd

    if hasattr(rows, "columns"):
        df = rows.rename(columns={k: v for k, v in LEGACY_COLUMNS.items() if v not in rows.columns})
    else:
        df = pd.DataFrame([{LEGACY_COLUMNS.get(k, k): v for k, v in r.items()} for r in rows],
                          columns=list(RESULT_COLUMNS))
    for c in ("rho_safety", "rho_margin", "rho_exact", "rho_min", "plan_s", "track_s", "total_s", "J",
              "path_length", "heading_changes", "horizon", "binaries", "mip_gap", "optimal_length", "inflate_radius", "dt", "q1", "q2",
              "goals"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    df["success"] = df["success"].map(lambda v: v is True or str(v).lower() == "true")
    for c in ("error", "message", "setting"):
        df[c] = df[c].astype(object).fillna("").astype(str)
    return df


def summarize(rows: Any, by: Sequence[str] = ("map", "planner", "setting")) -> pd.DataFrame:
    """Summary table (pandas DataFrame with :data:`SUMMARY_COLUMNS`) of result rows.

    Per group: tasks, successes, success rate, median and quartiles of ``total_s`` (successes),
    min and median of ``rho_exact`` (successes), median J, and the error types with their counts.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows (as read from ``results.csv``).
    by : sequence of str
        The columns to group by.
    """
    import pandas as pd

    df = results_frame(rows)
    out = []
    for key, g in df.groupby(list(by), sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        ok = g[g["success"]]
        t = ok["total_s"].dropna()
        q25, q50, q75 = (t.quantile([0.25, 0.5, 0.75]).tolist() if len(t) else [math.nan] * 3)
        errs = g.loc[g["error"] != "", "error"].value_counts()
        rec = dict(zip(by, key))
        rec.update(tasks=len(g), successes=len(ok), success_rate=len(ok) / len(g) if len(g) else math.nan,
                   time_median_s=q50, time_q25_s=q25, time_q75_s=q75, time_iqr_s=q75 - q25,
                   rho_min_m=ok["rho_exact"].min() if len(ok) else math.nan,
                   rho_median_m=ok["rho_exact"].median() if len(ok) else math.nan,
                   J_median=ok["J"].median() if len(ok) else math.nan,
                   errors="; ".join(f"{k}: {v}" for k, v in errs.items()))
        out.append(rec)
    cols = list(by) + [c for c in SUMMARY_COLUMNS if c not in by]
    return pd.DataFrame(out, columns=cols)


def write_summary(results_csv: str | Path, out_csv: str | Path | None=None, by: Sequence[str] = ("map", "planner", "setting")) -> Path:
    """Write ``summary.csv`` beside ``results.csv`` (or to ``out_csv``); returns its path.

    Parameters
    ----------
    results_csv : str or Path
        The ``results.csv`` file.
    out_csv : str or Path, optional
        Where to write (default ``summary.csv`` beside ``results_csv``).
    by : sequence of str
        The columns to group by.
    """
    results_csv = Path(results_csv)
    out = Path(out_csv) if out_csv else results_csv.with_name("summary.csv")
    summarize(read_results(results_csv), by).to_csv(out, index=False, float_format="%.6g")
    return out


def _plot_setup(rows, out_dir):
    """Matplotlib (headless backend), the results frame, its successful rows and the output folder."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    df = results_frame(rows)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return plt, df, df[df["success"]], out


def plot_bench(rows: Any, out_dir: str | Path, rho_min: float | None = None) -> list[Path]:
    """The benchmark's figures into ``out_dir``: time CDFs per planner, ρ histograms with the ρ_min
    line, and J of LTL + MILP against A* + MILP per task. Returns the files written.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows.
    out_dir : str or Path
        Folder for the figures.
    rho_min : float, optional
        The ρ_min line of the histograms, metres (default: the rows' own).
    """
    plt, df, ok, out = _plot_setup(rows, out_dir)
    files = []
    planners = [p for p in PLANNERS if p in set(df["planner"])]
    fig, ax = plt.subplots(figsize=(6, 4))
    for p in planners:
        t = np.sort(ok.loc[ok["planner"] == p, "total_s"].dropna().to_numpy())
        n = int((df["planner"] == p).sum())
        if len(t):
            ax.step(t, np.arange(1, len(t) + 1) / n, where="post", label=f"{p} ({len(t)}/{n})")
    ax.set_xscale("log")
    ax.set_xlabel("plan + track time (s)")
    ax.set_ylabel("fraction of tasks solved")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("time CDF per planner (failures never reach 1)")
    files.append(_save(fig, out / "bench_time_cdf.png"))
    fig, ax = plt.subplots(figsize=(6, 4))
    milp = [p for p in planners if p in MILP_PLANNERS]
    for p in milp:
        r = ok.loc[ok["planner"] == p, "rho_exact"].dropna()
        if len(r):
            ax.hist(r, bins=30, alpha=0.5, label=p)
    lines = sorted(set(df.loc[df["planner"].isin(milp), "rho_min"].dropna())) if rho_min is None else [rho_min]
    for v in lines:
        ax.axvline(v, color="k", ls="--", lw=1)
    ax.set_xlabel("rho: exact min distance to the walls of the flown arcs (m); dashed: rho_min")
    ax.set_ylabel("tasks")
    ax.legend(fontsize=8)
    files.append(_save(fig, out / "bench_rho_hist.png"))
    a = ok[ok["planner"] == "ltl-milp"].set_index(["task_id", "setting"])["J"]
    b = ok[ok["planner"] == "astar-milp"].set_index(["task_id", "setting"])["J"]
    both = a.to_frame("ltl").join(b.to_frame("astar"), how="inner").dropna()
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    if len(both):
        maps = df.drop_duplicates("task_id").set_index("task_id")["map"]
        for m in sorted(set(maps)):
            sel = both[both.index.get_level_values(0).map(maps) == m]
            if len(sel):
                ax.scatter(sel["astar"], sel["ltl"], s=12, label=m)
        lim = [0, float(max(both.max())) * 1.05]
        ax.plot(lim, lim, "k--", lw=1)
        ax.legend(fontsize=8)
    ax.set_xlabel("J, A* + MILP")
    ax.set_ylabel("J, LTL + MILP")
    ax.set_title("J per task (dashed: equal)")
    files.append(_save(fig, out / "bench_J_ltl_vs_astar.png"))
    return files


def plot_sweep(rows: Any, out_dir: str | Path) -> list[Path]:
    """The sweep's figures into ``out_dir``: J and time against ρ_min per (q1, q2), the ρ/J
    trade-off, and where the MILP fails (and with which error). Returns the files written.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows of a sweep.
    out_dir : str or Path
        Folder for the figures.
    """
    plt, df, ok, out = _plot_setup(rows, out_dir)
    files = []
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for (q1, q2, dt), g in ok.groupby(["q1", "q2", "dt"]):
        g = g.sort_values("rho_min")
        lab = f"q1={q1:g}, q2={q2:g}, dt={dt:g}"
        a1.plot(g["rho_min"], g["J"], "o-", ms=3, label=lab)
        a2.plot(g["rho_min"], g["total_s"], "o-", ms=3, label=lab)
    a1.set_xlabel("rho_min (m)")
    a1.set_ylabel("J")
    a2.set_xlabel("rho_min (m)")
    a2.set_ylabel("plan + track time (s)")
    a1.legend(fontsize=7)
    files.append(_save(fig, out / "sweep_J_time_vs_rho_min.png"))
    fig, ax = plt.subplots(figsize=(5, 4))
    sc = ax.scatter(ok["rho_exact"], ok["J"], c=ok["rho_min"], s=14, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="rho_min (m)")
    ax.set_xlabel("rho achieved (m, exact)")
    ax.set_ylabel("J")
    ax.set_title("rho / J trade-off")
    files.append(_save(fig, out / "sweep_rho_J_tradeoff.png"))
    fig, ax = plt.subplots(figsize=(6, 4))
    df = df.assign(weights=[f"q1={a:g},q2={b:g},dt={c:g}" for a, b, c in zip(df["q1"], df["q2"], df["dt"])])
    ws = sorted(set(df["weights"]))
    for err, g in df.groupby(df["error"].replace("", "solved")):
        ax.scatter(g["rho_min"], [ws.index(w) for w in g["weights"]], label=err, s=30,
                   marker="o" if err == "solved" else "x")
    ax.set_yticks(range(len(ws)), ws, fontsize=7)
    ax.set_xlabel("rho_min (m)")
    ax.set_title("where the MILP stops being solvable, and why")
    ax.legend(fontsize=7)
    files.append(_save(fig, out / "sweep_failures.png"))
    return files


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
