"""The MILP windows of one round of Algorithm 1: one whole-horizon MILP (``_solve_window``),
or consecutive receding windows with look-ahead for long horizons (``_track_windows``); a
:class:`~tlnav_lib.tracking.tracker.Tracker`'s compiled problems are re-used here
(``_built_for``). Private to :mod:`tlnav_lib.tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError
from .geometry import _ends_in, _fmt, _Goal, _passage, _visit_step
from .rows import _build, _Builder, _Built, _EmptyStep, _Restructure, _Window
from .solve import _Compiled, _Context, _diagnose, _highs_options, _solve_fixed, _solve_milp

__all__: list[str] = []  # private helpers of the tracking MILP (tlnav_lib.tracking.milp)


@dataclass
class _Part:
    built: _Built
    box_of_segment: np.ndarray  # (segments,) index into the shrunk boxes, -1 without safety


def _solve_window(ctx: _Context, ref, start, v0, goals, terminal, offset):
    """One MILP over ``ref`` (steps ``offset .. offset + len(ref) - 1`` of the whole horizon).

    Goals that must be entered deeper than the solver tolerance are relaxed to the tolerance (and a
    warning says so) before the window is declared infeasible.

    Returns (X (n,4), U (n-1,2), _Part, LP-relaxation value or None).
    """
    try:
        return _solve_window_once(ctx, ref, start, v0, goals, terminal, offset)
    except InfeasibleError:
        tol = ctx.settings.tolerance_m
        deep = [g for g in goals if (ctx.settings.goal_margin_m if g.margin is None else g.margin) > tol]
        if not deep:
            raise
        shallow = [_Goal(g.name, g.box, g.index, tol) for g in goals]
        out = _solve_window_once(ctx, ref, start, v0, shallow, terminal, offset)
        names = ", ".join(sorted({g.name for g in deep}))
        ctx.notes.append(
            f"the goal margin was relaxed to {tol:g} m for {names} (steps {offset}..{offset + len(ref) - 1}): "
            "entering them deeper is infeasible with these limits"
        )
        return out


def _window_loop(ctx: _Context, offset: int, n_seg: int):
    """The ``loop`` of the :class:`_Window` starting at ``offset``."""
    if ctx.loop_start is None:
        return None
    m = ctx.loop_start - offset
    if 0 <= m <= n_seg:
        return (m, None)
    if m < 0:
        return (None, ctx.loop_point)
    return None


def _window(ctx: _Context, ref, start, v0, goals, terminal, offset) -> _Window:
    n_seg = len(ref) - 1
    sl = slice(offset, offset + n_seg)
    return _Window(
        ref=ref, start=np.asarray(start, float), goals=list(goals), v0=tuple(v0), terminal=terminal,
        labels=ctx.labels.window(offset, n_seg) if ctx.labels is not None else None,
        loop=_window_loop(ctx, offset, n_seg), free_start=offset == 0,
        shr=ctx.shr, cands=ctx.cands[sl] if ctx.cands is not None else None, offset=offset,
        timing=ctx.timing, raw=ctx.raw,
    )


#: How many compiled whole-horizon problems (and corridors) a :class:`Tracker` keeps.
_KEEP_COMPILED = 8


def _structure(win: _Window) -> tuple:
    """What a kept problem's cvxpy structure depends on beyond its parameters: the candidate boxes of
    every segment (a box shrunk to nothing by a larger rho_min leaves them), the goals' visits and
    the label bounds of the control points (constants of the problem; a rho_min at which the label
    changes must move, ``MilpSettings.label_shift_steps``, gives other ones)."""
    cands = () if win.cands is None else (tuple(len(c) for c in win.cands), np.concatenate(win.cands).tobytes())
    labels = None if win.labels is None else win.labels.control.tobytes()
    return (win.free_start, tuple((g.name, g.index) for g in win.goals), cands, labels)


def _built_for(ctx: _Context, win: _Window) -> _Built:
    """The problem of ``win``: the Tracker's compiled one when the candidate boxes stay the same (q1, q2,
    rho_min or Algorithm 1's margin changed: new parameter values, re-applied under DPP), else a new build."""
    gm = ctx.grid_map
    key = None
    values = (round(ctx.margin, 12), tuple(g.margin for g in win.goals))
    # the box data move with the margin in the big-M form with safety; otherwise a kept problem is
    # re-used only for the very same margins
    params = ctx.settings.formulation == "bigm" and win.shr is not None and win.raw is not None
    try:
        if ctx.reuse is not None and win.offset == 0 and win.terminal:
            key = _structure(win) if params else (_structure(win), values)
            hit = ctx.reuse.get(key)
            if hit is not None:
                try:
                    if hit.values != values:
                        hit.x_bounds = _Builder(win, ctx.controller, ctx.settings, "track", gm.width, gm.height,
                                                margin=ctx.margin).numbers(hit.kept)
                        hit.shrink.value = float(ctx.margin)
                        hit.values = values
                    hit.q1.value, hit.q2.value = float(ctx.controller.q1), float(ctx.controller.q2)
                    ctx.reuse[key] = ctx.reuse.pop(key)  # the most recently used last
                    return hit
                except _Restructure:
                    del ctx.reuse[key]
        built = _build(win, ctx.controller, ctx.settings, "track", gm.width, gm.height,
                       margin=ctx.margin if key is not None and params else None)
        built.values = values
    except _EmptyStep as e:
        k = win.offset + e.step
        lab = sorted(ctx.labels.label(k)) if ctx.labels is not None else []
        raise _passage(
            f"at reference step {k} {_fmt(win.ref[e.step])} no point keeps rho_min = {ctx.rho_min:g} m from the walls "
            f"and the reference's label there ({'{' + ', '.join(lab) + '}'}: inside exactly those regions"
            + (", and deep enough in the goal" if win.goals else "")
            + "): a region's edge runs closer than rho_min to a wall, or crosses the corridor where the reference turns",
            k) from None
    if key is not None:
        assert ctx.reuse is not None  # a key is made only where problems are kept
        ctx.reuse[key] = built
        while len(ctx.reuse) > _KEEP_COMPILED:  # the oldest first (a slider visits many values)
            ctx.reuse.pop(next(iter(ctx.reuse)))
    return built


