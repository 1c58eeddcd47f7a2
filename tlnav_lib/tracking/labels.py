"""Label-preserving tracking: the bounds that make the tracked motion pass the reference's labels.

The LTL stage returns a reference path ``τ_0..τ_H`` whose label word (the set of regions each
waypoint is in) satisfies the spec. An LTL formula without ``X`` cannot tell a word from a
stuttered copy of it, so the tracked motion satisfies every ``X``-free spec the reference satisfies
if the labels it passes through, in order, are the reference's labels with repeats allowed. This
module turns that into linear bounds on the tracking MILP's samples ``y_k`` and on the Bézier
control points ``c_k = y_k + v_k dt/2`` of the exact zero-order-hold arcs (over one step the
double integrator's position is the quadratic Bézier curve ``y_k, c_k, y_{k+1}``). Regions are
closed axis-aligned boxes: a point is in region ``r`` when it lies in ``r``'s closed box, as for the
transition system's cell centres.

With ``L_k`` the label of ``τ_k`` and ``D_k = L_k Δ L_{k+1}`` the regions that change on step ``k``:

* **samples**: ``y_k`` lies in every region of ``L_k`` (by ``tol``); for a region of ``D_{k-1}`` or
  ``D_k`` not in ``L_k`` it lies outside, beyond the side of the box that ``τ_k`` is furthest
  outside of. So ``y_k`` has exactly the label ``L_k`` (the regions not named here are kept out by
  the segment bounds below).
* **segments**: ``y_k``, ``y_{k+1}`` and ``c_k`` lie in every region of ``L_k ∩ L_{k+1}``, and
  beyond one common side of every region in neither label (the side both waypoints are furthest
  outside of). The arc lies in the convex hull of its three control points, so along the whole
  step those regions keep their membership.
* **crossings**: for a region ``r`` of ``D_k`` the control point ``c_k`` lies inside ``r`` on the
  three sides other than the crossing side ``σ`` (the side ``τ`` is outside of). Along the arc the
  signed distance to each side line of ``r`` is a quadratic in Bernstein form with coefficients
  at ``y_k, c_k, y_{k+1}``; by the variation-diminishing property it changes sign at most as often as
  its coefficients. Entering ``r``: every side's coefficients are ``(·, ≥0, ≥0)`` or ``(<0, ·, ≥0)``,
  so the arc's time inside each side's half-plane is one interval ending at the step's end, and so
  is their intersection: the arc enters ``r`` once and stays. Leaving is the mirror image.

With one region changing per step the tracked label word is then a stuttered copy of the
reference's. When several regions change on one step (regions sharing an edge), each still changes
once, but their order inside the step is not fixed: an intermediate label (e.g. on the shared
edge of two closed boxes, in both) may appear; the independent check of the result
(:mod:`tlnav_lib.check.spec_check`) judges the word actually flown.

**Moved changes.** Nothing above needs a label to be its waypoint's own: the bounds hold for any
labels ``L_k`` whose word with repeats removed is the reference's. Where the safe corridor does not
reach a label on the step the reference changes it (a region's edge closer than ``rho_min`` to a
wall), :func:`label_changes` lists how each change may move a few steps (in order, never across the
lasso's loop point) and :meth:`LabelChanges.bounds` gives the bounds of the moved labels; the
tracking MILP picks the steps with its box sequence (``MilpSettings.label_shift_steps``).

Everything is vectorised over waypoints and regions; the bounds are plain arrays, added to the
MILP as variable bounds (samples) and one block of inequalities (control points).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

import numpy as np

from ..errors import InfeasibleError
from ..planning.reference import Goal, deepest_in_visit, labels_of
from ..world.maps import Box

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["Goal", "LabelBounds", "LabelChanges", "deepest_in_visit", "label_bounds", "label_changes", "labels_of"]


@dataclass(frozen=True)
class LabelBounds:
    """Per-step bounds that keep the tracked motion in the reference's labels.

    Attributes
    ----------
    names : tuple of str
        Region names, the columns of ``labels``.
    labels : bool ndarray, shape (N, R)
        ``labels[k, r]``: waypoint ``τ_k`` is in region ``names[r]``.
    sample : ndarray, shape (N, 4)
        ``[x_lo, x_hi, y_lo, y_hi]`` (m, ±inf where free) for each sample ``y_k``: sample and both
        adjacent segment bounds intersected.
    control : ndarray, shape (N - 1, 4)
        The same for the Bézier control point ``c_k`` of step ``k``.
    changes : int ndarray, shape (N - 1,)
        Number of regions that change membership on each step.
    control_closed : ndarray, shape (N - 1, 4), optional
        ``control`` with the closed boxes (no ``tol``). A point given exactly (the start) needs no
        solver tolerance: where it meets these, the tracking MILP widens step 0's control bounds
        to hold it (the start may lie on a region's edge, as its closed box's label says).
    """

    names: tuple
    labels: np.ndarray
    sample: np.ndarray
    control: np.ndarray
    changes: np.ndarray
    control_closed: np.ndarray | None = None

    def control_from(self, start: ArrayLike) -> np.ndarray:
        """``control`` with step 0's bounds widened to hold ``start`` where it meets them in the closed boxes.

        Step 0's control point is the start itself when the motion starts there at rest; the arc
        of step 0 is then in the closed boxes of its label (the start is, by ``control_closed``,
        and the rest of the arc by the bounds with ``tol``), so the label is kept.

        Parameters
        ----------
        start : array_like, shape (2,)
            The start (m), the control point of step 0.
        """
        c = self.control
        if self.control_closed is None or len(c) == 0:
            return c
        p = np.asarray(start, dtype=float).reshape(2)
        lo, hi = self.control_closed[0, [0, 2]], self.control_closed[0, [1, 3]]
        if not ((p >= lo).all() and (p <= hi).all()):
            return c
        c = c.copy()
        c[0, [0, 2]] = np.minimum(c[0, [0, 2]], p)
        c[0, [1, 3]] = np.maximum(c[0, [1, 3]], p)
        return c

    def label(self, k: int) -> frozenset:
        """Region names of waypoint ``k``.

        Parameters
        ----------
        k : int
            Waypoint index.
        """
        return frozenset(n for n, b in zip(self.names, self.labels[k]) if b)

    def window(self, offset: int, steps: int) -> "LabelBounds":
        """The bounds of samples ``offset .. offset + steps`` (a window of a long horizon).

        Parameters
        ----------
        offset : int
            First sample of the window.
        steps : int
            Steps in the window (``steps + 1`` samples).
        """
        sl = slice(offset, offset + steps + 1)
        closed = None if self.control_closed is None else self.control_closed[offset : offset + steps]
        return LabelBounds(self.names, self.labels[sl], self.sample[sl], self.control[offset : offset + steps],
                           self.changes[offset : offset + steps], closed)


def _boxes(regions: Mapping[str, Box]) -> tuple[tuple, np.ndarray]:
    names = tuple(regions)
    arr = np.array([[b.x_min, b.x_max, b.y_min, b.y_max] for b in regions.values()], dtype=float).reshape(-1, 4)
    return names, arr


def _outside(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``(N, R, 4)`` how far (m) each point lies beyond each side of each box: left, right, below, above."""
    return np.stack([r[None, :, 0] - p[:, None, 0], p[:, None, 0] - r[None, :, 1],
                     r[None, :, 2] - p[:, None, 1], p[:, None, 1] - r[None, :, 3]], axis=-1)


