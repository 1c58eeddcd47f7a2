"""The tracking MILP of the paper (Sec. 3.2, Algorithm 1), with the safety the authors left out.

Given a reference path ``τ_0..τ_H`` (one waypoint per time step, from the LTL planner, A* or RRT*)
the vehicle's feedback-linearized model, the planar double integrator discretised with zero-order
hold at ``dt``, is driven along it by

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
:mod:`tlnav_lib.corridor` grows maximal obstacle-free boxes of cells of the *raw* map along the
reference path and shrinks them by ``rho_min`` (+ a small solver tolerance + the extra margin of
Algorithm 1's later rounds). For every segment ``k`` a few candidate boxes are kept: those whose
cells hold reference waypoints within ``window_steps`` of ``k``, nearest first
(``candidates_per_step`` of them). A binary per (segment, candidate) picks the box; big-M
constraints with tight per-box constants (the distance of the box to the hull of that step's
candidates) put three points in the chosen box:

* ``y_k`` and ``y_{k+1}`` — so the straight segment between the samples is inside the box (convex);
* the Bézier control point ``y_k + v_k dt/2`` (option ``continuous_safety``) — over one ZOH step the
  position is the quadratic Bézier curve with control points ``y_k, y_k + v_k dt/2, y_{k+1}``, which
  lies in their convex hull, so the *continuous-time* double-integrator motion is safe too.

Soundness: a point of a free box shrunk by ``r`` is at distance ``>= r`` from every wall (see
:mod:`tlnav_lib.corridor`); every sample, every segment and every ZOH arc is in such a box. A segment
with a single candidate needs no binary. Where boxes overlap, the vehicle may cut corners.

Algorithm 1's loop
------------------
After each solve the real unicycle is simulated (:func:`tlnav_lib.dynamics.simulate_unicycle`)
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
from typing import Any, Iterable, Sequence

import cvxpy as cp
from cvxpy import settings as cps
import numpy as np
import scipy.sparse as sp

from .corridor import FreeBoxes, free_boxes_along
from .dynamics import zoh_double_integrator
from .errors import InfeasibleError, SolverError, TlnavError
from .maps import Box, GridMap


@dataclass(frozen=True)
class MilpSettings:
    """Options of :func:`track`.

    Attributes
    ----------
    time_limit_s : float
        HiGHS time limit per solve, seconds.
    mip_gap : float
        Relative MIP gap at which HiGHS stops.
    threads : int
        HiGHS threads.
    max_rounds : int
        Rounds of Algorithm 1 (solve, simulate the unicycle, tighten).
    candidates_per_step : int
        Safe boxes offered to each segment (binaries per segment).
    window_steps : int
        A box is a candidate for segment ``k`` if it holds a waypoint ``τ_j`` with ``|j − k| <= window_steps``.
    switch_steps : int
        Segment ``k`` is offered the best box of every segment within this many steps (at most
        ``candidates_per_step`` of them); -1 offers each segment its own best boxes instead.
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
    formulation : {"hull", "bigm"}
        How "the segment is in one of its candidate boxes" is written: the disaggregated
        convex-hull form (tight LP relaxation, default) or big-M with tight per-box constants.
    lp_bound : bool
        Also solve the LP relaxation and report its optimal J (``TrackingResult.lp_bound``).
    simulate : bool
        Simulate the unicycle after each solve (needed for the loop of Algorithm 1).
    """

    time_limit_s: float = 30.0
    mip_gap: float = 1e-3
    threads: int = 1
    max_rounds: int = 3
    candidates_per_step: int = 2
    window_steps: int = 6
    goal_window_steps: int = 0
    switch_steps: int = 1
    safety: bool = True
    continuous_safety: bool = True
    tolerance_m: float = 1e-3
    formulation: str = "bigm"
    lp_bound: bool = False
    simulate: bool = True

    def __post_init__(self):
        for name in ("time_limit_s", "mip_gap", "tolerance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise TlnavError(f"MilpSettings.{name} must be a non-negative number, got {v!r}")
        for name in ("threads", "max_rounds", "candidates_per_step"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise TlnavError(f"MilpSettings.{name} must be a positive integer, got {v!r}")
        if self.formulation not in ("hull", "bigm"):
            raise TlnavError(f"MilpSettings.formulation must be 'hull' or 'bigm', got {self.formulation!r}")
        if not (isinstance(self.switch_steps, int) and self.switch_steps >= -1):
            raise TlnavError(f"MilpSettings.switch_steps must be an integer >= -1, got {self.switch_steps!r}")
        for name in ("window_steps", "goal_window_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise TlnavError(f"MilpSettings.{name} must be a non-negative integer, got {v!r}")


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
    rho : dict
        ``safety``: min distance (m) of the samples to the raw map's walls; ``margin``: safety − rho_min;
        ``goal``: min over goals of how deep (L∞, m) the trajectory gets into each goal in order
        (the last one at the final sample); ``unicycle_safety`` / ``unicycle_margin``: the same for
        the simulated unicycle (NaN when not simulated).
    sizes : dict
        ``variables``, ``binaries``, ``constraints`` (scalar rows), ``horizon``, ``boxes``, ``pairs``.
    status : str
        Solver status of the last round (``"optimal"``...), plus a note if ρ stayed below rho_min.
    iterations : int
        Rounds of Algorithm 1 performed.
    timings : dict
        Seconds: ``boxes_s``, ``compile_s``, ``solve_s`` (summed over rounds), ``simulate_s``,
        ``lp_bound_s``, ``milp_s`` (wall clock of the whole call).
    unicycle : object or None
        The :class:`~tlnav_lib.dynamics.UnicycleTrajectory` of the last round.
    boxes : tuple of Box
        Safe boxes (already shrunk) offered to the MILP in the last round.
    box_of_segment : ndarray, shape (H,) int
        Index into ``boxes`` of the box each segment uses (-1 when safety is off).
    margin_m : float
        How far the boxes were shrunk in the last round (rho_min + tolerance + extra).
    lp_bound : float or None
        Optimal J of the LP relaxation (when ``MilpSettings.lp_bound``).
    warnings : tuple of str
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
    rho: dict
    sizes: dict
    status: str
    iterations: int
    timings: dict
    unicycle: Any = None
    boxes: tuple = ()
    box_of_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    margin_m: float = 0.0
    lp_bound: float | None = None
    warnings: tuple = ()

    @property
    def positions(self) -> np.ndarray:
        """Sample positions ``(H+1, 2)`` in metres."""
        return np.stack([self.x, self.y], axis=1)


@dataclass(frozen=True)
class _Goal:
    name: str
    box: Box
    index: int


# ---------------------------------------------------------------------------------------------
# Candidate boxes
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Corridor:
    """Candidate safe boxes of every segment, shrunk by the round's margin."""

    boxes: np.ndarray  # (B, 4) shrunk bounds of the boxes that survive shrinking
    seg: np.ndarray  # (P,) segment of each (segment, box) pair
    box: np.ndarray  # (P,) box of each pair
    hull: np.ndarray  # (H, 4) hull of each segment's candidates


