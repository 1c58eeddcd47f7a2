"""The tracking MILP of the paper (Sec. 3.2, Algorithm 1), with the safety the authors left out.

Given a reference path ``τ_0..τ_H`` (one waypoint per time step, from the LTL planner, A* or RRT*)
the vehicle's feedback-linearized model, the planar double integrator discretised with zero-order
hold at ``dt``, is driven along it by::

    minimize   J = q1 Σ_{k<H} ‖u_k‖₁ + q2 Σ_{k<=H} ‖y_k − τ_k‖₁
    subject to x_{k+1} = A_d x_k + B_d u_k,      |a_x|, |a_y| <= u_max,  |v_x|, |v_y| <= v_max,
               x_0 = (start, 0, 0),              v_H = 0 and y_H in the last goal region,
               every other goal region visited, in the plan's order,
               every motion segment k -> k+1 inside one safe box (distance >= rho_min from walls).

Horizon
-------
``H = N − 1`` for ``N`` waypoints: sample ``k`` is compared with waypoint ``k`` and ``y_0`` is the
start. (The authors' code uses one more input step; that last input cannot influence any tracked
output, so nothing is lost.) The 1-norms are linear; cvxpy turns ``abs`` into epigraph variables.

Safety (what the authors' code commented out)
---------------------------------------------
:mod:`tlnav_lib.tracking.corridor` grows maximal obstacle-free boxes of cells of the *raw* map along the
reference path and shrinks them by ``rho_min`` (+ a small solver tolerance + the extra margin of
Algorithm 1's later rounds). A dynamic programme picks the box sequence along the reference with
the fewest box changes (consecutive boxes overlap after shrinking, so a connector box between two
corridors is always in it). Segment ``k`` is offered every box of that sequence within
``switch_steps`` of ``k`` (optionally topped up with other nearby boxes, ``candidates_per_step``);
deep inside one box a segment has a single candidate and needs no binary. A binary per
(segment, candidate) picks the box where there is a choice; big-M
constraints with tight per-box constants (the distance of the box to the hull of that step's
candidates) put three points in the chosen box:

* ``y_k`` and ``y_{k+1}`` — so the straight segment between the samples is inside the box (convex);
* the Bézier control point ``y_k + v_k dt/2`` (option ``continuous_safety``) — over one ZOH step the
  position is the quadratic Bézier curve with control points ``y_k, y_k + v_k dt/2, y_{k+1}``, which
  lies in their convex hull, so the *continuous-time* double-integrator motion is safe too.

Soundness: a point of a free box shrunk by ``r`` is at distance ``>= r`` from every wall (see
:mod:`tlnav_lib.tracking.corridor`); every sample, every segment and every ZOH arc is in such a box. A segment
with a single candidate needs no binary. Where boxes overlap, the vehicle may cut corners.

Algorithm 1's loop
------------------
After each solve the real unicycle is simulated (:func:`tlnav_lib.vehicle.dynamics.simulate_unicycle`)
and its distance to the walls is measured; if it dips below ``rho_min`` the boxes are shrunk by
the observed violation more and the MILP is solved again, at most ``max_rounds`` times.

Errors
------
Before the solver runs, a cheap geometric check (which candidate boxes are reachable from the
start through overlapping boxes) names where a too-large ``rho_min`` leaves no corridor, or which
goal cannot be reached. If the MILP is still infeasible (the dynamics cannot follow the corridor
in time), an elastic version with slacks on the safety and goal constraints is solved and the step
needing the largest slack is named. Both raise :class:`~tlnav_lib.errors.InfeasibleError`; a time
limit without a solution raises :class:`~tlnav_lib.errors.SolverError`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import cvxpy as cp
from cvxpy import settings as cps
import numpy as np
import scipy.sparse as sp

from . import bnb, highs
from .highs import highs_session
from .corridor import FreeBoxes, free_boxes_along
from ..vehicle.dynamics import simulate_inputs, zoh_double_integrator
from ..errors import ConfigError, InfeasibleError, SolveCancelledError, SolverError, TimeLimitError, TlnavError
from .labels import LabelBounds, LabelChanges, deepest_in_visit, label_bounds, label_changes, labels_of
from ..world.maps import Box, GridMap
from ..world.scenario import controller_settings
from ..logic.stl import Robustness, phi_robustness

__all__ = ["HIGHS_DEFAULTS", "MODES", "MilpSettings", "TrackingResult", "TrackingSizes", "TrackingTimings", "Tracker",
           "track", "ctrl_attr"]


#: HiGHS options used unless :attr:`MilpSettings.highs_options` overrides them. The sub-MIP
#: heuristics (RINS, RENS) took most of the solve time on the paper maps (they look for an
#: incumbent the MIP start already provides).
HIGHS_DEFAULTS: dict = {"mip_heuristic_run_rins": False, "mip_heuristic_run_rens": False}


@dataclass(frozen=True)
class MilpSettings:
    """Options of :func:`track`.

    Attributes
    ----------
    time_limit_s : float
        HiGHS time limit per solve, seconds.
    mip_gap : float
        Relative MIP gap at which HiGHS stops: the returned J is within this fraction of the optimum
        (1 % by default, plenty for a tracking controller; ``TrackingResult.mip_bound`` is the
        proven lower bound).
    threads : int
        HiGHS threads (1: the cores are usually shared).
    mip_start : bool
        Give HiGHS a start: the binaries of the fewest-change box sequence, switching where the
        reference does. HiGHS completes it (an LP with those binaries fixed) into its first
        incumbent, which is usually within the gap of the optimum already.
    highs_options : mapping or sequence of (name, value)
        Extra HiGHS options (names as HiGHS spells them, e.g. ``mip_heuristic_effort``), applied
        after :data:`HIGHS_DEFAULTS` (which switch off HiGHS's RINS/RENS sub-MIP heuristics: with the
        start they only cost time here).
    max_rounds : int
        Rounds of Algorithm 1 (solve, simulate the unicycle, tighten).
    candidates_per_step : int
        Segments offered fewer boxes than this by the box sequence are topped up with other nearby
        boxes (more corner cutting, more binaries); 1 (default) adds none.
    window_steps : int
        A top-up box is a candidate for segment ``k`` if it holds a waypoint ``τ_j`` with
        ``|j − k| <= window_steps``.
    switch_steps : int
        Segment ``k`` is offered every box that the fewest-change box sequence along the reference
        uses within this many steps of ``k``: the vehicle may change box up to this many steps
        before or after the reference does. Binaries appear only there.
    goal_window_steps : int
        An intermediate goal must hold a sample in ``[c − w, c + w]``, where ``c`` is the step at which
        the reference is deepest inside it during the planned visit (binaries choose the sample).
        0 (default) asks for the sample ``c`` itself: no binaries, and much faster.
    safety : bool
        False drops the safe boxes (the authors' LP, no obstacle constraints).
    continuous_safety : bool
        Also keep the ZOH arc between samples in the box (Bézier control point), not only the chord.
    tolerance_m : float
        Extra shrink (metres) absorbing the solver's feasibility tolerance.
    goal_margin_m : float
        The samples that visit a goal (and the final sample) must lie at least this deep inside
        the goal box (metres; less for goal boxes too small for it), so the goal robustness of the
        trajectory is at least this margin.
    formulation : {"bigm", "hull"}
        How "the segment is in one of its candidate boxes" is written: big-M with tight per-box
        constants (default, faster here) or the disaggregated convex-hull form (tighter LP
        relaxation).
    lp_bound : bool
        Also solve the LP relaxation and report its optimal J (``TrackingResult.lp_bound``).
    simulate : bool
        Simulate the unicycle after each solve (needed for the loop of Algorithm 1).
    max_horizon_steps : int
        Longer references are tracked in windows (receding horizon): each window optimises
        ``window_steps_commit + lookahead_steps`` steps from where the previous one stopped and keeps
        the first ``window_steps_commit``. Same safety constraints; the run time grows linearly
        with the horizon instead of with the branch-and-bound over every corner at once.
    window_steps_commit, lookahead_steps : int
        Window sizes (steps) for long horizons. A window whose end state leaves the next window no
        safe continuation is solved again, once, with a look-ahead of ``max(2 * lookahead_steps,
        50)`` steps (the result's warnings say so). 120 / 20 instead of 100 / 50 was measured
        0.75× the time (median) at the same J (within −0.4…+0.6 %) on the 131 windowed LTL + MILP
        tasks of ``data/bench/movingai_50`` (issue 10).
    window_max_choices : int
        Where the corridor turns often, a window commits fewer steps (down to 20) so that it holds
        at most this many segments with a choice of box (two or more binaries each): HiGHS's time
        per window grows faster than its number of binaries (measured on the Paris and Berlin
        street maps). 0 turns it off.
    warm_start : bool
        A :class:`Tracker` re-solve starts its MILP from the previous solution (the preview's, or
        the boxes of the last :meth:`Tracker.track` where they fit) instead of the rounded LP
        relaxation; HiGHS's MILP then skips the LP relaxation (unless ``lp_bound``; our branch
        and bound solves it as its root): faster re-plans (the
        playground's), J within ``mip_gap`` of the optimum as always, but a re-solve's trajectory
        then depends on the one before (it may differ from a fresh :func:`track`'s within the gap).
    label_shift_steps : int
        Where the safe corridor does not reach the reference's label at the step the reference
        changes it (a region's edge closer than ``rho_min`` to a wall), each label change may move
        up to this many steps earlier or later, in order, and never across a goal's visit or the
        lasso's loop point: the motion passes the same labels in the same order, so the guarantee
        is kept. The steps are chosen with the box sequence (no binaries); 0 keeps every change
        on the reference's step.
    branch_and_bound : bool
        Solve the MILP with tlnav's own LP-based branch and bound first (:mod:`tlnav_lib.tracking.bnb`: one
        warm-started HiGHS LP, best-first, the same relative gap): these MILPs have few binaries
        and a weak relaxation where the corridor turns, and HiGHS spends most of its time in the
        cut loop of its root node. Used for MILPs of at most 96 binaries (above that HiGHS's
        cuts win, measured on the four-map run); HiGHS's MILP takes over from the search's
        incumbent after 100 nodes. False: HiGHS's MILP from the start (the rounded relaxation's
        boxes).
    """

    time_limit_s: float = 30.0
    mip_gap: float = 1e-2
    threads: int = 1
    mip_start: bool = True
    highs_options: Any = ()
    max_rounds: int = 3
    candidates_per_step: int = 1
    window_steps: int = 6
    goal_window_steps: int = 0
    switch_steps: int = 2
    safety: bool = True
    continuous_safety: bool = True
    tolerance_m: float = 1e-3
    goal_margin_m: float = 0.5
    formulation: str = "bigm"
    lp_bound: bool = False
    simulate: bool = True
    max_horizon_steps: int = 300
    window_steps_commit: int = 120
    lookahead_steps: int = 20
    window_max_choices: int = 30
    warm_start: bool = False
    label_shift_steps: int = 6
    branch_and_bound: bool = True

    def __post_init__(self):
        opts = self.highs_options
        try:
            pairs = tuple(sorted(dict(opts.items() if hasattr(opts, "items") else opts).items()))
        except (TypeError, ValueError):
            raise ConfigError(f"MilpSettings.highs_options must be a mapping of HiGHS option names to values, got {opts!r}") from None
        if not all(isinstance(k, str) for k, _ in pairs):
            raise ConfigError(f"MilpSettings.highs_options: option names must be strings, got {opts!r}")
        object.__setattr__(self, "highs_options", pairs)
        for name in ("time_limit_s", "mip_gap", "tolerance_m", "goal_margin_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"MilpSettings.{name} must be a non-negative number, got {v!r}")
        for name in ("threads", "max_rounds", "candidates_per_step", "max_horizon_steps", "window_steps_commit"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"MilpSettings.{name} must be a positive integer, got {v!r}")
        if self.formulation not in ("hull", "bigm"):
            raise ConfigError(f"MilpSettings.formulation must be 'hull' or 'bigm', got {self.formulation!r}")
        for name in ("window_steps", "goal_window_steps", "switch_steps", "lookahead_steps", "window_max_choices",
                     "label_shift_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ConfigError(f"MilpSettings.{name} must be a non-negative integer, got {v!r}")


@dataclass(frozen=True)
class TrackingSizes:
    """Sizes of the tracking MILP (:attr:`TrackingResult.sizes`).

    Attributes
    ----------
    variables : int
        Scalar variables (the largest window's).
    binaries : int
        Binary variables (the largest window's).
    constraints : int
        Scalar constraint rows, equalities and inequalities (the largest window's).
    horizon : int
        Steps ``H`` of the whole trajectory.
    boxes : int
        Safe boxes offered to the MILP in the last round (0 with safety off).
    pairs : int
        (segment, candidate box) pairs, summed over the windows.
    windows : int
        MILPs solved per round: 1 unless the horizon is longer than
        ``MilpSettings.max_horizon_steps`` (0 for a task already done at the start).
    """

    variables: int
    binaries: int
    constraints: int
    horizon: int
    boxes: int
    pairs: int
    windows: int


@dataclass(frozen=True)
class TrackingTimings:
    """Where the time of one :func:`track` went (:attr:`TrackingResult.timings`), seconds.

    Summed over Algorithm 1's rounds and the windows of a long horizon; the parts overlap
    nothing, and ``milp_s`` is the wall clock of the whole call (the parts plus bookkeeping).

    Attributes
    ----------
    boxes_s : float
        Free boxes along the reference and the candidate boxes of each segment.
    compile_s : float
        cvxpy to HiGHS (near 0 on a :class:`Tracker` re-solve after a change of q1, q2).
    lp_relaxation_s : float
        The LP relaxation solved for the MIP start and the LP bound.
    solve_s : float
        HiGHS on the MILP.
    simulate_s : float
        The unicycle simulation (and its distance to the walls).
    lp_bound_s : float
        The whole-horizon LP relaxation solved for ``MilpSettings.lp_bound`` when the horizon was
        windowed; 0 otherwise.
    milp_s : float
        Wall clock of the whole call.
    """

    boxes_s: float = 0.0
    compile_s: float = 0.0
    lp_relaxation_s: float = 0.0
    solve_s: float = 0.0
    simulate_s: float = 0.0
    lp_bound_s: float = 0.0
    milp_s: float = 0.0


@dataclass(frozen=True)
class TrackingResult:
    """The tracked trajectory and how it was found.

    Attributes
    ----------
    t : ndarray, shape (H+1,)
        Sample times in seconds (``k * dt``).
    x, y, vx, vy : ndarray, shape (H+1,)
        Positions (m) and velocities (m/s) of the double integrator at the samples.
    ax, ay : ndarray, shape (H,)
        Accelerations (m/s²) held over ``[t_k, t_{k+1})``.
    reference : ndarray, shape (H+1, 2)
        The reference waypoints ``τ_k`` (m).
    J : float
        ``q1 Σ‖u_k‖₁ + q2 Σ‖y_k − τ_k‖₁`` of the returned trajectory.
    sum_u1 : float
        ``Σ_k ‖u_k‖₁`` (m/s²).
    tracking_error : float
        ``Σ_k ‖y_k − τ_k‖₁`` (m).
    max_tracking_error : float
        ``max_k ‖y_k − τ_k‖₂`` (m).
    rho : Robustness
        :func:`tlnav_lib.logic.stl.phi_robustness` of the samples on the raw map (``safety``: min
        distance (m) to the walls, ``margin``: safety − rho_min, ``goal``: the robustness of the
        sequenced reach ``F(g1 ∧ F(g2 ∧ …))``, m, +inf without goals), with ``unicycle_safety`` /
        ``unicycle_margin`` of the simulated unicycle (NaN when not simulated).
    sizes : TrackingSizes
        Variables, binaries and constraints of the MILP, horizon, boxes, pairs, windows.
    status : str
        Solver status of the last round (``"optimal"``...), plus a note if ρ stayed below rho_min.
    iterations : int
        Rounds of Algorithm 1 performed.
    timings : TrackingTimings
        Seconds, summed over rounds and windows: free boxes, compilation, LP relaxation, HiGHS,
        unicycle, LP bound, and ``milp_s``, the wall clock of the whole call.
    unicycle : object or None
        The :class:`~tlnav_lib.vehicle.dynamics.UnicycleTrajectory` of the last round.
    boxes : tuple of Box
        Safe boxes (already shrunk) offered to the MILP in the last round.
    box_of_segment : ndarray, shape (H,) int
        Index into ``boxes`` of the box each segment uses (-1 when safety is off).
    margin_m : float
        How far the boxes were shrunk in the last round (rho_min + tolerance + extra).
    lp_bound : float or None
        Optimal J of the LP relaxation of the last round (a lower bound on the optimal J; computed
        with the MIP start or when ``MilpSettings.lp_bound``).
    mip_bound : float or None
        The proven lower bound on the optimal J (None without binaries, and for windows):
        ``(J − mip_bound) / J <= MilpSettings.mip_gap``. The bound of our branch and bound
        (:mod:`tlnav_lib.tracking.bnb`: the least LP value of its open and pruned nodes), HiGHS's MILP dual
        bound, or the LP relaxation's optimum where the MIP start was already within the gap of
        it (then no search runs: HiGHS would stop at its root node with that same proof).
    warnings : tuple of str
    preview : bool
        True for a :meth:`Tracker.preview`: the binaries were fixed to the previous solution's boxes,
        so the trajectory is a feasible point of the same MILP (same safety certificate) but not
        proven within ``mip_gap`` of the optimum; :attr:`lp_gap` bounds how far it is.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    reference: np.ndarray
    J: float
    sum_u1: float
    tracking_error: float
    max_tracking_error: float
    rho: Robustness
    sizes: TrackingSizes
    status: str
    iterations: int
    timings: TrackingTimings
    unicycle: Any = None
    boxes: tuple = ()
    box_of_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    margin_m: float = 0.0
    lp_bound: float | None = None
    mip_bound: float | None = None
    warnings: tuple = ()
    preview: bool = False

    @property
    def positions(self) -> np.ndarray:
        """Sample positions ``(H+1, 2)`` in metres."""
        return np.stack([self.x, self.y], axis=1)

    @property
    def lp_gap(self) -> float | None:
        """``(J − lp_bound) / J``: J is certified within this fraction of the optimum (None without a bound)."""
        if self.lp_bound is None or not math.isfinite(self.lp_bound):
            return None
        return max(0.0, (self.J - self.lp_bound) / max(abs(self.J), 1e-9))


@dataclass(frozen=True)
class _Goal:
    name: str
    box: Box
    index: int
    margin: float | None = None  # how deep (m) the visit must go; None: MilpSettings.goal_margin_m


def _ends_in(goals, ref) -> bool:
    """Whether the last goal holds the reference's end (it must then hold the trajectory's end)."""
    return bool(goals) and bool(goals[-1].box.contains(ref[-1])[0])


# ---------------------------------------------------------------------------------------------
# Candidate boxes
# ---------------------------------------------------------------------------------------------
def _fmt(p) -> str:
    return f"({p[0]:.1f}, {p[1]:.1f})"


def _overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether boxes a (n,4) and b (m,4) intersect: (n, m) bool."""
    return (
        (np.maximum(a[:, None, 0], b[None, :, 0]) <= np.minimum(a[:, None, 1], b[None, :, 1]))
        & (np.maximum(a[:, None, 2], b[None, :, 2]) <= np.minimum(a[:, None, 3], b[None, :, 3]))
    )


def _box_meets(boxes: np.ndarray, g: Box) -> np.ndarray:
    return (
        (np.maximum(boxes[:, 0], g.x_min) <= np.minimum(boxes[:, 1], g.x_max))
        & (np.maximum(boxes[:, 2], g.y_min) <= np.minimum(boxes[:, 3], g.y_max))
    )


def _in_box(boxes: np.ndarray, p) -> np.ndarray:
    return (boxes[:, 0] <= p[0]) & (p[0] <= boxes[:, 1]) & (boxes[:, 2] <= p[1]) & (p[1] <= boxes[:, 3])


def _points_in(boxes: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Whether points p (N,2) lie in the closed boxes (B,4): (B, N) bool."""
    return (
        (p[None, :, 0] >= boxes[:, None, 0])
        & (p[None, :, 0] <= boxes[:, None, 1])
        & (p[None, :, 1] >= boxes[:, None, 2])
        & (p[None, :, 1] <= boxes[:, None, 3])
    )


def _passage(msg: str, k: int) -> InfeasibleError:
    """An InfeasibleError for a passage too narrow for rho_min at reference step ``k``.

    ``kind = "passage"`` and ``step = k`` let the pipeline block that place on the planning grid
    and look for another route.
    """
    err = InfeasibleError(msg)
    err.kind, err.step = "passage", int(k)
    return err


def _narrowest(fb, ref, k, reach: int = 3) -> int:
    """The waypoint within ``reach`` steps of ``k`` whose widest free box is the narrowest (the passage)."""
    js = np.arange(max(0, k - reach), min(len(ref), k + reach + 2))
    raw = fb.bounds
    held = _points_in(raw, ref[js])  # (B, J)
    side = np.minimum(raw[:, 1] - raw[:, 0], raw[:, 3] - raw[:, 2])[:, None]
    width = np.where(held, side, -np.inf).max(axis=0)
    return int(js[np.argmin(width)])


def _narrow(fb, ref, k, margin, rho_min, why=None) -> str:
    """Message: the corridor breaks at reference step ``k`` (says how wide the widest free box there is)."""
    H = len(ref) - 1
    raw = fb.bounds
    held = _in_box(raw, ref[k])
    width = float(np.min([raw[held, 1] - raw[held, 0], raw[held, 3] - raw[held, 2]], axis=0).max()) if held.any() else 0.0
    if why is None:
        if width < 2 * margin:
            why = f"the widest obstacle-free box there is {width:g} m across, less than 2 x {margin:.4g} m (rho_min + solver tolerance)"
        else:
            why = "no chain of overlapping safe boxes connects it to the start"
    return f"rho_min = {rho_min:g} m leaves no free corridor near {_fmt(ref[k])} (reference step {k} of {H}): {why}"


def _chain(fb, shr, valid, ref, start, goals, margin, rho_min, labels=None) -> np.ndarray:
    """The box sequence along the reference with the fewest box changes: (H,) box index per segment.

    Segment ``k`` may use a free box holding both waypoints ``τ_k, τ_{k+1}`` (either one, where no
    box holds both, e.g. a resampled A*/RRT* segment clipping a wall corner) whose shrunk version is
    not empty; consecutive boxes of the sequence must overlap after shrinking, so a safe path
    through the sequence exists (ignoring the dynamics). A dynamic programme over (segment, box)
    counts box changes. Raises InfeasibleError naming the first step where no such sequence can
    continue (too-large rho_min, narrow passage) or the goal whose box it cannot meet.
    """
    H = len(ref) - 1
    inside = _points_in(fb.bounds, ref)  # (B, N) waypoint in the raw free box
    cover = inside[:, :-1] & inside[:, 1:] & valid[:, None]
    weak = ~cover.any(axis=0)
    cover[:, weak] = ((inside[:, :-1] | inside[:, 1:]) & valid[:, None])[:, weak]
    if labels is not None:
        # a segment's box must meet the label bounds of both of its samples
        lab = labels.sample
        meets = _overlap(shr, np.where(np.isfinite(lab), lab, np.array([-1e18, 1e18, -1e18, 1e18])))  # (B, N)
        lab_cover = cover & meets[:, :-1] & meets[:, 1:]
        lost = np.flatnonzero(cover.any(axis=0) & ~lab_cover.any(axis=0))
        if len(lost):
            k = int(lost[0])
            names = sorted(labels.label(k) | labels.label(k + 1))
            err = _passage(
                f"near reference step {k} {_fmt(ref[k])} the safe corridor (rho_min = {rho_min:g} m from the walls) "
                f"does not reach the part of the map with the reference's label there (regions {names or 'none'}): "
                "a region's edge runs closer than rho_min to a wall; move the region or lower rho_min", k)
            err.label_step = k  # Tracker._corridor may move the label changes and try again
            raise err
        cover = lab_cover
    need = {}  # segment -> (goal, boxes meeting it)
    ends = _ends_in(goals, ref)
    for g in goals[:-1] if ends else goals:
        c = min(_visit_step(g, ref), H - 1)
        need[c] = (g, _box_meets(shr, g.box))
    if ends:
        need[H - 1] = (goals[-1], _box_meets(shr, goals[-1].box))
    ovl = _overlap(shr, shr) & valid[:, None] & valid[None, :]
    big = np.iinfo(np.int64).max // 4
    B = len(shr)
    cost = np.full((H, B), big, dtype=np.int64)
    c0 = cover[:, 0] & _in_box(fb.shrunk(rho_min), start)  # the start is given exactly: no solver tolerance
    if not cover[:, 0].any():
        raise _passage(_narrow(fb, ref, 0, margin, rho_min), _narrowest(fb, ref, 0))
    if not c0.any():
        raise InfeasibleError(
            f"the start {_fmt(start)} is not inside any obstacle-free box shrunk by rho_min = {rho_min:g} m around "
            f"the first reference waypoint {_fmt(ref[0])}: it is near a wall corner (the safe boxes are axis-aligned, "
            "so they need rho_min in x or in y); move the start or lower rho_min"
            if any(_in_box(fb.bounds[cover[:, 0]], start))
            else f"the start {_fmt(start)} is not inside any safe box around the first reference waypoint "
                 f"{_fmt(ref[0])}: the reference path should begin at the start's cell"
        )
    for k in range(H):
        if k == 0:
            row = np.where(c0, 0, big)
        else:
            prev = cost[k - 1]
            live = np.flatnonzero(prev < big)
            switch = np.where(ovl[live], prev[live, None], big).min(axis=0) + 1 if len(live) else np.full(B, big)
            row = np.where(cover[:, k], np.minimum(prev, switch), big)
        if not cover[:, k].any():
            raise _passage(_narrow(fb, ref, k, margin, rho_min), _narrowest(fb, ref, k))
        if not (row < big).any():
            # the safe boxes before and after step k do not overlap: the doorway between them is
            # the widest free box holding the waypoints on both sides of the break
            # (a segment no valid box holds whole, just before the break, is the doorway)
            js = [j for j in range(max(0, k - 2), k + 1) if weak[j]]
            r = fb.bounds[inside[:, js[-1]] & inside[:, js[-1] + 1]] if js else fb.bounds[:0]
            door = float(np.minimum(r[:, 1] - r[:, 0], r[:, 3] - r[:, 2]).max()) if len(r) else math.nan
            why = (
                f"the free passage there is {door:g} m wide, less than 2 x {margin:.4g} m (rho_min + solver tolerance)"
                if door < 2 * margin
                else None
            )
            raise _passage(_narrow(fb, ref, k, margin, rho_min, why), _narrowest(fb, ref, k))
        if k in need:
            g, meets = need[k]
            row = np.where(meets, row, big)
            if not (row < big).any():
                where = "at the end of the reference path" if k == H - 1 else f"at reference step {k + 1}"
                raise InfeasibleError(
                    f"goal '{g.name}' {_box_str(g.box)} has no point {rho_min:g} m (rho_min) away from the walls "
                    f"inside the corridor {where} {_fmt(ref[k + 1])}"
                )
        cost[k] = np.minimum(row, big)
    # Backtrack: stay in a box as long as possible (switch as early as the reference allows).
    area = (shr[:, 1] - shr[:, 0]) * (shr[:, 3] - shr[:, 2])
    chain = np.empty(H, dtype=np.int64)
    last = cost[H - 1]
    b = int(np.flatnonzero(last == last.min())[np.argmax(area[last == last.min()])])
    chain[H - 1] = b
    for k in range(H - 1, 0, -1):
        prev = cost[k - 1]
        if prev[b] == cost[k, b]:
            chain[k - 1] = b
            continue
        opts = np.flatnonzero(ovl[:, b] & (prev == cost[k, b] - 1))
        b = int(opts[np.argmax(area[opts])])
        chain[k - 1] = b
    return chain


def _shrunk_valid(fb, margin) -> tuple[np.ndarray, np.ndarray]:
    """The free boxes shrunk by ``margin`` (B, 4), and which of them are not empty (B,)."""
    shr = fb.shrunk(margin)
    return shr, (shr[:, 0] <= shr[:, 1]) & (shr[:, 2] <= shr[:, 3])


def _label_shift(fb, margin, ref, start, goals, changes, rho_min) -> tuple[np.ndarray | None, int]:
    """Steps (m,) for the label changes of ``changes`` (a :class:`~tlnav_lib.tracking.labels.LabelChanges`) on
    which a chain of overlapping safe boxes follows the labels, or None when none does; and the
    first step no such chain reaches (-1 when one does).

    :func:`_chain`'s dynamic programme over (segment, box), with each segment's phase (which
    block of the label word its two samples are in, :attr:`LabelChanges.phase_step`) as a third
    coordinate: a segment may use a box holding its waypoints that meets the bounds its phase
    puts on both samples, consecutive phases share the middle sample's block, and the cost is the
    number of box changes plus ``H + 1`` per step a change moves (so the fewest steps moved win).
    A goal's visit sample keeps a label whose bounds meet the goal's box.
    """
    H = len(ref) - 1
    shr, valid = _shrunk_valid(fb, margin)
    inside = _points_in(fb.bounds, ref)
    cover = inside[:, :-1] & inside[:, 1:] & valid[:, None]
    weak = ~cover.any(axis=0)
    cover[:, weak] = ((inside[:, :-1] | inside[:, 1:]) & valid[:, None])[:, weak]
    ks, a, b = changes.phase_step, changes.phase_from, changes.phase_to
    m, B = len(changes.steps), len(shr)
    inf = np.array([-1e18, 1e18, -1e18, 1e18])
    ok = (cover[:, ks] & _overlap(shr, np.where(np.isfinite(changes.phase_start), changes.phase_start, inf))
          & _overlap(shr, np.where(np.isfinite(changes.phase_end), changes.phase_end, inf)))  # (B, M)
    ok[:, ks == 0] &= _in_box(fb.shrunk(rho_min), start)[:, None]
    ends = _ends_in(goals, ref)
    for n, g in enumerate(goals):
        c = H if (ends and n == len(goals) - 1) else min(_visit_step(g, ref), H)
        gb = np.array([[g.box.x_min, g.box.x_max, g.box.y_min, g.box.y_max]])
        for rows, bounds in ((ks == c, changes.phase_start), (ks == c - 1, changes.phase_end)):
            ok[:, rows] &= _overlap(gb, np.where(np.isfinite(bounds[rows]), bounds[rows], inf))
    moved = np.where(a != b, (H + 1) * np.abs(ks - changes.steps[np.minimum(a, max(m - 1, 0))]), 0) if m else 0 * ks
    ovl = _overlap(shr, shr) & valid[:, None] & valid[None, :]
    big = np.iinfo(np.int64).max // 4
    first = np.searchsorted(ks, np.arange(H + 1))  # phases of step k: first[k] .. first[k + 1] - 1
    cost = np.full((len(ks), B), big, dtype=np.int64)
    for k in range(H):
        for p in range(first[k], first[k + 1]):
            if k == 0:
                if a[p] != 0:
                    continue
                base = np.zeros(B, dtype=np.int64)
            else:
                prev = np.arange(first[k - 1], first[k])
                prev = prev[b[prev] == a[p]]
                if not len(prev):
                    continue
                pmin = cost[prev].min(axis=0)
                live = np.flatnonzero(pmin < big)
                if not len(live):
                    continue
                base = np.minimum(pmin, np.where(ovl[live], pmin[live, None], big).min(axis=0) + 1)
            cost[p] = np.where(ok[:, p], np.minimum(base + moved[p], big), big)
        if cost[first[k] : first[k + 1]].min() >= big:
            return None, k
    last = np.arange(first[H - 1], first[H])
    last = last[b[last] == m]
    if not len(last) or cost[last].min() >= big:
        return None, H - 1
    at, where = np.unravel_index(np.argmin(cost[last]), (len(last), B))
    p, box = int(last[at]), int(where)
    steps = changes.steps.copy()
    for k in range(H - 1, -1, -1):
        if a[p] != b[p]:
            steps[a[p]] = k
        if k == 0:
            break
        want = cost[p, box] - moved[p]
        prev = np.arange(first[k - 1], first[k])
        prev = prev[b[prev] == a[p]]
        stay = prev[cost[prev, box] == want]
        if len(stay):
            p = int(stay[0])
            continue
        for q in prev:
            opts = np.flatnonzero(ovl[:, box] & (cost[q] == want - 1))
            if len(opts):
                p, box = int(q), int(opts[0])
                break
        else:  # cannot happen: every finite cost has a predecessor
            raise RuntimeError(f"internal error (please report): the label-shift backtrack broke at step {k}")
    return steps, -1


def _candidates(fb: FreeBoxes, ref, start, goals, margin, rho_min, settings: MilpSettings, labels=None) -> tuple:
    """Per-segment candidate boxes: (shrunk bounds (B,4), valid (B,), list of index arrays, chain (H,)).

    Segment ``k`` is offered every box the fewest-change sequence (:func:`_chain`) uses within
    ``switch_steps`` of ``k`` (so the vehicle may change box a little earlier or later than the
    reference does, and a connector box between two corridors is always there), then, up to
    ``candidates_per_step`` boxes in all, other nearby boxes ranked by how close to ``k`` they hold
    reference waypoints (more corner cutting, more binaries).
    """
    H = len(ref) - 1
    shr, valid = _shrunk_valid(fb, margin)
    chain = _chain(fb, shr, valid, ref, start, goals, margin, rho_min, labels)
    s = settings.switch_steps
    cands = []
    for k in range(H):
        js = np.arange(max(0, k - s), min(H, k + s + 1))
        js = js[np.argsort(np.abs(js - k), kind="stable")]
        seq = chain[js]
        _, first = np.unique(seq, return_index=True)
        cands.append(seq[np.sort(first)])
    C = settings.candidates_per_step
    if C > max(len(c) for c in cands):
        raw = fb.bounds
        inside = _points_in(raw, ref)
        n = len(ref)
        big = 10 * (n + 1)
        j = np.arange(n)
        last = np.maximum.accumulate(np.where(inside, j, -big), axis=1)
        nxt = np.minimum.accumulate(np.where(inside, j, big)[:, ::-1], axis=1)[:, ::-1]
        dpt = np.minimum(j - last, nxt - j)  # steps from waypoint j to the nearest waypoint in the box
        dseg = np.minimum(dpt[:, :-1], dpt[:, 1:]).astype(float)  # (B, H)
        dseg[~valid] = np.inf
        dseg[dseg > settings.window_steps] = np.inf
        area = (shr[:, 1] - shr[:, 0]) * (shr[:, 3] - shr[:, 2])
        key = dseg - 1e-6 * area[:, None] / (np.abs(area).max() + 1.0)  # nearest first, then larger
        order = np.argsort(key, axis=0, kind="stable")
        for k in range(H):
            if len(cands[k]) >= C:
                continue
            more = order[:, k][np.isfinite(dseg[order[:, k], k])]
            more = more[~np.isin(more, cands[k])][: C - len(cands[k])]
            cands[k] = np.concatenate([cands[k], more])
    # the first segment starts at the given start: only boxes holding it (shrunk by rho_min) serve it
    cands[0] = cands[0][_in_box(fb.shrunk(rho_min)[cands[0]], start)]
    return shr, valid, cands, chain


def _check_geometry(shr, cands, start) -> list:
    """Safety net after :func:`_chain`: the candidate boxes reachable from the start, step by step."""
    reach = cands[0]  # every first-segment candidate holds the start (see _candidates)
    reach_sets = [reach]
    for k in range(1, len(cands)):
        reach = cands[k][_overlap(shr[cands[k]], shr[reach]).any(axis=1)]
        if len(reach) == 0:  # cannot happen: the chain itself is connected
            raise RuntimeError(f"internal error (please report): candidate boxes of step {k} do not connect to the start")
        reach_sets.append(reach)
    return reach_sets


def _box_str(b: Box) -> str:
    return f"[{b.x_min:g}, {b.x_max:g}] x [{b.y_min:g}, {b.y_max:g}]"


# ---------------------------------------------------------------------------------------------
# Problem construction: one method per constraint family (as stlpy's solvers are written)
# ---------------------------------------------------------------------------------------------
#: What :class:`_Builder` builds: ``"track"`` the tracking MILP of the paper; ``"elastic"`` the
#: same dynamics with slacks on the safe-box and goal constraints (minimising the slacks), to name
#: the constraint an infeasible MILP cannot meet. The LP relaxation is not a separate build: it is
#: the compiled MILP solved with integrality dropped (``_Compiled.solve``).
MODES = ("track", "elastic")


class _Restructure(Exception):
    """Internal: a kept problem's constants (big-M, goal windows) differ for the new rho_min: build anew."""


class _EmptyStep(Exception):
    """Internal: the bounds of sample ``step`` (of the window being built) leave no point."""

    def __init__(self, step: int):
        super().__init__(step)
        self.step = step


@dataclass(frozen=True)
class _Window:
    """What one MILP covers: steps ``offset .. offset + len(ref) - 1`` of the whole horizon.

    ``v0`` is the initial velocity (m/s); ``terminal`` says the window ends the horizon (the vehicle
    ends at rest, and the last goal holds the end if it holds the reference's end); otherwise every
    goal is an intermediate one. ``labels`` is the window's :class:`~tlnav_lib.tracking.labels.LabelBounds`
    (label-preserving bounds on the samples and the Bézier control points, hard in every mode).
    ``loop = (m, point)``: the lasso's cycle starts at sample ``m`` of the window (the vehicle rests
    there, and the last sample comes back to it), or before the window at ``point`` (the last sample
    comes back to that point). ``shr`` (B, 4) are the shrunk safe boxes and ``cands`` the candidate
    box indices of each segment (None without safety). ``timing`` adds a timed spec's constraints
    (:class:`tlnav_lib.logic.timed.TimedConstraints`, see :meth:`_Builder.add_timed_spec`).
    """

    ref: np.ndarray
    start: np.ndarray
    goals: list
    v0: tuple = (0.0, 0.0)
    terminal: bool = True
    labels: Any = None
    loop: tuple | None = None
    free_start: bool = False
    shr: np.ndarray | None = None
    cands: list | None = None
    offset: int = 0
    timing: Any = None
    raw: np.ndarray | None = None


@dataclass
class _Built:
    problem: cp.Problem
    x: cp.Variable
    u: cp.Variable
    z: cp.Variable | None
    zg: cp.Variable | None
    pair_seg: np.ndarray
    pair_box: np.ndarray
    choice_of_pair: np.ndarray
    slack: cp.Variable | None
    goal_slack: cp.Variable | None
    num_binaries: int
    goal_windows: list
    goal_centres: list
    q1: cp.Parameter | None = None
    q2: cp.Parameter | None = None
    compiled: Any = None  # _Compiled, once compiled
    relaxed: Any = None  # ((q1, q2, values), LP value, MIP start, (J, values, status) of the fixed LP) a preview solved, for the MILP after it
    shrink: cp.Parameter | None = None  # a kept problem's box margin (m): its box data are constant ± shrink
    values: Any = None  # (margin, goal margins) the problem's box data and state bounds are for
    x_bounds: Any = None  # (lower, upper) (H+1, 4) state bounds of a kept problem, written into its compiled data
    kept: dict = field(default_factory=dict)  # what a new margin must leave the same (see _Builder.numbers)
    proven_bound: float | None = None  # the bound our own proof gave the last solve (no HiGHS MILP): LP relaxation or branch and bound


class _Builder:
    """Assembles the cvxpy problem of one window (vectorised over the horizon).

    :meth:`build` first collects the box bounds of every sample (safe-box hull, map extent, goals,
    labels, the lasso's loop point), then adds the constraint families one method each: dynamics
    and bounds, label-preserving control points, safe boxes (big-M or convex hull), goal visits,
    and the objective. A new constraint family is one more ``add_...`` method called in
    :meth:`build`.
    """

    def __init__(self, win: _Window, ctrl, settings: MilpSettings, mode: str = "track", width: float = 0.0,
                 height: float = 0.0, margin: float | None = None):
        if mode not in MODES:
            raise ValueError(f"unknown build mode {mode!r}")
        self.win, self.settings, self.mode = win, settings, mode
        # ``margin``: the boxes of ``win`` are shrunk by it (m) and the box data are written as a
        # constant ± a Parameter ``shrink`` holding it, so a kept problem whose candidate boxes stay
        # the same re-solves after a rho_min change under DPP (see numbers())
        self.shrink = cp.Parameter(name="shrink", value=float(margin)) if margin is not None and mode == "track" else None
        self.kept: dict = {}  # the margin-free numbers of a kept problem (see numbers())
        self.elastic = mode == "elastic"
        self.width, self.height = float(width), float(height)
        self.H = H = len(win.ref) - 1
        self.dt, self.u_max, self.v_max = float(ctrl.dt), float(ctrl.u_max), float(ctrl.v_max)
        self.q = (float(ctrl.q1), float(ctrl.q2))
        self.safety = settings.safety and win.shr is not None
        self.free_start = win.free_start and self.safety and settings.formulation == "bigm" and not any(win.v0)
        self.lo = np.full((H + 1, 2), -np.inf)
        self.hi = np.full((H + 1, 2), np.inf)
        self.cons: list = []
        self._rows: list = []  # linear rows on vec(x) and z, one constraint in the end (_add_rows)
        self.nbin = 0
        # the Bézier control point y_k + v_k dt/2 of every ZOH arc, as x_k @ C
        self.C = np.array([[1.0, 0.0], [0.0, 1.0], [self.dt / 2, 0.0], [0.0, self.dt / 2]])
        self.seg_hull: np.ndarray | None = None
        if self.safety:
            shr = win.shr
            assert shr is not None and win.cands is not None  # a safe window has its boxes
            self.seg_hull = np.array(
                [[shr[c, 0].min(), shr[c, 1].max(), shr[c, 2].min(), shr[c, 3].max()] for c in win.cands]
            )  # (H, 4) hull of each segment's candidates
        self._split_goals()
        self.z = self.zg = self.slack = self.goal_slack = None
        self.pair_seg = self.pair_box = self.choice_of_pair = np.zeros(0, int)
        self.goal_windows: list = []
        self.goal_centres: list = []

    def _split_goals(self):
        # Goals are entered at least goal_margin_m deep (so the goal part of phi has robustness >=
        # that margin, not a sample grazing the edge), and at least by the solver tolerance.
        s, win = self.settings, self.win
        tol = s.tolerance_m
        goals = [
            _Goal(g.name, g.box.shrink(max(tol, s.goal_margin_m) if g.margin is None else g.margin)
                  or g.box.shrink(tol) or g.box, g.index)
            for g in win.goals
        ]
        self.final = goals[-1] if (goals and win.terminal and _ends_in(win.goals, win.ref)) else None
        self.inter = (goals[:-1] if self.final is not None else list(goals)) if goals else []

    def build(self) -> _Built:
        self.bound_safe_hull()
        self.bound_map_extent()
        self.bound_goals()
        self.bound_labels()
        self.bound_loop_point()
        self.add_dynamics_and_bounds()
        self.add_label_control_points()
        if self.safety:
            self.add_safe_boxes()
        self.add_goal_visits()
        self.add_timed_spec()
        self._emit_rows()
        self.add_objective()
        problem = cp.Problem(cp.Minimize(self.objective), self.cons)
        return _Built(problem, self.x, self.u, self.z, self.zg, self.pair_seg, self.pair_box, self.choice_of_pair,
                      self.slack, self.goal_slack, self.nbin, self.goal_windows, self.goal_centres,
                      getattr(self, "q1", None), getattr(self, "q2", None), shrink=self.shrink,
                      x_bounds=self.x_bounds if self.shrink is not None else None, kept=self.kept)

    def numbers(self, kept: dict) -> tuple[np.ndarray, np.ndarray]:
        """The state bounds (H+1, 4) of this window, if a kept problem (built for the same candidate
        boxes with another margin; its :attr:`_Built.kept` is ``kept``) fits it once its ``shrink``
        is set to this window's margin: the same margin-free box data and big-M (exactly) and goal
        constants; raises _Restructure if not (and _EmptyStep as :meth:`build` does). Nothing is
        built: this is what a ``rho_min`` change costs when the candidates stay."""
        self.bound_safe_hull()
        self.bound_map_extent()
        self.bound_goals()
        self.bound_labels()
        self.bound_loop_point()
        bounds = self._state_bounds()
        new = self._box_numbers() if self.safety else {}
        new.update(self._goal_numbers())
        if new.keys() != kept.keys() or not all(np.array_equal(v, kept[k]) for k, v in new.items()):
            raise _Restructure("the box data or goal constants changed")
        return bounds

    # ---- bounds of the samples ----------------------------------------------------------------
    def bound_safe_hull(self):
        """Each sample lies in the hull of the candidates of both adjacent segments (tracking mode)."""
        if self.safety and not self.elastic:
            h = self.seg_hull
            self.lo[:-1] = h[:, [0, 2]]
            self.hi[:-1] = h[:, [1, 3]]
            self.lo[1:] = np.maximum(self.lo[1:], h[:, [0, 2]])
            self.hi[1:] = np.minimum(self.hi[1:], h[:, [1, 3]])

    def bound_map_extent(self):
        """Without safe boxes (or in the elastic mode) the samples stay on the map."""
        if self.elastic or not self.safety:
            self.lo[:] = np.maximum(self.lo, 0.0)
            self.hi[:, 0] = np.minimum(self.hi[:, 0], self.width)
            self.hi[:, 1] = np.minimum(self.hi[:, 1], self.height)

    def bound_goals(self):
        """The final goal holds the last sample; a visit with a fixed sample bounds that sample."""
        if self.elastic:
            return
        f, H = self.final, self.H
        if f is not None:
            self.lo[H] = np.maximum(self.lo[H], [f.box.x_min, f.box.y_min])
            self.hi[H] = np.minimum(self.hi[H], [f.box.x_max, f.box.y_max])
        if self.inter and self.settings.goal_window_steps == 0:
            # each visit's sample is fixed (the reference's deepest step): plain bounds, no binaries
            for g in self.inter:
                c = min(max(_visit_step(g, self.win.ref), 1), H)
                self.lo[c] = np.maximum(self.lo[c], [g.box.x_min, g.box.y_min])
                self.hi[c] = np.minimum(self.hi[c], [g.box.x_max, g.box.y_max])
            self.inter = []

    def bound_labels(self):
        lab = self.win.labels
        if lab is not None:
            self.lo = np.maximum(self.lo, lab.sample[:, [0, 2]])
            self.hi = np.minimum(self.hi, lab.sample[:, [1, 3]])

    def bound_loop_point(self):
        loop = self.win.loop
        if loop is not None and loop[0] is None and self.win.terminal:
            self.lo[self.H] = np.maximum(self.lo[self.H], loop[1])
            self.hi[self.H] = np.minimum(self.hi[self.H], loop[1])

    # ---- constraint families ------------------------------------------------------------------
    def _state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (H+1, 4) of the states (from the sample bounds, start, rest)."""
        H, win = self.H, self.win
        lo, hi = self.lo, self.hi
        empty = np.flatnonzero((lo[1:] > hi[1:] + 1e-9).any(axis=1))
        if len(empty):
            raise _EmptyStep(int(empty[0]) + 1)
        lo[0] = hi[0] = win.start
        lo = np.minimum(lo, hi)  # guard against round-off; emptiness was checked above
        self.lo = lo
        xlb = np.concatenate([lo, np.full((H + 1, 2), -self.v_max)], axis=1)
        xub = np.concatenate([hi, np.full((H + 1, 2), self.v_max)], axis=1)
        xlb[0, 2:] = xub[0, 2:] = win.v0  # start at rest (or the state where the previous window stopped)
        if win.terminal:
            xlb[H, 2:] = xub[H, 2:] = 0.0  # end at rest
        loop = win.loop
        if loop is not None and loop[0] is not None:
            xlb[loop[0], 2:] = xub[loop[0], 2:] = 0.0  # the cycle starts at rest, as it ends
        return xlb, xub

    def add_dynamics_and_bounds(self):
        """States and inputs with their bounds, the ZOH dynamics, start, rest and the loop closure."""
        H, win = self.H, self.win
        xlb, xub = self._state_bounds()
        loop = win.loop
        self.x_bounds = (xlb, xub)
        if self.shrink is None:
            self.x = cp.Variable((H + 1, 4), name="x", bounds=[xlb, xub])
        else:
            # a kept problem: the bounds move with rho_min, and are written into the compiled data
            # (_Compiled.refresh), not given to cvxpy: Parameter bounds would make q1, q2 * x non-DPP
            # (cvxpy 1.9), and constant ones would also bound cvxpy's auxiliary variables of |y - τ|
            # for the first margin only
            self.x = cp.Variable((H + 1, 4), name="x")
        self.u = cp.Variable((H, 2), name="u", bounds=[np.full((H, 2), -self.u_max), np.full((H, 2), self.u_max)])
        self.pos = self.x[:, 0:2]
        A_d, B_d = zoh_double_integrator(self.dt)
        self.cons.append(self.x[1:] == self.x[:-1] @ A_d.T + self.u @ B_d.T)
        if loop is not None and loop[0] is not None and win.terminal:
            self.cons.append(self.pos[loop[0]] == self.pos[H])
        if self.elastic:
            self.slack = cp.Variable(H + 1, name="slack", nonneg=True)

    def add_label_control_points(self):
        """Label-preserving bounds on the Bézier control points (hard in every mode)."""
        lab = self.win.labels
        if lab is None or self.H == 0:
            return
        for dim, (clo, chi) in enumerate(((0, 1), (2, 3))):
            for col, sense in ((clo, 1.0), (chi, -1.0)):
                bound = lab.control[:, col]
                rows = np.flatnonzero(np.isfinite(bound))
                if len(rows):  # sense * q >= sense * bound
                    self._add_rows(-sense * self._point_rows(rows, dim, control=True), -sense * bound[rows])

    # ---- linear rows on the states, stacked into one constraint ---------------------------------
    def _point_rows(self, k: np.ndarray, dim: int, control: bool = False) -> sp.csr_matrix:
        """Rows giving coordinate ``dim`` of samples ``k`` from ``vec(x)`` (column-major, as cvxpy), or
        with ``control`` of their Bézier control points ``y_k + v_k dt/2`` (``x_k @ C``)."""
        n1, m = self.H + 1, len(k)
        r = np.arange(m)
        if not control:
            return sp.csr_matrix((np.ones(m), (r, k + dim * n1)), shape=(m, 4 * n1))
        vals = np.r_[np.ones(m), np.full(m, self.dt / 2)]
        cols = np.r_[k + dim * n1, k + (2 + dim) * n1]
        return sp.csr_matrix((vals, (np.r_[r, r], cols)), shape=(m, 4 * n1))

    def _add_rows(self, Mx, rhs, Mz=None, shrink: float = 0.0):
        """Rows ``Mx vec(x) + Mz z <= rhs + shrink * self.shrink`` (``shrink``: the coefficient of a
        kept problem's margin Parameter), emitted as one cvxpy constraint by :meth:`_emit_rows`:
        cvxpy's compilation costs about 1.5 ms per constraint, whatever its size (issue 10)."""
        self._rows.append((sp.csr_matrix(Mx), Mz, np.ravel(rhs).astype(float), float(shrink)))

    def _emit_rows(self):
        if not self._rows:
            return
        Mx = sp.vstack([r[0] for r in self._rows], format="csr")
        rhs = np.concatenate([r[2] for r in self._rows])
        expr = Mx @ cp.vec(self.x, order="F")
        if self.z is not None:
            nz = self.z.size
            Mz = sp.vstack([r[1] if r[1] is not None else sp.csr_matrix((r[0].shape[0], nz)) for r in self._rows],
                           format="csr")
            if Mz.nnz:
                expr = expr + Mz @ self.z
        coef = np.concatenate([np.full(r[0].shape[0], r[3]) for r in self._rows])
        if self.shrink is not None and np.any(coef):
            self.cons.append(expr <= rhs + coef * self.shrink)
        else:
            self.cons.append(expr <= rhs)
        self._rows = []

    def _box_numbers(self) -> dict:
        """The (segment, candidate box) pairs and the numbers of their constraints.

        Big-M with tight per-box constants ``m_lo``, ``m_hi`` (P, 2): the distance of the box to the hull
        of its segment's candidates; the right-hand sides ``rhs_lo<i>``, ``rhs_hi<i>`` of point ``i``
        (sample k, sample k+1, control point) and the hull of the control points ``ctl_lo``,
        ``ctl_hi``. A kept problem (``shrink``) takes them from the raw boxes (``win.raw``), margin-free:
        a uniform shrink leaves the big-M as it is and moves each right-hand side by ``± shrink``.
        """
        win = self.win
        shr, cands = win.shr, win.cands
        assert shr is not None and cands is not None and self.seg_hull is not None  # only with safety
        self.pair_seg = pair_seg = np.concatenate([np.full(len(c), k) for k, c in enumerate(cands)])
        self.pair_box = pair_box = np.concatenate(cands)
        P = len(pair_seg)
        self.counts = counts = np.array([len(c) for c in cands])
        self.choice = choice = counts[pair_seg] > 1
        self.choice_of_pair = np.full(P, -1)
        self.choice_of_pair[choice] = np.arange(int(choice.sum()))
        self.bl = shr[pair_box][:, [0, 2]]  # (P, 2) box lower corner
        self.bh = shr[pair_box][:, [1, 3]]
        bl, bh, hull = self.bl, self.bh, self.seg_hull
        if self.shrink is not None:
            raw = win.raw
            assert raw is not None  # a kept problem is built from the raw boxes
            bl, bh = raw[pair_box][:, [0, 2]], raw[pair_box][:, [1, 3]]
            starts = np.r_[0, np.cumsum(counts)[:-1]]
            hull = np.stack([np.minimum.reduceat(bl[:, 0], starts), np.maximum.reduceat(bh[:, 0], starts),
                             np.minimum.reduceat(bl[:, 1], starts), np.maximum.reduceat(bh[:, 1], starts)], axis=1)
        if self.elastic:
            hl = np.zeros((P, 2)) - self.v_max * self.dt
            hh = np.tile([self.width, self.height], (P, 1)).astype(float) + self.v_max * self.dt
        else:
            hl = hull[pair_seg][:, [0, 2]]
            hh = hull[pair_seg][:, [1, 3]]
        m_lo = np.where(choice[:, None], np.maximum(bl - hl, 0.0), 0.0)
        m_hi = np.where(choice[:, None], np.maximum(hh - bh, 0.0), 0.0)
        out = dict(m_lo=m_lo, m_hi=m_hi)
        npt = 3 if self.settings.continuous_safety else 2
        # y_0 is the given start, at rest (so is the first control point): it was checked to lie in
        # its box shrunk by rho_min exactly, which keeps the first chord and arc safe; the solver
        # tolerance is for points the solver computes
        keep = np.flatnonzero(pair_seg != 0) if self.free_start else np.arange(P)
        self.rows_of = []
        for which in range(npt):
            rows = keep if which != 1 else np.arange(P)
            self.rows_of.append(rows)
            if len(rows):
                out[f"rhs_lo{which}"] = (bl - m_lo)[rows]
                out[f"rhs_hi{which}"] = (bh + m_hi)[rows]
        if self.settings.continuous_safety and not self.elastic:
            first = 1 if self.free_start else 0
            out["ctl_lo"] = hull[first:, [0, 2]]
            out["ctl_hi"] = hull[first:, [1, 3]]
        return out

    def add_safe_boxes(self):
        """Each segment's samples (and Bézier control point) in one of its candidate boxes."""
        s, H = self.settings, self.H
        num = self._box_numbers()
        self.kept.update(num)
        # a kept problem's box sides move with its margin Parameter: lower sides up, upper sides down
        # (the rows' ``shrink`` coefficient, :meth:`_add_rows`; the elastic mode keeps none)
        self.box_data = num
        pair_seg, counts, choice = self.pair_seg, self.counts, self.choice
        P = len(pair_seg)
        nz = int(choice.sum())
        self.nbin += nz
        if s.continuous_safety and not self.elastic:
            # the control point lies in its segment's hull: valid, and it bounds the big-M
            first = 1 if self.free_start else 0
            k = np.arange(first, H)
            for dim in range(2):
                Q = self._point_rows(k, dim, control=True)
                self._add_rows(-Q, -self.box_data["ctl_lo"][:, dim], shrink=-1.0)  # q >= lo + shrink
                self._add_rows(Q, self.box_data["ctl_hi"][:, dim], shrink=-1.0)  # q <= hi - shrink
        self.zpair = None
        if nz:
            self.z = z = cp.Variable(nz, name="z", boolean=True)
            Zm = sp.csr_matrix((np.ones(nz), (np.flatnonzero(choice), np.arange(nz))), shape=(P, nz))
            self.zpair = cp.reshape(Zm @ z, (P, 1), order="F")  # z of each pair (0 for forced pairs)
            G = sp.csr_matrix((np.ones(nz), (pair_seg[choice], np.arange(nz))), shape=(H, nz))
            self.cons.append((G @ z)[np.flatnonzero(counts > 1)] == 1)
        if nz and s.formulation == "hull" and not self.elastic:
            self._boxes_hull(choice, counts)
        else:
            self._boxes_bigm(nz)

    def _boxes_bigm(self, nz: int):
        """Big-M with tight per-box constants: ``bl - m_lo (1 - z) <= point <= bh + m_hi (1 - z)``."""
        pair_seg, d = self.pair_seg, self.box_data
        samples = [pair_seg, pair_seg + 1, pair_seg]
        npt = 3 if self.settings.continuous_safety else 2
        if self.elastic:  # the diagnosis's slacks, on cvxpy expressions
            P, H, x = len(pair_seg), self.H, self.x
            S0 = sp.csr_matrix((np.ones(P), (np.arange(P), pair_seg)), shape=(P, H + 1))
            S1 = sp.csr_matrix((np.ones(P), (np.arange(P), pair_seg + 1)), shape=(P, H + 1))
            pts = [S0 @ self.pos, S1 @ self.pos, S0 @ (x @ self.C)][:npt]
            for which, e in enumerate(pts):
                rows = self.rows_of[which]
                if not len(rows):
                    continue
                lo, hi = e, e
                if nz:
                    lo = e - cp.multiply(d["m_lo"], self.zpair)
                    hi = e + cp.multiply(d["m_hi"], self.zpair)
                if len(rows) < len(pair_seg):
                    lo, hi = lo[rows], hi[rows]
                assert self.slack is not None  # the elastic mode's
                sl = cp.reshape(self.slack[samples[which][rows]], (len(rows), 1), order="F")
                self.cons += [lo + sl >= d[f"rhs_lo{which}"], hi - sl <= d[f"rhs_hi{which}"]]
            return
        # rows on vec(x) and z, stacked with the other linear rows into one constraint
        cop = self.choice_of_pair
        for which in range(npt):
            rows = self.rows_of[which]
            if not len(rows):
                continue
            k = samples[which][rows]
            has_z = cop[rows] >= 0
            for dim in range(2):
                P = self._point_rows(k, dim, control=which == 2)
                Mlo = Mhi = None
                if nz:
                    r, zc = np.flatnonzero(has_z), cop[rows][has_z]
                    Mlo = sp.csr_matrix((d["m_lo"][rows][has_z, dim], (r, zc)), shape=(len(rows), nz))
                    Mhi = sp.csr_matrix((d["m_hi"][rows][has_z, dim], (r, zc)), shape=(len(rows), nz))
                self._add_rows(-P, -d[f"rhs_lo{which}"][:, dim], Mlo, shrink=-1.0)  # point - m_lo z >= rhs_lo + shrink
                self._add_rows(P, d[f"rhs_hi{which}"][:, dim], Mhi, shrink=-1.0)  # point + m_hi z <= rhs_hi - shrink

    def _boxes_hull(self, choice, counts):
        """Disaggregated (convex-hull) form: each point of a choice segment is the sum of one copy per
        candidate box, copy b confined to z_b * box_b. Its LP relaxation is the convex hull of the
        union of boxes, much tighter than big-M."""
        pair_seg, H, x, pos, C = self.pair_seg, self.H, self.x, self.pos, self.C
        bl, bh, z = self.bl, self.bh, self.z
        nz = int(choice.sum())
        ch = np.flatnonzero(choice)
        npt = 3 if self.settings.continuous_safety else 2
        copies = cp.Variable((nz, 2 * npt), name="copies")
        zcol = cp.reshape(z, (nz, 1), order="F")
        lo_c = np.tile(bl[ch], (1, npt))
        hi_c = np.tile(bh[ch], (1, npt))
        self.cons += [copies >= cp.multiply(lo_c, zcol), copies <= cp.multiply(hi_c, zcol)]
        segs = np.flatnonzero(counts > 1)
        Ssum = sp.csr_matrix((np.ones(nz), (np.searchsorted(segs, pair_seg[ch]), np.arange(nz))), shape=(len(segs), nz))
        whole = [pos[segs], pos[segs + 1]]
        if self.settings.continuous_safety:
            whole.append(x[segs] @ C)
        for n_pt, w_pt in enumerate(whole):
            self.cons.append(Ssum @ copies[:, 2 * n_pt : 2 * n_pt + 2] == w_pt)
        forced = np.flatnonzero(~choice)
        if len(forced):
            nf = len(forced)
            Sf0 = sp.csr_matrix((np.ones(nf), (np.arange(nf), pair_seg[forced])), shape=(nf, H + 1))
            Sf1 = sp.csr_matrix((np.ones(nf), (np.arange(nf), pair_seg[forced] + 1)), shape=(nf, H + 1))
            fp = [Sf0 @ pos, Sf1 @ pos] + ([Sf0 @ (x @ C)] if self.settings.continuous_safety else [])
            for e in fp:
                self.cons += [e >= bl[forced], e <= bh[forced]]

    def add_goal_visits(self):
        """Intermediate goals with a window of samples: one binary per sample, in the plan's order.

        In the elastic mode the goal constraints get slacks (the final goal's too)."""
        inter, H, pos = self.inter, self.H, self.pos
        s = self.settings
        if inter:
            w = s.goal_window_steps
            num = self._goal_numbers()
            self.kept.update(num)
            glo, ghi, mg_lo, mg_hi = num["goal_lo"], num["goal_hi"], num["goal_m_lo"], num["goal_m_hi"]
            ng = sum(len(ks) for ks in self.goal_windows)
            self.nbin += ng
            self.zg = zg = cp.Variable(ng, name="zg", boolean=True)
            gk = np.concatenate(self.goal_windows)
            gid = np.concatenate([np.full(len(ks), n) for n, ks in enumerate(self.goal_windows)])
            Sg = sp.csr_matrix((np.ones(ng), (np.arange(ng), gk)), shape=(ng, H + 1))
            goff = cp.reshape(1 - zg, (ng, 1), order="F")
            eg = Sg @ pos
            if self.elastic:
                self.goal_slack = cp.Variable(len(inter), name="goal_slack", nonneg=True)
                Gs = sp.csr_matrix((np.ones(ng), (np.arange(ng), gid)), shape=(ng, len(inter)))
                gsl = cp.reshape(Gs @ self.goal_slack, (ng, 1), order="F")
                self.cons += [eg >= glo - cp.multiply(mg_lo, goff) - gsl, eg <= ghi + cp.multiply(mg_hi, goff) + gsl]
            else:
                self.cons += [eg >= glo - cp.multiply(mg_lo, goff), eg <= ghi + cp.multiply(mg_hi, goff)]
            Gw = sp.csr_matrix((np.ones(ng), (gid, np.arange(ng))), shape=(len(inter), ng))
            self.cons.append(Gw @ zg == 1)
            if len(inter) > 1 and w > 0:
                Kw = sp.csr_matrix((gk.astype(float), (gid, np.arange(ng))), shape=(len(inter), ng))
                visit = Kw @ zg
                self.cons.append(visit[1:] >= visit[:-1] + 1)
        f = self.final
        if self.elastic and f is not None:
            fs = cp.Variable(name="final_slack", nonneg=True)
            self.goal_slack = fs if self.goal_slack is None else cp.hstack([self.goal_slack, fs])
            self.cons += [
                pos[H] >= np.array([f.box.x_min, f.box.y_min]) - fs,
                pos[H] <= np.array([f.box.x_max, f.box.y_max]) + fs,
            ]

    def _goal_numbers(self) -> dict:
        """The intermediate goals' sample windows and the numbers of their constraints (box corners, big-M)."""
        inter, H = self.inter, self.H
        if not inter:
            return {}
        w = self.settings.goal_window_steps
        self.goal_windows, self.goal_centres = [], []
        for g in inter:
            c = _visit_step(g, self.win.ref)
            ks = np.arange(max(1, c - w), min(H - 1, c + w) + 1)
            if len(ks) == 0:
                ks = np.array([min(max(c, 1), H)])
            self.goal_windows.append(ks)
            self.goal_centres.append(int(ks[np.argmin(np.abs(ks - c))]))
        ng = sum(len(ks) for ks in self.goal_windows)
        gk = np.concatenate(self.goal_windows)
        gid = np.concatenate([np.full(len(ks), n) for n, ks in enumerate(self.goal_windows)])
        glo = np.array([[inter[n].box.x_min, inter[n].box.y_min] for n in gid])
        ghi = np.array([[inter[n].box.x_max, inter[n].box.y_max] for n in gid])
        if self.elastic:
            plo, phi = np.zeros((ng, 2)), np.tile([self.width, self.height], (ng, 1))
        else:
            plo = np.where(np.isfinite(self.lo[gk]), self.lo[gk], 0.0)
            phi = np.where(np.isfinite(self.hi[gk]), self.hi[gk], [self.width, self.height])
        return dict(goal_lo=glo, goal_hi=ghi, goal_m_lo=np.maximum(glo - plo, 0.0), goal_m_hi=np.maximum(phi - ghi, 0.0))

    def add_timed_spec(self):
        """The timed spec's constraints on the states (``track(timing=...)``; not in the elastic mode,
        which names a violated wall or goal constraint).

        ``timing.constraints(x, offset)`` returns cvxpy constraints on the window's state variable
        ``x`` ((n, 4): position and velocity per sample, samples ``offset ..`` of the whole horizon)
        and the number of binaries they add (the LP relaxation drops their integrality with the
        others').
        """
        timing = self.win.timing
        if timing is None or self.elastic:
            return
        cons, nbin = timing.constraints(self.x, self.win.offset, relax=False)
        self.cons += list(cons)
        self.nbin += int(nbin)

    def add_objective(self):
        """``q1 Σ‖u_k‖₁ + q2 Σ‖y_k − τ_k‖₁`` with q1, q2 as cvxpy Parameters (a re-solve after a change of
        weights re-uses the compiled problem, DPP); the elastic mode minimises the slacks."""
        if self.elastic:
            self.objective = cp.sum(self.slack) + (cp.sum(self.goal_slack) if self.goal_slack is not None else 0)
            return
        self.q1 = cp.Parameter(nonneg=True, name="q1", value=self.q[0])
        self.q2 = cp.Parameter(nonneg=True, name="q2", value=self.q[1])
        self.objective = self.q1 * cp.sum(cp.abs(self.u)) + self.q2 * cp.sum(cp.abs(self.pos - self.win.ref))


def _build(win: _Window, ctrl, settings: MilpSettings, mode: str = "track", width: float = 0.0,
           height: float = 0.0, margin: float | None = None) -> _Built:
    """The cvxpy problem of window ``win`` in ``mode`` (see :data:`MODES` and :class:`_Builder`); with
    ``margin`` (the boxes' shrink, m) its box data move with a Parameter (:meth:`_Builder.numbers`)."""
    return _Builder(win, ctrl, settings, mode, width, height, margin).build()


def _weights(built: _Built) -> tuple[float, float]:
    """The q1, q2 a problem with weight Parameters was last solved with."""
    assert built.q1 is not None and built.q2 is not None  # tracking problems have them
    return float(built.q1.value), float(built.q2.value)  # type: ignore[arg-type]  # scalar Parameters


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
        self.built.problem.unpack_results(raw, self.chain, self.inverse)
        found = raw.get("solution") if isinstance(raw, dict) else None
        self.col_value = np.asarray(found.col_value, float) if found is not None and found.value_valid else None
        return self.built.problem.status, solve_s


def _solve(built: _Built, settings: MilpSettings, chain=None) -> tuple[str, float, float]:
    """Compile and solve with HiGHS, starting from the boxes ``chain`` if given (``settings.mip_start``);
    returns (status, compile seconds, solve seconds)."""
    comp = built.compiled = built.compiled or _Compiled(built)
    start = _start_binaries(built, chain) if (settings.mip_start and built.num_binaries and chain is not None) else {}
    status, solve_s = comp.solve(_highs_options(built, settings), start)
    return status, comp.compile_s, solve_s


# ---------------------------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------------------------
def _normalize_goals(goals, H) -> list[_Goal]:
    out = []
    for n, g in enumerate(goals or ()):
        try:
            name, box, index = g
        except (TypeError, ValueError):
            raise ConfigError(f"goal #{n} must be a (name, Box, path index) triple, got {g!r}") from None
        if not isinstance(box, Box):
            box = getattr(box, "box", None)
            if not isinstance(box, Box):
                raise ConfigError(f"goal '{name}': expected a Box (or a Region with .box), got {g[1]!r}")
        index = int(index)
        if not 0 <= index <= H:
            raise ConfigError(f"goal '{name}': path index {index} is outside the reference path 0..{H}")
        out.append(_Goal(str(name), box, index))
    out.sort(key=lambda g: g.index)
    return out


def _visit_step(g: _Goal, ref: np.ndarray) -> int:
    """The step where the reference is deepest inside goal ``g`` during the visit starting at ``g.index``."""
    return deepest_in_visit(ref, g.box, g.index)


@dataclass
class _Context:
    """What the windows of one round of Algorithm 1 share."""

    grid_map: GridMap
    controller: Any
    settings: MilpSettings
    shr: np.ndarray | None
    cands: list | None
    chain: np.ndarray | None
    margin: float
    rho_min: float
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


@dataclass
class _Part:
    built: _Built
    box_of_segment: np.ndarray  # (segments,) index into the shrunk boxes, -1 without safety


def _solve_window(ctx: _Context, ref, start, v0, goals, terminal, offset):
    """One MILP over ``ref`` (steps ``offset .. offset + len(ref) - 1`` of the whole horizon).

    Goals that must be entered deeper than the solver tolerance are relaxed to the tolerance (and a
    warning says so) before the window is declared infeasible.

    Returns (X (n,4), U (n-1,2), _Part, LP-relaxation value or None).
    """
    try:
        return _solve_window_once(ctx, ref, start, v0, goals, terminal, offset)
    except InfeasibleError:
        tol = ctx.settings.tolerance_m
        deep = [g for g in goals if (ctx.settings.goal_margin_m if g.margin is None else g.margin) > tol]
        if not deep:
            raise
        shallow = [_Goal(g.name, g.box, g.index, tol) for g in goals]
        out = _solve_window_once(ctx, ref, start, v0, shallow, terminal, offset)
        names = ", ".join(sorted({g.name for g in deep}))
        ctx.notes.append(
            f"the goal margin was relaxed to {tol:g} m for {names} (steps {offset}..{offset + len(ref) - 1}): "
            "entering them deeper is infeasible with these limits"
        )
        return out


def _window_loop(ctx: _Context, offset: int, n_seg: int):
    """The ``loop`` of the :class:`_Window` starting at ``offset``."""
    if ctx.loop_start is None:
        return None
    m = ctx.loop_start - offset
    if 0 <= m <= n_seg:
        return (m, None)
    if m < 0:
        return (None, ctx.loop_point)
    return None


def _window(ctx: _Context, ref, start, v0, goals, terminal, offset) -> _Window:
    n_seg = len(ref) - 1
    sl = slice(offset, offset + n_seg)
    return _Window(
        ref=ref, start=np.asarray(start, float), goals=list(goals), v0=tuple(v0), terminal=terminal,
        labels=ctx.labels.window(offset, n_seg) if ctx.labels is not None else None,
        loop=_window_loop(ctx, offset, n_seg), free_start=offset == 0,
        shr=ctx.shr, cands=ctx.cands[sl] if ctx.cands is not None else None, offset=offset,
        timing=ctx.timing, raw=ctx.raw,
    )


#: How many compiled whole-horizon problems (and corridors) a :class:`Tracker` keeps.
_KEEP_COMPILED = 8


def _structure(win: _Window) -> tuple:
    """What a kept problem's cvxpy structure depends on beyond its parameters: the candidate boxes of
    every segment (a box shrunk to nothing by a larger rho_min leaves them), the goals' visits and
    the label bounds of the control points (constants of the problem; a rho_min at which the label
    changes must move, ``MilpSettings.label_shift_steps``, gives other ones)."""
    cands = () if win.cands is None else (tuple(len(c) for c in win.cands), np.concatenate(win.cands).tobytes())
    labels = None if win.labels is None else win.labels.control.tobytes()
    return (win.free_start, tuple((g.name, g.index) for g in win.goals), cands, labels)


def _built_for(ctx: _Context, win: _Window) -> _Built:
    """The problem of ``win``: the Tracker's compiled one when the candidate boxes stay the same (q1, q2,
    rho_min or Algorithm 1's margin changed: new parameter values, re-applied under DPP), else a new build."""
    gm = ctx.grid_map
    key = None
    values = (round(ctx.margin, 12), tuple(g.margin for g in win.goals))
    # the box data move with the margin in the big-M form with safety; otherwise a kept problem is
    # re-used only for the very same margins
    params = ctx.settings.formulation == "bigm" and win.shr is not None and win.raw is not None
    try:
        if ctx.reuse is not None and win.offset == 0 and win.terminal:
            key = _structure(win) if params else (_structure(win), values)
            hit = ctx.reuse.get(key)
            if hit is not None:
                try:
                    if hit.values != values:
                        hit.x_bounds = _Builder(win, ctx.controller, ctx.settings, "track", gm.width, gm.height,
                                                margin=ctx.margin).numbers(hit.kept)
                        hit.shrink.value = float(ctx.margin)
                        hit.values = values
                    hit.q1.value, hit.q2.value = float(ctx.controller.q1), float(ctx.controller.q2)
                    ctx.reuse[key] = ctx.reuse.pop(key)  # the most recently used last
                    return hit
                except _Restructure:
                    del ctx.reuse[key]
        built = _build(win, ctx.controller, ctx.settings, "track", gm.width, gm.height,
                       margin=ctx.margin if key is not None and params else None)
        built.values = values
    except _EmptyStep as e:
        k = win.offset + e.step
        lab = sorted(ctx.labels.label(k)) if ctx.labels is not None else []
        raise _passage(
            f"at reference step {k} {_fmt(win.ref[e.step])} no point keeps rho_min = {ctx.rho_min:g} m from the walls "
            f"and the reference's label there ({'{' + ', '.join(lab) + '}'}: inside exactly those regions"
            + (", and deep enough in the goal" if win.goals else "")
            + "): a region's edge runs closer than rho_min to a wall, or crosses the corridor where the reference turns",
            k) from None
    if key is not None:
        assert ctx.reuse is not None  # a key is made only where problems are kept
        ctx.reuse[key] = built
        while len(ctx.reuse) > _KEEP_COMPILED:  # the oldest first (a slider visits many values)
            ctx.reuse.pop(next(iter(ctx.reuse)))
    return built


def _solve_window_once(ctx: _Context, ref, start, v0, goals, terminal, offset):
    settings = ctx.settings
    win = _window(ctx, ref, start, v0, goals, terminal, offset)
    n_seg = len(ref) - 1
    chain = ctx.chain[offset : offset + n_seg] if ctx.chain is not None else None
    built = _built_for(ctx, win)

    def infeasible():
        try:
            msg = _diagnose(win, ctx.controller, settings, ctx.grid_map, ctx.rho_min)
        except _EmptyStep:
            msg = "the tracking MILP is infeasible"
        if offset:
            msg += f" (in the window of steps {offset}..{offset + n_seg} of a windowed long horizon)"
        err = InfeasibleError(msg)
        err.kind = "dynamics"  # the geometry passed its checks: more time steps may help
        return err

    if built.compiled is None:
        built.compiled = _Compiled(built)
    else:
        built.compiled.refresh()  # only Parameters (q1, q2, shrink) and the kept state bounds changed
    comp = built.compiled
    ctx.timings["compile_s"] += comp.compile_s
    opts = _highs_options(built, settings)
    lp: float | None
    if ctx.fixed is not None:
        lp = _solve_fixed(ctx, built, comp, opts)
    else:
        lp = _solve_milp(ctx, built, comp, opts, chain, infeasible, offset, n_seg)
    X = np.asarray(built.x.value, float)
    U = np.asarray(built.u.value, float)
    box = np.full(n_seg, -1)
    if settings.safety and ctx.shr is not None:
        pb, ps = built.pair_box, built.pair_seg
        forced = built.choice_of_pair < 0
        box[ps[forced]] = pb[forced]
        if built.z is not None:
            zv = np.asarray(built.z.value)
            chosen = (~forced) & (zv[np.maximum(built.choice_of_pair, 0)] > 0.5)
            box[ps[chosen]] = pb[chosen]
    return X, U, _Part(built, box), lp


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
        # costs more than it saves on these problems (measured on the paper's maps, issue 10)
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
#: a node costs about 2.5 ms, a HiGHS window 0.3-1.3 s. Measured (issue 10) on 91 windows of 24
#: street and game map tasks, 86 finish within 100 nodes (median 10); on those 24 tasks a limit
#: of 300 took 69.7 s against 70.6 s in all (some windows faster, others slower), so 100 stays.
_BNB_MAX_NODES = 100
#: Larger MILPs go to HiGHS's MILP at once: on single-window tasks with 111 and 134 binaries
#: (ost003d), our search handing over to HiGHS after 100 nodes took 5.1 and 15.8 s where HiGHS's
#: own MILP took 4.7 and 15.3 s (issue 10, with the search's geometric branching); up to 96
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
    built.problem.unpack_results(raw, comp.chain, comp.inverse)  # the relaxation's values: the rounding reads them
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
        built.problem.unpack_results(out.raw, comp.chain, comp.inverse)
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
    Complex map: 0.19 s of MILP solve become one 0.06 s LP (issue 10).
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


#: Fewest steps a window commits when MilpSettings.window_max_choices shortens it.
_MIN_COMMIT_STEPS = 20
#: Shortest look-ahead of a window solved again because the next one had no safe continuation
#: (twice ``MilpSettings.lookahead_steps`` where that is longer).
_FALLBACK_LOOKAHEAD_STEPS = 50


def _track_windows(ctx: _Context, ref, start, goals):
    """Long horizons: consecutive MILP windows (receding horizon with look-ahead).

    Window ``w`` solves steps ``s .. s + chunk + lookahead`` from the state where the previous
    window's committed part ended, keeps the first ``chunk`` steps (``window_steps_commit``, fewer
    where more than ``window_max_choices`` segments in the window have a choice of box) and moves on; the last window
    ends at rest in the final goal. Every window keeps the same safe-box constraints, so the
    stitched trajectory is exactly as safe; its J is within the windows' gaps of a full-horizon
    optimum only in practice, not provably (compare with ``lp_bound``). Cost grows linearly with H.
    """
    settings = ctx.settings
    H = len(ref) - 1
    W, L = settings.window_steps_commit, settings.lookahead_steps
    last = len(goals) - 1 if _ends_in(goals, ref) else -1
    centre = {id(g): (_visit_step(g, ref) if n != last else H) for n, g in enumerate(goals)}
    Xs: list[np.ndarray] = [np.asarray([[start[0], start[1], 0.0, 0.0]])]
    Us: list[np.ndarray] = []
    parts: list[_Part] = []
    s, v0, pos0 = 0, (0.0, 0.0), np.asarray(start, float)
    choice = np.array([len(c) > 1 for c in ctx.cands]) if ctx.cands is not None else np.zeros(H, bool)
    cum = np.concatenate([[0], np.cumsum(choice)])  # choice segments before each step
    budget = settings.window_max_choices
    fallback = max(2 * L, _FALLBACK_LOOKAHEAD_STEPS)
    history: list[tuple[int, np.ndarray, tuple]] = []  # (first step, start point, start velocity) of each window kept
    longer: set[int] = set()  # windows (first steps) solved again with the fallback look-ahead
    while s < H:
        look = fallback if s in longer else L
        w = W
        # HiGHS's time grows faster than the number of binaries: where the corridor turns often,
        # commit fewer steps (down to MIN_COMMIT_STEPS) so a window holds at most `budget` choices
        while budget and w - 5 >= min(W, _MIN_COMMIT_STEPS) and cum[min(s + w + look, H)] - cum[s] > budget:
            w -= 5
        e = H if H - s <= w + look else s + w + look
        terminal = e == H
        gw = [
            _Goal(g.name, g.box, centre[id(g)] - s, g.margin)
            for n, g in enumerate(goals)
            if s < centre[id(g)] <= e and (terminal or n != last)
        ]
        try:
            X, U, part, _ = _solve_window(ctx, ref[s : e + 1], pos0, v0, gw, terminal, s)
        except InfeasibleError as exc:
            # the state where the window before stopped may have no safe continuation (it did not
            # look far enough ahead to slow down for a turn): that window is solved again with
            # the longer look-ahead, once; a geometric cause (a passage, a label) is raised as it is
            if exc.kind != "dynamics" or not history or history[-1][0] in longer:
                raise
            s, pos0, v0 = history.pop()
            longer.add(s)
            Xs.pop()
            Us.pop()
            parts.pop()
            ctx.notes.append(f"the window from step {s} was solved again with a look-ahead of {fallback} steps "
                             f"(with {L}, the next window had no safe continuation)")
            continue
        history.append((s, pos0, v0))
        keep = (e - s) if terminal else w
        Xs.append(X[1 : keep + 1])
        Us.append(U[:keep])
        part.box_of_segment = part.box_of_segment[:keep]
        parts.append(part)
        if ctx.loop_start is not None and s <= ctx.loop_start <= s + keep:
            ctx.loop_point = X[ctx.loop_start - s, :2].copy()
        s += keep
        pos0, v0 = X[keep, :2].copy(), (float(X[keep, 2]), float(X[keep, 3]))
    return np.concatenate(Xs), np.concatenate(Us), parts, None


@dataclass
class _Rounds:
    """What Algorithm 1's loop leaves: the last round's solution and its context."""

    X: np.ndarray
    U: np.ndarray
    parts: list
    lp_bound: float | None
    ctx: _Context
    goals: list
    uni: Any
    uni_d: float
    rounds: int
    warnings: list


class Tracker:
    """The tracking problem of one reference path, re-solved cheaply when the controller changes.

    Everything that does not depend on the controller's weights and ``rho_min`` is computed once:
    the checked reference, goals and label bounds, and the obstacle-free boxes along the path. For
    each margin (``rho_min`` + tolerance + Algorithm 1's extra) the candidate boxes are kept, and the
    whole-horizon problem is kept compiled with ``q1``, ``q2`` as cvxpy Parameters (DPP), so a
    re-solve after a change of weights (or back to a ``rho_min`` seen before) skips the build and the
    compilation. The MIP start is the rounded LP relaxation as in a first solve: starting HiGHS from
    the previous solution instead was measured slower (the time goes into HiGHS's proof of the
    gap, and the old optimum is a worse incumbent for new weights). Windowed long horizons are rebuilt
    each time (the boxes are still kept). :func:`track` is ``Tracker(...).track(controller)``.

    Parameters
    ----------
    grid_map, reference, goals, start, settings, regions, loop_start, reference_labels, simulator, timing
        As for :func:`track`.

    Examples
    --------
    A playground re-plan after a slider moved (``ref`` and ``goals`` as :func:`track` takes them,
    e.g. the arguments :func:`tlnav_lib.pipeline.run` passes; skipped as a doctest: it solves MILPs)::

        tracker = Tracker(sc.grid_map, ref, goals=goals, start=sc.start, regions=regions,
                          reference_labels=labels)
        first = tracker.track(sc.controller)
        again = tracker.track(dataclasses.replace(sc.controller, q1=3.0))  # no rebuild, no compile
        tighter = tracker.track(dataclasses.replace(sc.controller, rho_min=1.2))  # boxes re-used
    """

    def __init__(self, grid_map: GridMap, reference, *, goals: Iterable = (), start=None,
                 settings: MilpSettings | None = None, regions=None, loop_start: int | None = None,
                 reference_labels=None, simulator: Callable | None = None, timing=None):
        self.grid_map = grid_map
        self.settings = settings = settings or MilpSettings()
        ref = np.asarray(reference, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 2 or len(ref) < 1 or not np.isfinite(ref).all():
            raise ConfigError(f"reference must be a finite (N, 2) array with N >= 1 waypoints, got shape {ref.shape}")
        self.ref = ref
        self.H = H = len(ref) - 1
        self.start = ref[0].copy() if start is None else np.asarray(start, dtype=float).reshape(2)
        self.goals = _normalize_goals(goals, H)
        if loop_start is not None:
            loop_start = int(loop_start)
            if not (0 <= loop_start < H and np.allclose(ref[loop_start], ref[-1])):
                raise ConfigError(f"loop_start = {loop_start} must index a waypoint equal to the last one (0..{H - 1})")
        self.loop_start = loop_start
        self.simulator = simulator
        self.timing = timing
        self.labels: LabelBounds | None = None
        self._changes: LabelChanges | None = None  # where the label changes may move (label_shift_steps), once needed
        self._regions: dict[str, Box] | None = None
        if regions:
            self.labels = label_bounds(ref, regions, tol=settings.tolerance_m * 1e-3, labels=reference_labels)
            here = labels_of(self.start, regions)[0]
            if (here != self.labels.labels[0]).any():
                got = sorted(n for n, b in zip(self.labels.names, here) if b)
                want = sorted(self.labels.label(0))
                raise InfeasibleError(
                    f"the start {_fmt(self.start)} is in regions {got or 'none'} but the reference's first waypoint "
                    f"{_fmt(ref[0])} (its cell's centre, which the LTL stage labelled) is in {want or 'none'}: "
                    "move the start or the region edge so the start's cell is wholly in or out of each region"
                )
            self._regions = dict(regions)
        self._free: FreeBoxes | None = None  # along the reference (safety only)
        self._corridors: dict = {}  # margin -> (shr, cands, chain, goals with margins)
        self._problems: dict = {}  # compiled whole-horizon problems
        self._limits: tuple[float, ...] | None = None  # (dt, u_max, v_max) the compiled problems were built for
        # (box per segment, goal binaries) of the last track(), for preview()
        self._assignment: tuple[np.ndarray, np.ndarray | None] | None = None

    def track(self, controller) -> TrackingResult:
        """Track the reference with ``controller``.

        Parameters
        ----------
        controller : ControllerSettings
            ``dt`` (s), ``u_max`` (m/s²), ``v_max`` (m/s), ``rho_min`` (m), ``q1``, ``q2``. A change of
            ``q1``, ``q2`` or ``rho_min`` re-uses what was computed; a change of the others rebuilds.

        Returns
        -------
        TrackingResult

        Raises
        ------
        InfeasibleError, SolverError
            As :func:`track`.
        """
        t_all = time.perf_counter()
        controller = controller_settings(controller)  # checked once, where the settings are made
        rho_min = float(controller.rho_min)
        limits = [float(controller.dt), float(controller.u_max), float(controller.v_max)]
        if self.H == 0:
            return _at_rest(self.grid_map, self.ref, self.start, self.goals, controller, rho_min, t_all)
        if tuple(limits) != self._limits:  # the dynamics changed: nothing compiled can be re-used
            self._problems, self._limits = {}, tuple(limits)
        timings = dict(boxes_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0, lp_relaxation_s=0.0, lp_bound_s=0.0)
        t0 = time.perf_counter()
        if self.settings.safety and self._free is None:
            self._free = free_boxes_along(self.grid_map, np.vstack([self.start[None], self.ref]))
        timings["boxes_s"] += time.perf_counter() - t0
        warm, self._assignment = self._assignment, None
        try:
            r = self._algorithm_1(controller, rho_min, timings, warm=warm)
        except SolveCancelledError:  # a cancelled track is no answer: the last solution's boxes still hold
            self._assignment = warm
            raise
        if _previewable(self.settings, r):
            zg = r.parts[0].built.zg
            self._assignment = (r.parts[0].box_of_segment.copy(),
                                None if zg is None else np.round(np.asarray(zg.value, float)))
        lp_bound = self._lp_bound(r, timings)
        return self._result(r, controller, rho_min, lp_bound, timings, t_all)

    @property
    def has_solution(self) -> bool:
        """Whether the last :meth:`track` solved (so :meth:`preview` has its boxes to fix)."""
        return self._assignment is not None

    def preview(self, controller) -> TrackingResult | None:
        """A quick safe trajectory for ``controller``: the last :meth:`track`'s boxes, re-optimised.

        The binaries of the MILP are fixed to the box assignment of the last solution of
        :meth:`track` and the rest is solved as an LP (the same compiled problem, so the same
        constraints: every sample, segment and ZOH arc at least ``rho_min`` from the walls, the
        label-preserving bounds, the goals), then Algorithm 1's unicycle check runs as usual. The
        LP relaxation of the same MILP gives ``lp_bound``: the result's J is certified within
        :attr:`TrackingResult.lp_gap` of the optimum, but not within ``MilpSettings.mip_gap`` (call
        :meth:`track` for that). Meant for a change of ``q1``, ``q2`` or ``rho_min`` only.

        Parameters
        ----------
        controller : ControllerSettings
            As for :meth:`track`.

        Returns
        -------
        TrackingResult or None
            With ``preview=True``; None when there is nothing to fix or it does not fit: no
            :meth:`track` solved yet (or it failed), ``dt``, ``u_max`` or ``v_max`` changed, a
            windowed long horizon, no binaries, a box of the last solution that is no longer one
            of its segment's candidates under the new ``rho_min``, binaries of a timed spec, or an
            infeasible fixed LP.
        """
        t_all = time.perf_counter()
        controller = controller_settings(controller)
        limits = (float(controller.dt), float(controller.u_max), float(controller.v_max))
        if self._assignment is None or self.H == 0 or limits != self._limits:
            return None
        timings = dict(boxes_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0, lp_relaxation_s=0.0, lp_bound_s=0.0)
        rho_min = float(controller.rho_min)
        try:
            r = self._algorithm_1(controller, rho_min, timings, fixed=self._assignment)
        except (_NoPreview, InfeasibleError):
            return None
        return self._result(r, controller, rho_min, r.lp_bound, timings, t_all, preview=True)

    # ---- Algorithm 1 ------------------------------------------------------------------------
    def _corridor(self, margin: float, rho_min: float):
        """Candidate boxes for ``margin`` (cached): (shrunk boxes, candidates, chain, goals with margins,
        label bounds, note or None).

        Where the corridor does not reach the reference's label at the reference's step, the label
        changes move (:attr:`MilpSettings.label_shift_steps`, :func:`_label_shift`), and the label
        bounds returned are the moved labels' (the note says which changes moved)."""
        key = round(margin, 12)
        hit = self._corridors.get(key)
        if hit is not None and hit[4] == rho_min:
            return hit[:4] + hit[5:]
        gm, start = self.grid_map, self.start
        d_start = float(gm.signed_distance(start[None])[0])
        if d_start < margin:
            raise InfeasibleError(
                f"the start {_fmt(start)} is {d_start:.2f} m from the nearest wall or the map's edge (the edge "
                f"counts as a wall), less than rho_min = {rho_min:g} m (+ tolerance): no safe trajectory can begin there"
            )
        labels, note = self.labels, None
        assert self._free is not None  # made by track() before the corridor is asked for
        try:
            shr, _, cands, chain = _candidates(self._free, self.ref, start, self.goals, margin, rho_min, self.settings,
                                               labels)
        except InfeasibleError as err:
            if err.label_step is None or not self.settings.label_shift_steps:
                raise
            labels, note = self._moved_labels(err, margin, rho_min)
            shr, _, cands, chain = _candidates(self._free, self.ref, start, self.goals, margin, rho_min, self.settings,
                                               labels)
        _check_geometry(shr, cands, start)
        goals = _goal_margins(self.goals, self.ref, shr, cands, labels, self.settings)
        self._corridors[key] = (shr, cands, chain, goals, rho_min, labels, note)
        while len(self._corridors) > _KEEP_COMPILED:
            self._corridors.pop(next(iter(self._corridors)))
        return shr, cands, chain, goals, labels, note

    def _moved_labels(self, err: InfeasibleError, margin: float, rho_min: float):
        """(LabelBounds, note) with the label changes moved so the corridor reaches every label, or
        ``err`` (re-raised, saying that moving did not help)."""
        w = self.settings.label_shift_steps
        assert self._free is not None and self.labels is not None and self._regions is not None  # a label error
        assert err.label_step is not None and err.step is not None
        if self._changes is None:
            self._changes = label_changes(self.ref, self._regions, self.labels.labels, shift=w,
                                          pins=[] if self.loop_start is None else [self.loop_start],
                                          tol=self.settings.tolerance_m * 1e-3)
        ch = self._changes
        steps, k = _label_shift(self._free, margin, self.ref, self.start, self.goals, ch, rho_min)
        names = self.labels.names
        letters = ch.letters()

        def word(j):
            return "{" + ", ".join(n for n, x in zip(names, letters[j]) if x) + "}"

        if steps is None:
            # the real cause may be no label at all: a passage too narrow, a goal out of reach (raised
            # as a passage, so the pipeline still blocks the place and re-plans, as for the label)
            try:
                _chain(self._free, *_shrunk_valid(self._free, margin), self.ref, self.start, self.goals, margin,
                       rho_min)
            except InfeasibleError as cause:
                if cause.kind == "passage":
                    raise
                out = _passage(str(cause), err.step)
                out.label_step = err.label_step
                raise out from None
            shr, valid = _shrunk_valid(self._free, margin)
            shr = shr[valid]
            boxes = np.array([[b.x_min, b.x_max, b.y_min, b.y_max] for b in ch.regions.values()]).reshape(-1, 4)
            unsafe = [n for n, used, hit in zip(names, np.any(letters, axis=0).tolist(), np.any(_overlap(boxes, shr), axis=1).tolist())
                      if used and not hit]
            if unsafe:
                out = _passage(
                    f"the reference passes through region(s) {', '.join(repr(n) for n in unsafe)} but no safe box along it "
                    f"(obstacle-free, shrunk by rho_min = {rho_min:g} m + tolerance) meets them: no point of "
                    f"{'that region' if len(unsafe) == 1 else 'those regions'} near the path is rho_min from the walls; "
                    "move or enlarge the region or lower rho_min", err.step)
                out.label_step = err.label_step
                raise out from None
            blocks = sorted(set(ch.phase_from[ch.phase_step == k]) | set(ch.phase_to[ch.phase_step == k]))
            out = _passage(
                f"near reference step {k} {_fmt(self.ref[k])} the safe corridor (rho_min = {rho_min:g} m from the walls) "
                f"does not reach the part of the map with the reference's label there ({' or '.join(map(word, blocks))}), "
                f"even with each label change moved up to {w} steps earlier or later (MilpSettings.label_shift_steps): "
                "a region's edge runs closer than rho_min to a wall; move the region or lower rho_min", k)
            out.label_step = k
            raise out from None
        moved = np.flatnonzero(steps != ch.steps)
        parts = [f"{word(j)} -> {word(j + 1)} from step {ch.steps[j]} to {steps[j]}" for j in moved[:5]]
        note = ("the safe corridor does not reach the reference's labels on its own steps, so "
                f"{len(moved)} label change(s) moved (same labels, same order): " + "; ".join(parts)
                + ("; ..." if len(moved) > 5 else ""))
        return ch.bounds(steps), note

    def _algorithm_1(self, controller, rho_min: float, timings: dict, fixed=None, warm=None) -> _Rounds:
        """Solve, simulate the unicycle, tighten by the violation; at most ``max_rounds`` rounds.

        ``fixed``: :meth:`preview`'s binaries to fix (each round solves LPs instead of the MILP).
        ``warm``: the previous solution's binaries, the MILP's start where they fit (then, without
        ``MilpSettings.lp_bound``, the LP relaxation is not solved); a later round starts from the
        round before."""
        s, gm = self.settings, self.grid_map
        extra = 0.0
        warnings: list[str] = []
        rounds = 0
        goals = self.goals
        while True:
            rounds += 1
            margin = rho_min + s.tolerance_m + extra
            shr = cands = chain = note = None
            labels = self.labels
            if s.safety:
                t0 = time.perf_counter()
                shr, cands, chain, goals, labels, note = self._corridor(margin, rho_min)
                timings["boxes_s"] += time.perf_counter() - t0
            ctx = _Context(gm, controller, s, shr, cands, chain, margin, rho_min, timings,
                           labels=labels, loop_start=self.loop_start, reuse=self._problems, timing=self.timing,
                           fixed=fixed, raw=self._free.bounds if s.safety and self._free is not None else None, warm=warm)
            if note is not None:
                ctx.notes.append(note)
            if s.safety and self.H > s.max_horizon_steps:
                if fixed is not None:
                    raise _NoPreview("a windowed long horizon")
                X, U, parts, lp_bound = _track_windows(ctx, self.ref, self.start, goals)
            else:
                X, U, part, lp_bound = _solve_window(ctx, self.ref, self.start, (0.0, 0.0), goals, True, 0)
                parts = [part]
            uni, uni_d = None, math.nan
            if s.simulate:
                t0 = time.perf_counter()
                uni = simulate_inputs(X, U, controller, self.simulator)
                if uni is not None:
                    uni_d = _min_wall_distance(gm, np.stack([uni.x, uni.y], axis=1), getattr(uni, "sample_index", None))
                timings["simulate_s"] += time.perf_counter() - t0
            if not s.safety or uni is None or uni_d >= rho_min or rounds >= s.max_rounds:
                if s.safety and uni is not None and uni_d < rho_min:
                    warnings.append(
                        f"after {rounds} rounds the simulated unicycle still comes {uni_d:.3f} m from a wall "
                        f"(rho_min = {rho_min:g} m)"
                    )
                break
            extra += (rho_min - uni_d) + s.tolerance_m  # Algorithm 1: tighten by the violation
            if fixed is None and _previewable(s, _Rounds(X, U, parts, lp_bound, ctx, goals, uni, uni_d, rounds, [])):
                zg = parts[0].built.zg
                warm = (parts[0].box_of_segment.copy(), None if zg is None else np.round(np.asarray(zg.value, float)))
        warnings += [n for n in ctx.notes if n not in warnings]
        return _Rounds(X, U, parts, lp_bound, ctx, goals, uni, uni_d, rounds, warnings)

    # ---- the LP bound -----------------------------------------------------------------------
    def _lp_bound(self, r: _Rounds, timings: dict) -> float | None:
        """The LP bound of the last round: of the whole horizon (windows), or the LP's own optimum."""
        s, gm = self.settings, self.grid_map
        if not s.lp_bound:
            return r.lp_bound
        if len(r.parts) > 1:
            # windows: the bound of the whole horizon comes from its own LP relaxation (an LP scales)
            t0 = time.perf_counter()
            win = _Window(self.ref, self.start, list(r.goals), labels=r.ctx.labels, timing=self.timing,
                          loop=None if self.loop_start is None else (self.loop_start, None),
                          shr=r.ctx.shr, cands=r.ctx.cands)
            built = _build(win, r.ctx.controller, s, "track", gm.width, gm.height)
            comp = built.compiled = _Compiled(built)
            st, _ = comp.solve(_highs_options(built, s), relax=True)
            timings["lp_bound_s"] = time.perf_counter() - t0
            return float(built.problem.value) if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) else None
        if r.lp_bound is None:
            # no binaries: the problem solved is an LP, its optimum is its own bound
            return float(r.parts[0].built.problem.value)
        return r.lp_bound

    # ---- the result -------------------------------------------------------------------------
    def _result(self, r: _Rounds, controller, rho_min: float, lp_bound, timings: dict, t_all: float,
                preview: bool = False) -> TrackingResult:
        s, gm, ref, H = self.settings, self.grid_map, self.ref, self.H
        X, U, parts = r.X, r.U, r.parts
        pos = X[:, :2]
        q1, q2 = float(controller.q1), float(controller.q2)
        sum_u1 = float(np.abs(U).sum())
        err = float(np.abs(pos - ref).sum())
        rho = phi_robustness(gm, pos, r.goals, rho_min, unicycle_safety=r.uni_d)
        if s.safety:
            shr = r.ctx.shr
            assert shr is not None  # a safe track has its boxes
            box_of_segment = np.concatenate([p.box_of_segment for p in parts])
            used = np.unique(np.concatenate([p.built.pair_box for p in parts]))
            remap = np.full(len(shr), -1)
            remap[used] = np.arange(len(used))
            boxes = tuple(Box(*b) for b in shr[used])
            box_of_segment = np.where(box_of_segment >= 0, remap[np.maximum(box_of_segment, 0)], -1)
        else:
            boxes, box_of_segment = (), np.full(H, -1)
        size = [p.built.problem.size_metrics for p in parts]
        sizes = TrackingSizes(
            variables=max(int(m.num_scalar_variables) for m in size),
            binaries=max(int(p.built.num_binaries) for p in parts),
            constraints=max(int(m.num_scalar_eq_constr + m.num_scalar_leq_constr) for m in size),
            horizon=H,
            boxes=len(boxes),
            pairs=sum(int(len(p.built.pair_seg)) for p in parts),
            windows=len(parts),
        )
        built = parts[-1].built
        below = s.safety and r.uni is not None and r.uni_d < rho_min
        status = ("preview: " if preview else "") + built.problem.status + (" (rho below rho_min)" if below else "")
        timings["milp_s"] = time.perf_counter() - t_all
        dt = float(controller.dt)
        return TrackingResult(
            t=np.arange(H + 1) * dt,
            x=X[:, 0].copy(),
            y=X[:, 1].copy(),
            vx=X[:, 2].copy(),
            vy=X[:, 3].copy(),
            ax=U[:, 0].copy(),
            ay=U[:, 1].copy(),
            reference=ref.copy(),
            J=q1 * sum_u1 + q2 * err,
            sum_u1=sum_u1,
            tracking_error=err,
            max_tracking_error=float(np.linalg.norm(pos - ref, axis=1).max()),
            rho=rho,
            sizes=sizes,
            status=status,
            iterations=r.rounds,
            timings=TrackingTimings(**timings),
            unicycle=r.uni,
            boxes=boxes,
            box_of_segment=box_of_segment,
            margin_m=r.ctx.margin,
            lp_bound=lp_bound,
            mip_bound=_mip_bound(built) if len(parts) == 1 and not preview else None,
            warnings=tuple(r.warnings),
            preview=preview,
        )


def _previewable(settings: MilpSettings, r: _Rounds) -> bool:
    """Whether the rounds' solution has a box per segment that :meth:`Tracker.preview` can fix."""
    return bool(settings.safety and len(r.parts) == 1 and r.ctx.shr is not None)


def track(
    grid_map: GridMap,
    reference,
    *,
    goals: Iterable = (),
    start=None,
    controller,
    settings: MilpSettings | None = None,
    regions=None,
    loop_start: int | None = None,
    reference_labels=None,
    simulator: Callable | None = None,
    timing=None,
) -> TrackingResult:
    """Track a reference path with the safe MILP and Algorithm 1's loop.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) map; distances to its walls define ρ.
    reference : array_like, shape (N, 2)
        Reference waypoints ``τ_k`` in metres, one per time step (``N >= 1``; a single waypoint
        is a task already done at the start: the vehicle stays at rest).
    goals : iterable of Goal
        Goal region visits (:class:`~tlnav_lib.tracking.labels.Goal`, or plain ``(name, Box, step)``
        triples) in the plan's order with the path index where each visit begins. The
        sample where the reference is deepest in the visit is held ``goal_margin_m`` deep (less
        where the safe part of the region is smaller, and relaxed to the solver tolerance with a
        warning when that is infeasible); if the last goal holds the end of the reference it must
        hold the end of the trajectory.
    start : (float, float), optional
        Start position (m); default the first waypoint. The vehicle starts at rest.
    controller : ControllerSettings
        ``dt`` (s), ``u_max`` (m/s²), ``v_max`` (m/s), ``rho_min`` (m), ``q1``, ``q2``.
    settings : MilpSettings, optional
    regions : mapping of str to Box, optional
        The scenario's named regions: the motion is made *label-preserving* (see
        :mod:`tlnav_lib.tracking.labels`): samples, segments and ZOH arcs pass through the same sequence of
        region labels as the reference, with repeats allowed, so the trajectory satisfies every
        ``X``-free spec the reference satisfies.
    reference_labels : bool array_like, shape (N, len(regions)), optional
        The label of each waypoint (default: the closed region boxes holding it). A re-timed
        reference gives its in-between waypoints the label of the nearer grid cell, so a waypoint
        on a region's edge is not read as being in both regions.
    loop_start : int, optional
        The reference is a lasso whose cycle starts at waypoint ``loop_start`` (``reference[loop_start]
        == reference[-1]``): the vehicle rests there and comes back to the same point at rest, so the
        motion of the cycle can be repeated forever.
    timing : object, optional
        Extra constraints of a timed spec (:class:`tlnav_lib.logic.timed.TimedConstraints`): its
        ``constraints(x, offset, relax)`` is added to every MILP built. Timed specs need the whole
        horizon in one MILP (``settings.max_horizon_steps >= len(reference) - 1``).
    simulator : callable, optional
        ``simulator(a_x, a_y, dt, x0, y0) -> UnicycleTrajectory`` used by Algorithm 1's loop
        (default :func:`tlnav_lib.vehicle.dynamics.simulate_unicycle`).

    Returns
    -------
    TrackingResult

    Raises
    ------
    InfeasibleError
        No safe trajectory: the message names the place (narrow passage, start, goal, a region edge
        too close to a wall, or the step where the dynamics cannot follow the corridor).
    SolverError
        HiGHS stopped (time limit) without a solution, or failed.
    """
    return Tracker(grid_map, reference, goals=goals, start=start, settings=settings, regions=regions,
                   loop_start=loop_start, reference_labels=reference_labels, simulator=simulator,
                   timing=timing).track(controller)


def _goal_margins(goals, ref, shr, cands, labels, settings) -> list:
    """Each goal visit's depth (m): ``goal_margin_m``, or less where the safe part of the region is smaller.

    The visit's sample (the step where the reference is deepest in the region) must lie in a
    candidate box of an adjacent segment and in the label bounds of its step; the deepest point of
    the goal box over those is the most that can be asked.
    """
    tol = settings.tolerance_m
    H = len(ref) - 1
    out = []
    ends = _ends_in(goals, ref)
    for n, g in enumerate(goals):
        c = H if (ends and n == len(goals) - 1) else min(_visit_step(g, ref), H)
        segs = sorted({min(max(c - 1, 0), H - 1), min(c, H - 1)})
        cand = np.unique(np.concatenate([cands[k] for k in segs]))
        X = shr[cand].copy()
        if labels is not None:
            lab = labels.sample[c]
            X[:, [0, 2]] = np.maximum(X[:, [0, 2]], lab[[0, 2]])
            X[:, [1, 3]] = np.minimum(X[:, [1, 3]], lab[[1, 3]])
        b = g.box
        best = -math.inf
        for x0, x1, y0, y1 in X:
            if x0 > x1 or y0 > y1:
                continue
            x = min(max(0.5 * (b.x_min + b.x_max), x0), x1)
            y = min(max(0.5 * (b.y_min + b.y_max), y0), y1)
            best = max(best, min(x - b.x_min, b.x_max - x, y - b.y_min, b.y_max - y))
        out.append(_Goal(g.name, g.box, g.index, max(tol, min(settings.goal_margin_m, best - tol))))
    return out


def _at_rest(grid_map, ref, start, goals, controller, rho_min, t_all) -> TrackingResult:
    """The trajectory of a task already done at the start: one sample, at rest (no solve)."""
    pos = np.asarray(start, float).reshape(1, 2)
    d = float(grid_map.signed_distance(pos)[0])
    if d < rho_min:
        raise InfeasibleError(
            f"the start {_fmt(pos[0])} is {d:.2f} m from the nearest wall of the map, less than rho_min = "
            f"{rho_min:g} m: the task holds at the start, but staying there is not safe"
        )
    z = np.zeros(1)
    e = np.zeros((0,))
    return TrackingResult(
        t=z.copy(), x=pos[:, 0].copy(), y=pos[:, 1].copy(), vx=z.copy(), vy=z.copy(), ax=e, ay=e.copy(),
        reference=np.asarray(ref, float).copy(), J=0.0, sum_u1=0.0,
        tracking_error=float(np.abs(pos - ref).sum()), max_tracking_error=float(np.linalg.norm(pos - ref, axis=1).max()),
        rho=phi_robustness(grid_map, pos, goals, rho_min, unicycle_safety=d),
        sizes=TrackingSizes(variables=0, binaries=0, constraints=0, horizon=0, boxes=0, pairs=0, windows=0),
        status="at rest (the task holds at the start)", iterations=0,
        timings=TrackingTimings(milp_s=time.perf_counter() - t_all),
        warnings=("the spec already holds at the start: the vehicle stays at rest",),
    )


def _mip_bound(built: _Built) -> float | None:
    if not built.num_binaries:
        return None
    if built.proven_bound is not None:  # our own proof: the LP relaxation, or our branch and bound
        return built.proven_bound
    info = built.problem.solver_stats.extra_stats if built.problem.solver_stats is not None else None
    b = getattr(info, "mip_dual_bound", None)
    return float(b) if b is not None and math.isfinite(b) else None


def ctrl_attr(controller, name):
    """Attribute ``name`` of the controller settings, or a ConfigError naming the missing setting.

    Parameters
    ----------
    controller : ControllerSettings
        The controller settings (:class:`~tlnav_lib.world.scenario.ControllerSettings`, or any object
        with attributes ``dt``, ``u_max``, ``v_max``, ``rho_min``, ``q1``, ``q2``).
    name : str
        The attribute to read; a missing one raises :class:`~tlnav_lib.errors.ConfigError`.
    """
    try:
        return getattr(controller, name)
    except AttributeError:
        raise ConfigError(f"controller settings have no '{name}' (need dt, u_max, v_max, rho_min, q1, q2)") from None


def _min_wall_distance(grid_map: GridMap, pts: np.ndarray, anchors=None) -> float:
    """``min(grid_map.signed_distance(pts))``, exactly, evaluating few of the points.

    The signed distance is 1-Lipschitz: with the exact distance ``d_a`` at the anchor points
    (indices ``anchors``, e.g. the unicycle's samples among its fine grid), every point ``p`` has
    ``d(p) >= d_a - |p - a|`` for its nearest anchors before and after it, so only the points
    whose bound is below the anchors' minimum can lower it and need evaluating.
    """
    pts = np.asarray(pts, float)
    n = len(pts)
    if anchors is None or len(anchors) < 2 or n <= 2 * len(anchors):
        return float(np.min(grid_map.signed_distance(pts)))
    a = np.asarray(anchors, int)
    if a[0] != 0 or a[-1] != n - 1 or (np.diff(a) <= 0).any():
        return float(np.min(grid_map.signed_distance(pts)))
    da = grid_map.signed_distance(pts[a])
    best = float(da.min())
    seg = np.searchsorted(a, np.arange(n), side="right") - 1  # anchor at or before each point
    seg = np.minimum(seg, len(a) - 2)
    lo_a, hi_a = a[seg], a[seg + 1]
    bound = np.maximum(da[seg] - np.linalg.norm(pts - pts[lo_a], axis=1),
                       da[seg + 1] - np.linalg.norm(pts - pts[hi_a], axis=1))
    rest = np.flatnonzero(bound < best)
    if len(rest):
        best = min(best, float(np.min(grid_map.signed_distance(pts[rest]))))
    return best


def _diagnose(win: _Window, ctrl, settings: MilpSettings, grid_map: GridMap, rho_min: float) -> str:
    """Name the constraint the dynamics cannot meet, from an elastic re-solve of window ``win``."""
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


# The names stl_milp.py imported from here before highs_session and simulate_inputs became public
# (kept until it imports them from tracking.highs and vehicle.dynamics).
_highs_session = highs_session
_simulate = simulate_inputs
