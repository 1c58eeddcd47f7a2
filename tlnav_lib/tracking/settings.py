"""Options of the tracking MILP (:func:`tlnav_lib.tracking.milp.track`).

:class:`MilpSettings` (validated when made), :data:`~tlnav_lib.tracking.settings.HIGHS_DEFAULTS` (the HiGHS options used unless
the settings override them) and :data:`MODES` (what the row builder builds).

Examples
--------
>>> MilpSettings().mip_gap, MODES
(0.01, ('track', 'elastic'))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError

__all__ = ["HIGHS_DEFAULTS", "MODES", "MilpSettings"]


#: HiGHS options used unless :attr:`MilpSettings.highs_options` overrides them. The sub-MIP
#: heuristics (RINS, RENS) took most of the solve time on the paper maps (they look for an
#: incumbent the MIP start already provides).
HIGHS_DEFAULTS: dict = {"mip_heuristic_run_rins": False, "mip_heuristic_run_rens": False}


@dataclass(frozen=True)
class MilpSettings:
    """Options of :func:`~tlnav_lib.tracking.milp.track`.

    Attributes
    ----------
    time_limit_s : float
        HiGHS time limit per solve, seconds.
    mip_gap : float
        Relative MIP gap at which HiGHS stops: the returned J is within this fraction of the optimum
        (1 % by default, plenty for a tracking controller; ``TrackingResult.mip_bound`` is the
        proven lower bound).
    threads : int
        HiGHS threads (1: the cores are usually shared).
    mip_start : bool
        Give HiGHS a start: the binaries of the fewest-change box sequence, switching where the
        reference does. HiGHS completes it (an LP with those binaries fixed) into its first
        incumbent, which is usually within the gap of the optimum already.
    highs_options : mapping or sequence of (name, value)
        Extra HiGHS options (names as HiGHS spells them, e.g. ``mip_heuristic_effort``), applied
        after :data:`~tlnav_lib.tracking.settings.HIGHS_DEFAULTS` (which switch off HiGHS's RINS/RENS sub-MIP heuristics: with the
        start they only cost time here).
    max_rounds : int
        Rounds of Algorithm 1 (solve, simulate the unicycle, tighten).
    candidates_per_step : int
        Segments offered fewer boxes than this by the box sequence are topped up with other nearby
        boxes (more corner cutting, more binaries); 1 (default) adds none.
    window_steps : int
        A top-up box is a candidate for segment ``k`` if it holds a waypoint ``τ_j`` with
        ``|j − k| <= window_steps``.
    switch_steps : int
        Segment ``k`` is offered every box that the fewest-change box sequence along the reference
        uses within this many steps of ``k``: the vehicle may change box up to this many steps
        before or after the reference does. Binaries appear only there.
    goal_window_steps : int
        An intermediate goal must hold a sample in ``[c − w, c + w]``, where ``c`` is the step at which
        the reference is deepest inside it during the planned visit (binaries choose the sample).
        0 (default) asks for the sample ``c`` itself: no binaries, and much faster.
    safety : bool
        False drops the safe boxes (the authors' LP, no obstacle constraints).
    continuous_safety : bool
        Also keep the ZOH arc between samples in the box (Bézier control point), not only the chord.
    tolerance_m : float
        Extra shrink (metres) absorbing the solver's feasibility tolerance.
    goal_margin_m : float
        The samples that visit a goal (and the final sample) must lie at least this deep inside
        the goal box (metres; less for goal boxes too small for it), so the goal robustness of the
        trajectory is at least this margin.
    formulation : {"bigm", "hull"}
        How "the segment is in one of its candidate boxes" is written: big-M with tight per-box
        constants (default, faster here) or the disaggregated convex-hull form (tighter LP
        relaxation).
    lp_bound : bool
        Also solve the LP relaxation and report its optimal J (``TrackingResult.lp_bound``).
    simulate : bool
        Simulate the unicycle after each solve (needed for the loop of Algorithm 1).
    max_horizon_steps : int
        Longer references are tracked in windows (receding horizon): each window optimises
        ``window_steps_commit + lookahead_steps`` steps from where the previous one stopped and keeps
        the first ``window_steps_commit``. Same safety constraints; the run time grows linearly
        with the horizon instead of with the branch-and-bound over every corner at once.
    window_steps_commit, lookahead_steps : int
        Window sizes (steps) for long horizons. A window whose end state leaves the next window no
        safe continuation is solved again, once, with a look-ahead of ``max(2 * lookahead_steps,
        50)`` steps (the result's warnings say so). 120 / 20 instead of 100 / 50 was measured
        0.75× the time (median) at the same J (within −0.4…+0.6 %) on the 131 windowed LTL + MILP
        tasks of ``data/bench/movingai_50``.
    window_max_choices : int
        Where the corridor turns often, a window commits fewer steps (down to 20) so that it holds
        at most this many segments with a choice of box (two or more binaries each): HiGHS's time
        per window grows faster than its number of binaries (measured on the Paris and Berlin
        street maps). 0 turns it off.
    warm_start : bool
        A :class:`Tracker` re-solve starts its MILP from the previous solution (the preview's, or
        the boxes of the last :meth:`~tlnav_lib.tracking.tracker.Tracker.track` where they fit) instead of the rounded LP
        relaxation; HiGHS's MILP then skips the LP relaxation (unless ``lp_bound``; our branch
        and bound solves it as its root): faster re-plans (the
        playground's), J within ``mip_gap`` of the optimum as always, but a re-solve's trajectory
        then depends on the one before (it may differ from a fresh :func:`~tlnav_lib.tracking.milp.track`'s within the gap).
    label_shift_steps : int
        Where the safe corridor does not reach the reference's label at the step the reference
        changes it (a region's edge closer than ``rho_min`` to a wall), each label change may move
        up to this many steps earlier or later, in order, and never across a goal's visit or the
        lasso's loop point: the motion passes the same labels in the same order, so the guarantee
        is kept. The steps are chosen with the box sequence (no binaries); 0 keeps every change
        on the reference's step.
    branch_and_bound : bool
        Solve the MILP with tlnav's own LP-based branch and bound first (:mod:`tlnav_lib.tracking.bnb`: one
        warm-started HiGHS LP, best-first, the same relative gap): these MILPs have few binaries
        and a weak relaxation where the corridor turns, and HiGHS spends most of its time in the
        cut loop of its root node. Used for MILPs of at most 96 binaries (above that HiGHS's
        cuts win, measured on the four-map run); HiGHS's MILP takes over from the search's
        incumbent after 100 nodes. False: HiGHS's MILP from the start (the rounded relaxation's
        boxes).
    """

    time_limit_s: float = 30.0
    mip_gap: float = 1e-2
    threads: int = 1
    mip_start: bool = True
    highs_options: Any = ()
    max_rounds: int = 3
    candidates_per_step: int = 1
    window_steps: int = 6
    goal_window_steps: int = 0
    switch_steps: int = 2
    safety: bool = True
    continuous_safety: bool = True
    tolerance_m: float = 1e-3
    goal_margin_m: float = 0.5
    formulation: str = "bigm"
    lp_bound: bool = False
    simulate: bool = True
    max_horizon_steps: int = 300
    window_steps_commit: int = 120
    lookahead_steps: int = 20
    window_max_choices: int = 30
    warm_start: bool = False
    label_shift_steps: int = 6
    branch_and_bound: bool = True

    def __post_init__(self):
        opts = self.highs_options
        try:
            pairs = tuple(sorted(dict(opts.items() if hasattr(opts, "items") else opts).items()))
        except (TypeError, ValueError):
            raise ConfigError(f"MilpSettings.highs_options must be a mapping of HiGHS option names to values, got {opts!r}") from None
        if not all(isinstance(k, str) for k, _ in pairs):
            raise ConfigError(f"MilpSettings.highs_options: option names must be strings, got {opts!r}")
        object.__setattr__(self, "highs_options", pairs)
        for name in ("time_limit_s", "mip_gap", "tolerance_m", "goal_margin_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"MilpSettings.{name} must be a non-negative number, got {v!r}")
        for name in ("threads", "max_rounds", "candidates_per_step", "max_horizon_steps", "window_steps_commit"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"MilpSettings.{name} must be a positive integer, got {v!r}")
        if self.formulation not in ("hull", "bigm"):
            raise ConfigError(f"MilpSettings.formulation must be 'hull' or 'bigm', got {self.formulation!r}")
        for name in ("window_steps", "goal_window_steps", "switch_steps", "lookahead_steps", "window_max_choices",
                     "label_shift_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ConfigError(f"MilpSettings.{name} must be a non-negative integer, got {v!r}")


#: What :class:`~tlnav_lib.tracking.rows._Builder` builds: ``"track"`` the tracking MILP of the paper; ``"elastic"`` the
#: same dynamics with slacks on the safe-box and goal constraints (minimising the slacks), to name
#: the constraint an infeasible MILP cannot meet. The LP relaxation is not a separate build: it is
#: the compiled MILP solved with integrality dropped (``tlnav_lib.tracking.solve._Compiled.solve``).
MODES = ("track", "elastic")