def _fmt(p) -> str:
    return f"({p[0]:.1f}, {p[1]:.1f})"


def _candidates(fb: FreeBoxes, ref: np.ndarray, margin: float, settings: MilpSettings) -> tuple:
    """Per-segment candidate boxes: returns (shrunk bounds (B,4), list of index arrays per segment)."""
    H = len(ref) - 1
    shr = fb.shrunk(margin)
    valid = (shr[:, 0] <= shr[:, 1]) & (shr[:, 2] <= shr[:, 3])
    raw = fb.bounds
    inside = (
        (ref[None, :, 0] >= raw[:, None, 0])
        & (ref[None, :, 0] <= raw[:, None, 1])
        & (ref[None, :, 1] >= raw[:, None, 2])
        & (ref[None, :, 1] <= raw[:, None, 3])
    )  # (B, N)
    n = len(ref)
    big = 10 * (n + 1)
    j = np.arange(n)
    last = np.maximum.accumulate(np.where(inside, j, -big), axis=1)
    nxt = np.minimum.accumulate(np.where(inside, j, big)[:, ::-1], axis=1)[:, ::-1]
    dpt = np.minimum(j - last, nxt - j)  # steps from waypoint j to the nearest waypoint in the box
    dseg = np.minimum(dpt[:, :-1], dpt[:, 1:]).astype(float)  # (B, H)
    dseg[~valid] = np.inf
    dseg[dseg > settings.window_steps] = np.inf
    # Nearest first; among equals, the box holding the most waypoints near k (long corridor
    # boxes that let the vehicle cut across), then the larger box.
    w = settings.window_steps
    held = (
        (ref[None, :, 0] >= shr[:, None, 0])
        & (ref[None, :, 0] <= shr[:, None, 1])
        & (ref[None, :, 1] >= shr[:, None, 2])
        & (ref[None, :, 1] <= shr[:, None, 3])
    ).astype(np.int64)
    cum = np.concatenate([np.zeros((len(shr), 1), np.int64), held.cumsum(axis=1)], axis=1)
    k = np.arange(H)
    cover = cum[:, np.minimum(k + w + 2, n)] - cum[:, np.maximum(k - w, 0)]  # (B, H)
    area = (shr[:, 1] - shr[:, 0]) * (shr[:, 3] - shr[:, 2])
    key = dseg - cover / (2.0 * w + 3.0) - 1e-6 * area[:, None] / (np.abs(area).max() + 1.0)
    C = min(settings.candidates_per_step, len(fb))
    order = np.argsort(key, axis=0, kind="stable")  # (B, H)
    # The best box of every segment forms a chain along the path; a segment is offered the best
    # boxes of the segments within `switch_steps` of it (so binaries appear only where the chain
    # changes box, i.e. at corners and doorways), topped up with its own next-best boxes.
    best = order[0]
    s_w = settings.switch_steps
    cands = []
    for k in range(H):
        near = best[max(0, k - s_w) : k + s_w + 1]
        near = near[np.isfinite(dseg[near, k])]
        mine = order[:C, k]
        mine = mine[np.isfinite(dseg[mine, k])]
        pool = np.unique(np.concatenate([near, mine[:1]])) if settings.switch_steps >= 0 else mine
        pool = pool[np.argsort(key[pool, k], kind="stable")][:C]
        if len(pool) == 0:
            pool = mine[:1]
        cands.append(pool)
    # Repair: where no offered box overlaps one offered to the previous segment (the chain jumped
    # past a short connector), add the best nearby boxes that do.
    for k in range(1, H):
        prev = shr[cands[k - 1]]
        if len(prev) == 0 or _overlap(shr[cands[k]], prev).any():
            continue
        near = order[:, k][np.isfinite(dseg[order[:, k], k])]
        link = near[_overlap(shr[near], prev).any(axis=1)][:C]
        cands[k] = np.unique(np.concatenate([cands[k], link]))
    return shr, valid, cands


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


