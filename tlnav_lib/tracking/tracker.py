"""The tracking problem of one reference path, re-solved cheaply when the controller changes
(:class:`Tracker`): Algorithm 1's loop (solve, simulate the unicycle, tighten), the preview, the
result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import cvxpy as cp
import numpy as np

from ..errors import ConfigError, InfeasibleError, SolveCancelledError
from ..logic.stl import phi_robustness
from ..vehicle.dynamics import simulate_inputs
from ..vehicle.trajectory import Trajectory
from ..world.maps import Box, GridMap
from ..world.scenario import ControllerSettings, controller_settings
from .corridor import FreeBoxes, free_boxes_along
from .geometry import (
    _candidates,
    _chain,
    _check_geometry,
    _fmt,
    _goal_margins,
    _label_shift,
    _min_wall_distance,
    _normalize_goals,
    _overlap,
    _passage,
    _shrunk_valid,
)
from .labels import LabelBounds, LabelChanges, label_bounds, label_changes, labels_of
from .results import TrackingResult, TrackingSizes, TrackingTimings
from .rows import _build, _Window
from .settings import MilpSettings
from .solve import _Compiled, _Context, _highs_options, _mip_bound, _NoPreview
from .windows import _KEEP_COMPILED, _solve_window, _track_windows

__all__ = ["Tracker"]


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

    def track(self, controller: ControllerSettings) -> TrackingResult:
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
        controller = _controller_settings(controller)  # checked once, here at the public entry
        limits = [float(controller.dt), float(controller.u_max), float(controller.v_max)]
        if self.H == 0:
            return _at_rest(self.grid_map, self.ref, self.start, self.goals, controller, t_all)
        if tuple(limits) != self._limits:  # the dynamics changed: nothing compiled can be re-used
            self._problems, self._limits = {}, tuple(limits)
        timings = dict(boxes_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0, lp_relaxation_s=0.0, lp_bound_s=0.0)
        t0 = time.perf_counter()
        if self.settings.safety and self._free is None:
            self._free = free_boxes_along(self.grid_map, np.vstack([self.start[None], self.ref]))
        timings["boxes_s"] += time.perf_counter() - t0
        warm, self._assignment = self._assignment, None
        try:
            r = self._algorithm_1(controller, timings, warm=warm)
        except SolveCancelledError:  # a cancelled track is no answer: the last solution's boxes still hold
            self._assignment = warm
            raise
        if _previewable(self.settings, r):
            zg = r.parts[0].built.zg
            self._assignment = (r.parts[0].box_of_segment.copy(),
                                None if zg is None else np.round(np.asarray(zg.value, float)))
        lp_bound = self._lp_bound(r, timings)
        return self._result(r, controller, lp_bound, timings, t_all)

    @property
    def has_solution(self) -> bool:
        """Whether the last :meth:`track` solved (so :meth:`preview` has its boxes to fix)."""
        return self._assignment is not None

    def preview(self, controller: ControllerSettings) -> TrackingResult | None:
        """A quick safe trajectory for ``controller``: the last :meth:`track`'s boxes, re-optimised.

        The binaries of the MILP are fixed to the box assignment of the last solution of
        :meth:`track` and the rest is solved as an LP (the same compiled problem, so the same
        constraints: every sample, segment and ZOH arc at least ``rho_min`` from the walls, the
        label-preserving bounds, the goals), then Algorithm 1's unicycle check runs as usual. The
        LP relaxation of the same MILP gives ``lp_bound``: the result's J is certified within
        ``TrackingResult.lp_gap`` of the optimum, but not within ``MilpSettings.mip_gap`` (call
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
        controller = _controller_settings(controller)
        limits = (float(controller.dt), float(controller.u_max), float(controller.v_max))
        if self._assignment is None or self.H == 0 or limits != self._limits:
            return None
        timings = dict(boxes_s=0.0, compile_s=0.0, solve_s=0.0, simulate_s=0.0, lp_relaxation_s=0.0, lp_bound_s=0.0)
        try:
            r = self._algorithm_1(controller, timings, fixed=self._assignment)
        except (_NoPreview, InfeasibleError):
            return None
        return self._result(r, controller, r.lp_bound, timings, t_all, preview=True)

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

    def _algorithm_1(self, controller: ControllerSettings, timings: dict, fixed=None, warm=None) -> _Rounds:
        """Solve, simulate the unicycle, tighten by the violation; at most ``max_rounds`` rounds.

        ``fixed``: :meth:`preview`'s binaries to fix (each round solves LPs instead of the MILP).
        ``warm``: the previous solution's binaries, the MILP's start where they fit (then, without
        ``MilpSettings.lp_bound``, the LP relaxation is not solved); a later round starts from the
        round before."""
        s, gm = self.settings, self.grid_map
        rho_min = float(controller.rho_min)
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
            ctx = _Context(gm, controller, s, shr, cands, chain, margin, timings,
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
    def _result(self, r: _Rounds, controller: ControllerSettings, lp_bound, timings: dict, t_all: float,
                preview: bool = False) -> TrackingResult:
        s, gm, ref, H = self.settings, self.grid_map, self.ref, self.H
        rho_min = float(controller.rho_min)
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
            trajectory=Trajectory(t=np.arange(H + 1) * dt, x=X[:, 0].copy(), y=X[:, 1].copy(), vx=X[:, 2].copy(),
                                  vy=X[:, 3].copy(), ax=U[:, 0].copy(), ay=U[:, 1].copy()),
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


def _controller_settings(controller) -> ControllerSettings:
    """``controller`` as :class:`~tlnav_lib.world.scenario.ControllerSettings`, converted and checked once
    (:func:`~tlnav_lib.world.scenario.controller_settings`), at the public entries :meth:`Tracker.track`
    and :meth:`Tracker.preview`; a ConfigError names the type of anything else."""
    try:
        return controller_settings(controller)
    except ConfigError as exc:
        raise ConfigError(f"the controller must be a ControllerSettings (or have its attributes), "
                          f"got {type(controller).__name__}: {exc}") from None


def _at_rest(grid_map, ref, start, goals, controller: ControllerSettings, t_all) -> TrackingResult:
    """The trajectory of a task already done at the start: one sample, at rest (no solve)."""
    rho_min = float(controller.rho_min)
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
        trajectory=Trajectory(t=z.copy(), x=pos[:, 0].copy(), y=pos[:, 1].copy(), vx=z.copy(), vy=z.copy(), ax=e,
                              ay=e.copy()),
        reference=np.asarray(ref, float).copy(), J=0.0, sum_u1=0.0,
        tracking_error=float(np.abs(pos - ref).sum()), max_tracking_error=float(np.linalg.norm(pos - ref, axis=1).max()),
        rho=phi_robustness(grid_map, pos, goals, rho_min, unicycle_safety=d),
        sizes=TrackingSizes(variables=0, binaries=0, constraints=0, horizon=0, boxes=0, pairs=0, windows=0),
        status="at rest (the task holds at the start)", iterations=0,
        timings=TrackingTimings(milp_s=time.perf_counter() - t_all),
        warnings=("the spec already holds at the start: the vehicle stays at rest",),
    )
