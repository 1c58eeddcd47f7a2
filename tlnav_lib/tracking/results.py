"""What the tracking MILP returns: :class:`TrackingResult` with its :class:`TrackingSizes` and
:class:`TrackingTimings`; the trajectory itself is a :class:`~tlnav_lib.vehicle.trajectory.Trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..logic.stl import Robustness
from ..vehicle.trajectory import CarriesTrajectory, Trajectory

__all__ = ["TrackingResult", "TrackingSizes", "TrackingTimings"]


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
    """Where the time of one :func:`~tlnav_lib.tracking.milp.track` went (:attr:`TrackingResult.timings`), seconds.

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
class TrackingResult(CarriesTrajectory):
    """The tracked trajectory and how it was found.

    Attributes
    ----------
    trajectory : Trajectory
        The samples of the double integrator (:class:`~tlnav_lib.vehicle.trajectory.Trajectory`):
        times ``k * dt`` (s), positions (m), velocities (m/s), and the accelerations (m/s²) held
        over ``[t_k, t_{k+1})``. The read-only properties ``t, x, y, vx, vy, ax, ay`` and
        ``positions`` are its arrays.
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
        Solver status of the last round (``"optimal"``...), or ``"time limit (gap 12.3 %)"`` where
        HiGHS stopped at its time limit in some window (the largest gap; the solution kept is then
        safe, not proven optimal), plus a note if ρ stayed below rho_min.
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
        True for a :meth:`~tlnav_lib.tracking.tracker.Tracker.preview`: the binaries were fixed to the previous solution's boxes,
        so the trajectory is a feasible point of the same MILP (same safety certificate) but not
        proven within ``mip_gap`` of the optimum; :attr:`lp_gap` bounds how far it is.
    """

    trajectory: Trajectory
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
    def lp_gap(self) -> float | None:
        """``(J − lp_bound) / J``: J is certified within this fraction of the optimum (None without a bound)."""
        if self.lp_bound is None or not math.isfinite(self.lp_bound):
            return None
        return max(0.0, (self.J - self.lp_bound) / max(abs(self.J), 1e-9))
