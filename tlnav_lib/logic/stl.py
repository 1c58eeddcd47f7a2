"""Signal temporal logic (STL) in discrete time: formulas, a text syntax, quantitative robustness.

Time is the sample index ``t = 0, 1, ..., N-1`` (sample ``t`` is taken at ``t * dt`` seconds).
Temporal bounds are **in samples**; :func:`parse_stl` converts bounds written in seconds when it is
given ``dt`` (they must be whole multiples of ``dt``).  With the authors' ``dt = 1 s`` the two agree.

Quantitative (space) robustness ``ρ(φ, s, t)`` (Donzé & Maler 2010), operator by operator, exactly
as rtamt's discrete-time offline interpreter computes it (``rtamt.StlDiscreteTimeSpecification``,
checked against it in ``tests/logic/test_stl.py``)::

    ρ(e1 > e2, t)  = ρ(e1 >= e2, t) = e1(t) - e2(t)
    ρ(e1 < e2, t)  = ρ(e1 <= e2, t) = e2(t) - e1(t)     (strict and non-strict agree, as in rtamt)
    ρ(true, t)     = +inf,   ρ(false, t) = -inf
    ρ(¬φ, t)       = -ρ(φ, t)
    ρ(φ ∧ ψ, t)    = min(ρ(φ, t), ρ(ψ, t))
    ρ(φ ∨ ψ, t)    = max(ρ(φ, t), ρ(ψ, t))
    ρ(φ → ψ, t)    = max(-ρ(φ, t), ρ(ψ, t))
    ρ(G[a,b] φ, t) = min_{t' ∈ [t+a, t+b] ∩ T} ρ(φ, t')
    ρ(F[a,b] φ, t) = max_{t' ∈ [t+a, t+b] ∩ T} ρ(φ, t')
    ρ(φ U[a,b] ψ, t) = max_{t' ∈ [t+a, t+b] ∩ T} min( ρ(ψ, t'), min_{t'' ∈ [t, t')} ρ(φ, t'') )

where ``T = {0, ..., N-1}`` are the samples that exist.  Unbounded operators (``G φ``, ``F φ``,
``φ U ψ``, or ``b = inf``) use ``b = N - 1 - t``.

Conventions worth knowing (all rtamt's):

* **Signals shorter than the window** are cut at their end: the min/max runs over the samples
  that exist; over an empty set min is ``+inf`` and max is ``-inf`` (so ``G[5,9] φ`` at the
  last sample is ``+inf`` and ``F[5,9] φ`` is ``-inf``).
* **Until** requires φ on ``[t, t')``, *excluding* the instant ``t'`` where ψ is met (Donzé–Maler
  write ``[t, t']``; rtamt uses the half-open interval and so do we).  For ``t' = t`` the inner min
  is over the empty set, ``+inf``, so ``ρ(φ U[0,b] ψ, t) >= ρ(ψ, t)``.

The formula nodes and the text syntax (:func:`parse_stl`) are defined in
``tlnav_lib.logic.stl_syntax`` and re-exported here::

    G[0,10](d > 1)          F[2,5] (x - 3 >= 0)        a U[0,3] b
    alw (d > 1)             ev[0,20] (g1 > 0)         always (d > 1) -> eventually g1
    !(x < 2) & (y >= 1 | z <= 0)

A bare signal name used as a formula means ``name > 0``.  Map signals: :func:`wall_distance`
(signed distance to the walls of the **non-inflated** map, metres) and :func:`box_depth` (signed
depth inside a region box, metres) and :func:`box_margin` (its L∞ form, the MILP-encodable box
robustness of :mod:`tlnav_lib.tracking.stl_milp`); the paper's robustness numbers come from
:func:`safety_robustness`, :func:`goal_robustness` and :func:`phi_robustness`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence, Union

import numpy as np

from ..errors import SpecError
from .stl_syntax import (
    Always,
    And,
    Arith,
    Const,
    Eventually,
    Expr,
    Formula,
    Implies,
    Negate,
    Not,
    Num,
    Or,
    Predicate,
    Until,
    Var,
    parse_stl,
)
from .stl_syntax import _Formula as _Formula  # the nodes' base class, for type hints elsewhere

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..world.maps import Box, GridMap

__all__ = [
    "Var", "Num", "Arith", "Negate", "Expr", "Const", "Predicate", "Not", "And", "Or", "Implies", "Always",
    "Eventually", "Until", "Formula", "parse_stl", "SignalValue", "robustness_signal", "robustness",
    "wall_distance", "box_depth", "box_margin", "map_signals", "SafetyRobustness", "safety_robustness",
    "sequenced_reach_formula", "goal_robustness", "Robustness", "phi_robustness",
]

# --------------------------------------------------------------------------------------------
# Robustness
# --------------------------------------------------------------------------------------------

SignalValue = Union[np.ndarray, Sequence[float], Callable[[Mapping[str, np.ndarray]], np.ndarray]]


def _prepare_signals(formula, signals: Mapping[str, SignalValue]) -> tuple[dict[str, np.ndarray], int]:
    needed = formula.signals()
    missing = sorted(needed - set(signals))
    if missing:
        given = ", ".join(sorted(signals)) or "(none)"
        raise SpecError(f"formula reads signal(s) {', '.join(missing)} not given; given signals: {given}")
    arrays: dict[str, np.ndarray] = {}
    for name, value in signals.items():
        if not callable(value):
            arr = np.asarray(value, dtype=float)
            if arr.ndim != 1:
                raise SpecError(f"signal {name!r} must be 1-D (one value per sample), got shape {arr.shape}")
            arrays[name] = arr
    for name in needed:
        derive = signals[name]
        if callable(derive):
            arr = np.asarray(derive(dict(arrays)), dtype=float)
            if arr.ndim != 1:
                raise SpecError(f"derived signal {name!r} must return a 1-D array, got shape {arr.shape}")
            arrays[name] = arr
    lengths = {name: arrays[name].size for name in needed}
    if len(set(lengths.values())) > 1:
        raise SpecError(f"signals have different lengths: {lengths}")
    n = next(iter(lengths.values())) if lengths else max((a.size for a in arrays.values()), default=0)
    if n == 0:
        raise SpecError("signals are empty: robustness needs at least one sample")
    return arrays, n


def _window(rho: np.ndarray, lo: int, hi: int | None, reduce, empty: float) -> np.ndarray:
    """``out[t] = reduce(rho[t+lo : t+hi+1])`` over the existing samples, ``empty`` if none."""
    n = rho.size
    out = np.full(n, empty)
    if lo > n - 1:
        return out
    if hi is None or hi >= n - 1:
        acc = np.maximum.accumulate if reduce is np.max else np.minimum.accumulate
        suffix = acc(rho[::-1])[::-1]  # reduce over [t, n-1]
        out[: n - lo] = suffix[lo:]
        return out
    hi = min(hi, n - 1)
    padded = np.concatenate([rho, np.full(hi + 1, empty)])
    windows = np.lib.stride_tricks.sliding_window_view(padded[lo:], hi - lo + 1)[:n]
    return reduce(windows, axis=1)


def _until(phi: np.ndarray, psi: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    n = phi.size
    last = n - 1 if hi is None else min(hi, n - 1)
    phi_pad = np.concatenate([phi, np.full(n, np.inf)])
    psi_pad = np.concatenate([psi, np.full(n, -np.inf)])
    out = np.full(n, -np.inf)
    running = np.full(n, np.inf)  # min of phi over [t, t+k)
    for k in range(last + 1):
        if k >= lo:
            out = np.maximum(out, np.minimum(psi_pad[k:k + n], running))
        running = np.minimum(running, phi_pad[k:k + n])
    return out


def _expr_values(e, arrays: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    if isinstance(e, Var):
        return arrays[e.name]
    if isinstance(e, Num):
        return np.full(n, float(e.value))
    if isinstance(e, Negate):
        return -_expr_values(e.arg, arrays, n)
    if isinstance(e, Arith):
        a, b = _expr_values(e.left, arrays, n), _expr_values(e.right, arrays, n)
        with np.errstate(divide="ignore", invalid="ignore"):
            return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[e.op](a, b)
    raise SpecError(f"not an arithmetic expression: {e!r}")


def _rho(f, arrays: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    if isinstance(f, Predicate):
        lhs, rhs = _expr_values(f.lhs, arrays, n), _expr_values(f.rhs, arrays, n)
        return lhs - rhs if f.op in (">", ">=") else rhs - lhs
    if isinstance(f, Const):
        return np.full(n, np.inf if f.value else -np.inf)
    if isinstance(f, Not):
        return -_rho(f.arg, arrays, n)
    if isinstance(f, And):
        return np.minimum(_rho(f.left, arrays, n), _rho(f.right, arrays, n))
    if isinstance(f, Or):
        return np.maximum(_rho(f.left, arrays, n), _rho(f.right, arrays, n))
    if isinstance(f, Implies):
        return np.maximum(-_rho(f.left, arrays, n), _rho(f.right, arrays, n))
    if isinstance(f, Always):
        return _window(_rho(f.arg, arrays, n), f.lo, f.hi, np.min, np.inf)
    if isinstance(f, Eventually):
        return _window(_rho(f.arg, arrays, n), f.lo, f.hi, np.max, -np.inf)
    if isinstance(f, Until):
        return _until(_rho(f.left, arrays, n), _rho(f.right, arrays, n), f.lo, f.hi)
    raise SpecError(f"not an STL formula: {f!r}")


def robustness_signal(formula: Formula | str, signals: Mapping[str, SignalValue]) -> np.ndarray:
    """Robustness ``ρ(φ, s, t)`` at every sample ``t = 0..N-1`` (semantics in the module docstring).

    Parameters
    ----------
    formula : Formula or str
        A formula, or text for :func:`parse_stl` (bounds in samples).
    signals : mapping of str to array_like (N,) or callable
        Signal name -> values per sample.  A callable value is a derived signal: it is called with
        the dict of the array-valued signals and must return an array of shape (N,).

    Returns
    -------
    ndarray, shape (N,)
        May hold ``±inf`` (empty windows, ``true``/``false``).
    """
    if isinstance(formula, str):
        formula = parse_stl(formula, signals.keys())
    arrays, n = _prepare_signals(formula, signals)
    return _rho(formula, arrays, n)


def robustness(formula: Formula | str, signals: Mapping[str, SignalValue], t: int = 0) -> float:
    """Robustness ``ρ(φ, s, t)`` at sample ``t`` (default 0: the whole trace satisfies φ iff > 0).

    Parameters
    ----------
    formula : Formula or str
        A formula, or text for :func:`parse_stl` (bounds in samples).
    signals : mapping of str to array_like (N,) or callable
        Signal name -> values per sample, as for :func:`robustness_signal` (a callable is a
        derived signal computed from the array-valued ones).
    t : int, optional
        Sample index, ``0 <= t < N`` (a SpecError otherwise); default 0.

    Returns
    -------
    float
        May be ``±inf`` (empty windows, ``true``/``false``).
    """
    rho = robustness_signal(formula, signals)
    if not (0 <= int(t) < rho.size):
        raise SpecError(f"time index t = {t} is outside the signal's {rho.size} samples")
    return float(rho[int(t)])


# --------------------------------------------------------------------------------------------
# Map predicates and the paper's robustness numbers
# --------------------------------------------------------------------------------------------


def _points(xy) -> np.ndarray:
    p = np.asarray(xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise SpecError(f"positions must have shape (N, 2) with N >= 1, got {p.shape}")
    return p


def wall_distance(grid_map: GridMap, xy: ArrayLike) -> np.ndarray:
    """Signal ``d(t)``: signed distance in metres from each position to the nearest wall.

    ``grid_map`` should be the **non-inflated** map (the paper measures ρ on it).  Positive in
    free space, negative inside walls (``GridMap.signed_distance``).

    Parameters
    ----------
    grid_map : GridMap
    xy : array_like, shape (N, 2)
        Positions in metres.

    Returns
    -------
    ndarray, shape (N,)
    """
    return np.asarray(grid_map.signed_distance(_points(xy)), dtype=float)


def box_depth(box: Box, xy: ArrayLike) -> np.ndarray:
    """Signal ``g(t)``: signed depth in metres of each position inside an axis-aligned box.

    Inside (or on the edge of) ``box`` it is the distance to the nearest edge,
    ``min(x - x_min, x_max - x, y - y_min, y_max - y) >= 0``; outside it is minus the Euclidean
    distance to the box.  So ``g > 0`` is "strictly inside" and its robustness is how far.

    Parameters
    ----------
    box : Box
        Has ``x_min, x_max, y_min, y_max`` in metres.
    xy : array_like, shape (N, 2)

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _points(xy)
    x, y = p[:, 0], p[:, 1]
    inside_depth = box_margin(box, p)
    dx = np.maximum.reduce([box.x_min - x, np.zeros_like(x), x - box.x_max])
    dy = np.maximum.reduce([box.y_min - y, np.zeros_like(y), y - box.y_max])
    return np.where(inside_depth >= 0, inside_depth, -np.hypot(dx, dy))


