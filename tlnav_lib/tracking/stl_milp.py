"""The monolithic approach the paper improves on: the whole task as one STL mixed-integer program.

Instead of planning symbolically first and then tracking the reference (:mod:`tlnav_lib.pipeline`),
the task (goals, their order, walls, the safety margin) is written in bounded-time STL over the
position of the double integrator and solved as one MILP, the standard approach of Raman et al.
(2014), Belta & Sadraddini (2019) and ``stlpy``. Same dynamics, same solver (cvxpy + HiGHS on one
thread), so the two approaches can be measured side by side (``benchmarks/bench_stl_milp.py``).

STL (the text syntax of :func:`tlnav_lib.logic.stl.parse_stl`, bounds in seconds)
---------------------------------------------------------------------------------
Signals: ``x``, ``y`` (position, m) and one signal per named region, its signed box margin
:func:`tlnav_lib.logic.stl.box_margin` ``min(x − x_min, x_max − x, y − y_min, y_max − y)``. A bare region
name ``g1`` means ``g1 > 0`` ("inside g1"). Predicates must be affine in ``x``, ``y`` plus at most one
region signal; operators ``! & | -> F[a,b] G[a,b] U[a,b]`` (unbounded ones run to the horizon's end,
rtamt's convention, as in :mod:`tlnav_lib.logic.stl`). The robustness is rtamt's, so the MILP's
robustness variable equals :func:`tlnav_lib.logic.stl.robustness` of the returned trajectory at the optimum.

Encoding (standard big-M, one binary per predicate instance and time step)
--------------------------------------------------------------------------
Negations are pushed to the predicates; a predicate is a conjunction of half-planes
``a·p_t + b >= ρ`` (a region: its four sides) and gets one binary ``z``: ``a·p_t + b >= ρ − M (1 − z)``
with a tight ``M`` from per-step position bounds (the box reachable from the start at rest within the
world). Conjunctions and disjunctions are linear constraints on continuous ``w ∈ [0, 1]``
(``w <= z_i``, ``w <= Σ z_i``), so only predicates carry binaries; parts of the formula that must hold
(the top conjunction, ``G`` below it) are written as hard constraints with no binary at all;
predicates that always or never hold within the bounds are folded away. The encoder is
:class:`tlnav_lib.tracking.stl_encoding.StlEncoder`, shared with the tracking MILP's timed rows
(:mod:`tlnav_lib.tracking.timed_rows`).

The map as STL
--------------
The walls of a grid map become axis-aligned rectangles (:func:`wall_rectangles`: maximal merges of
wall cells; rectangles no free cell touches are dropped, they cannot be reached without first
passing a kept one), grown by ``rho_min`` (+ tolerance), and safety is ``G[0,T] ¬wall_k`` for each.
Certified between samples as the tracking MILP does: per step ``k``, rectangle and side, one binary
puts both samples ``p_k, p_{k+1}`` and the ZOH Bézier control point ``p_k + v_k dt/2`` on the same
outer side, so the whole arc is at distance ``>= rho_min`` from the walls. The map's edge is a wall:
positions (and control points) stay ``rho_min`` inside it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import cvxpy as cp
import numpy as np

from ..errors import ConfigError, InfeasibleError, SolverError, SpecError
from ..logic.stl import (
    Always,
    And,
    Arith,
    Const,
    Eventually,
    Implies,
    Negate,
    Not,
    Num,
    Or,
    Predicate,
    Until,
    Var,
    box_margin,
    parse_stl,
    robustness,
)
from ..vehicle.dynamics import simulate_inputs, zoh_double_integrator
from ..vehicle.trajectory import CarriesTrajectory, Trajectory
from ..world.maps import Box, GridMap
from ..world.scenario import DISCRETIZATIONS, STL_MILP_OBJECTIVES
from . import highs
from .highs import highs_session
from .milp import HIGHS_DEFAULTS
from .stl_encoding import POSITION_SIGNALS, RowSet, StlEncoder, predicate_rows, row_range
from .stl_size import OutOfTime, check_horizon, check_wall_rows

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..logic.ltl import Formula as LtlFormula
    from ..logic.stl import Formula
    from ..world.scenario import ControllerSettings, Scenario

__all__ = [
    "StlMilpSettings", "StlMilpResult", "synthesize", "synthesize_scenario", "scenario_settings", "scenario_formula",
    "stl_horizon", "ltl_to_stl", "wall_rectangles", "stl_signals", "POSITION_SIGNALS", "OBJECTIVES", "DISCRETIZATIONS",
]

#: The objectives and discretisations (the scenario file's contract, :mod:`tlnav_lib.world.scenario`).
OBJECTIVES = STL_MILP_OBJECTIVES


@dataclass(frozen=True)
class StlMilpSettings:
    """Options of :func:`synthesize`.

    Attributes
    ----------
    horizon : int
        ``H``: number of steps; samples ``0..H`` at ``k · dt`` seconds.
    objective : {"robustness", "input"}
        ``"robustness"``: maximise the spec's robustness ρ (ties broken by a tiny input cost);
        ``"input"``: minimise ``q1 Σ‖u_k‖₁`` subject to ρ >= ``min_robustness``.
    min_robustness : float or None
        Lower bound on ρ in metres (0: the spec holds; 0.5: goals entered 0.5 m deep, like the
        tracking MILP's ``goal_margin_m``). None with ``"robustness"``: no bound (least violation).
    end_at_rest : bool
        ``v_H = 0``.
    discretization : {"zoh", "euler"}
        Exact zero-order hold (default) or forward Euler (``p⁺ = p + dt v``, ``v⁺ = v + dt u``,
        stlpy's ``DoubleIntegrator``). With Euler the straight segment between samples is certified.
    time_limit_s : float
        Time limit of the whole synthesis, seconds, building the MILP included: HiGHS gets what is
        left (its incumbent is returned with status ``"time_limit"``); a build that outlasts it
        returns status ``"no_solution"`` with the reason in ``warnings``. A MILP too large for
        :data:`~tlnav_lib.tracking.stl_size.MAX_STL_MILP_MEMORY_BYTES` (:func:`~tlnav_lib.tracking.stl_size.wall_rows_estimate`) is refused before it is built.
    mip_gap : float
        Relative MIP gap at which HiGHS stops.
    threads : int
        HiGHS threads.
    tolerance_m : float
        Extra growth of the wall rectangles and shrink of the world (metres) absorbing the solver's
        feasibility tolerance.
    continuous_safety : bool
        Also keep the ZOH Bézier control point on the safe side (the arc, not only the chord).
    simulate : bool
        Simulate the unicycle under the solution's accelerations.
    highs_options : mapping
        Extra HiGHS options.
    """

    horizon: int = 40
    objective: str = "robustness"
    min_robustness: float | None = 0.0
    end_at_rest: bool = True
    discretization: str = "zoh"
    time_limit_s: float = 60.0
    mip_gap: float = 1e-2
    threads: int = 1
    tolerance_m: float = 1e-3
    continuous_safety: bool = True
    simulate: bool = True
    highs_options: Any = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, (int, np.integer)) and not isinstance(self.horizon, bool) and self.horizon >= 1):
            raise ConfigError(f"StlMilpSettings.horizon must be a positive whole number of steps, got {self.horizon!r}")
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"StlMilpSettings.objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.discretization not in DISCRETIZATIONS:
            raise ConfigError(f"StlMilpSettings.discretization must be one of {', '.join(DISCRETIZATIONS)}, "
                             f"got {self.discretization!r}")
        if self.min_robustness is None and self.objective == "input":
            raise ConfigError("StlMilpSettings.min_robustness must be a number with objective 'input'")
        for name in ("time_limit_s", "mip_gap", "tolerance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"StlMilpSettings.{name} must be a non-negative number, got {v!r}")
        if not (isinstance(self.threads, int) and self.threads >= 1):
            raise ConfigError(f"StlMilpSettings.threads must be a positive integer, got {self.threads!r}")
        object.__setattr__(self, "highs_options", tuple(sorted(dict(self.highs_options).items())))


@dataclass(frozen=True)
class StlMilpResult(CarriesTrajectory):
    """A solution of the monolithic STL MILP (or why there is none).

    Attributes
    ----------
    status : str
        ``"optimal"`` (within ``mip_gap``), ``"time_limit"`` (an incumbent, ``gap`` says how good),
        ``"infeasible"`` or ``"no_solution"`` (time limit before any incumbent, or solver failure).
    formula : str
        The STL formula solved (bounds in samples), without the wall constraints.
    robustness : float
        The MILP's robustness variable ρ (m); NaN without a solution.
    robustness_check : float
        :func:`tlnav_lib.logic.stl.robustness` of the returned samples (m); equals ``robustness`` at the
        optimum with objective ``"robustness"``; ``>= robustness`` otherwise.
    J : float
        ``q1 Σ‖u_k‖₁`` of the solution (the input part of the tracking MILP's J).
    sum_u1 : float
        ``Σ‖u_k‖₁`` (m/s²).
    trajectory : Trajectory
        The samples ``t, x, y, vx, vy`` (s, m, m/s; shape (H+1,)) and the accelerations ``ax, ay``
        held over each step (m/s²; shape (H,)); every array empty without a solution. The
        read-only properties ``t, x, y, vx, vy, ax, ay`` and ``positions`` delegate to it.
    rho : dict
        ``safety``: min distance of the samples to the walls (m; NaN without a map), ``margin``:
        safety − rho_min, ``unicycle_safety``: the same for the simulated unicycle.
    sizes : dict
        ``variables``, ``binaries``, ``constraints`` (scalar rows), ``horizon``, ``wall_rectangles``
        (after dropping unreachable ones), ``wall_binaries``, ``spec_binaries``.
    timings : dict
        Seconds: ``build_s``, ``compile_s``, ``solve_s``, ``simulate_s``, ``total_s``.
    gap : float or None
        Relative MIP gap reached (HiGHS).
    mip_bound : float or None
        HiGHS's dual bound on the objective.
    unicycle : object or None
        :class:`~tlnav_lib.vehicle.dynamics.UnicycleTrajectory` under the solution's accelerations.
    walls : tuple of Box
        The wall rectangles (not grown).
    warnings : tuple of str
    """

    status: str
    formula: str
    robustness: float
    robustness_check: float
    J: float
    sum_u1: float
    trajectory: Trajectory
    rho: dict
    sizes: dict
    timings: dict
    gap: float | None = None
    mip_bound: float | None = None
    unicycle: Any = None
    walls: tuple = ()
    warnings: tuple = ()

    @property
    def solved(self) -> bool:
        """Whether a trajectory was found (optimal or at the time limit)."""
        return self.status in ("optimal", "time_limit")


    def to_json(self) -> dict:
        """Plain JSON-serialisable dictionary in the shape of ``tlnav plan``'s output."""
        num = lambda v: None if v is None or not math.isfinite(float(v)) else float(v)  # noqa: E731
        traj = uni = None
        if self.solved:
            traj = self.trajectory.to_json()
            if self.unicycle is not None:
                uni = {k: np.asarray(getattr(self.unicycle, k), float).tolist()
                       for k in ("t", "x", "y", "theta", "v", "omega")}
        return {
            "planner": "stl-milp", "status": self.status, "spec": self.formula,
            "robustness": num(self.robustness), "robustness_check": num(self.robustness_check),
            "trajectory": traj, "unicycle": uni, "rho": {k: num(v) for k, v in self.rho.items()},
            "J": num(self.J), "timings": {k: num(v) for k, v in self.timings.items()},
            "milp": {k: int(v) for k, v in self.sizes.items()} | {"status": self.status, "gap": num(self.gap)},
            "warnings": list(self.warnings),
        }


# ---------------------------------------------------------------------------------------------
# Walls as rectangles
# ---------------------------------------------------------------------------------------------
def wall_rectangles(grid_map: GridMap, *, reachable_only: bool = True) -> tuple[Box, ...]:
    """The walls of a grid map as axis-aligned rectangles in metres.

    Wall cells are merged greedily into maximal rectangles (runs along x, then grown along y while
    the whole run is wall). With ``reachable_only`` the rectangles that no free cell touches (8
    neighbours) are dropped: a path from free space reaches them only through a kept one. The
    map's edge is not included (callers keep positions inside the map).

    Parameters
    ----------
    grid_map : GridMap
    reachable_only : bool

    Returns
    -------
    tuple of Box
    """
    occ = np.asarray(grid_map.occupied, bool)
    nx_, ny_ = occ.shape
    used = np.zeros_like(occ)
    free = np.pad(~occ, 1, constant_values=False)
    near_free = np.zeros_like(occ)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            near_free |= free[1 + di: 1 + di + nx_, 1 + dj: 1 + dj + ny_]
    s = grid_map.cell_size
    out = []
    for j in range(ny_):
        for i in range(nx_):
            if not occ[i, j] or used[i, j]:
                continue
            i1 = i
            while i1 + 1 < nx_ and occ[i1 + 1, j] and not used[i1 + 1, j]:
                i1 += 1
            j1 = j
            while j1 + 1 < ny_ and occ[i:i1 + 1, j1 + 1].all() and not used[i:i1 + 1, j1 + 1].any():
                j1 += 1
            used[i:i1 + 1, j:j1 + 1] = True
            if reachable_only and not near_free[i:i1 + 1, j:j1 + 1].any():
                continue
            out.append(Box(i * s, (i1 + 1) * s, j * s, (j1 + 1) * s))
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# Signals and the LTL task
# ---------------------------------------------------------------------------------------------
def _boxes(regions: Mapping) -> dict[str, Box]:
    out = {}
    for name, r in (regions or {}).items():
        box = r if isinstance(r, Box) else getattr(r, "box", None)
        if not isinstance(box, Box):
            raise ConfigError(f"region {name!r} must be a Box or have a .box, got {r!r}")
        if name in POSITION_SIGNALS:
            raise SpecError(f"region name {name!r} clashes with the position signal {name!r} of the STL MILP")
        out[name] = box
    return out


def stl_signals(xy: ArrayLike, regions: Mapping) -> dict[str, np.ndarray]:
    """The signals the STL MILP's formulas read: ``x``, ``y`` and each region's box margin (m).

    Parameters
    ----------
    xy : array_like, shape (N, 2)
        Positions in metres.
    regions : mapping of str to Box (or objects with ``.box``)

    Returns
    -------
    dict of str to ndarray (N,)
    """
    p = np.asarray(xy, float).reshape(-1, 2)
    out = {"x": p[:, 0].copy(), "y": p[:, 1].copy()}
    for name, box in _boxes(regions).items():
        out[name] = box_margin(box, p)
    return out


def ltl_to_stl(spec: str | LtlFormula, regions: Iterable[str], *, obstacle: str = "obstacle") -> Formula:
    """The co-safe LTL task of a scenario as an STL formula over the horizon.

    ``F φ`` and ``φ U ψ`` become their unbounded STL forms (satisfied within the horizon), a
    region ``g`` becomes ``g > 0`` (inside, box margin). ``obstacle`` is the walls, which the MILP
    avoids by construction: ``!obstacle`` becomes ``true`` (and ``obstacle`` ``false``).

    Parameters
    ----------
    spec : str or tlnav_lib.logic.ltl.Formula
    regions : iterable of str
        The scenario's region names.
    obstacle : str

    Returns
    -------
    Formula
        A :mod:`tlnav_lib.logic.stl` formula (bounds in samples).

    Raises
    ------
    SpecError
        For ``X``, ``R``, ``W``, ``M`` and for ``G`` over an eventuality (``G F``, a recurrence),
        which have no bounded-horizon encoding here; the message names the operator.
    """
    from ..logic.ltl import parse_ltl, to_nnf

    names = set(regions)
    f = parse_ltl(spec, names | {obstacle}) if isinstance(spec, str) else spec
    text = str(f)

    def has_eventuality(g) -> bool:
        return g.op in ("F", "U", "M") or any(has_eventuality(c) for c in g.children)

    def conv(g):
        op = g.op
        if op in ("true", "false"):
            return Const(op == "true")
        if op == "ap":
            return Const(False) if g.name == obstacle else Predicate(Var(g.name), ">", Num(0.0))
        if op == "!":
            a = g.children[0]
            return Const(True) if a.name == obstacle else Not(conv(a))
        if op in ("&", "|"):
            a, b = (conv(c) for c in g.children)
            return _fold(op, a, b)
        if op == "F":
            a = conv(g.children[0])
            return a if isinstance(a, Const) else Eventually(a)
        if op == "G":
            if has_eventuality(g.children[0]):
                raise SpecError(f"in {text!r}: 'G' over an eventuality ({g}) is a recurrence (G F), which has no "
                                "finite-horizon STL MILP encoding; use a co-safe spec (F, U, G over regions only)")
            a = conv(g.children[0])
            return a if isinstance(a, Const) else Always(a)
        if op == "U":
            a, b = (conv(c) for c in g.children)
            return Until(a, b)
        raise SpecError(f"in {text!r}: operator {op!r} ({g}) is not supported by the STL MILP "
                        "(use ! & | -> F G U over regions)")

    return conv(to_nnf(f))


def _fold(op, a, b):
    if isinstance(a, Const) or isinstance(b, Const):
        c, other = (a, b) if isinstance(a, Const) else (b, a)
        if op == "&":
            return other if c.value else Const(False)
        return Const(True) if c.value else other
    return And(a, b) if op == "&" else Or(a, b)


# ---------------------------------------------------------------------------------------------
# The MILP
# ---------------------------------------------------------------------------------------------
def _reach(H: int, dt: float, u_max: float, v_max: float) -> np.ndarray:
    """Upper bound (m, per axis) on the distance from a start at rest after k steps, k = 0..H."""
    k = np.arange(H + 1)
    v = np.minimum(k * u_max * dt, v_max)
    d = np.zeros(H + 1)
    d[1:] = np.cumsum(0.5 * dt * (v[:-1] + v[1:]))
    return d


def _dynamics(dt: float, discretization: str):
    if discretization == "zoh":
        return zoh_double_integrator(dt)
    A = np.eye(4)
    A[0, 2] = A[1, 3] = dt
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = dt
    return A, B


def _walls_rows(rows: RowSet, walls, grow, lo, hi, qlo, qhi, H, dt, with_control, nz0, deadline: float = math.inf):
    """Per step, wall and side one binary; the points of the step on that side. Returns (#binaries, #hard).

    Raises OutOfTime when ``time.perf_counter()`` passes ``deadline`` (checked at every step)."""
    nz = nz0
    for k in range(H):
        if time.perf_counter() > deadline:
            raise OutOfTime(f"the wall rows of step {k} of {H}")
        pts = [(lo[k], hi[k], [(4 * k, 1.0)], [(4 * k + 1, 1.0)]),
               (lo[k + 1], hi[k + 1], [(4 * (k + 1), 1.0)], [(4 * (k + 1) + 1, 1.0)])]
        if with_control:
            pts.append((qlo[k], qhi[k], [(4 * k, 1.0), (4 * k + 2, dt / 2)], [(4 * k + 1, 1.0), (4 * k + 3, dt / 2)]))
        for w in walls:
            x0, x1, y0, y1 = w.x_min - grow, w.x_max + grow, w.y_min - grow, w.y_max + grow
            # side rows: (sign on x, sign on y, const): left x0 - x >= 0, right x - x1, below y0 - y, above y - y1
            sides = ((-1.0, 0.0, x0), (1.0, 0.0, -x1), (0.0, -1.0, y0), (0.0, 1.0, -y1))
            feasible, done = [], False
            for sx, sy, c in sides:
                mins, ok = [], True
                for plo, phi, _, _ in pts:
                    mn, mx = row_range((sx, sy, c), plo, phi)
                    if mx < 0:
                        ok = False
                        break
                    mins.append(mn)
                if not ok:
                    continue
                if min(mins) >= 0:
                    done = True  # the bounds already keep the step on this side
                    break
                feasible.append(((sx, sy, c), mins))
            if done:
                continue
            if not feasible:
                raise InfeasibleError(
                    f"step {k}: the reachable positions [{lo[k][0]:.2f}, {hi[k][0]:.2f}] x [{lo[k][1]:.2f}, {hi[k][1]:.2f}] m "
                    f"lie inside the wall rectangle [{w.x_min:g}, {w.x_max:g}] x [{w.y_min:g}, {w.y_max:g}] m grown by "
                    f"{grow:.3f} m: no safe trajectory from this start")
            single = len(feasible) == 1
            for (sx, sy, c), mins in feasible:
                zi = nz
                if not single:
                    nz += 1
                for (_, _, tx, ty), mn in zip(pts, mins):
                    if mn >= 0:
                        continue  # this point is on that side anyway
                    terms = [("x", i, sx * a) for i, a in tx] + [("x", i, sy * a) for i, a in ty]
                    if single:
                        rows.add(terms, c)
                    else:
                        rows.add(terms + [("z", zi, mn)], c - mn)  # side >= mn (1 - z)
            if not single:
                first = nz - len(feasible)
                rows.add([("z", first + n, 1.0) for n in range(len(feasible))], -1.0)
    return nz - nz0


def synthesize(spec: str | Formula, *, regions: Mapping, start: ArrayLike, controller: ControllerSettings,
               settings: StlMilpSettings | None = None, grid_map: GridMap | None = None,
               bounds: Sequence[float] | None = None) -> StlMilpResult:
    """Solve the STL synthesis MILP: a trajectory of the double integrator satisfying ``spec``.

    Parameters
    ----------
    spec : str or Formula
        STL over ``x``, ``y`` and the regions (text of :func:`tlnav_lib.logic.stl.parse_stl`, interval
        bounds in **seconds**, multiples of ``controller.dt``), or a formula with bounds in samples.
    regions : mapping of str to Box (or objects with ``.box``)
    start : (float, float)
        Start position (m); the vehicle starts at rest.
    controller : ControllerSettings
        ``dt`` (s), ``u_max`` (m/s²), ``v_max`` (m/s) per axis, ``rho_min`` (m, clearance from the
        walls of ``grid_map``), ``q1`` (weight of Σ‖u‖₁).
    settings : StlMilpSettings, optional
    grid_map : GridMap, optional
        The raw map: its walls become rectangles kept ``rho_min`` away, samples and ZOH arcs; the
        map's edge is a wall.
    bounds : (x_min, x_max, y_min, y_max), optional
        Position bounds (m) without a map (required then: big-M needs bounded positions).

    Returns
    -------
    StlMilpResult
        ``status`` says whether a trajectory was found; infeasibility is a status, not an error.

    Raises
    ------
    SpecError
        The formula reads unknown signals or has a non-affine predicate.
    InfeasibleError
        The start is too close to a wall or outside the bounds (named).
    SolverError
        HiGHS failed.
    """
    t_all = time.perf_counter()
    s = _setup(spec, regions, start, controller, settings or StlMilpSettings(), grid_map, bounds)
    deadline = t_all + float(s.settings.time_limit_s)  # the build counts against the time limit too
    t0 = time.perf_counter()
    rows = RowSet()
    enc = StlEncoder(s.boxes, s.lo, s.hi, s.rho_lo, s.rho_hi, rows, s.H)
    top = enc.encode(s.formula, 0, True, True)
    spec_binaries = enc.nz
    walls: tuple = ()
    wall_bins = 0
    if grid_map is not None:
        walls = wall_rectangles(grid_map)
        check_wall_rows(walls, s.rho_min + s.settings.tolerance_m, s.lo, s.hi, s.qlo, s.qhi, s.H, s.dt)
        try:
            wall_bins = _walls_rows(rows, walls, s.rho_min + s.settings.tolerance_m, s.lo, s.hi, s.qlo, s.qhi, s.H,
                                    s.dt, s.control_points, enc.nz, deadline)
        except OutOfTime as exc:
            return _out_of_time(s, walls, spec_binaries, t_all, exc.where)
    if top is False:
        return _failed("infeasible", s.formula, s.H, walls, spec_binaries, wall_bins, t_all,
                       ("the spec cannot hold within the horizon from this start (decided before solving)",))
    prog = _program(s, rows, enc.nz + wall_bins, enc.nw)
    build_s = time.perf_counter() - t0
    if time.perf_counter() > deadline:
        return _out_of_time(s, walls, spec_binaries, t_all, "the program (before compiling it)")
    status, compile_s, solve_s, info, values = _solve_highs(prog.problem, s.settings, prog.nz > 0, deadline)
    if status == "out_of_time":
        return _out_of_time(s, walls, spec_binaries, t_all, "compiling the program for HiGHS")
    timings = dict(build_s=build_s, compile_s=compile_s, solve_s=solve_s, simulate_s=0.0)
    sm = prog.problem.size_metrics
    sizes = dict(variables=int(sm.num_scalar_variables), binaries=int(prog.nz),
                 constraints=int(sm.num_scalar_eq_constr + sm.num_scalar_leq_constr), horizon=s.H,
                 wall_rectangles=len(walls), wall_binaries=int(wall_bins), spec_binaries=int(spec_binaries))
    return _result(s, prog, status, info, values, sizes, timings, walls, t_all)


@dataclass(frozen=True)
class _Setup:
    """What :func:`synthesize` reads: the formula, the limits and the bounds (m) of every step."""

    formula: Formula
    boxes: dict
    settings: StlMilpSettings
    controller: Any
    grid_map: GridMap | None
    H: int
    dt: float
    u_max: float
    v_max: float
    q1: float
    rho_min: float
    start: np.ndarray
    world: np.ndarray  # (2, 2): lower and upper corner of the allowed positions
    lo: np.ndarray  # (H+1, 2): per-step position bounds (reachable from the start at rest)
    hi: np.ndarray
    qlo: np.ndarray  # (H+1, 2): bounds of the ZOH control points
    qhi: np.ndarray
    rho_lo: float
    rho_hi: float

    @property
    def control_points(self) -> bool:
        """Whether the ZOH Bézier control points are kept safe too (the arc, not only the chord)."""
        return self.settings.continuous_safety and self.settings.discretization == "zoh"


def _setup(spec, regions, start, controller, settings: StlMilpSettings, grid_map, bounds) -> _Setup:
    """Parse, read the controller and bound the positions and the robustness (big-M needs them)."""
    boxes = _boxes(regions)
    dt, u_max, v_max = (float(getattr(controller, n)) for n in ("dt", "u_max", "v_max"))
    rho_min = float(controller.rho_min) if grid_map is not None else 0.0
    H = int(settings.horizon)
    check_horizon(H)
    formula = parse_stl(spec, set(boxes) | set(POSITION_SIGNALS), dt=dt) if isinstance(spec, str) else spec
    start = np.asarray(start, float).reshape(2)
    world = _world(grid_map, bounds, start, rho_min, settings.tolerance_m)
    d = _reach(H, dt, u_max, v_max)[:, None]
    lo = np.maximum(start - d, world[0])
    hi = np.minimum(start + d, world[1])
    qlo, qhi = np.maximum(lo - v_max * dt / 2, world[0]), np.minimum(hi + v_max * dt / 2, world[1])
    rho_lo, rho_hi = _rho_bounds(formula, boxes, world, settings)
    return _Setup(formula=formula, boxes=boxes, settings=settings, controller=controller, grid_map=grid_map, H=H,
                  dt=dt, u_max=u_max, v_max=v_max, q1=float(controller.q1), rho_min=rho_min, start=start,
                  world=world, lo=lo, hi=hi, qlo=qlo, qhi=qhi, rho_lo=rho_lo, rho_hi=rho_hi)


def _world(grid_map, bounds, start: np.ndarray, rho_min: float, tol: float) -> np.ndarray:
    """The allowed positions ``[[x_min, y_min], [x_max, y_max]]`` (m); the start must be inside."""
    if grid_map is not None:
        m = rho_min + tol
        world = np.array([[m, m], [grid_map.width - m, grid_map.height - m]])
        d0 = float(grid_map.signed_distance(start[None])[0])
        if d0 < rho_min + tol:
            raise InfeasibleError(f"the start ({start[0]:.2f}, {start[1]:.2f}) is {d0:.2f} m from the nearest wall or "
                                  f"the map's edge, less than rho_min = {rho_min:g} m (+ tolerance)")
    elif bounds is not None:
        b = [float(v) for v in bounds]
        world = np.array([[b[0], b[2]], [b[1], b[3]]])
    else:
        raise ConfigError("synthesize needs a grid_map or position bounds (x_min, x_max, y_min, y_max)")
    if not ((world[0] <= start) & (start <= world[1])).all():
        raise InfeasibleError(f"the start ({start[0]:.2f}, {start[1]:.2f}) is outside the allowed positions "
                              f"[{world[0, 0]:g}, {world[1, 0]:g}] x [{world[0, 1]:g}, {world[1, 1]:g}] m")
    return world


def _rho_bounds(formula, boxes, world: np.ndarray, settings: StlMilpSettings) -> tuple[float, float]:
    """Bounds on ρ (m): any predicate's value over the world bounds it; fixed with objective ``"input"``."""
    span = []
    stack = [formula]
    while stack:
        g = stack.pop()
        if isinstance(g, Predicate):
            for pos in (True, False):
                span += [row_range(r, world[0], world[1])[1] for r in predicate_rows(g, pos, boxes)[1]]
        for name in ("arg", "left", "right"):
            if hasattr(g, name) and not isinstance(getattr(g, name), (Var, Num, Arith, Negate)):
                stack.append(getattr(g, name))
    r_cap = max(span) if span else 0.0
    if settings.objective == "robustness":
        rho_lo = -r_cap if settings.min_robustness is None else float(settings.min_robustness)
        return rho_lo, max(r_cap, rho_lo)
    assert settings.min_robustness is not None  # StlMilpSettings requires it with objective 'input'
    return float(settings.min_robustness), float(settings.min_robustness)


@dataclass(frozen=True)
class _Program:
    """The cvxpy problem of :func:`synthesize` and the variables its result reads."""

    problem: cp.Problem
    x: cp.Variable  # (H+1, 4): px, py, vx, vy
    u: cp.Variable  # (H, 2): ax, ay
    rho: cp.Variable | None  # None: ρ fixed to rho_lo (objective "input")
    nz: int  # binaries: the spec's and the walls'


def _program(s: _Setup, rows: RowSet, nz: int, nw: int) -> _Program:
    """Variables with their bounds, the dynamics, the encoded rows and the objective."""
    H = s.H
    xlb = np.concatenate([s.lo, np.full((H + 1, 2), -s.v_max)], axis=1)
    xub = np.concatenate([s.hi, np.full((H + 1, 2), s.v_max)], axis=1)
    xlb[0] = xub[0] = [s.start[0], s.start[1], 0.0, 0.0]
    if s.settings.end_at_rest:
        xlb[H, 2:] = xub[H, 2:] = 0.0
    x = cp.Variable((H + 1, 4), name="x", bounds=[xlb, xub])
    u = cp.Variable((H, 2), name="u", bounds=[np.full((H, 2), -s.u_max), np.full((H, 2), s.u_max)])
    z = cp.Variable(nz, name="z", boolean=True) if nz else None
    w = cp.Variable(nw, name="w", bounds=[np.zeros(nw), np.ones(nw)]) if nw else None
    rho = cp.Variable(name="rho", bounds=[s.rho_lo, s.rho_hi]) if s.settings.objective == "robustness" else None
    A, B = _dynamics(s.dt, s.settings.discretization)
    cons = [x[1:] == x[:-1] @ A.T + u @ B.T]
    if s.control_points and s.grid_map is not None:  # the control points stay inside the map too
        q = x[:-1, 0:2] + (s.dt / 2) * x[:-1, 2:4]
        cons += [q >= s.world[0], q <= s.world[1]]
    if rows.const:
        cons.append(_rows_constraint(rows, x, z, w, rho, s.rho_lo, H))
    effort = s.q1 * cp.sum(cp.abs(u))
    objective: cp.Maximize | cp.Minimize
    if rho is not None:
        eps = 1e-3 / max(1.0, s.q1 * 2 * H * s.u_max)  # tie-break: at most 1 mm of robustness
        objective = cp.Maximize(rho - eps * effort)
    else:
        objective = cp.Minimize(effort)
    return _Program(cp.Problem(objective, cons), x, u, rho, nz)


def _rows_constraint(rows: RowSet, x, z, w, rho, rho_fixed: float, H: int):
    """The rows of the spec and the walls as one vector constraint ``A_x x + A_z z + A_w w + a ρ + c >= 0``."""
    expr = rows.matrix("x", 4 * (H + 1)) @ cp.reshape(x, (4 * (H + 1),), order="C") + np.array(rows.const)
    if z is not None:
        expr = expr + rows.matrix("z", z.size) @ z
    if w is not None:
        expr = expr + rows.matrix("w", w.size) @ w
    rc = np.asarray(rows.matrix("rho", 1).todense()).ravel()
    if rho is not None:
        expr = expr + rc * rho
    else:
        expr = expr + rc * rho_fixed
    return expr >= 0


def _result(s: _Setup, prog: _Program, status: str, info, values, sizes: dict, timings: dict, walls: tuple,
            t_all: float) -> StlMilpResult:
    """The solution read back, checked (robustness of the samples) and simulated."""
    if values is None:
        timings["total_s"] = time.perf_counter() - t_all
        return StlMilpResult(status=status, formula=str(s.formula), robustness=math.nan, robustness_check=math.nan,
                             J=math.nan, sum_u1=math.nan, trajectory=Trajectory.empty(),
                             rho=dict(safety=math.nan, margin=math.nan, unicycle_safety=math.nan),
                             sizes=sizes, timings=timings, walls=walls)
    X, U = values[prog.x], values[prog.u]
    rho_val = float(values[prog.rho]) if prog.rho is not None else s.rho_lo
    pos = X[:, :2]
    check = robustness(s.formula, stl_signals(pos, s.boxes))
    sum_u1 = float(np.abs(U).sum())
    uni, uni_d = None, math.nan
    grid_map = s.grid_map
    if s.settings.simulate:
        t1 = time.perf_counter()
        uni = simulate_inputs(X, U, s.controller)
        if uni is not None and grid_map is not None:
            uni_d = float(np.min(grid_map.signed_distance(np.stack([uni.x, uni.y], axis=1))))
        timings["simulate_s"] = time.perf_counter() - t1
    safety = float(np.min(grid_map.signed_distance(pos))) if grid_map is not None else math.nan
    gap = getattr(info, "mip_gap", None) if prog.nz else 0.0
    bound = getattr(info, "mip_dual_bound", None) if prog.nz else None
    timings["total_s"] = time.perf_counter() - t_all
    return StlMilpResult(
        status=status, formula=str(s.formula), robustness=rho_val, robustness_check=float(check),
        J=s.q1 * sum_u1, sum_u1=sum_u1, trajectory=Trajectory.from_states(np.arange(s.H + 1) * s.dt, X.copy(), U.copy()),
        rho=dict(safety=safety, margin=safety - s.rho_min, unicycle_safety=uni_d),
        sizes=sizes, timings=timings, gap=None if gap is None or not math.isfinite(gap) else float(gap),
        mip_bound=None if bound is None or not math.isfinite(bound) else float(bound),
        unicycle=uni, walls=walls,
    )


def _failed(status, formula, H, walls, spec_bins, wall_bins, t_all, warnings) -> StlMilpResult:
    sizes = dict(variables=0, binaries=int(spec_bins + wall_bins), constraints=0, horizon=H, wall_rectangles=len(walls),
                 wall_binaries=int(wall_bins), spec_binaries=int(spec_bins))
    return StlMilpResult(status=status, formula=str(formula), robustness=math.nan, robustness_check=math.nan,
                         J=math.nan, sum_u1=math.nan, trajectory=Trajectory.empty(),
                         rho=dict(safety=math.nan, margin=math.nan, unicycle_safety=math.nan), sizes=sizes,
                         timings=dict(build_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0,
                                      total_s=time.perf_counter() - t_all),
                         walls=walls, warnings=tuple(warnings))


def _out_of_time(s: "_Setup", walls, spec_bins: int, t_all: float, where: str) -> StlMilpResult:
    """The result of a build that used up the time limit: status ``no_solution`` (as HiGHS's time limit without
    an incumbent), no trajectory, the reason in its warnings."""
    return _failed("no_solution", s.formula, s.H, walls, spec_bins, 0, t_all,
                   (f"the time limit of {float(s.settings.time_limit_s):g} s passed while building the MILP "
                    f"({where}), before HiGHS could start: no trajectory; shorten the horizon or raise the time "
                    "limit",))


def _solve_highs(problem: cp.Problem, settings: StlMilpSettings, mip: bool, deadline: float = math.inf):
    """Compile with cvxpy, solve with HiGHS quietly; keep the incumbent at a time limit.

    HiGHS gets the time left until ``deadline`` (at most ``settings.time_limit_s``); none left after
    compiling: status ``"out_of_time"``, not solved.

    Returns (status, compile seconds, solve seconds, HiGHS info, {variable: value} or None).
    """
    opts = dict(time_limit=float(settings.time_limit_s), threads=int(settings.threads))
    if mip:
        opts["mip_rel_gap"] = float(settings.mip_gap)
        opts.update(HIGHS_DEFAULTS)
    opts.update(dict(settings.highs_options))
    t0 = time.perf_counter()
    data, chain, inverse = problem.get_problem_data(cp.HIGHS, canon_backend=cp.SCIPY_CANON_BACKEND)
    compile_s = time.perf_counter() - t0
    left = deadline - time.perf_counter()
    if left <= 0:
        return "out_of_time", compile_s, 0.0, None, None
    opts["time_limit"] = min(float(opts["time_limit"]), left)
    t0 = time.perf_counter()
    try:
        with highs_session():
            raw = highs.solve_via_data(chain.solver, data, False, False, dict(opts))
    except cp.error.SolverError as exc:
        raise SolverError(f"HiGHS failed on the STL MILP: {exc}") from None
    solve_s = time.perf_counter() - t0
    info, model_status = raw.get("info"), str(raw.get("model_status"))
    if "Infeasible" in model_status:
        return "infeasible", compile_s, solve_s, info, None
    has_point = getattr(info, "primal_solution_status", 0) == 2
    if "Optimal" in model_status or ("TimeLimit" in model_status and has_point):
        col = np.asarray(raw["solution"].col_value, float)
        offsets = data[cp.settings.PARAM_PROB].var_id_to_col
        values = {}
        for var in problem.variables():
            start = offsets[var.id]
            values[var] = col[start:start + var.size].reshape(var.shape, order="F") if var.shape else col[start]
        return ("optimal" if "Optimal" in model_status else "time_limit"), compile_s, solve_s, info, values
    return "no_solution", compile_s, solve_s, info, None


def stl_horizon(formula) -> int | None:
    """Samples after ``t = 0`` that the formula reads (its bounded horizon), None if an operator is unbounded.

    ``G[a,b] φ`` and ``F[a,b] φ`` read ``b + horizon(φ)``, ``φ U[a,b] ψ`` ``b + max``; predicates 0.

    Parameters
    ----------
    formula : Formula
        A parsed STL formula (:func:`tlnav_lib.logic.stl.parse_stl`), bounds in samples.

    Returns
    -------
    int or None
        Samples (steps of ``dt``).
    """
    if isinstance(formula, (Const, Predicate)):
        return 0
    if isinstance(formula, Not):
        return stl_horizon(formula.arg)
    if isinstance(formula, (And, Or, Implies, Until)):
        a, b = stl_horizon(formula.left), stl_horizon(formula.right)
        if a is None or b is None:
            return None
        if isinstance(formula, Until):
            return None if formula.hi is None else formula.hi + max(a, b)
        return max(a, b)
    if isinstance(formula, (Always, Eventually)):
        a = stl_horizon(formula.arg)
        return None if a is None or formula.hi is None else formula.hi + a
    raise SpecError(f"not an STL formula: {formula!r}")


def scenario_formula(scenario: Scenario, *, spec: str | LtlFormula | None = None, stl: str | None = None) -> Formula:
    """The formula the STL MILP solves for a scenario (bounds in samples).

    ``stl`` (text, bounds in seconds), else the LTL ``spec`` (:func:`ltl_to_stl`), else the
    scenario's ``[spec] stl``, else its LTL spec. A timed spec (:func:`tlnav_lib.logic.timed.is_timed`) is
    read by :func:`tlnav_lib.tracking.timed_rows.timed_milp_formula`.

    Parameters
    ----------
    scenario : Scenario
        Gives the regions, the controller's ``dt`` (s) and the default specs.
    spec : str, optional
        An LTL (or timed) spec in tlnav's syntax, translated by :func:`ltl_to_stl`; used when
        ``stl`` is not given.
    stl : str, optional
        STL text over the region and position signals, bounds in seconds (converted to samples
        of ``dt``); takes precedence over ``spec``.

    Returns
    -------
    Formula
    """
    from ..logic.timed import is_timed
    from .timed_rows import timed_milp_formula

    names = set(scenario.regions) | set(POSITION_SIGNALS)
    if stl is not None:
        return parse_stl(stl, names, dt=scenario.controller.dt)
    ltl = spec if spec is not None else (None if getattr(scenario, "stl", None) else scenario.spec)
    # a timed spec (tlnav_lib.logic.timed): its STL, obstacle left to the walls' constraints
    if isinstance(ltl, str) and is_timed(ltl):
        return timed_milp_formula(ltl, scenario.regions, scenario.controller.dt)
    if spec is not None:
        return ltl_to_stl(spec, scenario.regions)
    stl_text = getattr(scenario, "stl", None)
    if stl_text:
        return parse_stl(stl_text, names, dt=scenario.controller.dt)
    return ltl_to_stl(scenario.spec, scenario.regions)


def scenario_settings(scenario: Scenario, *, horizon: int | None = None, time_limit_s: float | None = None,
                      formula: Formula | None = None, **changes: Any) -> StlMilpSettings:
    """:class:`StlMilpSettings` from a scenario's ``[stl_milp]`` table and ``[controller] discretization``.

    Parameters
    ----------
    scenario : Scenario
    horizon : int, optional
        Steps; overrides ``[stl_milp] horizon``. Without either: the formula's bounded horizon
        (:func:`stl_horizon`), else :class:`StlMilpSettings`'s default (40).
    time_limit_s : float, optional
        Seconds; overrides ``[stl_milp] time_limit_s``.
    formula : Formula, optional
        The formula solved (for its horizon).
    **changes
        Other :class:`StlMilpSettings` fields.

    Returns
    -------
    StlMilpSettings
    """
    table = dict(getattr(scenario, "stl_milp", None) or {})
    kw = {k: table[k] for k in ("objective", "end_at_rest", "time_limit_s", "min_robustness") if k in table}
    kw["discretization"] = getattr(scenario.controller, "discretization", "zoh")
    H = horizon if horizon is not None else table.get("horizon")
    if H is None and formula is not None:
        H = stl_horizon(formula) or None
    if H is not None:
        kw["horizon"] = int(H)
    if time_limit_s is not None:
        kw["time_limit_s"] = float(time_limit_s)
    kw.update(changes)
    return StlMilpSettings(**kw)


def synthesize_scenario(scenario: Scenario, settings: StlMilpSettings | None = None, *,
                        spec: str | LtlFormula | None = None, stl: str | None = None) -> StlMilpResult:
    """The scenario's task solved monolithically: its spec and its walls (or world box) as one MILP.

    Parameters
    ----------
    scenario : Scenario
        Map (walls, ``rho_min`` from them) or ``[world]`` box (positions bounded to it), start,
        regions and controller settings.
    settings : StlMilpSettings, optional
        Default: :func:`scenario_settings` (the scenario's ``[stl_milp]`` table and
        discretisation).
    spec : str, optional
        LTL instead of the scenario's spec (translated by :func:`ltl_to_stl`).
    stl : str, optional
        An STL spec (bounds in seconds) instead of the scenario's; see :func:`scenario_formula`.

    Returns
    -------
    StlMilpResult
    """
    formula = scenario_formula(scenario, spec=spec, stl=stl)
    if settings is None:
        settings = scenario_settings(scenario, formula=formula)
    world = getattr(scenario, "world", None)
    return synthesize(formula, regions=scenario.regions, start=scenario.start, controller=scenario.controller,
                      settings=settings, grid_map=None if world is not None else scenario.grid_map,
                      bounds=None if world is None else world.as_list())