def _check_geometry(grid_map, fb, shr, valid, cands, ref, start, goals, margin, rho_min, settings):
    """Raise InfeasibleError naming where the shrunk corridor breaks (ignores the dynamics)."""
    H = len(ref) - 1

    def narrow(k):
        # widest free box holding waypoint k, to say how narrow the passage is
        raw = fb.bounds
        held = _in_box(raw, ref[k])
        width = float(np.min([raw[held, 1] - raw[held, 0], raw[held, 3] - raw[held, 2]], axis=0).max()) if held.any() else 0.0
        if width < 2 * margin:
            why = f"the widest obstacle-free box there is {width:g} m across, less than 2 x {margin:.3g} m"
        else:
            why = f"no chain of overlapping safe boxes within {settings.window_steps} steps of it connects it to the start"
        return f"rho_min = {rho_min:g} m leaves no free corridor near {_fmt(ref[k])} (reference step {k} of {H}): {why}"

    d_start = float(grid_map.signed_distance(np.asarray(start, float)[None])[0])
    if d_start < margin:
        raise InfeasibleError(
            f"the start {_fmt(start)} is {d_start:.2f} m from the nearest wall of the map, "
            f"less than rho_min = {rho_min:g} m (+ tolerance): no safe trajectory can begin there"
        )
    reach = cands[0][_in_box(shr[cands[0]], start)] if H > 0 else np.zeros(0, int)
    if len(cands[0]) == 0:
        raise InfeasibleError(narrow(0))
    if len(reach) == 0:
        raise InfeasibleError(
            f"the start {_fmt(start)} is not inside any safe box around the first reference "
            f"waypoint {_fmt(ref[0])}: the reference path should begin at the start's cell"
        )
    reach_sets = [reach]
    for k in range(1, H):
        c = cands[k]
        if len(c) == 0:
            raise InfeasibleError(narrow(k))
        ok = _overlap(shr[c], shr[reach]).any(axis=1)
        reach = c[ok]
        if len(reach) == 0:
            raise InfeasibleError(narrow(k))
        reach_sets.append(reach)
    if goals:
        last = goals[-1]
        if not _box_meets(shr[reach_sets[-1]], last.box).any():
            raise InfeasibleError(
                f"goal '{last.name}' {_box_str(last.box)} has no point {rho_min:g} m (rho_min) away from the walls "
                f"inside the corridor at the end of the reference path {_fmt(ref[-1])}"
            )
    return reach_sets


def _box_str(b: Box) -> str:
    return f"[{b.x_min:g}, {b.x_max:g}] x [{b.y_min:g}, {b.y_max:g}]"


# ---------------------------------------------------------------------------------------------
# Problem construction
# ---------------------------------------------------------------------------------------------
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