def _apply_inside(b: np.ndarray, mask: np.ndarray, r: np.ndarray, tol: float, open_side=None) -> None:
    """Intersect bounds ``b`` (N, 4) with every box ``r`` (R, 4) where ``mask`` (N, R), shrunk by tol.

    ``open_side`` (N, R) int: that side of the box is not enforced (-1: none).
    """
    lo = r + np.array([tol, -tol, tol, -tol])  # (R, 4) shrunk box
    for s, (fn, col) in enumerate(((np.maximum, 0), (np.minimum, 1), (np.maximum, 2), (np.minimum, 3))):
        m = mask if open_side is None else mask & (open_side != s)
        val = np.where(m, lo[None, :, col], -np.inf if fn is np.maximum else np.inf)
        red = val.max(axis=1) if fn is np.maximum else val.min(axis=1)
        b[:, col] = fn(b[:, col], red)


def _apply_outside(b: np.ndarray, mask: np.ndarray, side: np.ndarray, r: np.ndarray, tol: float) -> None:
    """Keep bounds ``b`` (N, 4) beyond side ``side`` (N, R) of box ``r`` where ``mask`` (N, R)."""
    # side 0 (left of r): x <= r.x_min - tol; 1: x >= r.x_max + tol; 2: y <= r.y_min - tol; 3: y >= r.y_max + tol
    for s, col, fn, val in ((0, 1, np.minimum, r[:, 0] - tol), (1, 0, np.maximum, r[:, 1] + tol),
                            (2, 3, np.minimum, r[:, 2] - tol), (3, 2, np.maximum, r[:, 3] + tol)):
        m = mask & (side == s)
        v = np.where(m, val[None, :], np.inf if fn is np.minimum else -np.inf)
        red = v.min(axis=1) if fn is np.minimum else v.max(axis=1)
        b[:, col] = fn(b[:, col], red)


