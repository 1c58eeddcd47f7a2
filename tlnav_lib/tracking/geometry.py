"""The geometry of the tracking MILP's safe corridor, before any row is written.

The fewest-change chain of safe boxes along the reference (``_chain``), the label changes moved
where the corridor misses a label (``_label_shift``), each segment's candidate boxes
(``_candidates``, ``_check_geometry``), the goals' visits and depths, and the messages
that name a passage too narrow for ``rho_min``. Private to :mod:`tlnav_lib.tracking`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, InfeasibleError
from ..world.maps import Box, GridMap
from .corridor import FreeBoxes
from .labels import deepest_in_visit
from .settings import MilpSettings

__all__: list[str] = []  # private helpers of the tracking MILP (tlnav_lib.tracking.milp)


@dataclass(frozen=True)
class _Goal:
    name: str
    box: Box
    index: int
    margin: float | None = None  # how deep (m) the visit must go; None: MilpSettings.goal_margin_m


def _ends_in(goals, ref) -> bool:
    """Whether the last goal holds the reference's end (it must then hold the trajectory's end)."""
    return bool(goals) and bool(goals[-1].box.contains(ref[-1])[0])


def _fmt(p) -> str:
    return f"({p[0]:.1f}, {p[1]:.1f})"


def _overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether boxes a (n,4) and b (m,4) intersect: (n, m) bool."""
    return (
        (np.maximum(a[:, None, 0], b[None, :, 0]) <= np.minimum(a[:, None, 1], b[None, :, 1]))
        & (np.maximum(a[:, None, 2], b[None, :, 2]) <= np.minimum(a[:, None, 3], b[None, :, 3]))
    )


def _box_meets(boxes: np.ndarray, g: Box) -> np.ndarray:
    return (
        (np.maximum(boxes[:, 0], g.x_min) <= np.minimum(boxes[:, 1], g.x_max))
        & (np.maximum(boxes[:, 2], g.y_min) <= np.minimum(boxes[:, 3], g.y_max))
    )


def _in_box(boxes: np.ndarray, p) -> np.ndarray:
    return (boxes[:, 0] <= p[0]) & (p[0] <= boxes[:, 1]) & (boxes[:, 2] <= p[1]) & (p[1] <= boxes[:, 3])


