"""The row builder of the tracking MILP: one cvxpy problem per window (:class:`_Builder`).

A :class:`_Window` says what one MILP covers; ``_build`` turns it into a :class:`_Built`
(the problem, its variables and the (segment, box) pairs of its binaries). Private to
:mod:`tlnav_lib.tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..vehicle.dynamics import zoh_double_integrator
from ..world.scenario import ControllerSettings
from .geometry import _ends_in, _Goal, _visit_step
from .settings import MODES, MilpSettings

__all__: list[str] = []  # private helpers of the tracking MILP (tlnav_lib.tracking.milp)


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
    (:class:`tlnav_lib.tracking.timed_rows.TimedConstraints`, see :meth:`_Builder.add_timed_spec`).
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
    time_limit_gap: float | None = None  # the last solve stopped at HiGHS's time limit: its relative gap (nan: unknown); None: it did not


class _Builder:
    """Assembles the cvxpy problem of one window (vectorised over the horizon).

    :meth:`build` first collects the box bounds of every sample (safe-box hull, map extent, goals,
    labels, the lasso's loop point), then adds the constraint families one method each: dynamics
    and bounds, label-preserving control points, safe boxes (big-M or convex hull), goal visits,
    and the objective. A new constraint family is one more ``add_...`` method called in
    :meth:`build`.
    """

    def __init__(self, win: _Window, ctrl: ControllerSettings, settings: MilpSettings, mode: str = "track",
                 width: float = 0.0, height: float = 0.0, margin: float | None = None):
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
        self.z: cp.Variable | None = None
        self.zg: cp.Variable | None = None
        self.slack: cp.Variable | None = None
        self.goal_slack: Any = None  # a Variable, or the elastic mode's stack of slacks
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
                  or g.box.shrink(tol) or g.box, g.index, mid_hold=g.mid_hold)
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
            assert h is not None  # a safe build has its hulls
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
        control = lab.control
        if self.win.offset == 0 and not np.any(self.win.v0):
            control = lab.control_from(self.win.start)  # step 0's control point is the start, given exactly
        for dim, (clo, chi) in enumerate(((0, 1), (2, 3))):
            for col, sense in ((clo, 1.0), (chi, -1.0)):
                bound = control[:, col]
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
        cvxpy's compilation costs about 1.5 ms per constraint, whatever its size."""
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


def _build(win: _Window, ctrl: ControllerSettings, settings: MilpSettings, mode: str = "track", width: float = 0.0,
           height: float = 0.0, margin: float | None = None) -> _Built:
    """The cvxpy problem of window ``win`` in ``mode`` (see :data:`MODES` and :class:`_Builder`); with
    ``margin`` (the boxes' shrink, m) its box data move with a Parameter (:meth:`_Builder.numbers`)."""
    return _Builder(win, ctrl, settings, mode, width, height, margin).build()


def _weights(built: _Built) -> tuple[float, float]:
    """The q1, q2 a problem with weight Parameters was last solved with."""
    assert built.q1 is not None and built.q2 is not None  # tracking problems have them
    return float(built.q1.value), float(built.q2.value)  # type: ignore[arg-type]  # scalar Parameters
