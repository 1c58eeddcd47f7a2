"""Timed specs in the two-stage pipeline: deadlines, time windows and dwell times.

A scenario's spec may mix LTL with bounded STL operators (bounds in **seconds**)::

    F[0,60] g3 & F g1 & G !obstacle         reach g3 within 60 s, g1 at some time
    F[0,100] G[0,5] g1                       be in g1 for 5 s in a row, starting within 100 s
    G[0,30] !g2 & F g2                       keep out of g2 for the first 30 s, then reach it
    !g2 U[10,40] g1                          reach g1 between 10 s and 40 s, avoiding g2 until then

The syntax is :func:`tlnav_lib.logic.stl.parse_stl`'s (one parser: region names are its signals, a bare
name ``g`` means "inside ``g``", ``obstacle`` means closer than ``rho_min`` to a wall). The method:

1. **LTL stage on the untimed abstraction.** The bounds are dropped (:attr:`TimedSpec.untimed`) and
   the grid planner finds the shortest route. Where a deadline cannot be met along that route,
   the few other visiting orders of the goals are planned too (``untimed & F(p1 & F(p2 & …))``) and
   the shortest route whose earliest-arrival bounds meet every deadline is kept; the note says which
   order was chosen and why (:func:`choose_route`).
2. **Schedule.** The route is turned into a time-indexed reference (:func:`schedule`): a speed
   profile along the grid path (trapezoids between stops at a fraction of ``v_max``, accelerating at
   ``ACCEL_FRACTION · u_max``) with holds at every region visit and at the end, and extra waiting where a window asks for it
   (arrive early and stay, dwell over ``[a, b]``, wait outside a keep-out until it ends). The
   reference's own label word at the samples is checked against the timed spec (boolean STL).
3. **Tracking MILP with the timing as constraints.** The timed conjuncts of the spec are encoded
   on the tracking MILP's position samples with the monolithic STL MILP's big-M encoder
   (:mod:`tlnav_lib.tracking.stl_milp`) with robustness ``>= min_robustness``; the label-preserving bounds
   fold every predicate whose sample cannot be in (or out of) its region, so binaries appear only
   on the samples inside ``[a, b]`` that the reference spends in the region (:class:`tlnav_lib.tracking.timed_rows.TimedConstraints`).
4. **Evidence.** The robustness of the whole timed spec is computed by :mod:`tlnav_lib.logic.stl` on the
   tracked samples (:func:`timed_robustness`; rtamt agrees, ``tests/test_timed_*.py``), with the sample
   where each timed operator is satisfied (:func:`witnesses`).

Signals of the robustness: each region ``g`` is its box margin :func:`tlnav_lib.logic.stl.box_margin`
(``min(x − x_min, x_max − x, y − y_min, y_max − y)``, m, the STL MILP's), ``obstacle`` is
``rho_min − d`` with ``d`` the distance to the walls of the raw map, so ``G !obstacle`` has
robustness ``min d − rho_min``.

Deadlines that cannot be met raise :class:`~tlnav_lib.errors.TimingError` naming the deadline and
the earliest possible arrival: *provably* (:func:`earliest_arrival_bound`: the straight-line
distance from the start to the region's safe part, from rest under ``u_max`` and ``v_max`` per axis;
walls only make it later) or along every candidate route (its length per axis and the same speed
bounds).
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import SpecError, SpecSyntaxError, TimingError, TlnavError
from ..tracking.labels import Goal
from .stl import (Always, And, Const, Eventually, Formula, Implies, Not, Num, Or, Predicate, Until, Var, box_margin,
                  parse_stl, robustness, robustness_signal)

__all__ = [
    "TimedOperator", "TimedSpec", "Schedule", "is_timed", "parse_timed_spec",
    "timed_signals", "timed_robustness", "witnesses", "earliest_arrival_bound", "axis_time",
    "schedule", "labels_satisfy", "RouteChoice", "choose_route", "MAX_TIMED_STEPS", "SPEED_FRACTIONS", "DEFAULT_MIN_ROBUSTNESS",
]

#: A timed spec is tracked in one MILP horizon of at most this many samples.
MAX_TIMED_STEPS = 2000
#: The reference's cruise speeds tried, as fractions of ``v_max`` (slowest first: the tracking
#: MILP follows slow references most easily; 0.5 is the untimed pipeline's speed).
SPEED_FRACTIONS = (0.5, 0.6, 0.7, 0.8, 0.9)
#: Default required robustness (m) of every timed operator.
DEFAULT_MIN_ROBUSTNESS = 0.05
#: The reference's acceleration along the path, as a fraction of ``u_max``.
ACCEL_FRACTION = 0.75

OBSTACLE = "obstacle"
_INTERVAL_RE = re.compile(r"\b(G|F|U|alw|always|ev|eventually|until)\s*\[")
_TEMPORAL_RE = re.compile(r"\b(G|F|U|alw|always|ev|eventually|until)\b")
_LTL_ONLY = {"X": "X (next)", "R": "R (release)", "W": "W (weak until)", "M": "M (strong release)"}


@dataclass(frozen=True)
class TimedOperator:
    """One bounded operator of a timed spec.

    Attributes
    ----------
    kind : {"F", "G", "U"}
    text : str
        The operator's sub-formula, bounds in seconds (e.g. ``"F[0,60] g3"``).
    lo_s, hi_s : float
        The window ``[a, b]`` in seconds, relative to the time its sub-formula is evaluated.
    lo, hi : int
        The same in samples.
    line, column : int
        Where the operator is written in the spec (1-based).
    formula : Formula
        The :mod:`tlnav_lib.logic.stl` node (bounds in samples).
    depth : int
        0 for an operator not inside another temporal operator.
    """

    kind: str
    text: str
    lo_s: float
    hi_s: float
    lo: int
    hi: int
    line: int
    column: int
    formula: Formula
    depth: int

    @property
    def where(self) -> str:
        return f"line {self.line}, column {self.column}"


@dataclass(frozen=True)
class TimedSpec:
    """A parsed timed spec.

    Attributes
    ----------
    text : str
        As written.
    formula : Formula
        The :mod:`tlnav_lib.logic.stl` formula, bounds in samples of ``dt``.
    untimed : str
        The LTL abstraction (bounds dropped) the grid planner solves.
    operators : tuple of TimedOperator
        The bounded operators, in the order they are written.
    dt : float
        Sampling period (s).
    regions : tuple of str
        The region names the spec reads.
    """

    text: str
    formula: Formula
    untimed: str
    operators: tuple
    dt: float
    regions: tuple

    @property
    def horizon_steps(self) -> int:
        """The last sample any bounded window reaches (from t = 0), in samples."""
        return int(_bounded_horizon(self.formula))

    def timed_conjuncts(self) -> tuple:
        """The top-level conjuncts that contain a bounded operator (what the tracking MILP encodes)."""
        return tuple(c for c in _conjuncts(self.formula) if _has_bound(c))


def is_timed(text) -> bool:
    """Whether a spec text has a bounded temporal operator (``F[a,b]``, ``G[a,b]``, ``U[a,b]``).

    Parameters
    ----------
    text : str or object
        A scenario's spec; ``#`` comments are ignored. Anything that is not a ``str`` (an
        already parsed LTL formula, ``None``) is not timed.
    """
    return isinstance(text, str) and _INTERVAL_RE.search(_strip_comments(text)) is not None


def _strip_comments(text: str) -> str:
    # '#' comments as in the LTL syntax; replaced by spaces so lines and columns stay put
    return re.sub(r"#[^\n]*", lambda m: " " * len(m.group()), text)


def _line_col(text: str, pos: int) -> tuple[int, int]:
    line = text.count("\n", 0, pos) + 1
    return line, pos - (text.rfind("\n", 0, pos) + 1) + 1


def _fmt_s(v: float) -> str:
    return f"{v:g}"


def parse_timed_spec(text: str, regions: Sequence[str], dt: float) -> TimedSpec:
    """Parse a spec mixing LTL and bounded STL operators (bounds in seconds).

    Parameters
    ----------
    text : str
        The spec; ``#`` starts a comment.
    regions : sequence of str
        The scenario's region names (``obstacle`` is always known).
    dt : float
        Sampling period (s): bounds must be whole multiples of it.

    Returns
    -------
    TimedSpec

    Raises
    ------
    SpecSyntaxError
        With line and column: syntax errors, ``b < a``, a bound that is not a multiple of ``dt``,
        a window longer than any horizon (:data:`MAX_TIMED_STEPS` samples), an LTL-only operator
        (``X R W M``) next to time bounds, a predicate that is not a region name.
    """
    if not isinstance(text, str):
        raise SpecError(f"a timed spec must be text, got {type(text).__name__}")
    names = tuple(regions)
    clean = _strip_comments(text)
    for m in re.finditer(r"\b([A-Za-z_][A-Za-z0-9_]*)\b", clean):
        word = m.group(1)
        if word in _LTL_ONLY and word not in names:
            line, col = _line_col(text, m.start())
            raise SpecSyntaxError(
                f"{_LTL_ONLY[word]} cannot be used in a timed spec: time bounds count seconds on the samples, "
                f"while the pipeline reads {word} on the label word (at the next change of label); write it with "
                "F, G, U (bounded or not)", text, line, col)
    formula = parse_stl(clean, set(names) | {OBSTACLE}, dt=dt)
    from .ltl import parse_ltl

    try:
        untimed = str(parse_ltl(_untimed(formula, text)))  # Spot-style text with minimal parentheses
    except SpecError as exc:  # a comparison such as (g1 > 0.5): point at the first one
        cmp = re.search(r"[<>]", clean)
        line, col = _line_col(text, cmp.start() if cmp else 0)
        raise SpecSyntaxError(str(exc), text, line, col) from None
    # bounded operators in the order they are written (= in-order traversal of the tree)
    tokens = [m for m in _TEMPORAL_RE.finditer(clean)]
    nodes: list = []
    _in_order(formula, 0, nodes)
    if len(tokens) != len(nodes):  # cannot happen with parse_stl's grammar; keep the error honest
        raise SpecError(f"internal error: {len(tokens)} temporal operators written but {len(nodes)} parsed")
    ops = []
    for tok, (node, depth) in zip(tokens, nodes):
        line, col = _line_col(text, tok.start())
        if node.hi is None:
            if node.lo:
                raise SpecSyntaxError(f"the window [{node.lo * dt:g}, inf] of {tok.group(1)} has no end: the two-stage "
                                      "pipeline needs finite windows (drop the bounds for an untimed operator)",
                                      text, line, col)
            continue
        if node.hi > MAX_TIMED_STEPS:
            raise SpecSyntaxError(
                f"the window [{node.lo * dt:g}, {node.hi * dt:g}] s is longer than any horizon: it ends {node.hi} samples "
                f"after its start (dt = {dt:g} s), more than the {MAX_TIMED_STEPS} samples the tracking MILP solves "
                "in one horizon", text, line, col)
        kind = "G" if isinstance(node, Always) else "F" if isinstance(node, Eventually) else "U"
        ops.append(TimedOperator(kind=kind, text=_text_s(node, dt), lo_s=node.lo * dt, hi_s=node.hi * dt,
                                 lo=int(node.lo), hi=int(node.hi), line=line, column=col, formula=node, depth=depth))
    if not ops:
        raise SpecSyntaxError("the spec has no bounded operator (write F[a,b], G[a,b] or U[a,b] with times in seconds, "
                              "or use the LTL syntax)", text, 1, 1)
    total = _bounded_horizon(formula)
    if total > MAX_TIMED_STEPS:
        op = max(ops, key=lambda o: o.hi)
        raise SpecSyntaxError(
            f"the nested windows reach {total * dt:g} s ({total} samples at dt = {dt:g} s), longer than any horizon "
            f"(at most {MAX_TIMED_STEPS} samples)", text, op.line, op.column)
    return TimedSpec(text=text, formula=formula, untimed=untimed, operators=tuple(ops), dt=float(dt),
                     regions=tuple(sorted(formula.signals() - {OBSTACLE})))


def _in_order(f, depth, out) -> None:
    if isinstance(f, (Always, Eventually)):
        out.append((f, depth))
        _in_order(f.arg, depth + 1, out)
    elif isinstance(f, Until):
        _in_order(f.left, depth + 1, out)
        out.append((f, depth))
        _in_order(f.right, depth + 1, out)
    elif isinstance(f, Not):
        _in_order(f.arg, depth, out)
    elif isinstance(f, (And, Or, Implies)):
        _in_order(f.left, depth, out)
        _in_order(f.right, depth, out)


def _bounded_horizon(f) -> int:
    """Largest sample a bounded window reaches from t = 0 (unbounded operators count their bounded insides)."""
    if isinstance(f, (Const, Predicate)):
        return 0
    if isinstance(f, Not):
        return _bounded_horizon(f.arg)
    if isinstance(f, (And, Or, Implies)):
        return max(_bounded_horizon(f.left), _bounded_horizon(f.right))
    inner = _bounded_horizon(f.arg) if isinstance(f, (Always, Eventually)) else max(
        _bounded_horizon(f.left), _bounded_horizon(f.right))
    return (f.hi if f.hi is not None else 0) + inner


def _latest_window_start(f) -> float:
    """The latest sample (from t = 0) at which a bounded window of ``f`` can open; -inf without windows.

    A trajectory that rests at its end for ever has, on its samples up to at least this one, the
    same robustness as the infinite resting motion: every window then holds an existing sample,
    and repeating the last sample changes no min or max.
    """
    if isinstance(f, (Const, Predicate)):
        return -math.inf
    if isinstance(f, Not):
        return _latest_window_start(f.arg)
    if isinstance(f, (And, Or, Implies)):
        return max(_latest_window_start(f.left), _latest_window_start(f.right))
    inner = _latest_window_start(f.arg) if isinstance(f, (Always, Eventually)) else max(
        _latest_window_start(f.left), _latest_window_start(f.right))
    if f.hi is None:  # unbounded: its window runs to the end anyway; inner windows open at any time
        return inner if inner == -math.inf else math.inf
    return max(float(f.lo), f.hi + inner)


def _has_bound(f) -> bool:
    if isinstance(f, (Always, Eventually, Until)) and f.hi is not None:
        return True
    return any(_has_bound(getattr(f, k)) for k in ("arg", "left", "right") if hasattr(f, k)
               and not isinstance(getattr(f, k), (Var, Num)))


def _conjuncts(f) -> list:
    out, stack = [], [f]
    while stack:
        g = stack.pop()
        if isinstance(g, And):
            stack += [g.right, g.left]
        else:
            out.append(g)
    return out


def _region_of(p, text) -> str:
    if (isinstance(p, Predicate) and isinstance(p.lhs, Var) and p.op == ">" and isinstance(p.rhs, Num)
            and float(p.rhs.value) == 0.0):
        return p.lhs.name
    raise SpecError(f"in the timed spec {text!r}: the predicate {p} is not a region name (a timed spec's atoms are "
                    "the scenario's regions and obstacle)")


def _untimed(f, text, neg: bool = False) -> str:
    """The LTL abstraction of ``f`` (of ``!f`` when ``neg``): a condition every satisfying run's labels meet.

    Negations are pushed to the regions first. Then a bounded ``F[a,b] φ`` becomes ``F φ``, a
    bounded ``G[a,b] φ`` becomes ``F φ`` (φ holds at least at ``t + a``; ``G[0,30] !g`` asks nothing
    of the route, only of its timing), ``φ U[a,b] ψ`` becomes ``φ U ψ``; unbounded operators stay.
    A negated bounded until implies nothing of the route (``true``).
    """
    if isinstance(f, Const):
        return "true" if f.value != neg else "false"
    if isinstance(f, Predicate):
        return ("!" if neg else "") + _region_of(f, text)
    if isinstance(f, Not):
        return _untimed(f.arg, text, not neg)
    if isinstance(f, Implies):
        return _untimed(Or(Not(f.left), f.right), text, neg)
    if isinstance(f, (And, Or)):
        op = "&" if isinstance(f, And) != neg else "|"
        return f"({_untimed(f.left, text, neg)} {op} {_untimed(f.right, text, neg)})"
    if isinstance(f, (Always, Eventually)):
        arg = _untimed(f.arg, text, neg)
        if f.hi is not None:
            return f"F({arg})"
        return f"{'G' if isinstance(f, Always) != neg else 'F'}({arg})"
    if isinstance(f, Until):
        if neg:
            if f.hi is not None:
                return "true"
            return f"!({_untimed(f.left, text)} U {_untimed(f.right, text)})"
        return f"({_untimed(f.left, text)} U {_untimed(f.right, text)})"
    raise SpecError(f"not a formula: {f!r}")


def _text_s(f, dt) -> str:
    """A sub-formula printed with bounds in seconds."""
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Predicate):
        return _region_of(f, str(f))
    if isinstance(f, Not):
        return f"!{_text_s(f.arg, dt)}"
    if isinstance(f, (And, Or, Implies)):
        op = {And: "&", Or: "|", Implies: "->"}[type(f)]
        return f"({_text_s(f.left, dt)} {op} {_text_s(f.right, dt)})"

    def iv(g):
        return "" if g.hi is None else f"[{_fmt_s(g.lo * dt)},{_fmt_s(g.hi * dt)}]"

    if isinstance(f, (Always, Eventually)):
        return f"{'G' if isinstance(f, Always) else 'F'}{iv(f)} {_text_s(f.arg, dt)}"
    return f"({_text_s(f.left, dt)} U{iv(f)} {_text_s(f.right, dt)})"


# --------------------------------------------------------------------------------------------
# Robustness and witnesses
# --------------------------------------------------------------------------------------------
def timed_signals(xy, regions: Mapping, grid_map=None, rho_min: float = 0.0) -> dict[str, np.ndarray]:
    """Signals of a timed spec on positions ``xy`` (N, 2): each region's box margin (m) and ``obstacle``.

    ``obstacle`` is ``rho_min − d`` (``d``: signed distance to the raw map's walls, the map edge
    included), so ``!obstacle`` has robustness ``d − rho_min``; without a map it is ``-inf`` (never).

    Parameters
    ----------
    xy : array_like, shape (N, 2)
        Positions ``(x, y)`` in metres, one per sample (reshaped to ``(-1, 2)``).
    regions : mapping of str to Box or Region
        The regions, by name; a value with a ``box`` attribute (a :class:`~tlnav_lib.world.scenario.Region`)
        stands for its box.
    grid_map : GridMap, optional
        The raw (not inflated) map whose :meth:`~tlnav_lib.world.maps.GridMap.signed_distance` gives ``d``;
        without one (or an object without ``signed_distance``) ``obstacle`` is ``-inf`` everywhere.
    rho_min : float
        Clearance (m) from the walls below which ``obstacle`` holds.

    Returns
    -------
    dict of str to ndarray, shape (N,)
        One signal (m) per region name and ``obstacle``.
    """
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = {}
    for name, r in regions.items():
        out[name] = box_margin(getattr(r, "box", r), p)
    if grid_map is not None and hasattr(grid_map, "signed_distance"):
        out[OBSTACLE] = float(rho_min) - np.asarray(grid_map.signed_distance(p), dtype=float)
    else:
        out[OBSTACLE] = np.full(len(p), -np.inf)
    return out


def timed_robustness(spec: TimedSpec, xy, regions: Mapping, grid_map=None, rho_min: float = 0.0) -> float:
    """Robustness (m) at ``t = 0`` of the whole timed spec on the samples ``xy`` (see :func:`timed_signals`).

    Parameters
    ----------
    spec : TimedSpec
        From :func:`parse_timed_spec`; its bounds are in samples of ``spec.dt``, so ``xy`` must be
        sampled with the same period.
    xy : array_like, shape (N, 2)
        Positions ``(x, y)`` in metres, sample ``k`` at ``k · dt`` seconds.
    regions : mapping of str to Box or Region
        Every region the spec names (a value with a ``box`` attribute stands for its box).
    grid_map : GridMap, optional
        The raw map for the ``obstacle`` signal; without one ``obstacle`` never holds.
    rho_min : float
        Clearance (m) from the walls below which ``obstacle`` holds.

    Returns
    -------
    float
        Positive when the samples satisfy the spec.
    """
    return float(robustness(spec.formula, timed_signals(xy, regions, grid_map, rho_min)))


def witnesses(spec: TimedSpec, signals: Mapping[str, np.ndarray]) -> list[dict]:
    """Per bounded operator: where it is evaluated and the sample that satisfies it (or fails it worst).

    Operators are evaluated at ``t = 0`` when at the top; inside another operator at that
    operator's witness sample (``F``: the sample with the largest robustness of its argument in the
    window; ``G``: the sample with the smallest; ``U``: the sample ``t'`` that realises the max).

    Parameters
    ----------
    spec : TimedSpec
        From :func:`parse_timed_spec`.
    signals : mapping of str to ndarray, shape (N,)
        Every signal the spec reads (its region names and ``obstacle``), one value per sample, all of
        the same length ``N`` (e.g. :func:`timed_signals` of the tracked samples).

    Returns
    -------
    list of dict
        ``operator`` (text, bounds in s), ``line``, ``column``, ``kind``, ``window_s`` (absolute
        ``[t + a, t + b]`` in seconds), ``at_sample`` (the evaluation time ``t``), ``sample`` and
        ``time_s`` (the witness), ``robustness`` (m) and ``satisfied`` (robustness > 0).
    """
    n = len(next(iter(signals.values())))
    dt = spec.dt
    where = {id(op.formula): op for op in spec.operators}
    out: list[dict] = []

    def rho_of(f):
        return robustness_signal(f, signals)

    def visit(f, t):
        if isinstance(f, Not):
            return visit(f.arg, t)
        if isinstance(f, (And, Or, Implies)):
            visit(f.left, t)
            visit(f.right, t)
            return
        if not isinstance(f, (Always, Eventually, Until)):
            return
        lo = t + f.lo
        hi = n - 1 if f.hi is None else min(t + f.hi, n - 1)
        ks = np.arange(lo, hi + 1)
        if isinstance(f, Until):
            phi, psi = rho_of(f.left), rho_of(f.right)
            vals = np.array([min(psi[k], np.min(phi[t:k]) if k > t else np.inf) for k in ks]) if len(ks) else ks
            k = int(ks[np.argmax(vals)]) if len(ks) else None
            child = [(f.left, t), (f.right, k)] if k is not None else []
        else:
            arg = rho_of(f.arg)
            pick = np.argmax if isinstance(f, Eventually) else np.argmin
            k = int(ks[pick(arg[ks])]) if len(ks) else None
            child = [(f.arg, k)] if k is not None else []
        if id(f) in where:
            op = where[id(f)]
            r = float(robustness_signal(f, signals)[t]) if t < n else -math.inf
            out.append(dict(operator=op.text, kind=op.kind, line=op.line, column=op.column,
                            window_s=[(t + f.lo) * dt, (t + f.hi) * dt], at_sample=int(t),
                            sample=k, time_s=None if k is None else k * dt, robustness=r, satisfied=bool(r > 0)))
        for g, s in child:
            if s is not None:
                visit(g, s)

    visit(spec.formula, 0)
    return sorted(out, key=lambda d: (d["line"], d["column"]))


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
            out.append(_Req("reach", _region_of(c.arg, spec.text), c.lo, c.hi, op=op))
        elif isinstance(c, Always) and c.hi is not None and isinstance(c.arg, Predicate):
            out.append(_Req("dwell", _region_of(c.arg, spec.text), c.lo, c.hi, op=op))
        elif (isinstance(c, Always) and c.hi is not None and isinstance(c.arg, Not)
              and isinstance(c.arg.arg, Predicate)):
            name = _region_of(c.arg.arg, spec.text)
            if name != OBSTACLE:
                out.append(_Req("keepout", name, c.lo, c.hi, op=op))
        elif (isinstance(c, Eventually) and c.hi is not None and isinstance(c.arg, Always) and c.arg.hi is not None
              and isinstance(c.arg.arg, Predicate)):
            out.append(_Req("reach_dwell", _region_of(c.arg.arg, spec.text), c.lo, c.hi, c.arg.lo, c.arg.hi, op=op))
        elif isinstance(c, Until) and c.hi is not None and isinstance(c.right, Predicate):
            out.append(_Req("until", _region_of(c.right, spec.text), c.lo, c.hi, op=op))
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
        Region visits (:class:`~tlnav_lib.tracking.labels.Goal`) with the sample where each begins.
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
    from ..tracking.labels import deepest_in_visit, labels_of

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
        The grid route's waypoints ``(x, y)`` in metres (e.g. a :class:`~tlnav_lib.planning.product.ReferencePlan`'s
        ``path``, cut at its loop point).
    regions : mapping of str to Box
        The regions the labels are computed for (the columns of :attr:`Schedule.labels`, in this
        order); the spec's regions among them get their windows scheduled.
    spec : TimedSpec
        From :func:`parse_timed_spec` with the period ``controller.dt``.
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
    hold = int(math.ceil(v_max / (u_max * dt) - 1e-9))
    names = tuple(regions)
    visits = _route_visits(path, regions)
    # no hold at the start: the speed profile itself ramps up from rest (the untimed pipeline's
    # reference starts at full speed, so it holds its first waypoint instead)
    stops = {0: 0, len(path) - 1: hold}
    for _, _s, _e, deep in visits:
        stops[deep] = max(stops.get(deep, 0), hold)
    reqs = _requirements(spec)
    from ..tracking.labels import labels_of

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
        # resting motion does (see _latest_window_start)
        end = _latest_window_start(spec.formula)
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


def labels_satisfy(spec: TimedSpec, labels: np.ndarray, names: Sequence[str]) -> bool:
    """Whether a label sequence (one row per sample) satisfies the timed spec (boolean STL).

    Parameters
    ----------
    spec : TimedSpec
        From :func:`parse_timed_spec`.
    labels : bool ndarray, shape (K, R)
        Whether sample ``k`` is in region ``names[r]`` (e.g. :attr:`Schedule.labels`).
    names : sequence of str
        The region of each column of ``labels``; a region of the spec not among them is never
        entered, and ``obstacle`` never holds.
    """
    sig = {n: np.where(labels[:, i], 1.0, -1.0) for i, n in enumerate(names)}
    for n in spec.regions:
        sig.setdefault(n, -np.ones(len(labels)))
    sig[OBSTACLE] = -np.ones(len(labels))
    return bool(robustness(spec.formula, sig) > 0)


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

    plan: object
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
        From :func:`parse_timed_spec` with the period ``controller.dt``.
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
        no candidate route meets it; the message names the deadline and the earliest arrival.
    NoPlanError
        From the LTL stage.
    """
    from ..planning.product import plan_reference

    dt = float(controller.dt)
    reqs = _requirements(spec)
    for q in reqs:
        if q.kind == "keepout" and q.a == 0 and q.region in regions:
            box = getattr(regions[q.region], "box", regions[q.region])
            if box.contains(np.asarray(start, float))[0]:
                raise TimingError(f"the start {tuple(float(c) for c in start)} is inside {q.region}, which "
                                  f"{q.op.text if q.op else 'the spec'} ({q.op.where if q.op else ''}) keeps out from 0 s")
        if q.kind == "keepout" or q.region not in regions:
            continue
        lb = earliest_arrival_bound(start, getattr(regions[q.region], "box", regions[q.region]), controller, margin)
        if math.ceil(lb / dt - 1e-9) > q.deadline:
            op = q.op
            raise TimingError(
                f"the deadline {q.deadline * dt:g} s of {op.text if op else q.region} ({op.where if op else ''}) "
                f"cannot be met: the earliest possible arrival {margin:g} m deep in {q.region} is {lb:.2f} s "
                f"(straight-line distance from the start {tuple(round(float(c), 3) for c in start)} at most "
                f"v_max = {controller.v_max:g} m/s per axis, from rest with u_max = {controller.u_max:g} m/s²; "
                "walls only make it later)")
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
        from ..pipeline import rest_instead_of_cycle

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