def _build(ref, start, goals, ctrl, settings, shr, cands, relax=False, elastic=False, width=0.0, height=0.0):
    """Assemble the cvxpy problem (vectorised over the horizon)."""
    H = len(ref) - 1
    dt, u_max, v_max = float(ctrl.dt), float(ctrl.u_max), float(ctrl.v_max)
    A_d, B_d = zoh_double_integrator(dt)
    safety = settings.safety and shr is not None

    # position bounds of each sample: inside the hull of the candidates of both adjacent segments
    lo = np.full((H + 1, 2), -np.inf)
    hi = np.full((H + 1, 2), np.inf)
    if safety:
        seg_hull = np.array(
            [[shr[c, 0].min(), shr[c, 1].max(), shr[c, 2].min(), shr[c, 3].max()] for c in cands]
        )  # (H, 4)
        if not elastic:
            lo[:-1] = seg_hull[:, [0, 2]]
            hi[:-1] = seg_hull[:, [1, 3]]
            lo[1:] = np.maximum(lo[1:], seg_hull[:, [0, 2]])
            hi[1:] = np.minimum(hi[1:], seg_hull[:, [1, 3]])
    if elastic or not safety:
        lo[:] = np.maximum(lo, 0.0)
        hi[:, 0] = np.minimum(hi[:, 0], width)
        hi[:, 1] = np.minimum(hi[:, 1], height)
    # goals are shrunk by the tolerance so that the sample is strictly inside despite round-off
    tol = settings.tolerance_m
    goals = [_Goal(g.name, g.box.shrink(tol) or g.box, g.index) for g in goals]
    final = goals[-1] if goals else None
    if final is not None and not elastic:
        lo[H] = np.maximum(lo[H], [final.box.x_min, final.box.y_min])
        hi[H] = np.minimum(hi[H], [final.box.x_max, final.box.y_max])
    lo[0] = hi[0] = start
    lo = np.minimum(lo, hi)  # guard against round-off; emptiness was checked before

    xlb = np.concatenate([lo, np.full((H + 1, 2), -v_max)], axis=1)
    xub = np.concatenate([hi, np.full((H + 1, 2), v_max)], axis=1)
    xlb[0, 2:] = xub[0, 2:] = 0.0  # start at rest
    xlb[H, 2:] = xub[H, 2:] = 0.0  # end at rest
    x = cp.Variable((H + 1, 4), name="x", bounds=[xlb, xub])
    u = cp.Variable((H, 2), name="u", bounds=[np.full((H, 2), -u_max), np.full((H, 2), u_max)])
    pos = x[:, 0:2]
    cons = [x[1:] == x[:-1] @ A_d.T + u @ B_d.T]
    slack = goal_slack = None
    if elastic:
        slack = cp.Variable(H + 1, name="slack", nonneg=True)

    z = zg = None
    nbin = 0
    pair_seg = np.zeros(0, int)
    pair_box = np.zeros(0, int)
    choice_of_pair = np.zeros(0, int)
    if safety:
        pair_seg = np.concatenate([np.full(len(c), k) for k, c in enumerate(cands)])
        pair_box = np.concatenate(cands)
        P = len(pair_seg)
        counts = np.array([len(c) for c in cands])
        choice = counts[pair_seg] > 1
        choice_of_pair = np.full(P, -1)
        choice_of_pair[choice] = np.arange(int(choice.sum()))
        nz = int(choice.sum())
        nbin += nz
        bl = shr[pair_box][:, [0, 2]]  # (P, 2) box lower corner
        bh = shr[pair_box][:, [1, 3]]
        hl = seg_hull[pair_seg][:, [0, 2]]
        hh = seg_hull[pair_seg][:, [1, 3]]
        if elastic:
            hl = np.zeros_like(hl)
            hh = np.tile([width, height], (P, 1)).astype(float)
            hl -= v_max * dt
            hh += v_max * dt
        m_lo = np.where(choice[:, None], np.maximum(bl - hl, 0.0), 0.0)
        m_hi = np.where(choice[:, None], np.maximum(hh - bh, 0.0), 0.0)
        rows = np.arange(P)
        S0 = sp.csr_matrix((np.ones(P), (rows, pair_seg)), shape=(P, H + 1))
        S1 = sp.csr_matrix((np.ones(P), (rows, pair_seg + 1)), shape=(P, H + 1))
        pts = [S0 @ pos, S1 @ pos]
        if settings.continuous_safety:
            C = np.array([[1.0, 0.0], [0.0, 1.0], [dt / 2, 0.0], [0.0, dt / 2]])
            pts.append(S0 @ (x @ C))
            # the control point lies in its segment's hull: valid, and it bounds the big-M
            if not elastic:
                q = x[:-1] @ C
                cons += [q >= seg_hull[:, [0, 2]], q <= seg_hull[:, [1, 3]]]
        if nz:
            z = cp.Variable(nz, name="z", boolean=not relax, bounds=None if not relax else [0, 1])
            Zm = sp.csr_matrix((np.ones(nz), (np.flatnonzero(choice), np.arange(nz))), shape=(P, nz))
            off = cp.reshape(1 - Zm @ z, (P, 1), order="F")  # 1 − z (0 for forced pairs)
            G = sp.csr_matrix((np.ones(nz), (pair_seg[choice], np.arange(nz))), shape=(H, nz))
            seg_has_choice = counts > 1
            cons.append((G @ z)[np.flatnonzero(seg_has_choice)] == 1)
            if relax:
                cons += [z >= 0, z <= 1]
        else:
            off = np.zeros((P, 1))
        samples = [pair_seg, pair_seg + 1, pair_seg]
        if nz and settings.formulation == "hull" and not elastic:
            # Disaggregated (convex-hull) form: each point of a choice segment is the sum of one
            # copy per candidate box, copy b confined to z_b * box_b. Its LP relaxation is the
            # convex hull of the union of boxes, much tighter than big-M.
            ch = np.flatnonzero(choice)
            npt = len(pts)
            copies = cp.Variable((nz, 2 * npt), name="copies")
            zcol = cp.reshape(z, (nz, 1), order="F")
            lo_c = np.tile(bl[ch], (1, npt))
            hi_c = np.tile(bh[ch], (1, npt))
            cons += [copies >= cp.multiply(lo_c, zcol), copies <= cp.multiply(hi_c, zcol)]
            segs = np.flatnonzero(counts > 1)
            Ssum = sp.csr_matrix((np.ones(nz), (np.searchsorted(segs, pair_seg[ch]), np.arange(nz))), shape=(len(segs), nz))
            whole = [pos[segs], pos[segs + 1]]
            if settings.continuous_safety:
                whole.append(x[segs] @ C)
            for n_pt, w_pt in enumerate(whole):
                cons.append(Ssum @ copies[:, 2 * n_pt : 2 * n_pt + 2] == w_pt)
            forced = np.flatnonzero(~choice)
            if len(forced):
                Sf0 = sp.csr_matrix((np.ones(len(forced)), (np.arange(len(forced)), pair_seg[forced])), shape=(len(forced), H + 1))
                Sf1 = sp.csr_matrix((np.ones(len(forced)), (np.arange(len(forced)), pair_seg[forced] + 1)), shape=(len(forced), H + 1))
                fp = [Sf0 @ pos, Sf1 @ pos] + ([Sf0 @ (x @ C)] if settings.continuous_safety else [])
                for e in fp:
                    cons += [e >= bl[forced], e <= bh[forced]]
            pts = []
        for which, e in enumerate(pts):
            lo_rhs = bl - cp.multiply(m_lo, off) if nz else bl
            hi_rhs = bh + cp.multiply(m_hi, off) if nz else bh
            if elastic:
                sl = cp.reshape(slack[samples[which]], (P, 1), order="F")
                cons += [e >= lo_rhs - sl, e <= hi_rhs + sl]
            else:
                cons += [e >= lo_rhs, e <= hi_rhs]

    # intermediate goals: one binary per sample of the window, in the plan's order
    windows = []
    inter = goals[:-1] if goals else []
    if inter:
        w = settings.goal_window_steps
        rows_g, cols_k = [], []
        for g in inter:
            c = _visit_step(g, ref)
            ks = np.arange(max(1, c - w), min(H - 1, c + w) + 1)
            if len(ks) == 0:
                ks = np.array([min(max(c, 1), H)])
            windows.append(ks)
        ng = sum(len(ks) for ks in windows)
        nbin += ng
        zg = cp.Variable(ng, name="zg", boolean=not relax, bounds=None if not relax else [0, 1])
        gk = np.concatenate(windows)
        gid = np.concatenate([np.full(len(ks), n) for n, ks in enumerate(windows)])
        glo = np.array([[inter[n].box.x_min, inter[n].box.y_min] for n in gid])
        ghi = np.array([[inter[n].box.x_max, inter[n].box.y_max] for n in gid])
        plo = np.where(np.isfinite(lo[gk]), lo[gk], 0.0) if not elastic else np.zeros((ng, 2))
        phi = np.where(np.isfinite(hi[gk]), hi[gk], [width, height]) if not elastic else np.tile([width, height], (ng, 1))
        mg_lo = np.maximum(glo - plo, 0.0)
        mg_hi = np.maximum(phi - ghi, 0.0)
        Sg = sp.csr_matrix((np.ones(ng), (np.arange(ng), gk)), shape=(ng, H + 1))
        goff = cp.reshape(1 - zg, (ng, 1), order="F")
        eg = Sg @ pos
        if elastic:
            goal_slack = cp.Variable(len(inter), name="goal_slack", nonneg=True)
            Gs = sp.csr_matrix((np.ones(ng), (np.arange(ng), gid)), shape=(ng, len(inter)))
            gsl = cp.reshape(Gs @ goal_slack, (ng, 1), order="F")
            cons += [eg >= glo - cp.multiply(mg_lo, goff) - gsl, eg <= ghi + cp.multiply(mg_hi, goff) + gsl]
        else:
            cons += [eg >= glo - cp.multiply(mg_lo, goff), eg <= ghi + cp.multiply(mg_hi, goff)]
        Gw = sp.csr_matrix((np.ones(ng), (gid, np.arange(ng))), shape=(len(inter), ng))
        cons.append(Gw @ zg == 1)
        if relax:
            cons += [zg >= 0, zg <= 1]
        if len(inter) > 1:
            Kw = sp.csr_matrix((gk.astype(float), (gid, np.arange(ng))), shape=(len(inter), ng))
            visit = Kw @ zg
            cons.append(visit[1:] >= visit[:-1] + 1)
    if elastic and final is not None:
        fs = cp.Variable(name="final_slack", nonneg=True)
        goal_slack = fs if goal_slack is None else cp.hstack([goal_slack, fs])
        cons += [
            pos[H] >= np.array([final.box.x_min, final.box.y_min]) - fs,
            pos[H] <= np.array([final.box.x_max, final.box.y_max]) + fs,
        ]

    if elastic:
        objective = cp.sum(slack) + (cp.sum(goal_slack) if goal_slack is not None else 0)
    else:
        objective = float(ctrl.q1) * cp.sum(cp.abs(u)) + float(ctrl.q2) * cp.sum(cp.abs(pos - ref))
    problem = cp.Problem(cp.Minimize(objective), cons)
    return _Built(problem, x, u, z, zg, pair_seg, pair_box, choice_of_pair, slack, goal_slack, nbin, windows)


