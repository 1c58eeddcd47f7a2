"""Benchmark tasks: plain data (a start, goal boxes and a spec on one map file), and their TOML.

:func:`generate_tasks` draws seeded tasks on any MovingAI map; :func:`scen_tasks` reads the
single-goal problems of a ``.scen`` file; :func:`task_from_scenario_file` makes the one task of
``tlnav sweep`` from a scenario file; :func:`write_task_files` saves each task as a scenario TOML
``tlnav plan`` re-runs alone. Re-exported by :mod:`tlnav_lib.apps.bench`.

:func:`require_extra` is the one check of an optional dependency (an extra of ``pyproject.toml``:
``ompl`` for RRT*, Dask for the runner, ipywidgets for the playground): a
:class:`MissingDependencyError` naming the extra to install, before any work starts.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..errors import ConfigError

__all__ = ["SPEC_KINDS", "BENCH_RHO_MIN", "BenchError", "EXTRAS", "MissingDependencyError", "require_extra", "Task", "generate_tasks", "read_scen", "scen_tasks", "task_scenario_doc",
           "task_to_toml", "write_task_files", "task_from_scenario_file"]

#: Spec kinds of generated tasks: any order ``F g1 & ... & F gk``, ordered ``F(g1 & F(g2 & ...))``,
#: patrol ``G F g1 & ... & G F gk`` (the LTL stage only: a lasso).
SPEC_KINDS = ("any", "ordered", "patrol")
#: ``rho_min`` (m) of generated and ``.scen`` tasks (:func:`generate_tasks`, :func:`scen_tasks`,
#: ``tlnav bench --rho-min``), set here only. It is the benchmark's own value, not the paper's 1 m
#: (the default of :class:`~tlnav_lib.world.scenario.ControllerSettings`, whose other settings the
#: tasks keep): half the generated tasks' 1 m wall inflation on the MovingAI maps' 1 m cells, and the
#: value the results in ``data/bench/`` were made with; changing it would change every benchmark task.
BENCH_RHO_MIN = 0.5


class BenchError(ConfigError):
    """A benchmark or sweep was asked for with bad arguments (the message names which)."""


#: The extras of ``pyproject.toml`` that :func:`require_extra` checks, and the modules each provides.
EXTRAS = {"baselines": ("ompl",), "bench": ("dask", "distributed"), "notebooks": ("ipywidgets", "ipympl")}


class MissingDependencyError(ConfigError):
    """An optional dependency is not installed; the message names the extra that installs it."""


def _importable(module: str) -> bool:
    """Whether ``module`` can be imported, without importing it (None in ``sys.modules``: not)."""
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require_extra(extra: str, needed_for: str, otherwise: str | None = None) -> None:
    """Raise :class:`MissingDependencyError` unless every module of the extra ``extra`` is importable.

    The check finds the modules without importing them, so it is cheap enough to run before any
    work (the command line exits 2 with the message).

    Parameters
    ----------
    extra : str
        A key of :data:`~tlnav_lib.apps.bench_tasks.EXTRAS` (``"baselines"``, ``"bench"``, ``"notebooks"``).
    needed_for : str
        What needs it, for the message (``"tlnav reproduce (the RRT* baseline)"``).
    otherwise : str, optional
        What works without it, appended to the message (``"run without it: --planners ltl"``).

    Examples
    --------
    >>> sorted(EXTRAS)
    ['baselines', 'bench', 'notebooks']
    """
    missing = [m for m in EXTRAS[extra] if not _importable(m)]
    if missing:
        raise MissingDependencyError(
            f"{needed_for} needs {' and '.join(missing)} (optional, not installed): "
            f"pip install 'tlnav[{extra}]' (in a checkout: pip install -e '.[{extra}]')"
            + (f"; or {otherwise}" if otherwise else ""))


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
        One of :data:`~tlnav_lib.apps.bench_tasks.SPEC_KINDS`.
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
    from ..world.scenario import ControllerSettings  # the paper's defaults; scipy (maps): not at import

    paper = ControllerSettings()
    c = {k: float(getattr(paper, k)) for k in ("dt", "u_max", "q1", "q2", "v_max")} | {"rho_min": float(rho_min)}
    c.update({k: float(v) for k, v in (controller or {}).items()})
    return tuple(sorted(c.items()))


def generate_tasks(map_path: str | Path, n: int, *, goals: int = 3, seed: int = 0, kind: str = "any",
                   region_size: float = 4.0, min_spacing: float = 40.0, inflate_radius: float = 1.0,
                   rho_min: float = BENCH_RHO_MIN, controller: dict | None = None, cell_size: float = 1.0,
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
        The spec (see :data:`~tlnav_lib.apps.bench_tasks.SPEC_KINDS`).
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
    sizes = (region_size, min_spacing, inflate_radius, rho_min)
    if not all(math.isfinite(v) for v in sizes) or region_size <= 0 or min(sizes) < 0:
        raise BenchError("region size must be positive; spacing, inflation and rho_min must not be negative "
                         f"(all finite), got {region_size:g}, {min_spacing:g}, {inflate_radius:g}, {rho_min:g}")
    path = Path(map_path).resolve()
    gm = load_movingai_map(path, cell_size)
    if region_size > max(gm.nx, gm.ny) * cell_size:
        raise BenchError(f"{path.name}: a {region_size:g} m goal box does not fit the {gm.nx} x {gm.ny} cell map")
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
               rho_min: float = BENCH_RHO_MIN, controller: dict | None = None) -> list[Task]:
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
    """Scenario TOML text of ``task``, readable by :func:`tlnav_lib.io.scenario_toml.load_scenario`.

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


def task_from_scenario_file(path: str | Path) -> Task:
    """A :class:`Task` from a scenario TOML file whose map is a MovingAI file (for ``tlnav sweep``).

    Parameters
    ----------
    path : str or Path
        The scenario TOML file.
    """
    from ..io.scenario_toml import load_scenario  # scipy (maps): not on the command line's start-up path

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