def _solve_window_once(ctx: _Context, ref, start, v0, goals, terminal, offset):
    settings = ctx.settings
    win = _window(ctx, ref, start, v0, goals, terminal, offset)
    n_seg = len(ref) - 1
    chain = ctx.chain[offset : offset + n_seg] if ctx.chain is not None else None
    built = _built_for(ctx, win)

    def infeasible():
        try:
            msg = _diagnose(win, ctx.controller, settings, ctx.grid_map)
        except _EmptyStep:
            msg = "the tracking MILP is infeasible"
        if offset:
            msg += f" (in the window of steps {offset}..{offset + n_seg} of a windowed long horizon)"
        err = InfeasibleError(msg)
        err.kind = "dynamics"  # the geometry passed its checks: more time steps may help
        return err

    if built.compiled is None:
        built.compiled = _Compiled(built)
    else:
        built.compiled.refresh()  # only Parameters (q1, q2, shrink) and the kept state bounds changed
    comp = built.compiled
    ctx.timings["compile_s"] += comp.compile_s
    opts = _highs_options(built, settings)
    lp: float | None
    if ctx.fixed is not None:
        lp = _solve_fixed(ctx, built, comp, opts)
    else:
        lp = _solve_milp(ctx, built, comp, opts, chain, infeasible, offset, n_seg)
    X = np.asarray(built.x.value, float)
    U = np.asarray(built.u.value, float)
    box = np.full(n_seg, -1)
    if settings.safety and ctx.shr is not None:
        pb, ps = built.pair_box, built.pair_seg
        forced = built.choice_of_pair < 0
        box[ps[forced]] = pb[forced]
        if built.z is not None:
            zv = np.asarray(built.z.value)
            chosen = (~forced) & (zv[np.maximum(built.choice_of_pair, 0)] > 0.5)
            box[ps[chosen]] = pb[chosen]
    return X, U, _Part(built, box), lp


#: Fewest steps a window commits when MilpSettings.window_max_choices shortens it.
_MIN_COMMIT_STEPS = 20