def _solve(built: _Built, settings: MilpSettings) -> tuple[str, float, float]:
    """Solve with HiGHS; returns (status, compile seconds, solve seconds)."""
    opts = dict(time_limit=float(settings.time_limit_s), threads=int(settings.threads))
    if built.num_binaries:
        opts["mip_rel_gap"] = float(settings.mip_gap)
    try:
        built.problem.solve(solver=cp.HIGHS, **opts)
    except cp.error.SolverError as exc:
        raise SolverError(f"HiGHS failed on the tracking MILP: {exc}") from None
    compile_s = float(built.problem.compilation_time or 0.0)
    solve_s = float(built.problem.solver_stats.solve_time or 0.0)
    return built.problem.status, compile_s, solve_s


# ---------------------------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------------------------
def _normalize_goals(goals, H) -> list[_Goal]:
    out = []
    for n, g in enumerate(goals or ()):
        try:
            name, box, index = g
        except (TypeError, ValueError):
            raise TlnavError(f"goal #{n} must be a (name, Box, path index) triple, got {g!r}") from None
        if not isinstance(box, Box):
            box = getattr(box, "box", None)
            if not isinstance(box, Box):
                raise TlnavError(f"goal '{name}': expected a Box (or a Region with .box), got {g[1]!r}")
        index = int(index)
        if not 0 <= index <= H:
            raise TlnavError(f"goal '{name}': path index {index} is outside the reference path 0..{H}")
        out.append(_Goal(str(name), box, index))
    out.sort(key=lambda g: g.index)
    return out


