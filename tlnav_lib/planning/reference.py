"""The reference stage: what turns a product-search plan into the reference the MILP tracks.

:func:`~tlnav_lib.planning.product.plan_reference` returns a :class:`ReferencePlan` (a grid path
of cell centres). This module holds what the tracking stage is handed from it: the regions the
spec names (:func:`spec_regions`), the waypoints' labels (:func:`labels_of`) and goal visits
(:class:`Goal`, :func:`milp_goals`, :func:`deepest_in_visit`), the reference's label word
(:func:`reference_word`, a :class:`~tlnav_lib.logic.words.LabelWord`), whether a lasso's cycle
may be replaced by resting at its loop point (:func:`rest_instead_of_cycle`), and its re-timing
to the MILP's steps (:func:`steps_per_move`, :func:`retime`, with the holds of :func:`hold_steps`:
:func:`milp_reference`), and the size of that MILP estimated before any of it is built
(:func:`milp_estimate`, :func:`check_milp_estimate`, refused over :data:`MAX_PLAN_MEMORY_BYTES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping, NamedTuple, overload

import numpy as np

from ..errors import ConfigError
from ..logic.ltl import OBSTACLE
from ..logic.stl import box_margin
from ..logic.words import LabelWord, holds
from ..world.maps import Box

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ..world.scenario import ControllerSettings, Scenario

__all__ = [
    "ReferencePlan", "Goal", "MilpReference", "labels_of", "deepest_in_visit", "spec_regions", "milp_goals",
    "reference_word", "rest_instead_of_cycle", "retime", "steps_per_move", "hold_steps", "milp_reference",
    "MILP_VARIABLES_PER_STEP", "BYTES_PER_VARIABLE", "MAX_PLAN_MEMORY_BYTES", "MilpEstimate", "milp_estimate",
    "check_milp_estimate",
]


@dataclass(frozen=True)
class ReferencePlan:
    """The symbolic planner's result: a grid path that satisfies the spec.

    Attributes
    ----------
    spec : str
        The specification as parsed (printed back in tlnav's ASCII syntax).
    formula : ltl.Formula
        The parsed specification (before simplification with respect to the map).
    cells : tuple of (int, int)
        Grid cells ``(i, j)`` of the path, the start first; 4-connected consecutive cells.
    path : ndarray, shape (N, 2)
        Cell centres in metres (the reference path for the tracking MILP).
    loop_start : int or None
        Index into ``cells`` where the lasso's cycle starts (``cells[loop_start] == cells[-1]``);
        ``None`` for a co-safe spec, whose plan is a finite good prefix.
    region_visits : tuple of (str, int)
        Each proposition of the spec that the path visits, in order of first entry, with the index
        into ``cells`` of that first entry.
    cosafe : bool
        Whether the (simplified) spec was co-safe, so a finite prefix suffices.
    automaton_states : int
        Number of states of the Büchi automaton searched.
    product_states_explored : int
        Product states reached by the searches (a size measure of the work done).
    warnings : tuple of str
        Notes for the user: vacuous propositions, simplifications made with respect to the map.
    timings : dict
        Seconds: ``translate_s`` (LTL -> automaton), ``search_s`` (product search), ``ltl_s``
        (the whole call, parsing and checks included).
    """

    spec: str
    formula: object
    cells: tuple
    path: np.ndarray
    loop_start: int | None
    region_visits: tuple
    cosafe: bool
    automaton_states: int
    product_states_explored: int
    warnings: tuple = ()
    timings: dict = field(default_factory=dict)

    @property
    def num_moves(self) -> int:
        """Number of moves along the path (``len(cells) - 1``)."""
        return len(self.cells) - 1

    @property
    def prefix(self) -> tuple:
        """Cells before the cycle (all cells for a co-safe plan)."""
        return self.cells if self.loop_start is None else self.cells[: self.loop_start]

    @property
    def cycle(self) -> tuple:
        """Cells of the cycle, from ``loop_start`` up to the last cell excluded (empty if co-safe)."""
        return () if self.loop_start is None else self.cells[self.loop_start : -1]



class Goal(NamedTuple):
    """One visit of a goal region along a reference path, as the tracking MILP takes it.

    A tuple, so ``name, box, step = goal`` works and a plain ``(name, Box, step)`` triple can be
    passed wherever a Goal is asked for.
    """

    #: The region's name in the scenario (e.g. ``"g1"``).
    name: str
    #: The region's box (metres).
    box: Box
    #: Index of the reference waypoint (the MILP's time step) where the visit begins.
    step: int


def labels_of(points: ArrayLike, regions: Mapping[str, Box]) -> np.ndarray:
    """``(N, R)`` bool: which closed region boxes hold each point ``(N, 2)`` (m).

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Positions in metres.
    regions : mapping str -> Box
        The region boxes, in the order of the result's columns.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    r = np.array([[b.x_min, b.x_max, b.y_min, b.y_max] for b in regions.values()], dtype=float).reshape(-1, 4)
    return (
        (p[:, None, 0] >= r[None, :, 0]) & (p[:, None, 0] <= r[None, :, 1])
        & (p[:, None, 1] >= r[None, :, 2]) & (p[:, None, 1] <= r[None, :, 3])
    )


def deepest_in_visit(points: ArrayLike, box: Box, k: int) -> int:
    """Index of the point deepest (L∞, m) inside ``box`` during the visit that begins at index ``k``.

    The visit is the run of points from ``k`` on that stay in the closed box; ``k`` itself is
    returned when ``points[k]`` is outside it.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Positions in metres.
    box : Box
        The region.
    k : int
        Index where the visit begins.
    """
    d = box_margin(box, np.asarray(points, dtype=float)[k:])
    out = np.flatnonzero(d < 0)
    run = d[: out[0]] if len(out) else d
    return int(k) + (int(np.argmax(run)) if len(run) else 0)


def spec_regions(scenario: Scenario, spec: str) -> dict[str, Box]:
    """The scenario's regions that ``spec`` names (``{name: Box}``, scenario order; no ``obstacle``).

    Parameters
    ----------
    scenario : Scenario
        The scenario whose regions are looked up.
    spec : str
        An LTL spec in tlnav's syntax (:func:`tlnav_lib.logic.ltl.parse_ltl`); its propositions that are
        not regions of the scenario are left out.
    """
    from ..logic.ltl import parse_ltl

    names = parse_ltl(spec).atoms()
    return {n: r.box for n, r in scenario.regions.items() if n in names and n != OBSTACLE}


def milp_goals(scenario: Scenario, plan: ReferencePlan,
               regions: dict[str, Box] | None = None) -> tuple[np.ndarray, tuple[Goal, ...], tuple[str, ...]]:
    """Reference waypoints and the goal visits (:class:`Goal`) for the MILP from a reference plan.

    Every visit counts, not only the first: each maximal run of waypoints inside a region the spec
    names (``regions``, default :func:`spec_regions`) is one visit, with the index where it begins,
    in path order. The MILP enters each visit ``goal_margin_m`` deep; the label-preserving bounds
    (:mod:`tlnav_lib.tracking.labels`) keep the whole motion in the reference's sequence of labels. The whole
    reference is tracked, a lasso's cycle included.

    Parameters
    ----------
    scenario : Scenario
        The scenario the plan was made on.
    plan : ReferencePlan
        The LTL stage's result (:class:`ReferencePlan`): its ``path`` (cell
        centres, metres) and ``spec`` are used.
    regions : dict, optional
        ``{name: Box}`` of the regions that count as goals; default: those ``plan.spec`` names
        (:func:`spec_regions`).

    Returns
    -------
    reference : ndarray, shape (N, 2)
    goals : tuple of Goal
    warnings : tuple of str
    """
    ref = np.asarray(plan.path, dtype=float).reshape(-1, 2)
    regions = spec_regions(scenario, plan.spec) if regions is None else regions
    goals = []
    if regions and len(ref):
        inside = labels_of(ref, regions)  # (N, R)
        starts = inside & ~np.vstack([np.zeros((1, inside.shape[1]), bool), inside[:-1]])
        for k, r in zip(*np.nonzero(starts)):
            name = list(regions)[r]
            goals.append(Goal(name, regions[name], int(k)))
    return ref, tuple(goals), ()


def _letters(ref: np.ndarray, regions: dict[str, Box]) -> list[frozenset[str]]:
    names = list(regions)
    inside = labels_of(ref, regions) if names else np.zeros((len(ref), 0), bool)
    return [frozenset(n for n, b in zip(names, row) if b) for row in inside]


def reference_word(ref: np.ndarray, regions: dict[str, Box], loop_start: int | None) -> LabelWord:
    """The reference's label word (a :class:`~tlnav_lib.logic.words.LabelWord`); it rests at its end if not a lasso.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres (N >= 1), one letter each.
    regions : dict
        ``{name: Box}``: the propositions of the letters (a waypoint's letter is the set of regions
        it lies in).
    loop_start : int or None
        Index into ``ref`` where a lasso's cycle starts (``ref[loop_start]`` equals ``ref[-1]``,
        which is not repeated in the loop); None: the word ends with its last letter for ever.

    Notes
    -----
    The word has its repeats removed (:meth:`~tlnav_lib.logic.words.LabelWord.stutter_free`), as
    the flown word of the check has: ``X`` is "at the next change of label" on both.
    """
    letters = _letters(ref, regions)
    if loop_start is None:
        return LabelWord(prefix=tuple(letters[:-1]), loop=(letters[-1],)).stutter_free()
    return LabelWord(prefix=tuple(letters[:loop_start]),
                     loop=tuple(letters[loop_start:-1]) or (letters[-1],)).stutter_free()


def rest_instead_of_cycle(spec: str, ref: np.ndarray, regions: dict[str, Box], loop_start: int | None) -> bool:
    """Whether stopping at the lasso's loop point for ever satisfies ``spec`` as well as its cycle does.

    The grid has no self-loops, so a reach-avoid lasso closes with a 2-cycle; a vehicle can stay.
    Checked with the evaluator of :mod:`tlnav_lib.logic.words` (the independent check's) on the reference's labels.

    Parameters
    ----------
    spec : str
        The LTL spec in tlnav's syntax.
    ref : ndarray, shape (N, 2)
        The lasso's waypoints in metres.
    regions : dict
        ``{name: Box}`` giving the waypoints' labels.
    loop_start : int or None
        Index into ``ref`` where the cycle starts; None (no cycle) returns False.
    """
    if loop_start is None:
        return False
    letters = _letters(ref, regions)
    return holds(spec, LabelWord(prefix=tuple(letters[:loop_start]), loop=(letters[loop_start],)).stutter_free())


@overload
def retime(ref: np.ndarray, steps_per_move: int, labels: None = None) -> np.ndarray: ...
@overload
def retime(ref: np.ndarray, steps_per_move: int, labels: ArrayLike) -> tuple[np.ndarray, np.ndarray]: ...
def retime(ref: np.ndarray, steps_per_move: int,
           labels: ArrayLike | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The reference with every move split into ``steps_per_move`` equal steps (m, one per MILP step).

    With ``labels`` ((N, R) bool, one row per waypoint) also returns the re-timed waypoints'
    labels: each takes the label of the nearer of its move's two cells (the later one at the
    midpoint), so a waypoint on a region's edge is not read as in both regions.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres.
    steps_per_move : int
        Steps per move (see :func:`steps_per_move`); 1 or less, or fewer than two waypoints,
        returns ``ref`` unchanged.
    labels : array_like of bool, shape (N, R), optional
        ``labels[k, r]``: waypoint ``k`` lies in region ``r``.

    Returns
    -------
    ndarray, shape ((N - 1) * steps_per_move + 1, 2)
        The re-timed waypoints, metres; with ``labels``, the pair ``(waypoints, labels)``, the
        labels of shape ``((N - 1) * steps_per_move + 1, R)``.
    """
    n = int(steps_per_move)
    if n <= 1 or len(ref) < 2:
        return ref if labels is None else (ref, np.asarray(labels, bool))
    j = np.arange(n) / n
    seg = ref[:-1, None, :] + j[None, :, None] * (ref[1:] - ref[:-1])[:, None, :]
    out = np.vstack([seg.reshape(-1, 2), ref[-1:]])
    if labels is None:
        return out
    lab = np.asarray(labels, bool)
    src = np.arange(len(ref) - 1)[:, None] + (j[None, :] >= 0.5)
    return out, np.vstack([lab[src.ravel()], lab[-1:]])


def steps_per_move(ref: np.ndarray, controller: ControllerSettings) -> int:
    """MILP steps per reference move so that the reference asks for at most half of ``v_max``.

    One waypoint per step (the paper's setting) moves one cell per ``dt``: 1 m/s on a 1 m grid
    at dt = 1 s. A shorter ``dt`` or a coarser grid would ask for more than the vehicle can do,
    so each move is split into equal steps.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        Reference waypoints in metres; the longest move (L-infinity, per axis) decides.
    controller : ControllerSettings
        Uses ``v_max`` (m/s) and ``dt`` (s).

    Returns
    -------
    int
        At least 1 (also for fewer than two waypoints).
    """
    if len(ref) < 2:
        return 1
    move = float(np.max(np.abs(np.diff(ref, axis=0))))
    speed = 0.5 * float(controller.v_max)
    return max(1, int(math.ceil(move / (speed * float(controller.dt)) - 1e-9)))


def hold_steps(controller: ControllerSettings) -> int:
    """Steps to speed up from rest to ``v_max`` (or to brake from it): ``⌈v_max / (u_max · dt)⌉``.

    The reference moves at ``v_max / 2`` from its first waypoint on, but the vehicle starts at
    rest, and the last move may end at rest in the goal, ``goal_margin`` deep: so the reference
    holds its first waypoint, and its last (a lasso: its loop point), this many steps.

    Parameters
    ----------
    controller : ControllerSettings
        Uses ``v_max`` (m/s), ``u_max`` (m/s²) and ``dt`` (s).

    Examples
    --------
    >>> from tlnav_lib.world.scenario import ControllerSettings
    >>> hold_steps(ControllerSettings(v_max=2.0, u_max=1.0, dt=0.5))
    4
    """
    c = controller
    return int(math.ceil(float(c.v_max) / (float(c.u_max) * float(c.dt)) - 1e-9))


class MilpReference(NamedTuple):
    """A reference re-timed for the tracking MILP (:func:`milp_reference`): one waypoint per MILP step."""

    #: ``(K, 2)`` waypoints (m), one per MILP step.
    waypoints: np.ndarray
    #: ``(K, R)`` bool: the waypoints' labels (the columns of the regions given).
    labels: np.ndarray
    #: The goal visits with their steps in the re-timed reference.
    goals: tuple[Goal, ...]
    #: Step where the cycle starts (the last copy of the loop point), or None.
    loop_start: int | None
    #: ``(K,)``: for each step, its waypoint of :func:`retime`'s result (before the holds); the
    #: grid waypoint is that index ``// steps_per_move``.
    source: np.ndarray


def milp_reference(ref: np.ndarray, goals: tuple[Goal, ...], loop_start: int | None, labels: ArrayLike,
                   per_move: int, hold: int) -> MilpReference:
    """The reference the MILP tracks: :func:`retime` into ``per_move`` steps per move, with holds.

    Extra copies of some waypoints, ``hold`` each: the first (speed up from rest), each goal
    visit's deepest one (go ``goal_margin`` deep and come out again) and, without a cycle, the
    last (brake); a goal's step becomes its first waypoint's first copy, the loop start its loop
    point's last copy.

    Parameters
    ----------
    ref : ndarray, shape (N, 2)
        The reference waypoints (m), e.g. :func:`milp_goals`'s.
    goals : tuple of Goal
        Its goal visits (steps index ``ref``).
    loop_start : int or None
        Index into ``ref`` where a lasso's cycle starts; None: the reference rests at its end.
    labels : array_like of bool, shape (N, R)
        The waypoints' labels (:func:`labels_of`).
    per_move : int
        Steps per move (:func:`steps_per_move`).
    hold : int
        Steps of each hold (:func:`hold_steps`).

    Returns
    -------
    MilpReference

    Examples
    --------
    >>> ref = np.array([[0.5, 0.5], [1.5, 0.5]])
    >>> r = milp_reference(ref, (), None, np.zeros((2, 0), bool), per_move=2, hold=1)
    >>> r.waypoints[:, 0].tolist(), r.source.tolist()
    ([0.5, 0.5, 1.0, 1.5, 1.5], [0, 0, 1, 2, 2])
    """
    n = per_move
    tref, tlab = retime(ref, n, labels)
    extra = np.zeros(len(tref), dtype=int)
    if len(tref) > 1:
        extra[0] += hold
        for g in goals:
            extra[deepest_in_visit(ref, g.box, g.step) * n] += hold
        if loop_start is None:
            extra[-1] += hold
    idx = np.repeat(np.arange(len(tref)), 1 + extra)
    first = np.concatenate([[0], np.cumsum(1 + extra)[:-1]])  # new index of each waypoint's first copy
    last = first + extra  # ... and of its last copy
    tgoals = tuple(g._replace(step=int(first[g.step * n])) for g in goals)
    tloop = None if loop_start is None else int(last[loop_start * n])
    return MilpReference(tref[idx], tlab[idx], tgoals, tloop, idx)


# ---- the size of the MILP, before it is built --------------------------------------------------
#: Variables of the tracking MILP per step: the state (4), the input (2), ``|u|`` (2),
#: ``|y - τ|`` (2), a slack (1) and at least one box binary (1).
MILP_VARIABLES_PER_STEP = 12
#: Memory per variable and step of a whole run (bytes): the re-timed reference and its labels, the
#: MILP windows, the unicycle simulated at 10 substeps per step, the result and its JSON. Measured
#: on the Simple scenario re-timed to 84, 831 and 3,084 steps: about 20 kB per step.
BYTES_PER_VARIABLE = 2_000
#: Most memory a plan may need by :func:`milp_estimate` (2 GB): a larger one is refused before
#: anything is built, with its horizon and memory.
MAX_PLAN_MEMORY_BYTES = 2_000_000_000


class MilpEstimate(NamedTuple):
    """The size of the tracking MILP of a reference (:func:`milp_estimate`); floats, as they may be huge."""

    #: MILP steps per grid move (:func:`steps_per_move` of one cell).
    steps_per_move: float
    #: Steps of each hold (:func:`hold_steps`).
    hold_steps: float
    #: MILP steps of the whole reference.
    horizon: float
    #: ``horizon * MILP_VARIABLES_PER_STEP``.
    variables: float
    #: ``variables * BYTES_PER_VARIABLE``.
    memory_bytes: float

    @property
    def fits(self) -> bool:
        """Whether the memory is within :data:`MAX_PLAN_MEMORY_BYTES`."""
        return self.memory_bytes <= MAX_PLAN_MEMORY_BYTES


def _div(a: float, b: float) -> float:
    """``a / b`` for positive ``a``, inf where ``b`` underflowed to 0 or the quotient overflows."""
    try:
        return a / b
    except (ZeroDivisionError, OverflowError):
        return math.inf


def _ceil(x: float) -> float:
    """``ceil(x)`` as a float (inf stays inf), at least 1."""
    return max(1.0, float(math.ceil(x - 1e-9))) if math.isfinite(x) else math.inf


def milp_estimate(controller: ControllerSettings, cell_size: float, moves: int = 1, goals: int = 0,
                  loop: bool = False, per_move: int | None = None) -> MilpEstimate:
    """The horizon and memory of tracking a reference of ``moves`` grid moves, computed before building it.

    The re-timing makes each move of one cell ``⌈cell / (v_max / 2 · dt)⌉`` MILP steps
    (:func:`steps_per_move`); the reference holds its first waypoint, each goal visit and (no
    cycle) its last ``⌈v_max / (u_max · dt)⌉`` steps each (:func:`hold_steps`,
    :func:`milp_reference`). The memory is ``horizon × MILP_VARIABLES_PER_STEP × BYTES_PER_VARIABLE``.

    Parameters
    ----------
    controller : ControllerSettings
        Uses ``dt``, ``u_max`` and ``v_max``.
    cell_size : float
        The grid's cell (m): the length of one move.
    moves : int
        Grid moves of the reference (1: the shortest plan, an estimate before planning).
    goals : int
        Goal visits held.
    loop : bool
        A lasso (its last waypoint is not held).
    per_move : int, optional
        Steps per move, if known (default: from ``cell_size``).

    Examples
    --------
    >>> from tlnav_lib.world.scenario import ControllerSettings
    >>> milp_estimate(ControllerSettings(dt=0.5, v_max=2.0, u_max=1.0), 1.0, moves=10).horizon
    29.0
    """
    dt, u_max, v_max = float(controller.dt), float(controller.u_max), float(controller.v_max)
    n = float(per_move) if per_move is not None else _ceil(_div(float(cell_size), 0.5 * v_max * dt))
    h = _div(v_max, u_max * dt)
    hold = max(0.0, float(math.ceil(h - 1e-9))) if math.isfinite(h) else math.inf
    holds = 1 + int(goals) + (0 if loop else 1)
    horizon = max(0, int(moves)) * n + 1 + hold * holds
    variables = horizon * MILP_VARIABLES_PER_STEP
    return MilpEstimate(n, hold, horizon, variables, variables * BYTES_PER_VARIABLE)


def _count(x: float) -> str:
    return f"{x:,.0f}" if x < 1e15 else f"{x:.3g}"


def check_milp_estimate(controller: ControllerSettings, cell_size: float, moves: int = 1, goals: int = 0,
                        loop: bool = False, per_move: int | None = None, what: str = "") -> MilpEstimate:
    """:func:`milp_estimate`, refused with ConfigError (the horizon and memory named) over :data:`MAX_PLAN_MEMORY_BYTES`.

    Parameters
    ----------
    controller, cell_size, moves, goals, loop, per_move :
        As for :func:`milp_estimate`.
    what : str
        What is estimated, for the message (default: the shortest plan, one move).

    Raises
    ------
    ConfigError
        The estimate is over the limit: the message gives ``dt``, ``u_max``, ``v_max``, the steps per
        move and per hold, the horizon and the memory it would need.
    """
    e = milp_estimate(controller, cell_size, moves, goals, loop, per_move)
    if e.fits:
        return e
    c = controller
    what = what or "even the shortest plan (one grid move)"
    raise ConfigError(
        f"dt = {float(c.dt):g} s, u_max = {float(c.u_max):g} m/s², v_max = {float(c.v_max):g} m/s on "
        f"{float(cell_size):g} m cells make {_count(e.steps_per_move)} MILP steps per grid move and holds of "
        f"{_count(e.hold_steps)} steps: {what} needs a horizon of {_count(e.horizon)} steps and about "
        f"{e.memory_bytes / 1e9:,.3g} GB of memory, over the limit of {MAX_PLAN_MEMORY_BYTES / 1e9:g} GB; "
        "use a larger dt, v_max or u_max"
    )