#: Shortest look-ahead of a window solved again because the next one had no safe continuation
#: (twice ``MilpSettings.lookahead_steps`` where that is longer).
_FALLBACK_LOOKAHEAD_STEPS = 50


def _track_windows(ctx: _Context, ref, start, goals):
    """Long horizons: consecutive MILP windows (receding horizon with look-ahead).

    Window ``w`` solves steps ``s .. s + chunk + lookahead`` from the state where the previous
    window's committed part ended, keeps the first ``chunk`` steps (``window_steps_commit``, fewer
    where more than ``window_max_choices`` segments in the window have a choice of box) and moves on; the last window
    ends at rest in the final goal. Every window keeps the same safe-box constraints, so the
    stitched trajectory is exactly as safe; its J is within the windows' gaps of a full-horizon
    optimum only in practice, not provably (compare with ``lp_bound``). Cost grows linearly with H.
    """
    settings = ctx.settings
    H = len(ref) - 1
    W, L = settings.window_steps_commit, settings.lookahead_steps
    last = len(goals) - 1 if _ends_in(goals, ref) else -1
    centre = {id(g): (_visit_step(g, ref) if n != last else H) for n, g in enumerate(goals)}
    Xs: list[np.ndarray] = [np.asarray([[start[0], start[1], 0.0, 0.0]])]
    Us: list[np.ndarray] = []
    parts: list[_Part] = []
    s, v0, pos0 = 0, (0.0, 0.0), np.asarray(start, float)
    choice = np.array([len(c) > 1 for c in ctx.cands]) if ctx.cands is not None else np.zeros(H, bool)
    cum = np.concatenate([[0], np.cumsum(choice)])  # choice segments before each step
    budget = settings.window_max_choices
    fallback = max(2 * L, _FALLBACK_LOOKAHEAD_STEPS)
    history: list[tuple[int, np.ndarray, tuple]] = []  # (first step, start point, start velocity) of each window kept
    longer: set[int] = set()  # windows (first steps) solved again with the fallback look-ahead
    while s < H:
        look = fallback if s in longer else L
        w = W
        # HiGHS's time grows faster than the number of binaries: where the corridor turns often,
        # commit fewer steps (down to MIN_COMMIT_STEPS) so a window holds at most `budget` choices
        while budget and w - 5 >= min(W, _MIN_COMMIT_STEPS) and cum[min(s + w + look, H)] - cum[s] > budget:
            w -= 5
        e = H if H - s <= w + look else s + w + look
        terminal = e == H
        gw = [
            _Goal(g.name, g.box, centre[id(g)] - s, g.margin)
            for n, g in enumerate(goals)
            if s < centre[id(g)] <= e and (terminal or n != last)
        ]
        try:
            X, U, part, _ = _solve_window(ctx, ref[s : e + 1], pos0, v0, gw, terminal, s)
        except InfeasibleError as exc:
            # the state where the window before stopped may have no safe continuation (it did not
            # look far enough ahead to slow down for a turn): that window is solved again with
            # the longer look-ahead, once; a geometric cause (a passage, a label) is raised as it is
            if exc.kind != "dynamics" or not history or history[-1][0] in longer:
                raise
            s, pos0, v0 = history.pop()
            longer.add(s)
            Xs.pop()
            Us.pop()
            parts.pop()
            ctx.notes.append(f"the window from step {s} was solved again with a look-ahead of {fallback} steps "
                             f"(with {L}, the next window had no safe continuation)")
            continue
        history.append((s, pos0, v0))
        keep = (e - s) if terminal else w
        Xs.append(X[1 : keep + 1])
        Us.append(U[:keep])
        part.box_of_segment = part.box_of_segment[:keep]
        parts.append(part)
        if ctx.loop_start is not None and s <= ctx.loop_start <= s + keep:
            ctx.loop_point = X[ctx.loop_start - s, :2].copy()
        s += keep
        pos0, v0 = X[keep, :2].copy(), (float(X[keep, 2]), float(X[keep, 3]))
    return np.concatenate(Xs), np.concatenate(Us), parts, None