def _visit_step(g: _Goal, ref: np.ndarray) -> int:
    """The step where the reference is deepest inside goal ``g`` during the visit starting at ``g.index``."""
    d = _goal_depth(g.box, ref[g.index :])
    stay = np.flatnonzero(d < 0)
    run = d[: stay[0]] if len(stay) else d
    if len(run) == 0:  # the plan's index is not inside the box: use it as given
        return g.index
    return g.index + int(np.argmax(run))


def _goal_depth(box: Box, p: np.ndarray) -> np.ndarray:
    """L∞ depth (m) of points (N,2) inside ``box`` (negative outside)."""
    return np.minimum.reduce([p[:, 0] - box.x_min, box.x_max - p[:, 0], p[:, 1] - box.y_min, box.y_max - p[:, 1]])


def goal_robustness(goals: Sequence, positions: np.ndarray) -> float:
    """How deep (L∞, m) a trajectory gets into each goal, visiting them in order; the last at the end.

    Each intermediate goal's best depth is taken over the samples after the previous goal was first
    entered; the last goal's depth is that of the final sample. Returns the minimum over goals
    (``+inf`` without goals); positive means every goal is reached in order.
    """
    gs = _normalize_goals(goals, len(positions) - 1)
    if not gs:
        return math.inf
    p = np.asarray(positions, float)
    start, worst = 0, math.inf
    for g in gs[:-1]:
        d = _goal_depth(g.box, p[start:])
        worst = min(worst, float(d.max()))
        entered = np.flatnonzero(d >= 0)
        start = start + (int(entered[0]) if len(entered) else int(np.argmax(d)))
    return min(worst, float(_goal_depth(gs[-1].box, p[-1:])[0]))