def box_margin(box: Box, xy: ArrayLike) -> np.ndarray:
    """Signal ``r(t)``: the signed box margin ``min(x - x_min, x_max - x, y - y_min, y_max - y)``, metres.

    The usual box robustness of STL synthesis (Raman et al. 2014, stlpy): the minimum of four
    affine functions of the position, so an MILP can encode it exactly. Inside the box it equals
    :func:`box_depth`; outside it is minus the larger axis distance to the box (the L∞ distance),
    not the Euclidean one.

    Parameters
    ----------
    box : Box
        Has ``x_min, x_max, y_min, y_max`` in metres.
    xy : array_like, shape (N, 2)

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _points(xy)
    x, y = p[:, 0], p[:, 1]
    return np.minimum.reduce([x - box.x_min, box.x_max - x, y - box.y_min, box.y_max - y])


def map_signals(grid_map: GridMap, xy: ArrayLike, regions: Mapping[str, Any] | None = None, *,
                wall_signal: str = "d") -> dict[str, np.ndarray]:
    """Signals of a trajectory for :func:`robustness`: ``d`` (:func:`wall_distance`) and one
    :func:`box_depth` signal per region, named after it.

    Parameters
    ----------
    grid_map : GridMap
        The **non-inflated** map the wall distance is measured on.
    xy : array_like, shape (N, 2)
        Positions in metres, one per sample.
    regions : mapping of str to Box, optional
        Region name -> ``Box``, or any object with a ``.box`` (a scenario ``Region``); each gives
        a signal of that name. Default: none.
    wall_signal : str, optional
        Name of the wall-distance signal (default ``"d"``); a region of that name raises SpecError.

    Returns
    -------
    dict of str to ndarray, shape (N,)
        Metres.
    """
    signals = {wall_signal: wall_distance(grid_map, xy)}
    for name, region in (regions or {}).items():
        if name == wall_signal:
            raise SpecError(f"region name {name!r} clashes with the wall-distance signal name")
        signals[name] = box_depth(getattr(region, "box", region), xy)
    return signals


@dataclass(frozen=True)
class SafetyRobustness:
    """Robustness of the safety part ``alw(d > rho_min)`` of the paper's φ.

    Attributes
    ----------
    rho_safety : float
        ``min_k d(x_k)``: the closest approach to a wall over the samples, metres (the paper's
        Table 1 "ρ(φ)" column).  Equals the robustness of ``alw(d > 0)``.
    margin : float
        ``rho_safety - rho_min``: the robustness of Breach's ``alw(d > rho_min)``; ``>= 0`` means the
        MILP's safety constraint holds.
    rho_min : float
        The required clearance in metres.
    distances : ndarray, shape (N,)
        ``d(x_k)`` per sample in metres.
    """

    rho_safety: float
    margin: float
    rho_min: float
    distances: np.ndarray

    @property
    def satisfied(self) -> bool:
        """True when ``rho_safety >= rho_min``."""
        return self.margin >= 0.0


def safety_robustness(grid_map: GridMap, xy: ArrayLike, rho_min: float) -> SafetyRobustness:
    """Safety robustness of a trajectory against the walls of the **non-inflated** map.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) map.
    xy : array_like, shape (N, 2)
        Positions in metres (one per time step).
    rho_min : float
        Required clearance in metres.

    Returns
    -------
    SafetyRobustness
        ``rho_safety = min_k d(x_k)``, ``margin = rho_safety - rho_min``.
    """
    if not math.isfinite(rho_min):
        raise SpecError(f"rho_min must be a finite distance in metres, got {rho_min!r}")
    d = wall_distance(grid_map, xy)
    rho = float(d.min())
    return SafetyRobustness(rho_safety=rho, margin=rho - float(rho_min), rho_min=float(rho_min), distances=d)


def sequenced_reach_formula(names: Sequence[str]) -> Formula:
    """``F(g1 & F(g2 & ... F(gm)))``: visit the regions in this order (each ``g > 0``).

    Parameters
    ----------
    names : sequence of str
        Signal names of the regions (e.g. :func:`box_depth` signals), in visiting order; empty
        gives ``true``.
    """
    if not names:
        return Const(True)
    f: Formula = Eventually(Predicate(Var(names[-1]), ">", Num(0.0)))
    for name in reversed(names[:-1]):
        f = Eventually(And(Predicate(Var(name), ">", Num(0.0)), f))
    return f


def goal_robustness(xy: ArrayLike, boxes: Sequence, *, ordered: bool = True) -> float:
    """Robustness at ``t = 0`` of reaching the goal boxes, in metres.

    ``ordered=True`` (default): the *sequenced reach* ``F(g1 ∧ F(g2 ∧ … F(gm)))`` with
    ``g_i = box_depth(boxes[i], x) > 0`` — the boxes are entered in the given order (the intended
    meaning of the paper's Example B).  ``ordered=False``: ``F g1 ∧ … ∧ F gm`` — each box is
    entered at some time, any order (what the authors' NuSMV spec asks).  Positive means the path
    gets strictly inside every box (by that many metres at the worst goal); negative is minus how
    far it stays from the worst one.

    Parameters
    ----------
    xy : array_like, shape (N, 2)
        Positions in metres.
    boxes : sequence of Box (or objects with ``.box``)
        The goal regions, in visiting order.
    ordered : bool, optional

    Returns
    -------
    float
        ``+inf`` when ``boxes`` is empty (nothing to reach).
    """
    p = _points(xy)
    names = [f"g{k + 1}" for k in range(len(boxes))]
    signals = {name: box_depth(getattr(b, "box", b), p) for name, b in zip(names, boxes)}
    if not names:
        return math.inf
    if ordered:
        formula = sequenced_reach_formula(names)
    else:
        formula = Eventually(Predicate(Var(names[0]), ">", Num(0.0)))
        for name in names[1:]:
            formula = And(formula, Eventually(Predicate(Var(name), ">", Num(0.0))))
    return robustness(formula, signals)


@dataclass(frozen=True)
class Robustness:
    """The paper's φ robustness of one trajectory (or reference path), in metres.

    Made by :func:`phi_robustness` (the one place these numbers are computed:
    :attr:`tlnav_lib.tracking.milp.TrackingResult.rho`, :attr:`tlnav_lib.pipeline.PipelineResult.rho` and
    the Table 1 metrics of ``tlnav_lib.apps.metrics`` are all this value).

    Attributes
    ----------
    safety : float
        ``min_k d(p_k)``: the closest approach of the samples to the walls of the **non-inflated**
        map, metres; the robustness of ``alw(d > 0)`` and Table 1's "ρ(φ)" column.
    margin : float
        ``safety - rho_min`` (m): the robustness of Breach's ``alw(d > rho_min)``; ``>= 0`` means
        the MILP's safety constraint holds on the samples.
    goal : float
        :func:`goal_robustness` of the samples (m): the sequenced reach ``F(g1 ∧ F(g2 ∧ …))`` with
        :func:`box_depth` predicates, or ``∧_i F g_i`` when not ordered; ``> 0`` means every goal
        box is entered (that deep at the worst one); ``+inf`` without goals.
    rho_min : float
        The required clearance to the walls, metres.
    distances : ndarray, shape (N,)
        ``d(p_k)`` per sample, metres (Figures 4 and 5).
    unicycle_safety : float
        ``min d`` over the simulated unicycle's fine samples (m), measured by Algorithm 1's loop
        of :mod:`tlnav_lib.tracking.milp`; NaN when no unicycle was simulated.
    """

    safety: float
    margin: float
    goal: float
    rho_min: float
    distances: np.ndarray = dataclasses.field(repr=False, compare=False)
    unicycle_safety: float = math.nan

    @property
    def unicycle_margin(self) -> float:
        """``unicycle_safety - rho_min`` (m); NaN when no unicycle was simulated."""
        return self.unicycle_safety - self.rho_min

    def to_json(self) -> dict[str, float | None]:
        """``safety``, ``margin`` and ``goal`` (the ``rho`` object of ``tlnav plan``'s JSON), None where
        not finite."""
        return {k: (v if math.isfinite(v) else None)
                for k, v in (("safety", self.safety), ("margin", self.margin), ("goal", self.goal))}


def phi_robustness(grid_map: GridMap, xy: ArrayLike, boxes: Sequence, rho_min: float, *,
                   ordered: bool = True, unicycle_safety: float = math.nan) -> Robustness:
    """The paper's φ robustness components of a trajectory.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) map.
    xy : array_like, shape (N, 2)
        Positions in metres, one per time step.
    boxes : sequence of Box (or objects with ``.box``, e.g. :class:`~tlnav_lib.tracking.labels.Goal`)
        The goal regions, in visiting order.
    rho_min : float
        Required clearance to the walls, metres.
    ordered : bool, optional
        True (default): the goals are reached in the given order; False: in any order (see
        :func:`goal_robustness`).
    unicycle_safety : float, optional
        The simulated unicycle's closest approach to the walls (m), if one was measured: stored
        as :attr:`Robustness.unicycle_safety` (default NaN: none).

    Returns
    -------
    Robustness
        ``safety = min_k d(x_k)`` in metres on the non-inflated map (robustness of ``alw(d > 0)``;
        the number in Table 1), ``margin = safety - rho_min`` (robustness of Breach's
        ``alw(d > rho_min)``), ``goal``: :func:`goal_robustness`, the per-sample distances.

    Examples
    --------
    >>> import numpy as np
    >>> from tlnav_lib.world.maps import Box, GridMap
    >>> gm = GridMap(np.zeros((10, 10), dtype=bool), 1.0)
    >>> rho = phi_robustness(gm, [[2.0, 2.0], [5.0, 5.0]], [Box(4, 6, 4, 6)], rho_min=1.0)
    >>> float(rho.safety), float(rho.margin), float(rho.goal)
    (2.0, 1.0, 1.0)
    """
    safety = safety_robustness(grid_map, xy, rho_min)
    return Robustness(safety=safety.rho_safety, margin=safety.margin,
                      goal=float(goal_robustness(xy, boxes, ordered=ordered)), rho_min=safety.rho_min,
                      distances=safety.distances, unicycle_safety=float(unicycle_safety))
