"""The tracking MILP of the paper (its Section 3.2 and Algorithm 1), with the safety the authors left out.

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

Modules
-------
This module is the entry point, :func:`track`, and re-exports the public names of the modules the
MILP is written in: :mod:`~tlnav_lib.tracking.settings` (:class:`MilpSettings`,
:data:`~tlnav_lib.tracking.settings.HIGHS_DEFAULTS`, :data:`~tlnav_lib.tracking.settings.MODES`), :mod:`~tlnav_lib.tracking.results` (:class:`TrackingResult`,
:class:`TrackingSizes`, :class:`TrackingTimings`) and :mod:`~tlnav_lib.tracking.tracker`
(:class:`Tracker`, Algorithm 1's loop). Behind them, private to the stage:
:mod:`~tlnav_lib.tracking.geometry` (the box chain, candidate boxes, moved label changes),
:mod:`~tlnav_lib.tracking.rows` (the row builder), :mod:`~tlnav_lib.tracking.solve` (compile, HiGHS,
branch and bound, warm starts, the previews' fixed binaries, the diagnosis of an infeasible MILP)
and :mod:`~tlnav_lib.tracking.windows` (one MILP, or receding windows for long horizons).
"""

from __future__ import annotations

from typing import Callable, Iterable

from ..world.maps import GridMap
from ..world.scenario import ControllerSettings
from .results import TrackingResult, TrackingSizes, TrackingTimings
from .settings import HIGHS_DEFAULTS, MODES, MilpSettings
from .tracker import Tracker

__all__ = ["HIGHS_DEFAULTS", "MODES", "MilpSettings", "TrackingResult", "TrackingSizes", "TrackingTimings", "Tracker",
           "track"]


def track(
    grid_map: GridMap,
    reference,
    *,
    goals: Iterable = (),
    start=None,
    controller: ControllerSettings,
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
        ``dt`` (s), ``u_max`` (m/s²), ``v_max`` (m/s), ``rho_min`` (m), ``q1``, ``q2``. Another object
        with these attributes is converted once (:func:`~tlnav_lib.world.scenario.controller_settings`,
        which checks every value); anything else is a :class:`~tlnav_lib.errors.ConfigError`.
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
        Extra constraints of a timed spec (:class:`tlnav_lib.tracking.timed_rows.TimedConstraints`): its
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