def track(
    grid_map: GridMap,
    reference,
    *,
    goals: Iterable = (),
    start=None,
    controller,
    settings: MilpSettings | None = None,
) -> TrackingResult:
    """Track a reference path with the safe MILP and Algorithm 1's loop.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) map; distances to its walls define ρ.
    reference : array_like, shape (N, 2)
        Reference waypoints ``τ_k`` in metres, one per time step (``N >= 2``).
    goals : iterable of (name, Box, index)
        Goal regions in the plan's order with the path index where the plan visits them; the last
        one must hold the end of the trajectory, the others are visited within
        ``goal_window_steps`` of their index, in order.
    start : (float, float), optional
        Start position (m); default the first waypoint. The vehicle starts at rest.
    controller : ControllerSettings
        ``dt`` (s), ``u_max`` (m/s²), ``v_max`` (m/s), ``rho_min`` (m), ``q1``, ``q2``.
    settings : MilpSettings, optional

    Returns
    -------
    TrackingResult

    Raises
    ------
    InfeasibleError
        No safe trajectory: the message names the place (narrow passage, start, goal or the step
        where the dynamics cannot follow the corridor).
    SolverError
        HiGHS stopped (time limit) without a solution, or failed.
    """
    t_all = time.perf_counter()
    settings = settings or MilpSettings()
    ref = np.asarray(reference, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != 2 or len(ref) < 2 or not np.isfinite(ref).all():
        raise TlnavError(f"reference must be a finite (N, 2) array with N >= 2 waypoints, got shape {ref.shape}")
    H = len(ref) - 1
    start = ref[0].copy() if start is None else np.asarray(start, dtype=float).reshape(2)
    gs = _normalize_goals(goals, H)
    rho_min = float(ctrl_attr(controller, "rho_min"))
    for name in ("dt", "u_max", "v_max"):
        v = float(ctrl_attr(controller, name))
        if not (math.isfinite(v) and v > 0):
            raise TlnavError(f"ControllerSettings.{name} must be positive, got {v!r}")

    timings = dict(boxes_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0, lp_bound_s=0.0)
    t0 = time.perf_counter()
    fb = free_boxes_along(grid_map, np.vstack([start[None], ref])) if settings.safety else None
    timings["boxes_s"] += time.perf_counter() - t0

    extra = 0.0
    warnings: list[str] = []
    rounds = 0
    lp_bound = None
    while True:
        rounds += 1
        margin = rho_min + settings.tolerance_m + extra
        shr = cands = None
        if settings.safety:
            t0 = time.perf_counter()
            shr, valid, cands = _candidates(fb, ref, margin, settings)
            _check_geometry(grid_map, fb, shr, valid, cands, ref, start, gs, margin, rho_min, settings)
            timings["boxes_s"] += time.perf_counter() - t0
        built = _build(ref, start, gs, controller, settings, shr, cands, width=grid_map.width, height=grid_map.height)
        status, c_s, s_s = _solve(built, settings)
        timings["compile_s"] += c_s
        timings["solve_s"] += s_s
        if status in (cp.INFEASIBLE, cps.INFEASIBLE_OR_UNBOUNDED):
            raise InfeasibleError(
                _diagnose(ref, start, gs, controller, settings, shr, cands, grid_map, margin, rho_min)
            )
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise SolverError(
                f"HiGHS stopped with status '{status}' without a usable solution of the tracking MILP "
                f"(horizon {H}, {built.num_binaries} binaries, time limit {settings.time_limit_s:g} s): "
                "raise MilpSettings.time_limit_s or lower candidates_per_step"
            )
        X = np.asarray(built.x.value)
        U = np.asarray(built.u.value)
        uni, uni_d = None, math.nan
        if settings.simulate:
            t0 = time.perf_counter()
            uni = _simulate(X, U, controller)
            if uni is not None:
                uni_d = float(np.min(grid_map.signed_distance(np.stack([uni.x, uni.y], axis=1))))
            timings["simulate_s"] += time.perf_counter() - t0
        if not settings.safety or uni is None or uni_d >= rho_min or rounds >= settings.max_rounds:
            if settings.safety and uni is not None and uni_d < rho_min:
                warnings.append(
                    f"after {rounds} rounds the simulated unicycle still comes {uni_d:.3f} m from a wall "
                    f"(rho_min = {rho_min:g} m)"
                )
            break
        extra += (rho_min - uni_d) + settings.tolerance_m  # Algorithm 1: tighten by the violation

    if settings.lp_bound:
        t0 = time.perf_counter()
        relaxed = _build(ref, start, gs, controller, settings, shr, cands, relax=True, width=grid_map.width, height=grid_map.height)
        st, _, _ = _solve(relaxed, settings)
        lp_bound = float(relaxed.problem.value) if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) else None
        timings["lp_bound_s"] = time.perf_counter() - t0

    # ---- metrics -----------------------------------------------------------------------------
    pos = X[:, :2]
    q1, q2 = float(controller.q1), float(controller.q2)
    sum_u1 = float(np.abs(U).sum())
    err = float(np.abs(pos - ref).sum())
    d = grid_map.signed_distance(pos)
    rho = dict(
        safety=float(d.min()),
        margin=float(d.min()) - rho_min,
        goal=goal_robustness([(g.name, g.box, g.index) for g in gs], pos) if gs else math.inf,
        unicycle_safety=uni_d,
        unicycle_margin=uni_d - rho_min,
    )
    size = built.problem.size_metrics
    if settings.safety:
        box_of_segment = np.full(H, -1)
        pb, ps = built.pair_box, built.pair_seg
        forced = built.choice_of_pair < 0
        box_of_segment[ps[forced]] = pb[forced]
        if built.z is not None:
            zv = np.asarray(built.z.value)
            chosen = (~forced) & (zv[np.maximum(built.choice_of_pair, 0)] > 0.5)
            box_of_segment[ps[chosen]] = pb[chosen]
        used = np.unique(built.pair_box)
        remap = np.full(len(shr), -1)
        remap[used] = np.arange(len(used))
        boxes = tuple(Box(*b) for b in shr[used])
        box_of_segment = np.where(box_of_segment >= 0, remap[np.maximum(box_of_segment, 0)], -1)
    else:
        boxes, box_of_segment = (), np.full(H, -1)
    sizes = dict(
        variables=int(size.num_scalar_variables),
        binaries=int(built.num_binaries),
        constraints=int(size.num_scalar_eq_constr + size.num_scalar_leq_constr),
        horizon=H,
        boxes=len(boxes),
        pairs=int(len(built.pair_seg)),
    )
    status = built.problem.status + ("" if not warnings else " (rho below rho_min)")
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
        iterations=rounds,
        timings=timings,
        unicycle=uni,
        boxes=boxes,
        box_of_segment=box_of_segment,
        margin_m=margin,
        lp_bound=lp_bound,
        warnings=tuple(warnings),
    )


