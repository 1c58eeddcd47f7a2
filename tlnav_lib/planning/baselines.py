"""Baseline planners of the paper's Table 1: grid A* and OMPL's RRT*, goal to goal in sequence.

Both plan on the **inflated** map (as the authors did with MATLAB's ``plannerAStarGrid`` and
``plannerRRTStar``) and visit the goals in the order of the LTL plan. Their paths are then tracked by
the same MILP as the LTL path ("MILP + A*", "MILP + RRT*"); :func:`resample_path` turns them into
one waypoint per time step with the LTL path's spacing (one cell per step).

* :func:`astar_grid` — 8-connected A* with Euclidean step costs (√2 for diagonals) that never cuts
  a wall corner (a diagonal move needs both side cells free), Euclidean heuristic (admissible and
  consistent, so the path is optimal on that graph).
* :func:`rrt_star` — OMPL's ``RRTstar`` on ``RealVectorStateSpace(2)`` with range 0.5 m (MATLAB's
  ``MaxConnectionDistance``), run for a fixed number of iterations after the first solution, seeded.
  Runs in a fresh process by default, because OMPL's global seed can only be set once per process:
  that makes every call with the same inputs return the same path.
"""

from __future__ import annotations

import heapq
import math
import pickle
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterator, Sequence

import numpy as np

from ..errors import ConfigError, NoPlanError, ScenarioError
from ..world.maps import GridMap

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..world.scenario import Region, Scenario

__all__ = [
    "MOVES8", "SQRT2", "BaselinePath", "path_length", "resample_path", "segment_collision", "goal_cell",
    "grid_neighbours", "astar_grid", "plan_astar", "RRTStarSettings", "rrt_star",
]

#: 8-connected moves (di, dj).
MOVES8 = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class BaselinePath:
    """A baseline planner's path through a sequence of goals.

    Attributes
    ----------
    planner : str
        ``"A*"`` or ``"RRT*"``.
    path : ndarray, shape (N, 2)
        Waypoints in metres, the start first.
    goal_indices : tuple of int
        Index into ``path`` where each goal (in ``goals`` order) is reached.
    goals : tuple of str
        Region names, in the order visited.
    planning_s : float
        Planning time in seconds (search only, summed over legs).
    details : dict
        Planner-specific numbers: A* ``expansions``; RRT* ``iterations``, ``first_solution_iterations``
        (per leg), ``seed``, ``wall_s`` (including the worker process start).
    """

    planner: str
    path: np.ndarray
    goal_indices: tuple
    goals: tuple
    planning_s: float
    details: dict = field(default_factory=dict)

    @property
    def length(self) -> float:
        """Path length in metres."""
        return path_length(self.path)


# ---- geometry helpers ----------------------------------------------------------------------------
def path_length(path: ArrayLike) -> float:
    """Length (m) of the polyline ``path`` (N, 2).

    Parameters
    ----------
    path : array_like, shape (N, 2)
        Positions in metres.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def resample_path(path: ArrayLike, spacing: float, goal_indices: Sequence[int] = ()) -> tuple[np.ndarray, tuple]:
    """Resample a polyline to (nearly) equal steps of at most ``spacing`` metres.

    Each stretch between consecutive goal indices is resampled on its own with
    ``ceil(length / spacing)`` equal steps, so every goal point stays a sample.

    Parameters
    ----------
    path : array_like, shape (N, 2)
        Waypoints in metres.
    spacing : float
        Largest step in metres (the LTL path's: one cell per time step).
    goal_indices : sequence of int
        Indices into ``path`` that must remain samples (ascending).

    Returns
    -------
    samples : ndarray, shape (M, 2)
    new_goal_indices : tuple of int
        Where the ``goal_indices`` points are in ``samples``.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if spacing <= 0:
        raise ConfigError(f"spacing must be positive, got {spacing}")
    if len(p) < 2:
        return p.copy(), tuple(0 for _ in goal_indices)
    cuts = sorted({0, len(p) - 1, *[int(g) for g in goal_indices]})
    out = [p[:1]]
    where = {0: 0}
    for a, b in zip(cuts[:-1], cuts[1:]):
        seg = p[a:b + 1]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))])
        n = max(1, math.ceil(s[-1] / spacing - 1e-9))
        if s[-1] == 0:
            where[b] = sum(len(o) for o in out) - 1
            continue
        q = np.linspace(0.0, s[-1], n + 1)[1:]
        out.append(np.stack([np.interp(q, s, seg[:, 0]), np.interp(q, s, seg[:, 1])], axis=1))
        where[b] = sum(len(o) for o in out) - 1
    return np.concatenate(out), tuple(where[int(g)] for g in goal_indices)


