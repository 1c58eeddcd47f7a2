"""Solving a built tracking MILP: compile once for HiGHS (:class:`_Compiled`), the MIP start, our
branch and bound (:mod:`tlnav_lib.tracking.bnb`) or HiGHS's MILP (``_solve_milp``), warm starts,
the previews' fixed binaries (``_solve_fixed``) and the diagnosis of an infeasible MILP
(``_diagnose``). :class:`_Context` is what the windows of one round share. Private to
:mod:`tlnav_lib.tracking`.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
from cvxpy import settings as cps

from ..errors import ConfigError, SolverError, TimeLimitError, TlnavError
from ..world.maps import GridMap
from ..world.scenario import ControllerSettings
from . import bnb, highs
from .geometry import _box_str, _fmt
from .highs import highs_session
from .rows import _build, _Built, _weights, _Window
from .settings import HIGHS_DEFAULTS, MilpSettings

__all__: list[str] = []  # private helpers of the tracking MILP (tlnav_lib.tracking.milp)


def _rounded_boxes(relaxed: _Built, shr: np.ndarray | None, chain: np.ndarray, dt: float) -> np.ndarray:
    """Box per segment (H,) for the MIP start: the candidate the LP relaxation's points leave least.

    For each (segment, candidate box) pair, how far (L∞, m) the relaxed solution's ``y_k``,
    ``y_{k+1}`` and Bézier control point lie outside the box; each segment takes its best box
    (the box sequence's own box on ties).
    """
    assert shr is not None  # a MIP start is made only with safety, where the boxes exist
    X = np.asarray(relaxed.x.value, float)
    H = len(X) - 1
    ps, pb = relaxed.pair_seg, relaxed.pair_box
    pts = [X[ps, :2], X[ps + 1, :2], X[ps, :2] + 0.5 * dt * X[ps, 2:]]
    b = shr[pb]
    out = np.zeros(len(ps))
    for p in pts:
        out = np.maximum(out, np.maximum.reduce([b[:, 0] - p[:, 0], p[:, 0] - b[:, 1], b[:, 2] - p[:, 1], p[:, 1] - b[:, 3]]))
    out = out - 1e-9 * (pb == chain[ps])  # ties: the sequence's box
    best = np.full(H, np.inf)
    np.minimum.at(best, ps, out)
    choose = chain.copy()
    hit = out <= best[ps]
    choose[ps[hit]] = pb[hit]
    return choose


def _start_binaries(built: _Built, chain) -> dict:
    """MIP start: {variable: values} choosing each segment's box of ``chain`` and each goal's centre sample.

    A segment whose ``chain`` box is not one of its candidates starts in its first candidate.
    """
    out = {}
    if built.z is not None and chain is not None:
        choice = built.choice_of_pair >= 0
        ps, pb = built.pair_seg, built.pair_box
        want = np.asarray(chain)[ps]
        has = np.zeros(int(ps.max()) + 1 if len(ps) else 0, bool)
        np.logical_or.at(has, ps, pb == want)
        first = np.r_[True, ps[1:] != ps[:-1]]  # the first candidate of each segment
        pick = np.where(has[ps], pb == want, first)
        val = np.zeros(int(choice.sum()))
        val[built.choice_of_pair[choice]] = pick[choice].astype(float)
        out[built.z] = val
    if built.zg is not None:
        val = np.concatenate([(ks == c).astype(float) for ks, c in zip(built.goal_windows, built.goal_centres)])
        out[built.zg] = val
    return out


def _highs_options(built: _Built, settings: MilpSettings) -> dict:
    opts = dict(time_limit=float(settings.time_limit_s), threads=int(settings.threads))
    if built.num_binaries:
        opts["mip_rel_gap"] = float(settings.mip_gap)
        opts.update(HIGHS_DEFAULTS)
    opts.update(dict(settings.highs_options))
    return opts


class _Compiled:
    """A built problem compiled once for HiGHS (cvxpy ``get_problem_data``).

    Its LP relaxation (integrality dropped) and the MILP itself (with a start) are solved from the
    same data, and a problem whose q1, q2 Parameters changed is re-compiled from cvxpy's DPP cache.
    """

    def __init__(self, built: _Built):
        self.built = built
        self.compile_s = 0.0
        self.refresh()

    def refresh(self):
        """(Re-)compile: after q1, q2 changed only the parameters are applied again."""
        t0 = time.perf_counter()
        self.data, self.chain, self.inverse = self.built.problem.get_problem_data(cp.HIGHS)
        self.col = self.data[cps.PARAM_PROB].var_id_to_col
        if self.built.x_bounds is not None:  # a kept problem: the state bounds of its current parameters
            x, c0 = self.built.x, self.col[self.built.x.id]
            for k, b, inf in zip((cps.LOWER_BOUNDS, cps.UPPER_BOUNDS), self.built.x_bounds, (-np.inf, np.inf)):
                n = self.data["c"].shape[0]
                arr = np.full(n, inf) if self.data.get(k) is None else np.array(self.data[k], float)
                arr[c0 : c0 + x.size] = np.ravel(b, order="F")
                self.data[k] = arr
        self.compile_s = time.perf_counter() - t0

    def _start_vector(self, start) -> np.ndarray:
        if isinstance(start, np.ndarray):  # every column's value (a solution of this compiled problem)
            return start
        values = np.zeros(self.data["c"].shape[0])
        for var, val in start.items():
            values[self.col[var.id] : self.col[var.id] + var.size] = np.ravel(val, order="F")
        return values

    def solve(self, opts: dict, start: dict | np.ndarray | None = None, relax: bool = False,
              fix: dict | None = None) -> tuple[str, float]:
        """Solve with HiGHS (the LP relaxation if ``relax``); returns (cvxpy status, seconds in HiGHS).

        ``start`` maps variables to start values (HiGHS completes a partial start with an LP), or is
        the value of every column (:attr:`col_value` of an earlier solve of the same compiled problem).
        ``fix`` maps binary variables to 0/1 values: their columns are fixed there and integrality
        is dropped, so the solve is an LP (every binary must be fixed: see :meth:`Tracker.preview`).
        """
        import highspy

        data = self.data
        if (relax or fix) and (data[cps.BOOL_IDX] or data[cps.INT_IDX]):
            data = dict(data)
            idx = np.asarray(data[cps.BOOL_IDX], dtype=int)
            n = data["c"].shape[0]
            lb = np.full(n, -np.inf) if data[cps.LOWER_BOUNDS] is None else np.array(data[cps.LOWER_BOUNDS], float)
            ub = np.full(n, np.inf) if data[cps.UPPER_BOUNDS] is None else np.array(data[cps.UPPER_BOUNDS], float)
            lb[idx], ub[idx] = np.maximum(lb[idx], 0.0), np.minimum(ub[idx], 1.0)
            for var, val in (fix or {}).items():
                c0 = self.col[var.id]
                lb[c0 : c0 + var.size] = ub[c0 : c0 + var.size] = np.ravel(val, order="F")
            data[cps.LOWER_BOUNDS], data[cps.UPPER_BOUNDS] = lb, ub
            data[cps.BOOL_IDX], data[cps.INT_IDX] = [], []
            opts = {k: v for k, v in opts.items() if not k.startswith("mip_")}
        solver = self.chain.solver
        cache = None
        start = start if start is not None and len(start) else None
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = self._start_vector(start).tolist()
            sol.value_valid = True
            cache = {solver.name(): (None, None, {"model_status": "kOptimal", "solution": sol})}
        t0 = time.perf_counter()
        with highs_session():
            try:
                raw = highs.solve_via_data(solver, data, start is not None, False, dict(opts), solver_cache=cache)
            except cp.error.SolverError as exc:
                raise SolverError(f"HiGHS failed on the tracking MILP: {exc}") from None
            except ValueError as exc:
                raise ConfigError(f"bad HiGHS option in MilpSettings.highs_options: {exc}") from None
        solve_s = time.perf_counter() - t0
        _unpack(self.built.problem, raw, self.chain, self.inverse)
        found = raw.get("solution") if isinstance(raw, dict) else None
        self.col_value = np.asarray(found.col_value, float) if found is not None and found.value_valid else None
        return self.built.problem.status, solve_s


def _unpack(problem: cp.Problem, raw, chain, inverse) -> None:
    """``problem.unpack_results``, without cvxpy's "Solution may be inaccurate" warning.

    cvxpy warns on every status it counts as inaccurate, HiGHS's time limit among them. The
    library does not print: a time limit is said in the result's status and warnings instead
    (:func:`_solve_milp`), and a point HiGHS left there is checked before it is used.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
        problem.unpack_results(raw, chain, inverse)


def _solve(built: _Built, settings: MilpSettings, chain=None) -> tuple[str, float, float]:
    """Compile and solve with HiGHS, starting from the boxes ``chain`` if given (``settings.mip_start``);
    returns (status, compile seconds, solve seconds)."""
    comp = built.compiled = built.compiled or _Compiled(built)
    start = _start_binaries(built, chain) if (settings.mip_start and built.num_binaries and chain is not None) else {}
    status, solve_s = comp.solve(_highs_options(built, settings), start)
    return status, comp.compile_s, solve_s


def _mip_bound(built: _Built) -> float | None:
    if not built.num_binaries:
        return None
    if built.proven_bound is not None:  # our own proof: the LP relaxation, or our branch and bound
        return built.proven_bound
    info = built.problem.solver_stats.extra_stats if built.problem.solver_stats is not None else None
    b = getattr(info, "mip_dual_bound", None)
    return float(b) if b is not None and math.isfinite(b) else None


@dataclass
class _Context:
    """What the windows of one round of Algorithm 1 share."""

    grid_map: GridMap
    controller: ControllerSettings
    settings: MilpSettings
    shr: np.ndarray | None
    cands: list | None
    chain: np.ndarray | None
    margin: float
    timings: dict
    raw: np.ndarray | None = None  # the obstacle-free boxes before shrinking (B, 4), with shr
    labels: Any = None  # LabelBounds of the whole horizon, or None
    loop_start: int | None = None
    notes: list = field(default_factory=list)
    loop_point: Any = None
    reuse: dict | None = None  # Tracker's compiled whole-horizon problems, by structure
    timing: Any = None  # track(timing=...): extra constraints of a timed spec, or None
    fixed: Any = None  # Tracker.preview: (box per segment, goal binaries or None) to fix, else None
    warm: Any = None  # the same, of the previous solution: the MILP's start where it fits (HiGHS's path: no LP relaxation)

    @property
    def rho_min(self) -> float:
        """The controller's ``rho_min`` (m)."""
        return float(self.controller.rho_min)


def _solve_milp(ctx: _Context, built: _Built, comp: _Compiled, opts: dict, chain, infeasible, offset: int,
                n_seg: int) -> float | None:
    """The MILP of one window; returns the LP bound or None.

    Its MIP start: the preview's solution of this very MILP (same q1, q2 and margin), else the
    previous solution's boxes (``ctx.warm``, where they fit and ``lp_bound`` is not asked for: no LP
    relaxation), else the rounded LP relaxation's boxes. Solved by our branch and bound
    (:func:`_branch_and_bound`, up to :data:`_BNB_MAX_BINARIES` binaries), else by HiGHS's MILP
    after :func:`_complete_start`; either ends early where the start is within the gap of the
    LP relaxation."""
    settings = ctx.settings
    start_vals: dict | np.ndarray = {}
    lp: float | None = None
    built.proven_bound = None
    built.time_limit_gap = None
    use_bnb = settings.branch_and_bound and 0 < built.num_binaries <= _BNB_MAX_BINARIES  # our search, else HiGHS's MILP
    hit, built.relaxed = built.relaxed, None
    previous = False  # the start comes from a previous solution
    if hit is not None and hit[0] == (*_weights(built), built.values):
        # the preview just solved this relaxation (HiGHS is deterministic): its rounded boxes, or
        # (warm_start) its solution of this very MILP (every column given, no completion LP)
        _, lp, start_vals, (fixed_J, fixed_values, fixed_status) = hit
        previous = isinstance(start_vals, np.ndarray)
        if previous and lp is not None and bnb.within_gap(fixed_J, lp, settings.mip_gap):
            # the preview's LP with the previous boxes is within the gap already: proven, no MILP
            for v, value in fixed_values.items():
                v.value = value
            built.problem._status = fixed_status  # cvxpy has no setter: the status of the solve whose values these are
            built.proven_bound = lp
            return lp
    elif (built.num_binaries and settings.mip_start and settings.warm_start and not settings.lp_bound and ctx.warm is not None
          and (start_vals := _warm_start(built, ctx.warm))):
        previous = True  # the previous solution's boxes: no LP relaxation (its bound is not asked for)
    elif built.num_binaries and (settings.mip_start or settings.lp_bound) and not use_bnb:
        # The LP relaxation (the same compiled problem without integrality): its optimum is a lower
        # bound on J, and rounding its box weights geometrically gives the MIP start.
        t1 = time.perf_counter()
        st, _ = comp.solve(opts, relax=True)
        ctx.timings["lp_relaxation_s"] += time.perf_counter() - t1
        if st in (cp.INFEASIBLE, cps.INFEASIBLE_OR_UNBOUNDED):
            raise infeasible()
        if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            lp = float(built.problem.value)
            if settings.mip_start and chain is not None:
                start_vals = _start_binaries(built, _rounded_boxes(built, ctx.shr, chain, float(ctx.controller.dt)))
    if use_bnb:
        t_bnb = time.perf_counter()
        done, lp, start_vals = _branch_and_bound(ctx, built, comp, chain, infeasible, start_vals, lp)
        if done:
            return lp
        # HiGHS's MILP goes on from the search's incumbent, in the time left
        opts = {**opts, "time_limit": max(float(settings.time_limit_s) - (time.perf_counter() - t_bnb), 1.0)}
    elif lp is not None and isinstance(start_vals, dict) and start_vals:
        done, start_vals = _complete_start(ctx, built, comp, opts, start_vals, lp)
        if done:
            return lp
    if previous:
        # from a previous solution HiGHS fixes columns by reduced cost and restarts its root, which
        # costs more than it saves on these problems (measured on the paper's maps)
        opts = {"mip_allow_restart": False, **opts}
    status, s_s = comp.solve(opts, start_vals)
    ctx.timings["solve_s"] += s_s
    if status in (cp.INFEASIBLE, cps.INFEASIBLE_OR_UNBOUNDED):
        raise infeasible()
    val = math.inf
    if status == cp.USER_LIMIT:
        bound = _mip_bound(built)
        val = float(built.problem.value) if built.x.value is not None and _satisfies(built) else math.inf
        val = _better_of_chain(ctx, built, comp, opts, chain, val)
    if math.isfinite(val):
        gap = (val - bound) / max(abs(val), 1e-9) if bound is not None else math.nan
        built.time_limit_gap = gap
        ctx.notes.append(
            f"HiGHS reached its time limit ({settings.time_limit_s:g} s) with a solution"
            + (f" within {100 * gap:.1f} % of the optimum" if math.isfinite(gap) else "")
            + f" (steps {offset}..{offset + n_seg}); it is as safe as an optimal one"
        )
    elif status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or built.x.value is None:
        err = TimeLimitError if status == cp.USER_LIMIT else SolverError
        raise err(
            f"HiGHS stopped with status '{status}' without a usable solution of the tracking MILP "
            f"(horizon {n_seg}, {built.num_binaries} binaries, time limit {settings.time_limit_s:g} s): "
            "raise the time limit (tlnav plan --time-limit, MilpSettings.time_limit_s) or lower switch_steps / candidates_per_step"
        )
    return lp


#: Nodes (LPs) of :func:`_branch_and_bound` before HiGHS's MILP takes over from its incumbent:
#: a node costs about 2.5 ms, a HiGHS window 0.3-1.3 s. Measured on 91 windows of 24
#: street and game map tasks, 86 finish within 100 nodes (median 10); on those 24 tasks a limit
#: of 300 took 69.7 s against 70.6 s in all (some windows faster, others slower), so 100 stays.
_BNB_MAX_NODES = 100


#: Larger MILPs go to HiGHS's MILP at once: on single-window tasks with 111 and 134 binaries
#: (ost003d), our search handing over to HiGHS after 100 nodes took 5.1 and 15.8 s where HiGHS's
#: own MILP took 4.7 and 15.3 s (with the search's geometric branching); up to 96
#: binaries (the paper's maps, every window of the street maps) the search wins.
_BNB_MAX_BINARIES = 96


def _branch_and_bound(ctx: _Context, built: _Built, comp: _Compiled, chain, infeasible, start_vals: dict | np.ndarray,
                      lp: float | None) -> tuple[bool, float | None, dict | np.ndarray]:
    """Our own LP-based branch and bound (:mod:`tlnav_lib.tracking.bnb`) on the compiled MILP.

    Its root is the LP relaxation (its optimum is ``lp`` unless a preview gave it, and its rounded
    boxes are the start when ``start_vals`` is empty); the start, completed by an LP, is the first
    incumbent. Returns (True, lp, _) with the problem's variables at the solution proven within
    ``mip_gap`` (its bound in ``built.proven_bound``), or (False, lp, start for HiGHS: the
    search's incumbent, every column, or ``start_vals``) when the search needed more than
    :data:`_BNB_MAX_NODES` nodes, ran out of time, or an LP failed. Raises ``infeasible()`` where
    the relaxation or every branch is infeasible.
    """
    s = ctx.settings
    t0 = time.perf_counter()
    with highs_session():
        try:
            search = bnb.Search(comp.data, float(s.time_limit_s))
        except ValueError:  # general integers: HiGHS's MILP
            return False, lp, start_vals
        with search.running():
            st, raw = search.root()
    ctx.timings["lp_relaxation_s"] += time.perf_counter() - t0
    if st == "infeasible":
        raise infeasible()
    if st != "optimal" or raw is None:
        return False, lp, start_vals
    t1 = time.perf_counter()
    _unpack(built.problem, raw, comp.chain, comp.inverse)  # the relaxation's values: the rounding reads them
    offset = float(built.problem.value) - search.root_value  # cvxpy's constant, outside HiGHS's objective
    if lp is None:
        lp = float(built.problem.value)
    has_start = isinstance(start_vals, np.ndarray) or bool(start_vals)
    if not has_start and s.mip_start and chain is not None:
        start_vals = _start_binaries(built, _rounded_boxes(built, ctx.shr, chain, float(ctx.controller.dt)))
        has_start = bool(start_vals)
    with highs_session(), search.running():
        if has_start:
            search.try_incumbent(comp._start_vector(start_vals)[search.bools])
        out = search.run(float(s.mip_gap), t0 + float(s.time_limit_s), _BNB_MAX_NODES)
    ctx.timings["solve_s"] += time.perf_counter() - t1
    if out.status == "infeasible":
        raise infeasible()
    if out.status == "optimal" and out.raw is not None and out.x is not None:
        _unpack(built.problem, out.raw, comp.chain, comp.inverse)
        comp.col_value = out.x
        built.proven_bound = out.bound + offset
        return True, lp, start_vals
    return False, lp, (out.x.copy() if out.x is not None else start_vals)


def _complete_start(ctx: _Context, built: _Built, comp: _Compiled, opts: dict, start: dict,
                    lp: float) -> tuple[bool, dict | np.ndarray]:
    """Complete the MIP start (its binaries ``start``) ourselves: the LP with those binaries fixed.

    If its J is within ``mip_gap`` of the LP relaxation's ``lp`` (a lower bound on the MILP's
    optimum), it is the answer, proven as HiGHS would prove it at its root node, and no MILP is
    solved: returns (True, _); its bound is kept in ``built.proven_bound``. Otherwise returns (False,
    the start for HiGHS): every column of the completed start (so HiGHS does not solve that LP
    again), or {} where the start admits no solution (HiGHS would drop it). Measured on the
    Complex map: 0.19 s of MILP solve become one 0.06 s LP.
    """
    if not _only_box_binaries(built):
        return False, start  # a timed spec's binaries: fixing z and zg alone does not fix every binary
    st, s_s = comp.solve(opts, fix=start)
    ctx.timings["solve_s"] += s_s
    if st != cp.OPTIMAL or built.x.value is None or comp.col_value is None:
        return False, {}
    if bnb.within_gap(float(built.problem.value), lp, ctx.settings.mip_gap):
        built.proven_bound = lp
        return True, start
    return False, comp.col_value.copy()


def _only_box_binaries(built: _Built) -> bool:
    """Whether the box choices ``z`` and goal samples ``zg`` are all the problem's binaries (a timed
    spec adds others), so that fixing them leaves an LP."""
    return not any(v.attributes["boolean"] and v is not built.z and v is not built.zg for v in built.problem.variables())


def _warm_start(built: _Built, warm) -> dict:
    """MIP start {variable: 0/1 values} from the previous solution's binaries ``warm`` (see
    :func:`_fixed_binaries`), or {} where they do not fit this problem."""
    try:
        return _fixed_binaries(built, warm)
    except _NoPreview:
        return {}


def _satisfies(built: _Built, tol: float = 1e-5) -> bool:
    """Whether the values HiGHS left at a time limit satisfy the problem's constraints and integrality.

    At its time limit HiGHS can hand back a point that is not its incumbent (seen on
    random-64-64-20 with an RRT* reference: sample 1 moved 1.25 m from rest in 1 s with zero input,
    which the spec check then refused), so the point is checked before it is used.
    """
    for c in built.problem.constraints:
        v = c.violation()
        if v is None or (np.size(v) and float(np.max(v)) > tol):
            return False
    for z in (built.z, built.zg):
        if z is not None and (z.value is None or np.max(np.abs(z.value - np.round(z.value)), initial=0.0) > tol):
            return False
    return True


def _better_of_chain(ctx: _Context, built: _Built, comp: _Compiled, opts: dict, chain, val: float) -> float:
    """At a time limit: HiGHS's incumbent (J ``val``, ``inf`` if none), or the box sequence's own LP
    if that is cheaper; returns the J kept (``inf``: neither is a solution).

    On cluttered maps (one-cell passages: a choice of box at most steps) HiGHS can stop at its
    limit with an incumbent worse than the LP with every segment in the fewest-change sequence's
    box (measured on random-64-64-20: 300.9 against 238.2). Both are feasible for the same safe
    boxes, so the cheaper one is kept. Only reached at a time limit: an optimal solve is unchanged.
    The MILP's solver statistics (its proven bound) are kept either way.
    """
    if chain is None or built.z is None or not _only_box_binaries(built):
        return val  # a timed spec's binaries: fixing z alone would relax them
    saved = [(v, v.value) for v in built.problem.variables()]
    stats = built.problem.solver_stats
    # an LP, solved to optimality: the MILP's time limit would leave it half-way ("inaccurate")
    st, s_s = comp.solve({k: v for k, v in opts.items() if k != "time_limit"}, fix=_start_binaries(built, chain))
    ctx.timings["solve_s"] += s_s
    chain_val = float(built.problem.value) if st == cp.OPTIMAL else math.inf
    built.problem._solver_stats = stats  # cvxpy has no setter: the MILP's bound stays the one reported
    if chain_val < val:
        ctx.notes.append(f"the fewest-change box sequence's LP (J = {chain_val:.1f}) replaced HiGHS's incumbent at "
                         "its time limit" + (f" (J = {val:.1f})" if math.isfinite(val) else " (it had none)"))
        return chain_val
    for v, value in saved:
        v.value = value
    return val


class _NoPreview(Exception):
    """Internal: :meth:`Tracker.preview` cannot fix the previous solution's binaries (the reason)."""


def _fixed_binaries(built: _Built, fixed) -> dict:
    """{variable: 0/1 values} putting each segment in its box of ``fixed`` (and the goal binaries back).

    Raises _NoPreview where that box is no longer one of the segment's candidates, or where the
    problem has binaries that ``fixed`` does not cover (a timed spec's).
    """
    boxes, goal = fixed
    out, n = {}, 0
    if built.z is not None or len(built.pair_seg):
        ps, pb = built.pair_seg, built.pair_box
        H = int(ps.max()) + 1 if len(ps) else 0
        if len(boxes) != H:
            raise _NoPreview("the horizon changed")
        has = np.zeros(H, bool)
        np.logical_or.at(has, ps, pb == boxes[ps])
        if not has.all():
            k = int(np.flatnonzero(~has)[0])
            raise _NoPreview(f"the previous box of segment {k} is no longer one of its candidates")
        if built.z is not None:
            choice = built.choice_of_pair >= 0
            val = np.zeros(int(choice.sum()))
            val[built.choice_of_pair[choice]] = (pb[choice] == boxes[ps[choice]]).astype(float)
            out[built.z] = val
            n += val.size
    if built.zg is not None:
        if goal is None or len(goal) != built.zg.size:
            raise _NoPreview("the goal windows changed")
        out[built.zg] = np.round(goal)
        n += built.zg.size
    if n != built.num_binaries:
        raise _NoPreview("the problem has binaries the previous solution does not fix (a timed spec's)")
    return out


def _solve_fixed(ctx: _Context, built: _Built, comp: _Compiled, opts: dict) -> float:
    """:meth:`Tracker.preview`'s solve: the LP relaxation (the bound, returned), then the LP with the binaries fixed."""
    if not built.num_binaries:
        raise _NoPreview("no binaries: the full solve is an LP already")
    fix = _fixed_binaries(built, ctx.fixed)
    t1 = time.perf_counter()
    st, _ = comp.solve(opts, relax=True)
    ctx.timings["lp_relaxation_s"] += time.perf_counter() - t1
    if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise _NoPreview(f"the LP relaxation ended '{st}'")
    lp = float(built.problem.value)
    s = ctx.settings
    # the full MILP that follows starts from the relaxation's rounded boxes, as a fresh solve does,
    # or (warm_start) from the fixed LP's solution, feasible for it (the same constraints)
    start: dict | np.ndarray = (
        _start_binaries(built, _rounded_boxes(built, ctx.shr, ctx.chain, float(ctx.controller.dt)))
             if s.mip_start and not s.warm_start and ctx.chain is not None else {})
    st, s_s = comp.solve(opts, fix=fix)
    ctx.timings["solve_s"] += s_s
    if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or built.x.value is None:
        raise _NoPreview(f"the LP with the previous boxes ended '{st}'")
    if s.mip_start and s.warm_start and comp.col_value is not None:
        start = comp.col_value.copy()
    # the fixed LP's J and values: the MILP that follows ends here if they are within the gap of lp
    fixed_sol = (float(built.problem.value), {v: v.value for v in built.problem.variables()}, built.problem.status)
    built.relaxed = ((*_weights(built), built.values), lp, start, fixed_sol)
    return lp


def _diagnose(win: _Window, ctrl: ControllerSettings, settings: MilpSettings, grid_map: GridMap) -> str:
    """Name the constraint the dynamics cannot meet, from an elastic re-solve of window ``win``."""
    rho_min = float(ctrl.rho_min)
    H = len(win.ref) - 1
    ref, gs = win.ref, win.goals
    limits = (
        f"|a| <= {float(ctrl.u_max):g} m/s², |v| <= {float(ctrl.v_max):g} m/s, dt = {float(ctrl.dt):g} s, "
        f"horizon {H} steps"
    )
    try:
        el = _build(win, ctrl, settings, "elastic", grid_map.width, grid_map.height)
        st, _, _ = _solve(el, settings)
    except (SolverError, TlnavError):
        st = "error"
    if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return f"the tracking MILP is infeasible with {limits} (the diagnosis solve also failed: {st})"
    worst_goal, gval = None, 0.0
    if el.goal_slack is not None:
        gv = np.atleast_1d(np.asarray(el.goal_slack.value, float))
        if gv.size and gv.max() > 1e-6:
            worst_goal, gval = int(np.argmax(gv)), float(gv.max())
    sv = np.asarray(el.slack.value, float) if el.slack is not None else np.zeros(1)
    if worst_goal is not None and gval >= sv.max():
        g = gs[worst_goal] if worst_goal < len(gs) else gs[-1]
        return (
            f"goal '{g.name}' {_box_str(g.box)} cannot be reached (missed by {gval:.2f} m) with {limits} "
            f"while keeping rho_min = {rho_min:g} m from the walls; lengthen the reference or relax the limits"
        )
    k = int(np.argmax(sv))
    p = np.asarray(el.x.value)[k, :2]
    if sv[k] < 5e-3:  # nothing to relax near a wall: what fails is a constraint the re-solve leaves out
        return (
            f"the tracking MILP is infeasible with {limits}, yet a re-solve without the per-step corridor bounds "
            f"meets every wall and goal constraint (largest relaxation {sv[k]:.1e} m): the motion cannot keep each "
            f"step inside the hull of its step's safe boxes along the reference, or reach a goal at its fixed "
            f"visit step, with rho_min = {rho_min:g} m and these limits"
        )
    return (
        f"the vehicle cannot stay rho_min = {rho_min:g} m from the walls near {_fmt(p)} "
        f"(reference step {k} of {H}, waypoint {_fmt(ref[k])}) with {limits}: it would leave the safe "
        f"corridor by {sv[k]:.2f} m there (the safe corridor there is too narrow, or turns too sharply, for rho_min and these limits)"
    )