def ctrl_attr(controller, name):
    try:
        return getattr(controller, name)
    except AttributeError:
        raise TlnavError(f"controller settings have no '{name}' (need dt, u_max, v_max, rho_min, q1, q2)") from None


def _simulate(X, U, controller):
    """Simulate the real unicycle under the MILP's accelerations, starting at rest at ``x_0``."""
    from .dynamics import simulate_unicycle

    # Solver round-off (|a| ~ 1e-9) at rest would make the vehicle spin in place: drop it.
    a = np.where(np.abs(U) < 1e-7, 0.0, U)
    return simulate_unicycle(a[:, 0], a[:, 1], float(controller.dt), float(X[0, 0]), float(X[0, 1]))


def _diagnose(ref, start, gs, ctrl, settings, shr, cands, grid_map, margin, rho_min) -> str:
    """Name the constraint the dynamics cannot meet, from an elastic re-solve."""
    H = len(ref) - 1
    limits = (
        f"|a| <= {float(ctrl.u_max):g} m/s², |v| <= {float(ctrl.v_max):g} m/s, dt = {float(ctrl.dt):g} s, "
        f"horizon {H} steps"
    )
    try:
        el = _build(ref, start, gs, ctrl, settings, shr, cands, elastic=True, width=grid_map.width, height=grid_map.height)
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
    return (
        f"the vehicle cannot stay rho_min = {rho_min:g} m from the walls near {_fmt(p)} "
        f"(reference step {k} of {H}, waypoint {_fmt(ref[k])}) with {limits}: it would leave the safe "
        f"corridor by {sv[k]:.2f} m there (the safe corridor there is too narrow, or turns too sharply, for rho_min and these limits)"
    )