def segment_collision(grid_map: GridMap, path: ArrayLike, resolution: float = 0.01) -> tuple[float, float] | None:
    """First sample of the polyline (every ``resolution`` m) inside a wall or off the map.

    Returns ``None`` when the whole path is free, else ``(x, y)`` of the first bad sample.

    Parameters
    ----------
    grid_map : GridMap
        The map whose walls (and edge) the path must avoid.
    path : array_like, shape (N, 2)
        The polyline, metres.
    resolution : float
        Sample spacing along the polyline, metres.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    for a, b in zip(p[:-1], p[1:]) if len(p) > 1 else [(p[0], p[0])]:
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts = a + t * (b - a)
        off = ((pts[:, 0] < 0) | (pts[:, 1] < 0) | (pts[:, 0] > grid_map.width) | (pts[:, 1] > grid_map.height))
        cells = grid_map.cells_of(pts)
        bad = off | grid_map.occupied[cells[:, 0], cells[:, 1]]
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            return (float(pts[k, 0]), float(pts[k, 1]))
    return None


def goal_cell(grid_map: GridMap, region: Region) -> tuple[int, int]:
    """The planners' goal cell of ``region``: the cell of its centroid, or the free cell of the box
    nearest to that centroid when the centroid cell is a wall of ``grid_map``.

    Parameters
    ----------
    grid_map : GridMap
        The planners' (inflated) map.
    region : Region or Box
        The goal region (a Region's ``.box`` is used).
    """
    cx, cy = region.box.center
    i, j = grid_map.cell_of(cx, cy)
    if not grid_map.occupied[i, j]:
        return i, j
    cells = grid_map.cells_in_box(region.box)
    free = [(int(q[0]), int(q[1])) for q in cells if not grid_map.occupied[q[0], q[1]]]
    if not free:
        raise NoPlanError(f"goal region {region.name} has no free cell on the inflated map")
    return min(free, key=lambda q: ((q[0] + 0.5) * grid_map.cell_size - cx) ** 2
               + ((q[1] + 0.5) * grid_map.cell_size - cy) ** 2)


# ---- A* -------------------------------------------------------------------------------------------
def grid_neighbours(occupied: np.ndarray, i: int, j: int) -> Iterator[tuple[tuple[int, int], float]]:
    """Free 8-neighbours ``((i2, j2), cost)`` of cell ``(i, j)``; diagonals only when both side cells
    are free (no cutting wall corners). Costs are in cells (1 or √2).

    Parameters
    ----------
    occupied : ndarray of bool, shape (nx, ny)
        Wall cells.
    i, j : int
        The cell.
    """
    nx_, ny_ = occupied.shape
    yield from _neighbours(occupied, nx_, ny_, i, j)


def _neighbours(rows: Any, nx_: int, ny_: int, i: int, j: int):
    """:func:`grid_neighbours` on ``rows[i][j]`` (nested lists index ~10x faster than numpy scalars)."""
    for di, dj in MOVES8:
        a, b = i + di, j + dj
        if not (0 <= a < nx_ and 0 <= b < ny_) or rows[a][b]:
            continue
        if di and dj and (rows[i + di][j] or rows[i][j + dj]):
            continue
        yield (a, b), (SQRT2 if di and dj else 1.0)


def astar_grid(occupied: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[list, float, int]:
    """Shortest 8-connected path between two free cells with A* (Euclidean heuristic).

    Parameters
    ----------
    occupied : bool ndarray, shape (nx, ny)
        Walls, indexed ``[i, j]``.
    start, goal : (int, int)
        Free cells.

    Returns
    -------
    cells : list of (int, int)
        The path, start and goal included.
    cost : float
        Its length in cells (sum of 1 and √2 steps).
    expansions : int
        Cells taken off the open list.

    Raises
    ------
    NoPlanError
        Start or goal is a wall or off the grid, or the goal is unreachable.
    """
    occ = np.asarray(occupied, dtype=bool)
    for name, c in (("start", start), ("goal", goal)):
        if not (0 <= c[0] < occ.shape[0] and 0 <= c[1] < occ.shape[1]) or occ[c]:
            raise NoPlanError(f"A*: the {name} cell [{c[0]}, {c[1]}] is a wall or off the map")
    start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    gx, gy = goal
    rows = occ.tolist()  # nested Python lists: ~10x faster to index than numpy scalars here
    nx_, ny_ = occ.shape

    def h(c):
        return math.hypot(c[0] - gx, c[1] - gy)

    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    closed = set()
    # (f, tie, g, cell): the counter keeps pops deterministic (FIFO among equal f)
    open_ = [(h(start), 0, 0.0, start)]
    tie = 0
    expansions = 0
    while open_:
        _, _, gc, c = heapq.heappop(open_)
        if c in closed:
            continue
        closed.add(c)
        expansions += 1
        if c == goal:
            cells = []
            back: tuple[int, int] | None = c
            while back is not None:
                cells.append(back)
                back = parent[back]
            return cells[::-1], gc, expansions
        for nb, w in _neighbours(rows, nx_, ny_, *c):
            ng = gc + w
            if nb not in closed and ng < g.get(nb, math.inf) - 1e-12:
                g[nb] = ng
                parent[nb] = c
                tie += 1
                heapq.heappush(open_, (ng + h(nb), tie, ng, nb))
    raise NoPlanError(f"A*: cell [{gx}, {gy}] cannot be reached from [{start[0]}, {start[1]}] on the inflated map")


def plan_astar(scenario: Scenario, goals: Sequence[str], *, grid_map: GridMap | None = None) -> BaselinePath:
    """A* from the start through the goal regions ``goals`` in order (goal to goal).

    Parameters
    ----------
    scenario : Scenario
    goals : sequence of str
        Region names in the order to visit (the LTL plan's ``region_visits`` order).
    grid_map : GridMap, optional
        Planning map; default ``scenario.inflated_map``.

    Returns
    -------
    BaselinePath
        Cell centres of the path in metres.
    """
    gm = grid_map if grid_map is not None else scenario.inflated_map
    goals = _check_goals(scenario, goals)
    t0 = time.perf_counter()
    cur = gm.cell_of(*scenario.start)
    cells, idx, expansions = [cur], [], 0
    for name in goals:
        gc = goal_cell(gm, scenario.regions[name])
        leg, _, n = astar_grid(gm.occupied, cur, gc)
        expansions += n
        cells.extend(leg[1:])
        idx.append(len(cells) - 1)
        cur = gc
    dt = time.perf_counter() - t0
    return BaselinePath("A*", gm.cell_centers(cells), tuple(idx), tuple(goals), dt,
                        {"expansions": expansions, "cells": len(cells)})


def _check_goals(scenario, goals) -> tuple:
    goals = tuple(goals)
    if not goals:
        raise ScenarioError("the baselines need at least one goal region to visit")
    for g in goals:
        if g not in scenario.regions:
            raise ScenarioError(f"no region named '{g}'; the scenario defines: {', '.join(scenario.regions)}")
    return goals


# ---- RRT* (OMPL) ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RRTStarSettings:
    """Options of :func:`rrt_star`.

    Attributes
    ----------
    range_m : float
        Longest edge of the tree, metres (MATLAB ``MaxConnectionDistance`` = 0.5).
    iterations_after_solution : int
        Iterations to keep improving after the first solution of each leg.
    max_time_s : float
        Time cap per leg, seconds (reached only if no solution comes).
    seed : int
        OMPL's global seed (the authors': 100).
    goal_threshold_m : float
        A tree node this close to the goal point counts as reaching it.
    check_resolution_m : float
        Spacing of the state checks along each motion, metres.
    clearance_m : float
        A state is valid when the square of this half-side around it is free; with
        ``clearance_m >= check_resolution_m / 2`` every point of a checked motion is free.
    fresh_process : bool
        Run in a new process so that the seed takes effect (OMPL accepts one seed per process).
    """

    range_m: float = 0.5
    iterations_after_solution: int = 10000
    max_time_s: float = 10.0
    seed: int = 100
    goal_threshold_m: float = 0.25
    check_resolution_m: float = 0.05
    clearance_m: float = 0.03
    fresh_process: bool = True


def rrt_star(scenario: Scenario, goals: Sequence[str], *, grid_map: GridMap | None = None,
             settings: RRTStarSettings | None = None) -> BaselinePath:
    """OMPL RRT* from the start through the goal regions ``goals`` in order.

    Each leg runs from the previous leg's end to the goal region's centroid until
    ``iterations_after_solution`` iterations past its first exact solution. The whole path is then
    checked collision-free against ``grid_map`` every 0.01 m.

    Parameters
    ----------
    scenario : Scenario
    goals : sequence of str
        Region names, in the order to visit.
    grid_map : GridMap, optional
        Planning map; default ``scenario.inflated_map``.
    settings : RRTStarSettings, optional

    Returns
    -------
    BaselinePath

    Raises
    ------
    NoPlanError
        A leg found no exact solution within ``max_time_s`` or the path crosses a wall.
    """
    settings = settings or RRTStarSettings()
    gm = grid_map if grid_map is not None else scenario.inflated_map
    goals = _check_goals(scenario, goals)
    points = [tuple(map(float, scenario.start))] + [scenario.regions[g].box.center for g in goals]
    args = (gm.occupied.copy(), gm.cell_size, points, settings)
    t0 = time.perf_counter()
    out = _run_in_fresh_process(args) if settings.fresh_process else _rrt_star_legs(*args)
    wall = time.perf_counter() - t0
    if isinstance(out, str):
        raise NoPlanError(out)
    legs, iters, first, solve_s = out
    pieces = [legs[0][:1]]
    idx = []
    for leg in legs:
        pieces.append(leg[1:])
        idx.append(sum(len(p) for p in pieces) - 1)
    path = np.concatenate(pieces)
    bad = segment_collision(gm, path, 0.01)
    if bad is not None:
        raise NoPlanError(f"RRT*: the path crosses a wall of the inflated map near ({bad[0]:.2f}, {bad[1]:.2f}) m")
    return BaselinePath("RRT*", path, tuple(idx), goals, float(sum(solve_s)),
                        {"iterations": tuple(iters), "first_solution_iterations": tuple(first),
                         "seed": settings.seed, "wall_s": wall})


def _run_in_fresh_process(args):
    """Run :func:`_rrt_star_legs` in a new Python (``python -c``, pickles over stdin/stdout).

    A plain subprocess rather than multiprocessing: it never re-imports the caller's ``__main__``.
    """
    code = "import tlnav_lib.planning.baselines as b; b._worker_main()"
    proc = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(args), capture_output=True,
                          timeout=60 + 10 * len(args[2]) * args[3].max_time_s)
    if proc.returncode != 0 or not proc.stdout:
        tail = proc.stderr.decode(errors="replace").strip().splitlines()[-3:]
        raise NoPlanError("RRT*: the OMPL worker process failed: " + " | ".join(tail))
    return pickle.loads(proc.stdout)


def _worker_main() -> None:
    """Entry point of the RRT* worker process (reads the arguments from stdin)."""
    args = pickle.loads(sys.stdin.buffer.read())
    out = _rrt_star_legs(*args)
    sys.stdout.buffer.write(pickle.dumps(out))
    sys.stdout.buffer.flush()


def _rrt_star_legs(occupied: np.ndarray, cell_size: float, points: list, settings: RRTStarSettings):
    """Run the RRT* legs (in the worker process). Returns ``(legs, iterations, first, solve_s)`` or
    an error message string (exceptions do not cross the process boundary nicely)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    # Takes effect only before OMPL's first random number in this process (hence fresh_process).
    ou.RNG.setSeed(int(settings.seed))
    nx_, ny_ = occupied.shape
    width, height = nx_ * cell_size, ny_ * cell_size
    e = float(settings.clearance_m)
    occ = occupied

    def valid(state) -> bool:
        x, y = state[0], state[1]
        for px in (x - e, x + e):
            i = int(px // cell_size)
            if i < 0 or i >= nx_:
                return False
            for py in (y - e, y + e):
                j = int(py // cell_size)
                if j < 0 or j >= ny_ or occ[i, j]:
                    return False
        return True

    legs, iters, firsts, times = [], [], [], []
    cur = points[0]
    for goal_pt in points[1:]:
        res = _one_leg(ob, og, valid, width, height, cur, goal_pt, settings)
        if isinstance(res, str):
            return res
        xy, n_it, n_first, dt = res
        legs.append(xy)
        iters.append(n_it)
        firsts.append(n_first)
        times.append(dt)
        cur = (float(xy[-1, 0]), float(xy[-1, 1]))
    return legs, iters, firsts, times


def _one_leg(ob, og, valid, width, height, start_pt, goal_pt, settings):
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, float(width))
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, float(height))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(settings.check_resolution_m / space.getMaximumExtent())
    si.setup()
    start = space.allocState()
    start[0], start[1] = float(start_pt[0]), float(start_pt[1])
    goal = space.allocState()
    goal[0], goal[1] = float(goal_pt[0]), float(goal_pt[1])
    for what, st, pt in (("start", start, start_pt), ("goal", goal, goal_pt)):
        if not valid(st):
            return f"RRT*: the {what} point ({pt[0]:g}, {pt[1]:g}) m is in a wall of the inflated map"
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, float(settings.goal_threshold_m))
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.RRTstar(si)
    planner.setRange(float(settings.range_m))
    planner.setProblemDefinition(pdef)
    planner.setup()
    first = [None]
    t0 = time.perf_counter()
    t_end = t0 + settings.max_time_s

    def done() -> bool:
        # RRT* hands its solution to pdef only when solve returns, so watch bestCost instead.
        n = planner.numIterations()  # noqa: F821 (deleted below, after the last call)
        if first[0] is None and math.isfinite(planner.bestCost().value()):  # noqa: F821
            first[0] = n
        if first[0] is not None and n >= first[0] + settings.iterations_after_solution:
            return True
        return time.perf_counter() > t_end

    planner.solve(ob.PlannerTerminationCondition(done))
    dt = time.perf_counter() - t0
    n_it = planner.numIterations()
    if not pdef.hasExactSolution():
        return (f"RRT*: no path from ({start_pt[0]:g}, {start_pt[1]:g}) to ({goal_pt[0]:g}, {goal_pt[1]:g}) m "
                f"within {settings.max_time_s:g} s ({n_it} iterations)")
    p = pdef.getSolutionPath()
    xy = np.array([[p.getState(k)[0], p.getState(k)[1]] for k in range(p.getStateCount())])
    # drop the OMPL objects here, inside the function, so nanobind sees no leaks at exit
    del p, planner, pdef, start, goal, si, space, bounds
    return xy, int(n_it), int(first[0] if first[0] is not None else n_it), dt
