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
   order was chosen and why (:func:`tlnav_lib.planning.timed_route.choose_route`).
2. **Schedule.** The route is turned into a time-indexed reference
   (:func:`tlnav_lib.planning.timed_route.schedule`): a speed
   profile along the grid path (trapezoids between stops at a fraction of ``v_max``, accelerating at
   ``tlnav_lib.planning.timed_route.ACCEL_FRACTION · u_max``) with holds at every region visit and at the end, and extra waiting where a window asks for it
   (arrive early and stay, dwell over ``[a, b]``, wait outside a keep-out until it ends). The
   reference's own label word at the samples is checked against the timed spec (boolean STL).
3. **Tracking MILP with the timing as constraints.** The timed conjuncts of the spec are encoded
   on the tracking MILP's position samples with the monolithic STL MILP's big-M encoder
   (:mod:`tlnav_lib.tracking.stl_encoding`) with robustness ``>= min_robustness``; the label-preserving bounds
   fold every predicate whose sample cannot be in (or out of) its region, so binaries appear only
   on the samples inside ``[a, b]`` that the reference spends in the region (:class:`tlnav_lib.tracking.timed_rows.TimedConstraints`).
4. **Evidence.** The robustness of the whole timed spec is computed by :mod:`tlnav_lib.logic.stl` on the
   tracked samples (:func:`timed_robustness`; rtamt agrees, ``tests/logic/test_timed_spec.py``, ``tests/test_pipeline_timed.py``), with the sample
   where each timed operator is satisfied (:func:`witnesses`).

Signals of the robustness: each region ``g`` is its box margin :func:`tlnav_lib.logic.stl.box_margin`
(``min(x − x_min, x_max − x, y − y_min, y_max − y)``, m, the STL MILP's), ``obstacle`` is
``rho_min − d`` with ``d`` the distance to the walls of the raw map, so ``G !obstacle`` has
robustness ``min d − rho_min``.

Deadlines that cannot be met raise :class:`~tlnav_lib.errors.TimingError` naming the deadline and
the earliest possible arrival: *provably* (:func:`tlnav_lib.planning.timed_route.earliest_arrival_bound`: the straight-line
distance from the start to the region's safe part, from rest under ``u_max`` and ``v_max`` per axis;
walls only make it later) or along every candidate route (its length per axis and the same speed
bounds).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..errors import ConfigError, SpecError, SpecSyntaxError
from .stl import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Not,
    Num,
    Or,
    Predicate,
    Until,
    Var,
    box_margin,
    name_set,
    parse_stl,
    robustness,
    robustness_signal,
)

__all__ = [
    "TimedOperator", "TimedSpec", "is_timed", "parse_timed_spec", "timed_signals",
    "timed_robustness", "witnesses", "labels_satisfy", "MAX_TIMED_STEPS", "DEFAULT_MIN_ROBUSTNESS",
]

#: A timed spec is tracked in one MILP horizon of at most this many samples.
MAX_TIMED_STEPS = 2000
#: Default required robustness (m) of every timed operator.
DEFAULT_MIN_ROBUSTNESS = 0.05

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

    @property
    def latest_window_start(self) -> float:
        """The latest sample (from t = 0) at which a bounded window of the spec can open; -inf without one.

        A trajectory that rests at its end for ever has, on its samples up to at least this one,
        the same robustness as the infinite resting motion (``inf`` when an unbounded operator
        holds a bounded one: then no finite number of samples is enough by this argument).

        Examples
        --------
        >>> parse_timed_spec("F[3,9] G[0,4] g1", ("g1",), dt=1.0).latest_window_start  # G's window opens by 9
        9.0
        """
        return _latest_window_start(self.formula)

    def region_of(self, predicate: Formula) -> str:
        """The region name a predicate of this spec reads (``g`` for the predicate ``g > 0``).

        Parameters
        ----------
        predicate : Formula
            A :class:`~tlnav_lib.logic.stl.Predicate` of :attr:`formula`.

        Raises
        ------
        SpecError
            ``predicate`` is not a bare region name (e.g. a comparison ``g1 > 0.5``).

        Examples
        --------
        >>> t = parse_timed_spec("F[0,4] g1", ("g1",), dt=1.0)
        >>> t.region_of(t.formula.arg)
        'g1'
        """
        return _region_of(predicate, self.text)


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
    ConfigError
        ``text`` is not a ``str``, ``regions`` is not a collection of names, ``dt`` is not a
        positive number.
    SpecSyntaxError
        With line and column: syntax errors (a formula nested deeper than
        :data:`~tlnav_lib.logic.stl_syntax.MAX_NESTING` included), ``b < a``, a bound that is not a multiple of ``dt``,
        a window longer than any horizon (:data:`MAX_TIMED_STEPS` samples), an LTL-only operator
        (``X R W M``) next to time bounds, a predicate that is not a region name.
    """
    if not isinstance(text, str):
        raise ConfigError(f"a timed spec must be text (str), got {type(text).__name__}")
    names = tuple(sorted(name_set(regions, "regions")))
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


def labels_satisfy(spec: TimedSpec, labels: np.ndarray, names: Sequence[str]) -> bool:
    """Whether a label sequence (one row per sample) satisfies the timed spec (boolean STL).

    Parameters
    ----------
    spec : TimedSpec
        From :func:`parse_timed_spec`.
    labels : bool ndarray, shape (K, R)
        Whether sample ``k`` is in region ``names[r]`` (e.g. :attr:`~tlnav_lib.planning.timed_route.Schedule.labels`).
    names : sequence of str
        The region of each column of ``labels``; a region of the spec not among them is never
        entered, and ``obstacle`` never holds.
    """
    sig = {n: np.where(labels[:, i], 1.0, -1.0) for i, n in enumerate(names)}
    for n in spec.regions:
        sig.setdefault(n, -np.ones(len(labels)))
    sig[OBSTACLE] = -np.ones(len(labels))
    return bool(robustness(spec.formula, sig) > 0)