def _anchors(ref: np.ndarray, regions: Mapping[str, Box], at: np.ndarray, lab: np.ndarray) -> np.ndarray:
    """``(M, 2)``: for each query (waypoint ``at[i]``, label ``lab[i]``) the nearest waypoint that has that label.

    The sides the bounds keep a sample beyond (which side of a region it is outside of, which side an
    arc crosses) are read off a point that has the sample's label. A waypoint's label need not be
    the closed boxes holding it: a re-timed path's in-between waypoints take the label of the nearer
    grid cell (:func:`tlnav_lib.planning.reference.retime`), and where a region is not aligned with
    the cells such a waypoint lies inside a region its label is out of (or the converse). Its
    sides would then be read from the wrong place (a region "between" two waypoints that are both
    out of it, while one of them is in the box). The nearest waypoint (by index, the later on a
    tie, as ``retime`` takes the later cell at a move's midpoint) whose boxes give exactly that
    label is its grid cell, or an in-between waypoint closer to it; with none, the waypoint itself.
    """
    at = np.asarray(at, dtype=np.int64)
    out = ref[at].copy()
    if len(at) == 0 or lab.shape[1] == 0:
        return out
    geo = labels_of(ref, regions)
    idx = np.arange(len(ref))
    uniq, inv = np.unique(lab, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    for u in range(len(uniq)):
        q = np.flatnonzero(inv == u)
        ok = (geo == uniq[u][None, :]).all(axis=1)
        if not ok.any():
            continue
        prev = np.maximum.accumulate(np.where(ok, idx, -1))
        nxt = np.minimum.accumulate(np.where(ok, idx, len(ref))[::-1])[::-1]
        k = at[q]
        p, n = prev[k], nxt[k]
        dp = np.where(p >= 0, k - p, np.iinfo(np.int64).max)
        dn = np.where(n < len(ref), n - k, np.iinfo(np.int64).max)
        out[q] = ref[np.where(dn <= dp, np.minimum(n, len(ref) - 1), np.maximum(p, 0))]
    return out


def _pair_bounds(pa: np.ndarray, pb: np.ndarray, la: np.ndarray, lb: np.ndarray, r: np.ndarray,
                 tol: float) -> tuple:
    """The bounds one step puts on its two samples and its control point, vectorised over M steps.

    ``pa``, ``pb`` (M, 2) are points with the step's two labels (its waypoints, or :func:`_anchors`'
    points where a waypoint's boxes are not its label), ``la``, ``lb`` (M, R) the labels its two
    samples must have, ``r`` (R, 4) the region boxes. Returns ``(start, end, control, thin)``: the
    bounds (M, 4) of the first sample, the second sample and the control point (see the module
    docstring), and ``thin`` (M, R), a region in neither label that no common side keeps the two
    points out of (the bound is kept, on the side they are least inside of).
    """
    m = len(pa)
    free = np.tile([-np.inf, np.inf, -np.inf, np.inf], (m, 1)).astype(float)
    out_a, out_b = _outside(pa, r), _outside(pb, r)  # (M, R, 4)
    side_a, side_b = np.argmax(out_a, axis=-1), np.argmax(out_b, axis=-1)
    both, neither, change = la & lb, ~la & ~lb, la != lb
    # the segment: regions held at both ends, and one common side of regions held at neither end
    seg = free.copy()
    _apply_inside(seg, both, r, tol)
    common = np.minimum(out_a, out_b)
    side = np.argmax(common, axis=-1)
    gap = np.take_along_axis(common, side[..., None], axis=-1)[..., 0]
    thin = neither & (gap < -1e-9)
    _apply_outside(seg, neither, side, r, tol)
    # the control point: the segment's bounds, and inside every changing region but on its crossing side
    control = seg.copy()
    cross = np.where(~la & lb, side_a, side_b)
    _apply_inside(control, change, r, tol, open_side=cross)
    # the samples: inside their own regions, outside the changing regions they are not in (beyond
    # the side their waypoint is furthest outside of, the crossing side), and in the segment's bounds
    ends = []
    for lab, far in ((la, side_a), (lb, side_b)):
        e = free.copy()
        _apply_inside(e, lab, r, tol)
        _apply_outside(e, change & ~lab, far, r, tol)
        e[:, [0, 2]] = np.maximum(e[:, [0, 2]], seg[:, [0, 2]])
        e[:, [1, 3]] = np.minimum(e[:, [1, 3]], seg[:, [1, 3]])
        ends.append(e)
    return ends[0], ends[1], control, thin


def label_bounds(reference: ArrayLike, regions: Mapping[str, Box], *, tol: float = 1e-6, labels: ArrayLike | None=None,
                 strict: bool = True) -> LabelBounds:
    """The label-preserving bounds of a reference path (see the module docstring).

    Parameters
    ----------
    reference : array_like, shape (N, 2)
        Reference waypoints ``τ_k`` (m).
    regions : mapping of str to Box
        The scenario's named regions.
    tol : float
        How far (m) inside or outside a region a bounded point must be (the solver's tolerance).
    labels : bool array_like, shape (N, R), optional
        The waypoints' labels, if not the closed boxes holding them (e.g. in-between waypoints of a
        re-timed path take the nearer grid cell's label, not both labels of a shared edge).
    strict : bool
        Refuse a region thinner than the grid between two waypoints (below). False keeps the
        bounds instead (for labels moved off their waypoints, see :meth:`LabelChanges.bounds`).

    Returns
    -------
    LabelBounds

    Raises
    ------
    InfeasibleError
        A region thinner than the grid lies between two consecutive waypoints that are both outside
        it (the grid never saw it, so no label-preserving motion follows that step).
    """
    ref = np.asarray(reference, dtype=float).reshape(-1, 2)
    n = len(ref)
    names, r = _boxes(regions)
    inside = labels_of(ref, regions) if labels is None else np.asarray(labels, dtype=bool).reshape(n, len(names))
    free = np.tile([-np.inf, np.inf, -np.inf, np.inf], (n, 1)).astype(float)
    sample = free.copy()
    control = free[:-1].copy()
    if len(names) == 0 or n == 0:
        return LabelBounds(names, inside, sample, control, np.zeros(max(n - 1, 0), dtype=np.int64))
    anchor = ref if labels is None else _anchors(ref, regions, np.arange(n), inside)
    start, end, control, thin = _pair_bounds(anchor[:-1], anchor[1:], inside[:-1], inside[1:], r, tol)
    if strict and thin.any():
        k, q = np.argwhere(thin)[0]
        raise InfeasibleError(
            f"region '{names[q]}' {list(map(float, r[q]))} lies between reference waypoints {k} "
            f"({ref[k, 0]:g}, {ref[k, 1]:g}) and {k + 1} ({ref[k + 1, 0]:g}, {ref[k + 1, 1]:g}) although neither "
            "is in it: it is thinner than a grid cell, so the planner's labels miss it; make it at least one "
            "cell wide and aligned with the cells"
        )
    # y_k starts step k and ends step k - 1: both steps' bounds
    _apply_inside(sample, inside, r, tol)
    for rows, b in ((slice(None, -1), start), (slice(1, None), end)):
        sample[rows, [0, 2]] = np.maximum(sample[rows, [0, 2]], b[:, [0, 2]])
        sample[rows, [1, 3]] = np.minimum(sample[rows, [1, 3]], b[:, [1, 3]])
    change = inside[:-1] != inside[1:]
    closed = _pair_bounds(anchor[:1], anchor[1:2], inside[:1], inside[1:2], r, 0.0)[2] if n > 1 else None
    if closed is not None:
        closed = np.vstack([closed, control[1:]])  # only step 0's are read (control_from)
    return LabelBounds(names, inside, sample, control, change.sum(axis=1).astype(np.int64), closed)


@dataclass(frozen=True)
class LabelChanges:
    """The reference's label changes and the steps each may move to (see :func:`label_changes`).

    The reference's label word, with repeats removed, is ``λ_0 λ_1 … λ_m``; change ``j`` (from
    ``λ_j`` to ``λ_{j+1}``) happens on step ``steps[j]`` (between waypoints ``steps[j]`` and
    ``steps[j] + 1``). A tracked motion whose change ``j`` happens on any step ``s_j`` of
    ``lo[j] .. hi[j]``, with ``s_0 < s_1 < …``, passes the same labels in the same order, so the
    module's bounds, written for the moved labels (:meth:`LabelChanges.bounds`), keep the guarantee.

    Attributes
    ----------
    reference : ndarray, shape (N, 2)
        The reference waypoints (m).
    regions : mapping of str to Box
        The regions, in the order of the label columns.
    labels : bool ndarray, shape (N, R)
        The reference's labels.
    steps, lo, hi : int ndarray, shape (m,)
        The step of each change in the reference, and the first and last step it may move to.
    tol : float
        As for :func:`label_bounds` (m).
    phase_step, phase_from, phase_to : int ndarray, shape (M,)
        Every admissible (step ``k``, block of sample ``k``, block of sample ``k + 1``); the two
        blocks are equal (the step keeps its label) or consecutive (the step makes that change).
    phase_start, phase_end : ndarray, shape (M, 4)
        The bounds ``[x_lo, x_hi, y_lo, y_hi]`` (m) that phase puts on its step's first and second
        sample (:func:`label_bounds`' bounds of one step).
    """

    reference: np.ndarray
    regions: Mapping
    labels: np.ndarray
    steps: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tol: float
    phase_step: np.ndarray
    phase_from: np.ndarray
    phase_to: np.ndarray
    phase_start: np.ndarray
    phase_end: np.ndarray

    def letters(self) -> np.ndarray:
        """``(m + 1, R)`` bool: the labels ``λ_0 … λ_m`` of the blocks."""
        return self.labels[np.concatenate([[0], self.steps + 1]).astype(int)]

    def retimed(self, switch_steps: ArrayLike) -> np.ndarray:
        """``(N, R)`` bool: the labels with change ``j`` on step ``switch_steps[j]``.

        Parameters
        ----------
        switch_steps : int array_like, shape (m,)
            Strictly increasing steps, each within ``lo[j] .. hi[j]``.
        """
        s = np.asarray(switch_steps, dtype=np.int64).reshape(len(self.steps))
        if len(s) and ((s < self.lo).any() or (s > self.hi).any() or (np.diff(s) < 1).any()):
            raise ValueError(f"switch steps {s.tolist()} are not increasing inside their windows")
        block = np.searchsorted(s, np.arange(len(self.labels)), side="left")  # changes before each sample
        return self.letters()[block]

    def bounds(self, switch_steps: ArrayLike) -> LabelBounds:
        """The :class:`LabelBounds` of the labels with the changes on ``switch_steps`` (see :meth:`retimed`).

        Parameters
        ----------
        switch_steps : int array_like, shape (m,)
            As for :meth:`LabelChanges.retimed`.
        """
        return label_bounds(self.reference, self.regions, tol=self.tol, labels=self.retimed(switch_steps),
                            strict=False)


def label_changes(reference: ArrayLike, regions: Mapping[str, Box], labels: ArrayLike, *, shift: int,
                  pins: ArrayLike = (), tol: float = 1e-6) -> LabelChanges:
    """The label changes of a reference and the phases of each step when each may move ``shift`` steps.

    Parameters
    ----------
    reference : array_like, shape (N, 2)
        Reference waypoints (m).
    regions : mapping of str to Box
        The regions (the columns of ``labels``).
    labels : bool array_like, shape (N, R)
        The waypoints' labels (e.g. ``LabelBounds.labels``).
    shift : int
        How many steps before or after the reference's step a change may happen (0: none).
    pins : int array_like
        Samples whose label must stay the reference's (a goal's visit, the lasso's loop point): no
        change moves across them.
    tol : float
        As for :func:`label_bounds` (m).

    Returns
    -------
    LabelChanges
    """
    ref = np.asarray(reference, dtype=float).reshape(-1, 2)
    lab = np.asarray(labels, dtype=bool).reshape(len(ref), -1)
    H = len(ref) - 1
    steps = np.flatnonzero((lab[:-1] != lab[1:]).any(axis=1)).astype(np.int64)
    lo = np.maximum(steps - int(shift), 0)
    hi = np.minimum(steps + int(shift), H - 1)
    for p in np.unique(np.asarray(pins, dtype=np.int64)):
        before = steps < p  # a change before the pinned sample stays before it, one after stays after it
        hi = np.where(before, np.minimum(hi, p - 1), hi)
        lo = np.where(before, lo, np.maximum(lo, p))
    # changes j < j' keep at least j' - j steps apart: tighten the windows to what an increasing
    # sequence can reach
    m = len(steps)
    idx = np.arange(m)
    lo = np.maximum.accumulate(lo - idx) + idx if m else lo
    hi = (np.minimum.accumulate((hi - idx)[::-1])[::-1] + idx) if m else hi
    i = np.arange(H + 1)
    jmin = np.searchsorted(hi, i, side="left")  # changes that must have happened before sample i
    jmax = np.searchsorted(lo, i, side="left")  # changes that may have happened before sample i
    phases = [(k, j, j) for k in range(H)  # steps that keep block j's label
              for j in range(max(jmin[k], jmin[k + 1]), min(jmax[k], jmax[k + 1]) + 1)]
    phases += [(k, j, j + 1) for j in range(m) for k in range(int(lo[j]), int(hi[j]) + 1)]  # change j on step k
    ks, a, b = np.array(sorted(phases), dtype=np.int64).reshape(-1, 3).T
    _, r = _boxes(regions)
    letters = lab[np.concatenate([[0], steps + 1]).astype(int)]
    if len(r) and len(ks):
        start, end, _, _ = _pair_bounds(_anchors(ref, regions, ks, letters[a]), _anchors(ref, regions, ks + 1, letters[b]),
                                        letters[a], letters[b], r, tol)
    else:
        start = end = np.tile([-np.inf, np.inf, -np.inf, np.inf], (len(ks), 1)).astype(float)
    return LabelChanges(ref, regions, lab, steps, lo, hi, float(tol), ks, a, b, start, end)