def _points_in(boxes: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Whether points p (N,2) lie in the closed boxes (B,4): (B, N) bool."""
    return (
        (p[None, :, 0] >= boxes[:, None, 0])
        & (p[None, :, 0] <= boxes[:, None, 1])
        & (p[None, :, 1] >= boxes[:, None, 2])
        & (p[None, :, 1] <= boxes[:, None, 3])
    )


def _passage(msg: str, k: int) -> InfeasibleError:
    """An InfeasibleError for a passage too narrow for rho_min at reference step ``k``.

    ``kind = "passage"`` and ``step = k`` let the pipeline block that place on the planning grid
    and look for another route.
    """
    err = InfeasibleError(msg)
    err.kind, err.step = "passage", int(k)
    return err


def _narrowest(fb, ref, k, reach: int = 3) -> int:
    """The waypoint within ``reach`` steps of ``k`` whose widest free box is the narrowest (the passage)."""
    js = np.arange(max(0, k - reach), min(len(ref), k + reach + 2))
    raw = fb.bounds
    held = _points_in(raw, ref[js])  # (B, J)
    side = np.minimum(raw[:, 1] - raw[:, 0], raw[:, 3] - raw[:, 2])[:, None]
    width = np.where(held, side, -np.inf).max(axis=0)
    return int(js[np.argmin(width)])


def _narrow(fb, ref, k, margin, rho_min, why=None) -> str:
    """Message: the corridor breaks at reference step ``k`` (says how wide the widest free box there is)."""
    H = len(ref) - 1
    raw = fb.bounds
    held = _in_box(raw, ref[k])
    width = float(np.min([raw[held, 1] - raw[held, 0], raw[held, 3] - raw[held, 2]], axis=0).max()) if held.any() else 0.0
    if why is None:
        if width < 2 * margin:
            why = f"the widest obstacle-free box there is {width:g} m across, less than 2 x {margin:.4g} m (rho_min + solver tolerance)"
        else:
            why = "no chain of overlapping safe boxes connects it to the start"
    return f"rho_min = {rho_min:g} m leaves no free corridor near {_fmt(ref[k])} (reference step {k} of {H}): {why}"


def _chain(fb, shr, valid, ref, start, goals, margin, rho_min, labels=None) -> np.ndarray:
    """The box sequence along the reference with the fewest box changes: (H,) box index per segment.

    Segment ``k`` may use a free box holding both waypoints ``τ_k, τ_{k+1}`` (either one, where no
    box holds both, e.g. a resampled A*/RRT* segment clipping a wall corner) whose shrunk version is
    not empty; consecutive boxes of the sequence must overlap after shrinking, so a safe path
    through the sequence exists (ignoring the dynamics). A dynamic programme over (segment, box)
    counts box changes. Raises InfeasibleError naming the first step where no such sequence can
    continue (too-large rho_min, narrow passage) or the goal whose box it cannot meet.
    """
    H = len(ref) - 1
    inside = _points_in(fb.bounds, ref)  # (B, N) waypoint in the raw free box
    cover = inside[:, :-1] & inside[:, 1:] & valid[:, None]
    weak = ~cover.any(axis=0)
    cover[:, weak] = ((inside[:, :-1] | inside[:, 1:]) & valid[:, None])[:, weak]
    if labels is not None:
        # a segment's box must meet the label bounds of both of its samples
        lab = labels.sample
        meets = _overlap(shr, np.where(np.isfinite(lab), lab, np.array([-1e18, 1e18, -1e18, 1e18])))  # (B, N)
        lab_cover = cover & meets[:, :-1] & meets[:, 1:]
        lost = np.flatnonzero(cover.any(axis=0) & ~lab_cover.any(axis=0))
        if len(lost):
            k = int(lost[0])
            names = sorted(labels.label(k) | labels.label(k + 1))
            err = _passage(
                f"near reference step {k} {_fmt(ref[k])} the safe corridor (rho_min = {rho_min:g} m from the walls) "
                f"does not reach the part of the map with the reference's label there (regions {names or 'none'}): "
                "a region's edge runs closer than rho_min to a wall; move the region or lower rho_min", k)
            err.label_step = k  # Tracker._corridor may move the label changes and try again
            raise err
        cover = lab_cover
    need = {}  # segment -> (goal, boxes meeting it)
    ends = _ends_in(goals, ref)
    for g in goals[:-1] if ends else goals:
        c = min(_visit_step(g, ref), H - 1)
        need[c] = (g, _box_meets(shr, g.box))
    if ends:
        need[H - 1] = (goals[-1], _box_meets(shr, goals[-1].box))
    ovl = _overlap(shr, shr) & valid[:, None] & valid[None, :]
    big = np.iinfo(np.int64).max // 4
    B = len(shr)
    cost = np.full((H, B), big, dtype=np.int64)
    c0 = cover[:, 0] & _in_box(fb.shrunk(rho_min), start)  # the start is given exactly: no solver tolerance
    if not cover[:, 0].any():
        raise _passage(_narrow(fb, ref, 0, margin, rho_min), _narrowest(fb, ref, 0))
    if not c0.any():
        raise InfeasibleError(
            f"the start {_fmt(start)} is not inside any obstacle-free box shrunk by rho_min = {rho_min:g} m around "
            f"the first reference waypoint {_fmt(ref[0])}: it is near a wall corner (the safe boxes are axis-aligned, "
            "so they need rho_min in x or in y); move the start or lower rho_min"
            if any(_in_box(fb.bounds[cover[:, 0]], start))
            else f"the start {_fmt(start)} is not inside any safe box around the first reference waypoint "
                 f"{_fmt(ref[0])}: the reference path should begin at the start's cell"
        )
    for k in range(H):
        if k == 0:
            row = np.where(c0, 0, big)
        else:
            prev = cost[k - 1]
            live = np.flatnonzero(prev < big)
            switch = np.where(ovl[live], prev[live, None], big).min(axis=0) + 1 if len(live) else np.full(B, big)
            row = np.where(cover[:, k], np.minimum(prev, switch), big)
        if not cover[:, k].any():
            raise _passage(_narrow(fb, ref, k, margin, rho_min), _narrowest(fb, ref, k))
        if not (row < big).any():
            # the safe boxes before and after step k do not overlap: the doorway between them is
            # the widest free box holding the waypoints on both sides of the break
            # (a segment no valid box holds whole, just before the break, is the doorway)
            js = [j for j in range(max(0, k - 2), k + 1) if weak[j]]
            r = fb.bounds[inside[:, js[-1]] & inside[:, js[-1] + 1]] if js else fb.bounds[:0]
            door = float(np.minimum(r[:, 1] - r[:, 0], r[:, 3] - r[:, 2]).max()) if len(r) else math.nan
            why = (
                f"the free passage there is {door:g} m wide, less than 2 x {margin:.4g} m (rho_min + solver tolerance)"
                if door < 2 * margin
                else None
            )
            raise _passage(_narrow(fb, ref, k, margin, rho_min, why), _narrowest(fb, ref, k))
        if k in need:
            g, meets = need[k]
            row = np.where(meets, row, big)
            if not (row < big).any():
                where = "at the end of the reference path" if k == H - 1 else f"at reference step {k + 1}"
                raise InfeasibleError(
                    f"goal '{g.name}' {_box_str(g.box)} has no point {rho_min:g} m (rho_min) away from the walls "
                    f"inside the corridor {where} {_fmt(ref[k + 1])}"
                )
        cost[k] = np.minimum(row, big)
    # Backtrack: stay in a box as long as possible (switch as early as the reference allows).
    area = (shr[:, 1] - shr[:, 0]) * (shr[:, 3] - shr[:, 2])
    chain = np.empty(H, dtype=np.int64)
    last = cost[H - 1]
    b = int(np.flatnonzero(last == last.min())[np.argmax(area[last == last.min()])])
    chain[H - 1] = b
    for k in range(H - 1, 0, -1):
        prev = cost[k - 1]
        if prev[b] == cost[k, b]:
            chain[k - 1] = b
            continue
        opts = np.flatnonzero(ovl[:, b] & (prev == cost[k, b] - 1))
        b = int(opts[np.argmax(area[opts])])
        chain[k - 1] = b
    return chain


def _shrunk_valid(fb, margin) -> tuple[np.ndarray, np.ndarray]:
    """The free boxes shrunk by ``margin`` (B, 4), and which of them are not empty (B,)."""
    shr = fb.shrunk(margin)
    return shr, (shr[:, 0] <= shr[:, 1]) & (shr[:, 2] <= shr[:, 3])


def _label_shift(fb, margin, ref, start, goals, changes, rho_min) -> tuple[np.ndarray | None, int]:
    """Steps (m,) for the label changes of ``changes`` (a :class:`~tlnav_lib.tracking.labels.LabelChanges`) on
    which a chain of overlapping safe boxes follows the labels, or None when none does; and the
    first step no such chain reaches (-1 when one does).

    ``_chain``'s dynamic programme over (segment, box), with each segment's phase (which
    block of the label word its two samples are in, :attr:`LabelChanges.phase_step`) as a third
    coordinate: a segment may use a box holding its waypoints that meets the bounds its phase
    puts on both samples, consecutive phases share the middle sample's block, and the cost is the
    number of box changes plus ``H + 1`` per step a change moves (so the fewest steps moved win).
    A goal's visit sample keeps a label whose bounds meet the goal's box.
    """
    H = len(ref) - 1
    shr, valid = _shrunk_valid(fb, margin)
    inside = _points_in(fb.bounds, ref)
    cover = inside[:, :-1] & inside[:, 1:] & valid[:, None]
    weak = ~cover.any(axis=0)
    cover[:, weak] = ((inside[:, :-1] | inside[:, 1:]) & valid[:, None])[:, weak]
    ks, a, b = changes.phase_step, changes.phase_from, changes.phase_to
    m, B = len(changes.steps), len(shr)
    inf = np.array([-1e18, 1e18, -1e18, 1e18])
    ok = (cover[:, ks] & _overlap(shr, np.where(np.isfinite(changes.phase_start), changes.phase_start, inf))
          & _overlap(shr, np.where(np.isfinite(changes.phase_end), changes.phase_end, inf)))  # (B, M)
    ok[:, ks == 0] &= _in_box(fb.shrunk(rho_min), start)[:, None]
    ends = _ends_in(goals, ref)
    for n, g in enumerate(goals):
        c = H if (ends and n == len(goals) - 1) else min(_visit_step(g, ref), H)
        gb = np.array([[g.box.x_min, g.box.x_max, g.box.y_min, g.box.y_max]])
        for rows, bounds in ((ks == c, changes.phase_start), (ks == c - 1, changes.phase_end)):
            ok[:, rows] &= _overlap(gb, np.where(np.isfinite(bounds[rows]), bounds[rows], inf))
    moved = np.where(a != b, (H + 1) * np.abs(ks - changes.steps[np.minimum(a, max(m - 1, 0))]), 0) if m else 0 * ks
    ovl = _overlap(shr, shr) & valid[:, None] & valid[None, :]
    big = np.iinfo(np.int64).max // 4
    first = np.searchsorted(ks, np.arange(H + 1))  # phases of step k: first[k] .. first[k + 1] - 1
    cost = np.full((len(ks), B), big, dtype=np.int64)
    for k in range(H):
        for p in range(first[k], first[k + 1]):
            if k == 0:
                if a[p] != 0:
                    continue
                base = np.zeros(B, dtype=np.int64)
            else:
                prev = np.arange(first[k - 1], first[k])
                prev = prev[b[prev] == a[p]]
                if not len(prev):
                    continue
                pmin = cost[prev].min(axis=0)
                live = np.flatnonzero(pmin < big)
                if not len(live):
                    continue
                base = np.minimum(pmin, np.where(ovl[live], pmin[live, None], big).min(axis=0) + 1)
            cost[p] = np.where(ok[:, p], np.minimum(base + moved[p], big), big)
        if cost[first[k] : first[k + 1]].min() >= big:
            return None, k
    last = np.arange(first[H - 1], first[H])
    last = last[b[last] == m]
    if not len(last) or cost[last].min() >= big:
        return None, H - 1
    at, where = np.unravel_index(np.argmin(cost[last]), (len(last), B))
    p, box = int(last[at]), int(where)
    steps = changes.steps.copy()
    for k in range(H - 1, -1, -1):
        if a[p] != b[p]:
            steps[a[p]] = k
        if k == 0:
            break
        want = cost[p, box] - moved[p]
        prev = np.arange(first[k - 1], first[k])
        prev = prev[b[prev] == a[p]]
        stay = prev[cost[prev, box] == want]
        if len(stay):
            p = int(stay[0])
            continue
        for q in prev:
            opts = np.flatnonzero(ovl[:, box] & (cost[q] == want - 1))
            if len(opts):
                p, box = int(q), int(opts[0])
                break
        else:  # cannot happen: every finite cost has a predecessor
            raise RuntimeError(f"internal error (please report): the label-shift backtrack broke at step {k}")
    return steps, -1


def _candidates(fb: FreeBoxes, ref, start, goals, margin, rho_min, settings: MilpSettings, labels=None) -> tuple:
    """Per-segment candidate boxes: (shrunk bounds (B,4), valid (B,), list of index arrays, chain (H,)).

    Segment ``k`` is offered every box the fewest-change sequence (``_chain``) uses within
    ``switch_steps`` of ``k`` (so the vehicle may change box a little earlier or later than the
    reference does, and a connector box between two corridors is always there), then, up to
    ``candidates_per_step`` boxes in all, other nearby boxes ranked by how close to ``k`` they hold
    reference waypoints (more corner cutting, more binaries).
    """
    H = len(ref) - 1
    shr, valid = _shrunk_valid(fb, margin)
    chain = _chain(fb, shr, valid, ref, start, goals, margin, rho_min, labels)
    s = settings.switch_steps
    cands = []
    for k in range(H):
        js = np.arange(max(0, k - s), min(H, k + s + 1))
        js = js[np.argsort(np.abs(js - k), kind="stable")]
        seq = chain[js]
        _, first = np.unique(seq, return_index=True)
        cands.append(seq[np.sort(first)])
    C = settings.candidates_per_step
    if C > max(len(c) for c in cands):
        raw = fb.bounds
        inside = _points_in(raw, ref)
        n = len(ref)
        big = 10 * (n + 1)
        j = np.arange(n)
        last = np.maximum.accumulate(np.where(inside, j, -big), axis=1)
        nxt = np.minimum.accumulate(np.where(inside, j, big)[:, ::-1], axis=1)[:, ::-1]
        dpt = np.minimum(j - last, nxt - j)  # steps from waypoint j to the nearest waypoint in the box
        dseg = np.minimum(dpt[:, :-1], dpt[:, 1:]).astype(float)  # (B, H)
        dseg[~valid] = np.inf
        dseg[dseg > settings.window_steps] = np.inf
        area = (shr[:, 1] - shr[:, 0]) * (shr[:, 3] - shr[:, 2])
        key = dseg - 1e-6 * area[:, None] / (np.abs(area).max() + 1.0)  # nearest first, then larger
        order = np.argsort(key, axis=0, kind="stable")
        for k in range(H):
            if len(cands[k]) >= C:
                continue
            more = order[:, k][np.isfinite(dseg[order[:, k], k])]
            more = more[~np.isin(more, cands[k])][: C - len(cands[k])]
            cands[k] = np.concatenate([cands[k], more])
    # the first segment starts at the given start: only boxes holding it (shrunk by rho_min) serve it
    cands[0] = cands[0][_in_box(fb.shrunk(rho_min)[cands[0]], start)]
    return shr, valid, cands, chain


def _check_geometry(shr, cands, start) -> list:
    """Safety net after ``_chain``: the candidate boxes reachable from the start, step by step."""
    reach = cands[0]  # every first-segment candidate holds the start (see _candidates)
    reach_sets = [reach]
    for k in range(1, len(cands)):
        reach = cands[k][_overlap(shr[cands[k]], shr[reach]).any(axis=1)]
        if len(reach) == 0:  # cannot happen: the chain itself is connected
            raise RuntimeError(f"internal error (please report): candidate boxes of step {k} do not connect to the start")
        reach_sets.append(reach)
    return reach_sets


def _box_str(b: Box) -> str:
    return f"[{b.x_min:g}, {b.x_max:g}] x [{b.y_min:g}, {b.y_max:g}]"


def _normalize_goals(goals, H) -> list[_Goal]:
    out = []
    for n, g in enumerate(goals or ()):
        try:
            name, box, index = g
        except (TypeError, ValueError):
            raise ConfigError(f"goal #{n} must be a (name, Box, path index) triple, got {g!r}") from None
        if not isinstance(box, Box):
            box = getattr(box, "box", None)
            if not isinstance(box, Box):
                raise ConfigError(f"goal '{name}': expected a Box (or a Region with .box), got {g[1]!r}")
        index = int(index)
        if not 0 <= index <= H:
            raise ConfigError(f"goal '{name}': path index {index} is outside the reference path 0..{H}")
        out.append(_Goal(str(name), box, index))
    out.sort(key=lambda g: g.index)
    return out


def _visit_step(g: _Goal, ref: np.ndarray) -> int:
    """The step where the reference is deepest inside goal ``g`` during the visit starting at ``g.index``."""
    return deepest_in_visit(ref, g.box, g.index)


def _goal_margins(goals, ref, shr, cands, labels, settings) -> list:
    """Each goal visit's depth (m): ``goal_margin_m``, or less where the safe part of the region is smaller.

    The visit's sample (the step where the reference is deepest in the region) must lie in a
    candidate box of an adjacent segment and in the label bounds of its step; the deepest point of
    the goal box over those is the most that can be asked.
    """
    tol = settings.tolerance_m
    H = len(ref) - 1
    out = []
    ends = _ends_in(goals, ref)
    for n, g in enumerate(goals):
        c = H if (ends and n == len(goals) - 1) else min(_visit_step(g, ref), H)
        segs = sorted({min(max(c - 1, 0), H - 1), min(c, H - 1)})
        cand = np.unique(np.concatenate([cands[k] for k in segs]))
        X = shr[cand].copy()
        if labels is not None:
            lab = labels.sample[c]
            X[:, [0, 2]] = np.maximum(X[:, [0, 2]], lab[[0, 2]])
            X[:, [1, 3]] = np.minimum(X[:, [1, 3]], lab[[1, 3]])
        b = g.box
        best = -math.inf
        for x0, x1, y0, y1 in X:
            if x0 > x1 or y0 > y1:
                continue
            x = min(max(0.5 * (b.x_min + b.x_max), x0), x1)
            y = min(max(0.5 * (b.y_min + b.y_max), y0), y1)
            best = max(best, min(x - b.x_min, b.x_max - x, y - b.y_min, b.y_max - y))
        out.append(_Goal(g.name, g.box, g.index, max(tol, min(settings.goal_margin_m, best - tol))))
    return out


def _min_wall_distance(grid_map: GridMap, pts: np.ndarray, anchors=None) -> float:
    """``min(grid_map.signed_distance(pts))``, exactly, evaluating few of the points.

    The signed distance is 1-Lipschitz: with the exact distance ``d_a`` at the anchor points
    (indices ``anchors``, e.g. the unicycle's samples among its fine grid), every point ``p`` has
    ``d(p) >= d_a - |p - a|`` for its nearest anchors before and after it, so only the points
    whose bound is below the anchors' minimum can lower it and need evaluating.
    """
    pts = np.asarray(pts, float)
    n = len(pts)
    if anchors is None or len(anchors) < 2 or n <= 2 * len(anchors):
        return float(np.min(grid_map.signed_distance(pts)))
    a = np.asarray(anchors, int)
    if a[0] != 0 or a[-1] != n - 1 or (np.diff(a) <= 0).any():
        return float(np.min(grid_map.signed_distance(pts)))
    da = grid_map.signed_distance(pts[a])
    best = float(da.min())
    seg = np.searchsorted(a, np.arange(n), side="right") - 1  # anchor at or before each point
    seg = np.minimum(seg, len(a) - 2)
    lo_a, hi_a = a[seg], a[seg + 1]
    bound = np.maximum(da[seg] - np.linalg.norm(pts - pts[lo_a], axis=1),
                       da[seg + 1] - np.linalg.norm(pts - pts[hi_a], axis=1))
    rest = np.flatnonzero(bound < best)
    if len(rest):
        best = min(best, float(np.min(grid_map.signed_distance(pts[rest]))))
    return best
