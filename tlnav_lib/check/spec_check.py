"""Independent check that a tracked trajectory satisfies the LTL spec.

The planner guarantees the *reference path* satisfies the spec; the MILP only follows it. This
module looks at the trajectory the controller actually produced and decides the spec again, with
code that shares nothing with the planner (no automaton, no product):

1. :func:`label_word` turns the zero-order-hold trajectory into its word of labels. Between
   samples the position is the exact quadratic ``p_k + v_k τ + a_k τ²/2``; every crossing of a
   region's boundary is found from the roots of those quadratics, so a region the vehicle enters
   and leaves between two samples still appears. The ``obstacle`` proposition (clearance below
   ``rho_min``) is *sampled*, not exact: at the samples, at every region breakpoint and at
   ``obstacle_samples`` equally spaced instants inside each step.
2. :func:`holds` evaluates LTL on the resulting ultimately periodic word ``u · v^ω``, one least or
   greatest fixpoint per subformula, bottom-up, without recursion on the formula's depth
   (:class:`LabelWord`, :func:`holds` and :func:`evaluate` live in :mod:`tlnav_lib.logic.words`,
   which the planning stage shares; they are re-exported here).
3. :func:`check_spec` / :func:`verify_trajectory` return a :class:`SpecVerdict` with witnesses
   (when each top-level goal is first reached) and a one-line :meth:`SpecVerdict.describe`.

The word is stutter-free: consecutive equal letters are merged, so ``X`` means "at the next
*change* of label" (the trajectory is a continuous-time signal; the planner's grid steps are not
the word's positions).

Examples
--------
>>> from tlnav_lib.world.maps import Box
>>> regions = {"g1": Box(9, 11, 1, 4), "g2": Box(5, 6, 1, 4)}
>>> x = [1.5, 5.5, 9.5]; y = [2.0, 2.0, 2.0]          # two 1 s steps at constant speed
>>> w = label_word(x, y, [4, 4, 4], [0, 0, 0], [0, 0], [0, 0], 1.0, regions)
>>> [sorted(a) for a in w.prefix + w.loop]
[[], ['g2'], [], ['g1']]
>>> check_spec("F(g1 & F g2)", w).satisfied
False
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from ..errors import ConfigError
from ..logic.ltl import OBSTACLE, Formula
from ..logic.words import LabelWord, TrajectoryError, evaluate, format_letter, holds
from ..world.maps import Box, GridMap

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..vehicle.trajectory import Trajectory

__all__ = [
    "LabelWord",
    "SpecVerdict",
    "TrajectoryError",
    "label_word",
    "holds",
    "evaluate",
    "check_spec",
    "verify_trajectory",
    "OBSTACLE_SAMPLES_PER_STEP",
]

#: Name of the clearance proposition (the spec language's, :data:`tlnav_lib.logic.ltl.OBSTACLE`).
_OBSTACLE = OBSTACLE
#: Interior instants per step at which the clearance to the walls is sampled.
OBSTACLE_SAMPLES_PER_STEP = 16
# A boundary crossing only matters where the other coordinate lies on the box's edge; roots
# further than this (m) from the edge segment are dropped. Extra breakpoints are harmless.
_EDGE_SLACK_M = 1e-6
# Samples must follow the ZOH dynamics to this tolerance (m, m/s), relative to the values' scale.
_DYNAMICS_RTOL = 1e-6
_DYNAMICS_ATOL = 1e-4


# ----------------------------------------------------------------------------------------
# The word of labels of a ZOH trajectory
# ----------------------------------------------------------------------------------------

def _region_boxes(regions) -> tuple[list[str], np.ndarray]:
    """Names and bounds ``(R, 4)`` = ``x_min, x_max, y_min, y_max`` of a name -> Box/Region map."""
    names, bounds = [], []
    for name, r in dict(regions).items():
        box = getattr(r, "box", r)
        if not isinstance(box, Box):
            raise TrajectoryError(f"region {name!r} must be a maps.Box (or have a .box), "
                                  f"got {type(r).__name__}")
        if name == _OBSTACLE:
            raise TrajectoryError(f"a region may not be named {_OBSTACLE!r}: that proposition "
                                  "is the clearance to the walls")
        names.append(str(name))
        bounds.append((box.x_min, box.x_max, box.y_min, box.y_max))
    return names, np.array(bounds, dtype=float).reshape(-1, 4)


def _as_arrays(x, y, vx, vy, ax, ay, dt):
    arr = {}
    for key, val in (("x", x), ("y", y), ("vx", vx), ("vy", vy), ("ax", ax), ("ay", ay)):
        a = np.asarray(val, dtype=float)
        if a.ndim != 1:
            raise TrajectoryError(f"{key} must be a 1-D array, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a))[0])
            raise TrajectoryError(f"{key}[{k}] = {a[k]} is not finite")
        arr[key] = a
    n = len(arr["x"])
    if n == 0:
        raise TrajectoryError("the trajectory has no samples")
    for key in ("y", "vx", "vy"):
        if len(arr[key]) != n:
            raise TrajectoryError(f"{key} has {len(arr[key])} samples but x has {n}")
    for key in ("ax", "ay"):
        if len(arr[key]) != n - 1:
            raise TrajectoryError(f"{key} must have one value per step ({n - 1}), got {len(arr[key])}")
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not (
            math.isfinite(dt) and dt > 0):
        raise TrajectoryError(f"dt must be a positive number of seconds, got {dt!r}")
    dt = float(dt)
    # The interior is computed from the ZOH curves and the sample letters from the arrays: they
    # must describe the same motion.
    for p, v, a, name in ((arr["x"], arr["vx"], arr["ax"], "x"), (arr["y"], arr["vy"], arr["ay"], "y")):
        if n < 2:
            break
        p_end = p[:-1] + v[:-1] * dt + 0.5 * a * dt * dt
        v_end = v[:-1] + a * dt
        for got, want, what in ((p[1:], p_end, name), (v[1:], v_end, "v" + name)):
            scale = _DYNAMICS_ATOL + _DYNAMICS_RTOL * np.maximum(np.abs(got), np.abs(want))
            bad = np.abs(got - want) > scale
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise TrajectoryError(
                    f"sample {k + 1} does not follow the zero-order-hold double integrator from "
                    f"sample {k}: {what} = {got[k]:.9g}, the dynamics give {want[k]:.9g} (dt = {dt:g} s)")
    return arr, dt


def _crossings(p0, v, a, lo, hi, q0, w, b, olo, ohi, dt):
    """Parameters ``τ ∈ (0, dt)`` where one axis's curve meets the lines ``lo`` and ``hi``.

    ``p0, v, a`` (H,) are the axis's position, velocity and acceleration; ``lo, hi`` (R,) the
    box bounds on that axis; ``q0, w, b`` and ``olo, ohi`` the other axis and its bounds. Only
    crossings where the other coordinate lies on the box's edge (within ``_EDGE_SLACK_M``) are
    kept. Returns step indices and parameters of the kept roots.
    """
    A = (0.5 * a)[:, None]  # (H, 1)
    B = v[:, None]
    ks, taus = [], []
    for c in (lo, hi):
        C = p0[:, None] - c[None, :]  # (H, R)
        disc = B * B - 4.0 * A * C
        ok = disc >= 0.0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        # Numerically stable pair of roots (also covers A = 0: q/A is ±inf there and dropped).
        q = -0.5 * (B + np.where(B >= 0.0, sq, -sq))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = q / A
            r2 = C / q
        for r in (r1, r2):
            keep = ok & np.isfinite(r) & (r > 0.0) & (r < dt)
            k, j = np.nonzero(keep)
            if len(k) == 0:
                continue
            tau = r[k, j]
            other = q0[k] + w[k] * tau + 0.5 * b[k] * tau * tau
            on_edge = (other >= olo[j] - _EDGE_SLACK_M) & (other <= ohi[j] + _EDGE_SLACK_M)
            ks.append(k[on_edge])
            taus.append(tau[on_edge])
    if not ks:
        return np.zeros(0, dtype=int), np.zeros(0)
    return np.concatenate(ks), np.concatenate(taus)


def _obstacle_mask(grid_map: GridMap, pts: np.ndarray, rho_min: float) -> np.ndarray:
    """``signed_distance(p) < rho_min - 1e-9`` for points ``(N, 2)``, exact at every point.

    The signed distance is 1-Lipschitz, so the (cached) distance at the cell centre decides most
    points; only those within a cell's half-diagonal of the threshold are measured exactly.
    """
    threshold = rho_min - 1e-9
    out = np.zeros(len(pts), dtype=bool)
    if len(pts) == 0:
        return out
    cells = grid_map.cells_of(pts)
    centres = grid_map.cell_centers(cells)
    gap = np.hypot(*(pts - centres).T)
    d_c = grid_map.centre_distance(cells)
    sure_in = d_c + gap < threshold
    unsure = ~sure_in & (d_c - gap < threshold)
    out[sure_in] = True
    if unsure.any():
        out[unsure] = grid_map.signed_distance(pts[unsure]) < threshold
    return out


def label_word(x: ArrayLike, y: ArrayLike, vx: ArrayLike, vy: ArrayLike, ax: ArrayLike, ay: ArrayLike, dt: float, regions: Mapping[str, Any], *, grid_map: GridMap | None = None,
               rho_min: float = 0.0, loop_start: int | None = None, t0: float = 0.0,
               obstacle_samples: int = OBSTACLE_SAMPLES_PER_STEP) -> LabelWord:
    """The stutter-free word of labels of a zero-order-hold trajectory.

    Parameters
    ----------
    x, y : array_like, shape (H+1,)
        Positions (m) at the samples ``t_k = t0 + k dt``.
    vx, vy : array_like, shape (H+1,)
        Velocities (m/s) at the samples.
    ax, ay : array_like, shape (H,)
        Accelerations (m/s²) held constant over ``[t_k, t_k + dt)``; over step ``k`` the position
        is ``p_k + v_k τ + a_k τ²/2``, ``τ ∈ [0, dt]``.
    dt : float
        Sampling period (s).
    regions : mapping
        Region name -> :class:`~tlnav_lib.world.maps.Box` (or a scenario ``Region``); closed boxes.
    grid_map : GridMap, optional
        The raw map; when given, the proposition ``obstacle`` holds where
        ``grid_map.signed_distance(p) < rho_min - 1e-9``.
    rho_min : float
        Clearance to the walls (m) below which ``obstacle`` holds.
    loop_start : int, optional
        None: the vehicle rests at the last sample forever (the word is ``w · (last letter)^ω``).
        ``m`` with ``0 <= m < H``: the motion from sample ``m`` to ``H`` repeats forever (sample
        ``H`` must equal sample ``m``, positions and velocities).
    t0 : float
        Time (s) of sample 0.
    obstacle_samples : int
        Interior instants per step at which ``obstacle`` is sampled (equally spaced).

    Returns
    -------
    LabelWord

    Raises
    ------
    TrajectoryError
        Bad shapes, non-finite values, samples that do not follow the ZOH dynamics, or a
        ``loop_start`` whose samples do not close the loop.

    Notes
    -----
    Regions are exact: for every step and region the parameters where the curve meets the
    box's four boundary lines (roots of the quadratics) and each axis's turning point (for
    tangencies) are breakpoints; the label is evaluated at every breakpoint, at the midpoint of
    every interval between consecutive breakpoints, and at the samples. Between breakpoints no
    region membership can change, so no letter is missed (up to floating-point round-off of the
    computed crossing points, which only matters for measure-zero touches). ``obstacle`` is
    sampled: it can be missed if the clearance dips below ``rho_min`` only between samples.
    """
    arr, dt = _as_arrays(x, y, vx, vy, ax, ay, dt)
    names, bounds = _region_boxes(regions)
    n_samples = len(arr["x"])
    H = n_samples - 1
    if loop_start is not None:
        if isinstance(loop_start, bool) or not isinstance(loop_start, (int, np.integer)) or not (
                0 <= loop_start < H):
            raise TrajectoryError(f"loop_start must be a sample index in [0, {H}), got {loop_start!r}")
        m = int(loop_start)
        for key in ("x", "y", "vx", "vy"):
            a, b = arr[key][m], arr[key][H]
            if abs(a - b) > _DYNAMICS_ATOL + _DYNAMICS_RTOL * max(abs(a), abs(b)):
                raise TrajectoryError(f"loop_start = {m}: sample {H} does not return to sample {m} "
                                      f"({key} = {b:.9g} vs {a:.9g}), so the motion cannot repeat")
    X, Y, VX, VY, AX, AY = (arr[k] for k in ("x", "y", "vx", "vy", "ax", "ay"))

    # Breakpoints inside the steps: boundary crossings, turning points, obstacle samples.
    ks, taus = [np.zeros(0, dtype=int)], [np.zeros(0)]
    if H > 0:
        x0, y0, vx0, vy0 = X[:-1], Y[:-1], VX[:-1], VY[:-1]
        if len(names):
            k1, t1 = _crossings(x0, vx0, AX, bounds[:, 0], bounds[:, 1],
                                y0, vy0, AY, bounds[:, 2], bounds[:, 3], dt)
            k2, t2 = _crossings(y0, vy0, AY, bounds[:, 2], bounds[:, 3],
                                x0, vx0, AX, bounds[:, 0], bounds[:, 1], dt)
            ks += [k1, k2]
            taus += [t1, t2]
        for v, a in ((vx0, AX), (vy0, AY)):
            with np.errstate(divide="ignore", invalid="ignore"):
                tv = -v / a
            keep = np.isfinite(tv) & (tv > 0.0) & (tv < dt)
            ks.append(np.flatnonzero(keep))
            taus.append(tv[keep])
        if grid_map is not None and obstacle_samples > 0:
            frac = np.arange(1, obstacle_samples + 1) / (obstacle_samples + 1)
            ks.append(np.repeat(np.arange(H), obstacle_samples))
            taus.append(np.tile(frac * dt, H))
        # Every step's own start (τ = 0) and end (τ = dt) delimit its intervals.
        ks += [np.arange(H), np.arange(H)]
        taus += [np.zeros(H), np.full(H, dt)]
    k_all = np.concatenate(ks)
    t_all = np.concatenate(taus)
    order = np.lexsort((t_all, k_all))
    k_all, t_all = k_all[order], t_all[order]
    if len(k_all):
        dup = np.zeros(len(k_all), dtype=bool)
        dup[1:] = (k_all[1:] == k_all[:-1]) & (t_all[1:] == t_all[:-1])
        k_all, t_all = k_all[~dup], t_all[~dup]
    # Evaluate at each node but the step's end (the next sample), then at the midpoint after it.
    starts = t_all < dt
    nxt = np.flatnonzero(starts) + 1
    node_k, node_t = k_all[starts], t_all[starts]
    mid_t = 0.5 * (node_t + t_all[nxt])
    ev_k = np.concatenate([np.stack([node_k, node_k], axis=1).ravel(), [H]])
    ev_t = np.concatenate([np.stack([node_t, mid_t], axis=1).ravel(), [0.0]])
    at_sample = ev_t == 0.0
    kk = np.minimum(ev_k, max(H - 1, 0))
    if H > 0:
        px = X[kk] + VX[kk] * ev_t + 0.5 * AX[kk] * ev_t * ev_t
        py = Y[kk] + VY[kk] * ev_t + 0.5 * AY[kk] * ev_t * ev_t
    else:
        px, py = X[kk].copy(), Y[kk].copy()
    # Samples take the given values exactly (not the curve's end point).
    px[at_sample], py[at_sample] = X[ev_k[at_sample]], Y[ev_k[at_sample]]

    labels = ((px[:, None] >= bounds[None, :, 0]) & (px[:, None] <= bounds[None, :, 1])
              & (py[:, None] >= bounds[None, :, 2]) & (py[:, None] <= bounds[None, :, 3]))
    all_names = list(names)
    if grid_map is not None:
        obst = _obstacle_mask(grid_map, np.stack([px, py], axis=1), float(rho_min))
        labels = np.concatenate([labels, obst[:, None]], axis=1)
        all_names.append(_OBSTACLE)
    # Region membership is constant between breakpoints, so a letter seen at a midpoint holds
    # right after the breakpoint before it: report that time. Not so when the (sampled) obstacle
    # bit changed: then the midpoint is the first instant known to carry the letter.
    start_t = ev_t.copy()
    mids = np.arange(1, len(ev_t) - 1, 2)
    exact_change = np.ones(len(mids), dtype=bool)
    if grid_map is not None:
        exact_change = labels[mids, -1] == labels[mids - 1, -1]
    start_t[mids[exact_change]] = ev_t[mids[exact_change] - 1]
    times = t0 + ev_k * dt + start_t

    if loop_start is None:
        pre_idx = np.arange(len(ev_k) - 1)
        loop_idx = np.array([len(ev_k) - 1])
    else:
        pre_idx = np.flatnonzero(ev_k < loop_start)
        loop_idx = np.flatnonzero((ev_k >= loop_start) & (ev_k < H))
    return _collapse(labels, times, ev_k, pre_idx, loop_idx, all_names)


def _runs(rows: np.ndarray) -> np.ndarray:
    """Indices of the first row of each run of equal consecutive rows."""
    if len(rows) == 0:
        return np.zeros(0, dtype=int)
    change = np.ones(len(rows), dtype=bool)
    change[1:] = np.any(rows[1:] != rows[:-1], axis=1)
    return np.flatnonzero(change)


def _collapse(labels, times, steps, pre_idx, loop_idx, names) -> LabelWord:
    """Stutter-collapse ``labels[pre_idx] · labels[loop_idx]^ω`` into a :class:`LabelWord`."""
    loop = loop_idx[_runs(labels[loop_idx])]
    if len(loop) > 1 and np.array_equal(labels[loop[-1]], labels[loop[0]]):
        loop = loop[:-1]  # the last run wraps around into the first
    pre = pre_idx[_runs(labels[pre_idx])]
    loop_first = [int(i) for i in loop]
    if len(pre) and np.array_equal(labels[pre[-1]], labels[loop[0]]):
        # The prefix's last run continues into the loop: it first occurs in the prefix.
        loop_first[0] = int(pre[-1])
        pre = pre[:-1]
    name_arr = np.array(names, dtype=object)

    def letter(i):
        return frozenset(name_arr[labels[i]].tolist())

    first = [int(i) for i in pre] + loop_first
    return LabelWord(
        prefix=tuple(letter(i) for i in pre),
        loop=tuple(letter(i) for i in loop),
        times=tuple(float(times[i]) for i in first),
        steps=tuple(int(steps[i]) for i in first),
    )

# ----------------------------------------------------------------------------------------
# Verdicts
# ----------------------------------------------------------------------------------------

def _top_conjuncts(f: Formula) -> list[Formula]:
    out, stack = [], [f]
    while stack:
        g = stack.pop()
        if g.op == "&":
            stack.extend(reversed(g.children))
        else:
            out.append(g)
    return out


@dataclass(frozen=True)
class SpecVerdict:
    """Whether a trajectory's word satisfies the spec, with evidence.

    Attributes
    ----------
    satisfied : bool
        The word satisfies the spec.
    spec : str
        The spec as given (or printed, for a Formula).
    witnesses : tuple of (str, float or None, int or None)
        For each top-level conjunct ``F φ`` or ``ψ U φ``: its text, the time (s) and sample index
        of the first position where its goal ``φ`` holds, or ``None, None`` when it never does.
    word : LabelWord
        The word the spec was checked on.
    invariant_failures : tuple of (str, float, int)
        For each top-level conjunct ``G φ`` that fails: its text and the time (s) and sample
        index of the first position where ``φ`` does not hold.
    """

    satisfied: bool
    spec: str
    witnesses: tuple
    word: LabelWord
    invariant_failures: tuple = field(default=())

    def to_json(self) -> dict:
        """Plain JSON types (times in seconds, letters as sorted lists of names)."""
        return {
            "satisfied": bool(self.satisfied),
            "spec": self.spec,
            "witnesses": [{"formula": s, "time_s": t, "step": k} for s, t, k in self.witnesses],
            "invariant_failures": [{"formula": s, "time_s": t, "step": k}
                                   for s, t, k in self.invariant_failures],
            "word": self.word.to_json(),
        }

    def describe(self) -> str:
        """One line for a person: what was satisfied, or the first reason the spec fails."""
        if self.satisfied:
            return f"spec {self.spec!r} holds on the tracked trajectory (word {self.word})"
        if self.invariant_failures:
            text, t, k = self.invariant_failures[0]
            letter = _letter_at(self.word, t, k)
            return (f"spec {self.spec!r} violated: {text} fails first at {_when(t, k)}"
                    f"{f', where the label is {letter}' if letter else ''}")
        missing = [s for s, t, _ in self.witnesses if t is None]
        if missing:
            return (f"spec {self.spec!r} violated: the goal of {missing[0]} is never reached "
                    f"(word {self.word})")
        return f"spec {self.spec!r} violated by the word of labels {self.word}"


def _when(t, k) -> str:
    if t is None:
        return "a letter of the word"
    return f"t = {t:.3f} s (step {k})"


def _letter_at(word: LabelWord, t, k) -> str:
    for a, ta, ka in zip(word.letters, word.times, word.steps):
        if ta == t and ka == k:
            return format_letter(a)
    return ""


def check_spec(spec: str | Formula, word: LabelWord) -> SpecVerdict:
    """Decide ``spec`` on ``word`` and collect the witnesses of its top-level goals.

    Parameters
    ----------
    spec : str or Formula
        The LTL spec (strings parsed with :func:`tlnav_lib.logic.ltl.parse_ltl`).
    word : LabelWord
        E.g. from :func:`label_word`.

    Returns
    -------
    SpecVerdict
        Never raises on a violation; the caller decides what to do with it.

    Raises
    ------
    ConfigError
        ``spec`` is neither text nor a Formula, or ``word`` is not a :class:`LabelWord`.
    """
    if not isinstance(spec, (str, Formula)):
        raise ConfigError(f"check_spec's argument spec must be an LTL formula (str or Formula), got {type(spec).__name__}")
    if not isinstance(word, LabelWord):
        raise ConfigError(f"check_spec's argument word must be a LabelWord (e.g. from label_word), got "
                          f"{type(word).__name__}")
    val = evaluate(spec, word)
    f = val["formula"]
    text = spec if isinstance(spec, str) else str(f)
    witnesses, failures = [], []
    for g in _top_conjuncts(f):
        if g.op in ("F", "U"):
            goal = val[id(g.children[-1])]
            hits = np.flatnonzero(goal)
            if len(hits):
                i = int(hits[0])
                witnesses.append((str(g), word.times[i], word.steps[i]))
            else:
                witnesses.append((str(g), None, None))
        elif g.op == "G":
            bad = np.flatnonzero(~val[id(g.children[0])])
            if len(bad):
                i = int(bad[0])
                failures.append((str(g), word.times[i], word.steps[i]))
    return SpecVerdict(
        satisfied=bool(val[id(f)][0]),
        spec=text,
        witnesses=tuple(witnesses),
        word=word,
        invariant_failures=tuple(failures),
    )


def verify_trajectory(spec: str | Formula, trajectory: Trajectory | Any, regions: Mapping, *, grid_map: GridMap | None,
                      rho_min: float, dt: float, loop_start: int | None = None) -> SpecVerdict:
    """Check a tracked trajectory against the spec (label word + LTL evaluation).

    Parameters
    ----------
    spec : str or Formula
        The user's LTL spec.
    trajectory : Trajectory
        The flown samples (:class:`tlnav_lib.vehicle.trajectory.Trajectory`; its ``t[0]`` is the
        start time). A result that carries one (``TrackingResult``, ``StlMilpResult``,
        ``PipelineResult``: its ``trajectory``) is read through it.
    regions : mapping
        Region name -> Box or Region.
    grid_map : GridMap or None
        The raw map for the ``obstacle`` proposition (None: ``obstacle`` never holds).
    rho_min : float
        Required clearance to the walls, metres.
    dt : float
        Sampling period, seconds.
    loop_start : int, optional
        See :func:`label_word`.

    Returns
    -------
    SpecVerdict
    """
    tr = getattr(trajectory, "trajectory", trajectory)
    t = getattr(tr, "t", None)
    t0 = float(np.asarray(t, dtype=float)[0]) if t is not None and len(t) else 0.0
    word = label_word(tr.x, tr.y, tr.vx, tr.vy, tr.ax, tr.ay, dt, regions, grid_map=grid_map,
                      rho_min=rho_min, loop_start=loop_start, t0=t0)
    return check_spec(spec, word)
