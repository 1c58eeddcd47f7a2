"""The timed spec's route and schedule: the reference of a timed spec (:mod:`tlnav_lib.logic.timed`).

The planning stage of a timed spec (steps 1 and 2 of :mod:`tlnav_lib.logic.timed`'s method):

1. **Route.** :func:`choose_route` plans the untimed abstraction (:attr:`TimedSpec.untimed
   <tlnav_lib.logic.timed.TimedSpec.untimed>`) on the grid and keeps the shortest route; where a
   deadline cannot be met along it, the few other visiting orders of the goals are planned too
   (``untimed & F(p1 & F(p2 & …))``) and the shortest route whose schedules meet every window is
   kept. Deadlines below the proven earliest arrival (:func:`earliest_arrival_bound`) are refused
   before any planning.
2. **Schedule.** :func:`schedule` turns the route into a time-indexed reference: a speed profile
   along the grid path (trapezoids between stops at a fraction of ``v_max``, see
   :data:`SPEED_FRACTIONS`, accelerating at ``ACCEL_FRACTION · u_max``) with holds at every
   region visit and at the end, and extra waiting where a window asks for it. Its labels are
   checked against the timed spec (:func:`~tlnav_lib.logic.timed.labels_satisfy`).

The tracking MILP then follows a :class:`Schedule` with the timed conjuncts as extra rows.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import TimingError, TlnavError
from ..logic.ltl import OBSTACLE
from ..logic.stl import Always, Eventually, Not, Predicate, Until
from ..logic.timed import TimedOperator, TimedSpec, labels_satisfy, witnesses
from .product import plan_reference
from .reference import Goal, ReferencePlan, deepest_in_visit, hold_steps, labels_of, rest_instead_of_cycle

__all__ = [
    "Schedule", "RouteChoice", "axis_time", "earliest_arrival_bound", "schedule", "choose_route", "SPEED_FRACTIONS",
    "ACCEL_FRACTION",
]

#: The reference's cruise speeds tried, as fractions of ``v_max`` (slowest first: the tracking
#: MILP follows slow references most easily; 0.5 is the untimed pipeline's speed).
SPEED_FRACTIONS = (0.5, 0.6, 0.7, 0.8, 0.9)
#: The reference's acceleration along the path, as a fraction of ``u_max``.
ACCEL_FRACTION = 0.75


# --------------------------------------------------------------------------------------------
# Earliest arrival
# --------------------------------------------------------------------------------------------
def axis_time(distance: float, u_max: float, v_max: float) -> float:
    """Least time (s) to move ``distance`` (m) along one axis from rest, ``|a| <= u_max``, ``|v| <= v_max``.

    Accelerate at ``u_max`` up to ``v_max``, then cruise (no need to stop: the arrival is a crossing).

    Parameters
    ----------
    distance : float
        Distance to cover (m); a negative one counts as 0.
    u_max : float
        Bound on the acceleration (m/s²), > 0.
    v_max : float
        Bound on the speed (m/s), > 0.
    """
    d = max(0.0, float(distance))
    ramp = v_max * v_max / (2.0 * u_max)
    if d <= ramp:
        return math.sqrt(2.0 * d / u_max)
    return v_max / u_max + (d - ramp) / v_max


def earliest_arrival_bound(start, box, controller, margin: float = 0.0) -> float:
    """A proven lower bound (s) on the time to bring a sample ``margin`` deep into ``box`` from ``start`` at rest.

    Per axis the displacement to the box shrunk by ``margin`` needs :func:`axis_time` (the
    double integrator's axes are independent and each is bounded by ``u_max`` and ``v_max``);
    walls only lengthen the way. Discrete time: the first sample at or after it.

    Parameters
    ----------
    start : (float, float)
        The start position ``(x, y)`` in metres (at rest).
    box : Box
        The target region's box (``x_min``, ``x_max``, ``y_min``, ``y_max`` in metres).
    controller : ControllerSettings
        Its ``u_max`` (m/s²) and ``v_max`` (m/s), each bounding one axis.
    margin : float
        How deep (m) inside ``box`` the sample must be (e.g. the required robustness).

    Returns
    -------
    float
        Seconds; ``inf`` when ``box`` shrunk by ``margin`` is empty, 0 when ``start`` is already in it.
    """
    sx, sy = (float(v) for v in start)
    x0, x1 = box.x_min + margin, box.x_max - margin
    y0, y1 = box.y_min + margin, box.y_max - margin
    if x0 > x1 or y0 > y1:
        return math.inf
    dx = max(x0 - sx, 0.0, sx - x1)
    dy = max(y0 - sy, 0.0, sy - y1)
    u, v = float(controller.u_max), float(controller.v_max)
    return max(axis_time(dx, u, v), axis_time(dy, u, v))


def _route_arrival(path: np.ndarray, k: int, controller) -> tuple[float, float, float]:
    """(seconds, metres in x, metres in y) to follow the grid route from its start to waypoint ``k`` at best."""
    seg = np.abs(np.diff(path[: k + 1], axis=0)) if k > 0 else np.zeros((0, 2))
    lx, ly = float(seg[:, 0].sum()), float(seg[:, 1].sum())
    u, v = float(controller.u_max), float(controller.v_max)
    # the route's moves are axis-aligned: the time is at least that of the longer per-axis length
    # covered at v_max after speeding up once (a lower bound for this route, not for other routes)
    return max(axis_time(lx, u, v), axis_time(ly, u, v)), lx, ly


# --------------------------------------------------------------------------------------------
# Requirements of the bounded operators on the schedule
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Req:
    """What one top-level timed conjunct asks of the schedule (in samples)."""

    kind: str  # "reach" (F[a,b] g), "dwell" (G[a,b] g), "reach_dwell" (F[a,b] G[c,d] g), "keepout", "until"
    region: str
    a: int
    b: int
    c: int = 0
    d: int = 0
    op: TimedOperator | None = None

    @property
    def deadline(self) -> int:
        """The last sample at which the visit may begin."""
        return {"reach": self.b, "dwell": self.a, "reach_dwell": self.b + self.c, "until": self.b}.get(self.kind, 10**9)


def _requirements(spec: TimedSpec) -> list[_Req]:
    ops = {id(o.formula): o for o in spec.operators}
    out = []
    for c in spec.timed_conjuncts():
        op = ops.get(id(c))
        if isinstance(c, Eventually) and c.hi is not None and isinstance(c.arg, Predicate):
            out.append(_Req("reach", spec.region_of(c.arg), c.lo, c.hi, op=op))
        elif isinstance(c, Always) and c.hi is not None and isinstance(c.arg, Predicate):
            out.append(_Req("dwell", spec.region_of(c.arg), c.lo, c.hi, op=op))
        elif (isinstance(c, Always) and c.hi is not None and isinstance(c.arg, Not)
              and isinstance(c.arg.arg, Predicate)):
            name = spec.region_of(c.arg.arg)
            if name != OBSTACLE:
                out.append(_Req("keepout", name, c.lo, c.hi, op=op))
        elif (isinstance(c, Eventually) and c.hi is not None and isinstance(c.arg, Always) and c.arg.hi is not None
              and isinstance(c.arg.arg, Predicate)):
            out.append(_Req("reach_dwell", spec.region_of(c.arg.arg), c.lo, c.hi, c.arg.lo, c.arg.hi, op=op))
        elif isinstance(c, Until) and c.hi is not None and isinstance(c.right, Predicate):
            out.append(_Req("until", spec.region_of(c.right), c.lo, c.hi, op=op))
    return out


# --------------------------------------------------------------------------------------------
# The schedule: a time-indexed reference along the grid route
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Schedule:
    """A timed reference along a grid route.

    Attributes
    ----------
    reference : ndarray, shape (K, 2)
        One waypoint per MILP sample (m); sample ``k`` is at ``k · dt`` seconds.
    labels : bool ndarray, shape (K, R)
        The label of each sample (that of the nearer route waypoint), columns in ``names``.
    names : tuple of str
    source : int ndarray, shape (K,)
        The route waypoint each sample is nearest to.
    goals : tuple of Goal
        Region visits (:class:`~tlnav_lib.planning.reference.Goal`) with the sample where each begins.
    stops : dict
        Route waypoint -> hold (samples) at it.
    speed : float
        Cruise speed of the reference along the route (m/s).
    speed_fraction : float
        ``speed / v_max``.
    visits : tuple of (str, int, int, int, int)
        ``(region, first sample in it, last sample in it, first and last sample of its stop)``.
    """

    reference: np.ndarray
    labels: np.ndarray
    names: tuple
    source: np.ndarray
    goals: tuple[Goal, ...]
    stops: dict
    speed: float
    speed_fraction: float
    visits: tuple = field(default=())


def _visit_runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """(column, first row, last row) of each maximal run of True per column."""
    out = []
    for r in range(labels.shape[1]):
        col = labels[:, r].astype(np.int8)
        d = np.diff(np.concatenate([[0], col, [0]]))
        for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1):
            out.append((r, int(s), int(e)))
    return sorted(out, key=lambda t: t[1])


def _sample_route(path, stops: dict, v: float, a: float, dt: float):
    """Sample the route: trapezoidal speed (cruise ``v``, acceleration ``a``) between stops, holds at them.

    Returns (positions (K, 2), nearest waypoint (K,), {waypoint: (first, last) sample of its hold}).
    """
    n = len(path)
    keys = sorted(set(stops) | {0, n - 1})
    pos, src, held = [path[0]], [0], {}
    k = 0
    for s_i, e_i in zip(keys[:-1], keys[1:]):
        held[s_i] = (k, k + int(stops.get(s_i, 0)))
        for _ in range(int(stops.get(s_i, 0))):
            pos.append(path[s_i])
            src.append(s_i)
            k += 1
        leg = path[s_i: e_i + 1]
        seg = np.linalg.norm(np.diff(leg, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        L = float(cum[-1])
        if L <= 0:
            continue
        if L >= v * v / a:
            T = L / v + v / a
        else:
            T = 2.0 * math.sqrt(L / a)
        vp = min(v, math.sqrt(L * a))  # peak speed of the trapezoid (triangle when short)
        t_ramp = vp / a
        steps = max(1, int(math.ceil(T / dt - 1e-9)))
        scale = T / (steps * dt)  # stretch so the leg ends on a sample
        for j in range(1, steps + 1):
            t = j * dt * scale
            if t < t_ramp:
                s = 0.5 * a * t * t
            elif t > T - t_ramp:
                s = L - 0.5 * a * (T - t) ** 2
            else:
                s = 0.5 * a * t_ramp * t_ramp + vp * (t - t_ramp)
            s = min(max(s, 0.0), L)
            m = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
            f = 0.0 if seg[m] == 0 else (s - cum[m]) / seg[m]
            pos.append(leg[m] + f * (leg[m + 1] - leg[m]))
            src.append(s_i + m + (1 if f >= 0.5 else 0))
            k += 1
    last = keys[-1]
    held[last] = (k, k + int(stops.get(last, 0)))
    for _ in range(int(stops.get(last, 0))):
        pos.append(path[last])
        src.append(last)
        k += 1
    return np.asarray(pos, float), np.asarray(src, int), held


def _route_visits(path, regions: Mapping) -> list[tuple[str, int, int, int]]:
    """(region, first, last, deepest) route waypoint of each visit of a region, in route order."""
    lab = labels_of(path, regions) if regions else np.zeros((len(path), 0), bool)
    names = list(regions)
    out = []
    for r, s, e in _visit_runs(lab):
        out.append((names[r], s, e, deepest_in_visit(path, regions[names[r]], s)))
    return sorted(out, key=lambda t: t[1])


def schedule(path, regions: Mapping, spec: TimedSpec, controller, *,
             speed_fraction: float = 0.5) -> tuple[Schedule | None, list]:
    """A timed reference along a grid route that meets the spec's windows, at one cruise speed.

    Holds: ``⌈v_max / (u_max dt)⌉`` samples at the deepest waypoint of every region visit and at
    the end (as the untimed pipeline; the speed profile ramps up from rest at the start); then,
    until every window is met (at most a few dozen rounds, each only makes the schedule later): a
    reach window ``F[a,b] g`` whose visit's
    stop ends before ``a`` gets a longer stop; a dwell ``G[a,b] g`` a stop covering ``[a, b]``;
    ``F[a,b] G[c,d] g`` a stop covering ``d − c`` samples from ``max(arrival − c, a) + c``; a keep-out
    ``G[a,b] !g`` a wait before entering ``g`` until ``b`` has passed; ``φ U[a,b] g`` a wait before
    entering ``g`` until ``a``. The end is held until the spec's last window has opened. The
    result's labels are checked against the whole spec (boolean STL on the samples).

    Parameters
    ----------
    path : array_like, shape (M, 2)
        The grid route's waypoints ``(x, y)`` in metres (e.g. a :class:`~tlnav_lib.planning.reference.ReferencePlan`'s
        ``path``, cut at its loop point).
    regions : mapping of str to Box
        The regions the labels are computed for (the columns of :attr:`Schedule.labels`, in this
        order); the spec's regions among them get their windows scheduled.
    spec : TimedSpec
        From :func:`~tlnav_lib.logic.timed.parse_timed_spec` with the period ``controller.dt``.
    controller : ControllerSettings
        ``dt`` (s, the sampling period), ``u_max`` (m/s²) and ``v_max`` (m/s).
    speed_fraction : float
        The reference's cruise speed as a fraction of ``v_max`` (see :data:`SPEED_FRACTIONS`).

    Returns
    -------
    (Schedule or None, list of (_Req, first possible sample) that are too late)
        None with the late requirements when a deadline is missed at this speed.
    """
    path = np.asarray(path, float).reshape(-1, 2)
    dt, u_max, v_max = float(controller.dt), float(controller.u_max), float(controller.v_max)
    v = speed_fraction * v_max
    a = ACCEL_FRACTION * u_max
    hold = hold_steps(controller)
    names = tuple(regions)
    visits = _route_visits(path, regions)
    # no hold at the start: the speed profile itself ramps up from rest (the untimed pipeline's
    # reference starts at full speed, so it holds its first waypoint instead)
    stops = {0: 0, len(path) - 1: hold}
    for _, _s, _e, deep in visits:
        stops[deep] = max(stops.get(deep, 0), hold)
    reqs = _requirements(spec)
    for _ in range(8 * (len(reqs) + 1)):
        pos, src, held = _sample_route(path, stops, v, a, dt)
        lab = labels_of(path, regions)[src] if names else np.zeros((len(src), 0), bool)
        runs = [(names[r], s, e) for r, s, e in _visit_runs(lab)]
        late: list[tuple[_Req, int | None]] = []
        changed = False
        for q in reqs:
            mine = [(name, s, e) for name, s, e in runs if name == q.region]
            rv = [vv for vv in visits if vv[0] == q.region]
            if q.kind == "keepout":
                for _name, s, e in mine:
                    if s <= q.b and e >= q.a:
                        # wait at the waypoint before the visit until the keep-out has ended
                        first_wp = int(src[s])
                        wp = max(first_wp - 1, 0)
                        stops[wp] = stops.get(wp, 0) + (q.b + 1 - s)
                        changed = True
                        break
                if changed:
                    break
                continue
            if not rv:
                late.append((q, None))
                continue
            stop_wps = [(vv, held[vv[3]]) for vv in rv]
            if q.kind == "until":
                first = next((s for name, s, e in mine), None)
                if first is None or first > q.b:
                    late.append((q, first))
                elif first < q.a:
                    wp = max(int(src[first]) - 1, 0)
                    stops[wp] = stops.get(wp, 0) + (q.a - first)
                    changed = True
                    break
                continue
            ok = [(vv, (h0, h1)) for vv, (h0, h1) in stop_wps if h0 <= q.deadline]
            if not ok:
                late.append((q, stop_wps[0][1][0]))
                continue
            vv, (h0, h1) = ok[0]
            if q.kind == "reach":
                need = q.a
            elif q.kind == "dwell":
                need = q.b
            else:  # reach_dwell
                need = max(h0 - q.c, q.a) + q.d
            if h1 < need:
                stops[vv[3]] += need - h1
                changed = True
                break
        if late:
            return None, late
        if changed:
            continue
        # hold the end until every window has opened, so the finite samples decide the spec as the
        # resting motion does (see TimedSpec.latest_window_start)
        end = spec.latest_window_start
        end = spec.horizon_steps if end == math.inf else max(int(end), 0)
        if len(pos) - 1 < end:
            stops[len(path) - 1] += end - (len(pos) - 1)
            continue
        break
    else:
        return None, [(q, None) for q in reqs]
    goals = []
    vis = []
    for name, s, e in runs:
        goals.append(Goal(name, regions[name], int(s)))
        wp = next((vv[3] for vv in visits if vv[0] == name and vv[1] <= src[s] <= vv[2] + 1), int(src[s]))
        h = held.get(wp, (s, s))
        vis.append((name, int(s), int(e), int(h[0]), int(h[1])))
    return Schedule(reference=pos, labels=lab, names=names, source=src, goals=tuple(goals), stops=dict(stops),
                    speed=v, speed_fraction=float(speed_fraction), visits=tuple(vis)), []


# --------------------------------------------------------------------------------------------
# Choosing the route
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RouteChoice:
    """The route and schedules the timed pipeline settled on, and why.

    Attributes
    ----------
    plan : ReferencePlan
    schedules : tuple of Schedule
        Schedules meeting every window, slowest first (the MILP tries them in turn).
    order : tuple of str
        The regions in the order the route first enters them.
    note : str
        Which order was chosen and why.
    candidates : tuple of dict
        Every route considered: ``order``, ``moves``, ``meets`` and the late operators.
    """

    plan: ReferencePlan
    schedules: tuple
    order: tuple
    note: str
    candidates: tuple


def _first_order(plan, names) -> tuple:
    return tuple(n for n, _ in plan.region_visits if n in names)


def _late_text(q: _Req, k, dt, plan, controller, regions) -> str:
    op = q.op
    where = f" ({op.where})" if op is not None else ""
    vis = [vv for vv in _route_visits(plan.path, regions) if vv[0] == q.region]
    if vis:
        t, lx, ly = _route_arrival(np.asarray(plan.path, float), vis[0][1], controller)
        route = (f"the route reaches {q.region} after {lx:g} m in x and {ly:g} m in y of grid moves, "
                 f"at the earliest {t:.1f} s from rest (u_max = {controller.u_max:g} m/s², v_max = "
                 f"{controller.v_max:g} m/s per axis)")
    else:
        route = f"the route never enters {q.region}"
    what = {"reach": "the deadline", "dwell": "the dwell start", "reach_dwell": "the latest dwell start",
            "until": "the deadline"}.get(q.kind, "the window")
    return f"{what} {q.deadline * dt:g} s of {op.text if op else q.region}{where}: {route}"


def _refuse_impossible_windows(reqs, regions: Mapping, controller, start, margin: float) -> None:
    """Before any planning: a keep-out holding the start, a goal with no point ``margin`` deep, a
    deadline below its proven earliest-arrival bound (:func:`earliest_arrival_bound`): TimingError."""
    dt = float(controller.dt)
    for q in reqs:
        if q.kind == "keepout" and q.a == 0 and q.region in regions:
            box = getattr(regions[q.region], "box", regions[q.region])
            if box.contains(np.asarray(start, float))[0]:
                raise TimingError(f"the start {tuple(float(c) for c in start)} is inside {q.region}, which "
                                  f"{q.op.text if q.op else 'the spec'} ({q.op.where if q.op else ''}) keeps out from 0 s")
        if q.kind == "keepout" or q.region not in regions:
            continue
        box = getattr(regions[q.region], "box", regions[q.region])
        lb = earliest_arrival_bound(start, box, controller, margin)
        if not math.isfinite(lb):  # no point of the region lies margin deep: no robustness can reach it
            op = q.op
            raise TimingError(
                f"{op.text if op else q.region} ({op.where if op else ''}) cannot be met: region {q.region} is "
                f"{box.x_max - box.x_min:g} m x {box.y_max - box.y_min:g} m, so no point lies {margin:g} m deep in it "
                f"(every timed operator must hold with robustness {margin:g} m); make {q.region} at least "
                f"{2 * margin:g} m wide and tall")
        if math.ceil(lb / dt - 1e-9) > q.deadline:
            op = q.op
            raise TimingError(
                f"the deadline {q.deadline * dt:g} s of {op.text if op else q.region} ({op.where if op else ''}) "
                f"cannot be met: the earliest possible arrival {margin:g} m deep in {q.region} is {lb:.2f} s "
                f"(straight-line distance from the start {tuple(round(float(c), 3) for c in start)} at most "
                f"v_max = {controller.v_max:g} m/s per axis, from rest with u_max = {controller.u_max:g} m/s²; "
                "walls only make it later)")


def choose_route(ts, spec: TimedSpec, regions: Mapping, controller, start, *, margin: float = 0.0,
                 max_orders: int = 24):
    """Plan the untimed abstraction, then pick a route (visiting order) and schedules that meet the windows.

    The untimed shortest route is tried first; if a window is missed at every cruise speed of
    :data:`SPEED_FRACTIONS`, each other order of the goals the route visits is planned as
    ``untimed & F(p1 & F(p2 & …))`` (at most ``max_orders``), and the shortest route that meets every
    window is kept.

    Parameters
    ----------
    ts : TransitionSystem
        The grid transition system the LTL stage plans on
        (:func:`~tlnav_lib.planning.transition_system.build_transition_system`).
    spec : TimedSpec
        From :func:`~tlnav_lib.logic.timed.parse_timed_spec` with the period ``controller.dt``.
    regions : mapping of str to Box or Region
        The scenario's regions (a value with a ``box`` attribute stands for its box).
    controller : ControllerSettings
        ``dt`` (s), ``u_max`` (m/s²) and ``v_max`` (m/s) of the schedules and arrival bounds.
    start : (float, float)
        The start position ``(x, y)`` in metres (the vehicle starts at rest).
    margin : float
        How deep (m) inside a region an arrival counts for the proven earliest-arrival bound
        (the pipeline passes the required robustness).
    max_orders : int
        At most this many other visiting orders are planned when the shortest route is late.

    Returns
    -------
    RouteChoice

    Raises
    ------
    TimingError
        A deadline is below its proven earliest-arrival bound (:func:`earliest_arrival_bound`), or
        no candidate route meets it; the message names the deadline and the earliest arrival. A
        region narrower than ``2 * margin`` (no point of it lies ``margin`` deep) is refused so too.
    NoPlanError
        From the LTL stage.
    """
    dt = float(controller.dt)
    reqs = _requirements(spec)
    _refuse_impossible_windows(reqs, regions, controller, start, margin)
    base = plan_reference(ts, spec.untimed)
    names = set(spec.regions)
    order0 = _first_order(base, names)
    tried: list[dict[str, Any]] = []

    unmet: set = set()

    boxes = {n: getattr(r, "box", r) for n, r in regions.items() if n in names}

    def route_of(plan) -> np.ndarray:
        path = np.asarray(plan.path, float)
        if plan.loop_start is None:
            return path
        if not rest_instead_of_cycle(plan.spec, path, boxes, plan.loop_start):
            raise TimingError(f"the untimed part of '{spec.text}' needs a repeated cycle (a recurrence such as G F): "
                              "timed specs are planned on finite horizons only")
        return path[: plan.loop_start + 1]  # staying at the loop point satisfies the spec as well

    def attempt(plan):
        scheds, late_all = [], None
        path = route_of(plan)
        for fr in SPEED_FRACTIONS:
            sc, late = schedule(path, boxes,
                                spec, controller, speed_fraction=fr)
            if sc is not None and labels_satisfy(spec, sc.labels, sc.names):
                scheds.append(sc)
                continue
            if sc is not None:  # a shape the schedule does not know: which operators fail on its labels
                sig = {n: np.where(sc.labels[:, i], 1.0, -1.0) for i, n in enumerate(sc.names)}
                for n in spec.regions:
                    sig.setdefault(n, -np.ones(len(sc.labels)))
                sig[OBSTACLE] = -np.ones(len(sc.labels))
                unmet.update(f"{w['operator']} (line {w['line']}, column {w['column']})"
                             for w in witnesses(spec, sig) if not w["satisfied"])
            if late_all is None or sc is None:
                late_all = late
        return scheds, late_all

    scheds, late = attempt(base)
    tried.append(dict(order=list(order0), moves=base.num_moves, meets=bool(scheds),
                      late=[q.op.text for q, _ in (late or []) if q.op] if not scheds else []))
    if scheds:
        note = (f"the untimed shortest route (order {', '.join(order0) or '-'}, {base.num_moves} moves) meets every "
                f"window at {scheds[0].speed_fraction:g} v_max")
        return RouteChoice(base, tuple(scheds), order0, note, tuple(tried))
    first_late = late
    goals = [n for n in order0]
    best = None
    for perm in itertools.islice(itertools.permutations(goals), 1, max_orders + 1):
        chain = perm[-1]
        for p in reversed(perm[:-1]):
            chain = f"({p} & F {chain})"
        try:
            plan = plan_reference(ts, f"({spec.untimed}) & F {chain}")
        except TlnavError:
            continue
        sc, lt = attempt(plan)
        tried.append(dict(order=list(_first_order(plan, names)), moves=plan.num_moves, meets=bool(sc),
                          late=[q.op.text for q, _ in (lt or []) if q.op] if not sc else []))
        if sc and (best is None or plan.num_moves < best[0].num_moves):
            best = (plan, sc)
    if best is None:
        why = "; ".join(_late_text(q, k, dt, base, controller, {n: getattr(r, "box", r) for n, r in regions.items()})
                        + ("" if k is None else f"; the fastest schedule tried ({max(SPEED_FRACTIONS):g} v_max, a stop "
                           f"at every region visit) gets there at {k * dt:g} s")
                        for q, k in (first_late or []))
        if not why and unmet:
            why = (f"the schedule does not meet {', '.join(sorted(unmet))} (only F[a,b] g, G[a,b] g, F[a,b] G[c,d] g, "
                   "G[a,b] !g and φ U[a,b] g at the top of the spec are scheduled)")
        raise TimingError(
            f"no route meets the timing: {why or 'a window cannot be scheduled'}; {len(tried)} visiting order(s) tried "
            f"({', '.join('/'.join(c['order']) for c in tried)}), at reference speeds up to "
            f"{max(SPEED_FRACTIONS):g} v_max")
    plan, sc = best
    order = _first_order(plan, names)
    late_ops = ", ".join(tried[0]["late"]) or "a window"
    note = (f"visiting order {', '.join(order)} chosen ({plan.num_moves} moves, at {sc[0].speed_fraction:g} v_max): the "
            f"untimed shortest route (order {', '.join(order0)}, {base.num_moves} moves) misses {late_ops} even at "
            f"{max(SPEED_FRACTIONS):g} v_max; of the {len(tried)} orders tried this is the shortest that meets every window")
    return RouteChoice(plan, tuple(sc), order, note, tuple(tried))
