"""The playground's controller: an editable scenario plus the calls into the pipeline.

:class:`PlaygroundController` holds the state the interactive notebook edits (the raw map, the
start, the goal regions, the LTL spec and the controller settings) and turns it into a validated
:class:`~tlnav_lib.world.scenario.Scenario` when asked to plan. It knows nothing about widgets, so it
can be driven (and tested) without a browser; :mod:`tlnav_lib.apps.widgets` is a thin layer over it.

The inflated map, the transition system and the LTL reference path are cached: re-planning after a
change of the controller settings (q1, q2, ρ_min, dt, ...) reuses the reference path (it does not
depend on them; ρ_min only matters to the MILP and to re-routing, which still runs); editing the
spec re-plans only the LTL stage's search; painting a wall, moving the start or a region, or
changing the inflation radius rebuilds everything. A plan can run in a worker thread
(:meth:`PlaygroundController.start_plan` / :meth:`~PlaygroundController.run_plan` /
:meth:`~PlaygroundController.finish_plan`), so the widgets stay responsive and coalesce changes.

The controller also owns what the playground *says* (so it is tested without a browser):

* :attr:`PlaygroundController.status` -- every user action run through
  :meth:`PlaygroundController.act` writes its own status line (or clears it), so no message
  outlives the action it was about;
* :meth:`PlaygroundController.stale_reasons` -- what changed since the shown result was planned
  (the widgets dim the result and show a "settings changed, press Plan" badge);
* :meth:`PlaygroundController.plan_blocker` -- why Plan is disabled (an invalid spec), so a bad
  spec never wipes the last good result;
* :func:`format_number`, :func:`format_box`, :func:`result_summary`, :func:`result_details` --
  numbers for people (no ``np.float64(...)`` reprs, meaningful digits).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable, Protocol, Sequence

import numpy as np

from ..errors import (
    ConfigError,
    InfeasibleError,
    MapError,
    NoPlanError,
    ScenarioError,
    SolveCancelledError,
    SolverError,
    SpecSyntaxError,
    SpecViolationError,
    TimeLimitError,
    TlnavError,
    UnknownPropositionError,
)
from ..world.maps import Box, GridMap, load_image_map, load_movingai_map, parse_text_map, save_text_map
from ..io.scenario_toml import paper_scenario, scenario_to_toml
from ..world.scenario import (
    OBSTACLE,
    ControllerSettings,
    Region,
    Scenario,
    region_name_problem,
    validate_scenario,
)

if TYPE_CHECKING:
    from ..tracking.milp import MilpSettings, TrackingResult
    from ..pipeline import PipelineResult
    from ..planning.product import ReferencePlan
    from ..check.spec_check import SpecVerdict
    from ..planning.transition_system import TransitionSystem

#: Stages :meth:`PlaygroundController.plan` can run.
STAGES = ("ltl", "full")  # the pipeline's words (pipeline.STAGES); "milp" is read as "full"
#: Parameters :meth:`PlaygroundController.set_param` accepts, with their lower bounds
#: (``True`` = strictly positive, ``False`` = non-negative).
PARAMS = {"rho_min": False, "q1": False, "q2": False, "dt": True, "u_max": True, "v_max": True,
          "inflate_radius": False}
#: Paper maps offered by :meth:`PlaygroundController.load_paper_map`.
PAPER_MAPS = ("simple", "complex")
#: File kinds :meth:`PlaygroundController.load_map_file` reads.
MAP_KINDS = ("image", "grid", "movingai")
#: Most samples of the unicycle's robustness curve kept for the plot (:attr:`PlaygroundResult.unicycle_curve`).
CURVE_SAMPLES = 400
#: Labels of the stages for people.
STAGE_LABELS = {"ltl": "LTL path", "full": "LTL + MILP"}
#: Labels and units of the settings, for status lines and the stale marker.
PARAM_LABELS = {"rho_min": ("ρ_min", "m"), "q1": ("q1", ""), "q2": ("q2", ""), "dt": ("dt", "s"),
                "u_max": ("u_max", "m/s²"), "v_max": ("v_max", "m/s"),
                "inflate_radius": ("inflation", "m")}


# -- numbers for people ------------------------------------------------------------------------
def format_number(value: object, digits: int = 3, unit: str = "") -> str:
    """``value`` for a person: ``digits`` significant digits, no exponent for everyday sizes.

    Integers (Python or numpy) print as integers, booleans as ``yes``/``no``, NaN as ``–`` and
    infinities as ``∞``; ``unit`` is appended after a space. Never shows a numpy repr.

    Parameters
    ----------
    value : number or object
        A Python or numpy number (bool, int, float); anything else prints as ``str(value)``.
    digits : int, optional
        Significant digits of a float (default 3); a float of ``10**digits`` or more prints
        rounded to an integer.
    unit : str, optional
        Unit appended after a space (default none).

    Examples
    --------
    >>> format_number(np.float64(1.26649)), format_number(0.0004342, unit="s"), format_number(12345.6)
    ('1.27', '0.000434 s', '12346')
    """
    if isinstance(value, (bool, np.bool_)):
        text = "yes" if value else "no"
    elif isinstance(value, (int, np.integer)):
        text = f"{int(value):d}"
    elif isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            text = "–"
        elif math.isinf(v):
            text = "∞" if v > 0 else "−∞"
        elif v == 0:
            text = "0"
        elif abs(v) >= 10 ** digits:
            text = f"{v:.0f}"
        else:
            text = f"{v:.{digits}g}"
            if "e" in text:  # tiny numbers: plain decimals, still `digits` significant
                text = f"{v:.{digits - 1 - int(math.floor(math.log10(abs(v))))}f}"
    else:
        text = str(value)
    return f"{text} {unit}" if unit else text


def format_seconds(seconds: float) -> str:
    """A duration for a person: ``0.43 ms``, ``29 ms``, ``1.41 s``, ``72 s``.

    Parameters
    ----------
    seconds : float
        The duration in seconds; below 1 s it is shown in milliseconds (2 significant digits),
        else in seconds (3); NaN or infinite gives ``–``.
    """
    s = float(seconds)
    if not math.isfinite(s):
        return "–"
    if s < 1.0:
        return format_number(s * 1000.0, 2, "ms")
    return format_number(s, 3, "s")


def format_point(p: Sequence[float], unit: str = "m") -> str:
    """``(14.5, 3.5) m``.

    Parameters
    ----------
    p : sequence of float
        The point ``(x, y)``; only ``p[0]`` and ``p[1]`` are read.
    unit : str, optional
        Unit after the parenthesis (default ``"m"``; ``""`` for none).
    """
    return f"({format_number(p[0])}, {format_number(p[1])}) {unit}".rstrip()


def format_box(box: Box | Sequence[float]) -> str:
    """A box as ``x 3–9, y 9–11 m`` (Box or ``[x0, x1, y0, y1]`` metres).

    Parameters
    ----------
    box : Box or sequence of 4 float
        A :class:`~tlnav_lib.world.maps.Box`, or ``[x_min, x_max, y_min, y_max]`` in metres.
    """
    x0, x1, y0, y1 = (box.x_min, box.x_max, box.y_min, box.y_max) if isinstance(box, Box) else box
    return f"x {format_number(x0)}–{format_number(x1)}, y {format_number(y0)}–{format_number(y1)} m"


def display_path(path: str | os.PathLike, start: str | os.PathLike | None = None) -> str:
    """``path`` relative to ``start`` (default: the working directory, i.e. the notebook's folder).

    Parameters
    ----------
    path : path-like
        The path to show.
    start : path-like, optional
        The folder it is shown relative to; default: the current working directory. A relative
        path climbing more than two folders up (``..``), or one on another drive, is shown as
        ``path`` itself.
    """
    path = Path(path)
    try:
        rel = os.path.relpath(path, Path(start) if start is not None else Path.cwd())
    except ValueError:  # another drive
        return str(path)
    return rel if rel.count("..") <= 2 else str(path)


@dataclass(frozen=True)
class Status:
    """The playground's status line.

    Attributes
    ----------
    text : str
        One line for a person ("" = nothing to say); errors may add lines (a caret).
    kind : {"info", "busy", "ok", "warning", "error"}
    action : str
        The action that wrote it (``"plan"``, ``"set_start"``, ...).
    """

    text: str = ""
    kind: str = "info"
    action: str = ""


@dataclass(frozen=True)
class SpecFeedback:
    """What the playground tells the user about the spec they typed.

    Attributes
    ----------
    text : str
        The spec as typed.
    ok : bool
        True when the spec parses and names only defined propositions (warnings allowed).
    formula : str or None
        The parsed formula printed back in tlnav's syntax (None if it does not parse).
    errors : tuple of str
        Syntax errors (with line, column and caret) or unknown proposition names.
    warnings : tuple of str
        Vacuity ("the plan does not depend on g1") and reachability ("no plan: g2 unreachable").
    line, column : int or None
        Position of a syntax error (1-based), if any.
    hints : tuple of str
        What to do about the errors (e.g. "draw a region named g1").
    """

    text: str
    ok: bool
    formula: str | None = None
    errors: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    line: int | None = None
    column: int | None = None
    hints: tuple[str, ...] = ()

    @property
    def message(self) -> str:
        """All errors, hints and warnings, one per line ("spec OK" when there are none)."""
        lines = ([f"error: {e}" for e in self.errors] + [f"hint: {h}" for h in self.hints]
                 + [f"warning: {w}" for w in self.warnings])
        return "\n".join(lines) if lines else f"spec OK: {self.formula}"


@dataclass(frozen=True)
class PlaygroundResult:
    """One run of the pipeline from the playground.

    Attributes
    ----------
    stage : str
        ``"ltl"`` (reference path only) or ``"full"`` (reference path, MILP tracking, unicycle).
    scenario : Scenario
        The validated scenario that was planned.
    reference : ReferencePlan
        The LTL stage's result (``reference.path`` is (N, 2) metres).
    tracking : TrackingResult or None
        The MILP stage's result (None for ``stage="ltl"``).
    trajectory : ndarray, shape (K, 2)
        The positions the robustness is measured on: the MILP trajectory, or the reference path.
    distances : ndarray, shape (K,)
        Signed distance (metres) of each trajectory sample to the walls of the raw map.
    rho : float
        Safety robustness ``min_k distances[k]`` in metres.
    metrics : dict
        Name -> value for the metrics table (ρ, J, times in seconds, MILP size, path length).
    pipeline : PipelineResult
        The full result of :func:`tlnav_lib.pipeline.run` (warnings, goals, ρ margin and goal,
        ``verdict`` of the independent spec check).
    state : dict
        The editable state it was planned from (:meth:`PlaygroundController.state`), to tell
        when it is out of date.
    unicycle_curve : (ndarray, ndarray) or None
        ``(t, d)``: times (s) and signed distances (m) to the raw map's walls of the simulated
        unicycle, for the robustness plot: at most ``CURVE_SAMPLES`` samples (every k-th
        and the last; its exact minimum over all samples is ``tracking.rho.unicycle_safety``).
        None without a unicycle.
    """

    stage: str
    scenario: Scenario
    reference: ReferencePlan
    tracking: TrackingResult | None
    trajectory: np.ndarray
    distances: np.ndarray
    rho: float
    metrics: dict = field(default_factory=dict)
    pipeline: PipelineResult | None = None
    state: dict = field(default_factory=dict)
    unicycle_curve: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def verdict(self) -> SpecVerdict | None:
        """The independent spec check (:class:`~tlnav_lib.check.spec_check.SpecVerdict`) or None."""
        return None if self.pipeline is None else self.pipeline.verdict

    @property
    def spec_satisfied(self) -> bool | None:
        """Whether the flown (or reference) word satisfies the spec (None: not checked)."""
        v = self.verdict
        return None if v is None else bool(v.satisfied)

    @property
    def warnings(self) -> tuple[str, ...]:
        """The pipeline's warnings (vacuity, re-timing, re-routing, relaxed goal margins, ...)."""
        return () if self.pipeline is None else tuple(self.pipeline.warnings)

    @property
    def preview(self) -> bool:
        """Whether this is a live preview (:meth:`PlaygroundController.run_plan` with ``preview=True``):
        safe and checked, J certified within ``tracking.lp_gap`` of the optimum, the full MILP to follow."""
        return self.tracking is not None and self.tracking.preview


@dataclass(frozen=True)
class PlanJob:
    """One plan, taken from the controller's state by :meth:`PlaygroundController.start_plan`.

    Attributes
    ----------
    stage : {"ltl", "full"}
    scenario : Scenario
        The validated (immutable) scenario to plan.
    ts : TransitionSystem
        Its transition system (the controller's cached one).
    state : dict
        :meth:`PlaygroundController.state` when the job was taken: a result is current while
        the state still equals it.
    milp_settings : MilpSettings or None
    t0 : float
        ``time.perf_counter()`` when the job was taken.
    ts_s : float
        Seconds spent validating and getting the transition system.
    """

    stage: str
    scenario: Scenario
    ts: TransitionSystem
    state: dict
    milp_settings: MilpSettings | None = None
    t0: float = 0.0
    ts_s: float = 0.0


@dataclass(frozen=True)
class PlanOutcome:
    """What :meth:`PlaygroundController.run_plan` produced: a result, an error, or both.

    Both are set when the result failed its independent spec check (``SpecViolationError``):
    the offending result is kept so it can be looked at.
    """

    result: PlaygroundResult | None
    error: BaseException | None


class PlaygroundController:
    """Editable scenario state and the pipeline calls behind the playground notebook.

    Parameters
    ----------
    scenario : Scenario, optional
        Initial scenario (default: the paper's Simple map, Example A).

    Attributes
    ----------
    name : str
        Scenario name (the map's, or the uploaded file's).
    cell_size : float
        Metres per cell.
    inflate_radius : float
        Metres the walls are grown by for the symbolic planner.
    start : (float, float)
        Start position in metres.
    regions : dict of str -> Region
        Goal regions (boxes in metres), in the order they were added.
    spec : str
        The LTL spec as last set (possibly invalid: :meth:`set_spec` reports why).
    controller : ControllerSettings
        dt, u_max, rho_min, q1, q2, v_max of the tracking MILP.
    last_result : PlaygroundResult or None
        The result shown: the last successful :meth:`plan` (a failed plan keeps it; loading
        another map clears it). :meth:`stale_reasons` says whether it is out of date.
    stage : {"full", "ltl"}
        The stage Plan runs.
    status : Status
        The status line, written by every action run through :meth:`act`.
    spec_feedback : SpecFeedback
        The last check of :attr:`spec`.

    Examples
    --------
    >>> c = PlaygroundController()          # the paper's Simple map
    >>> c.set_param("rho_min", 1.5)
    >>> c.paint((30, 27))                   # a wall cell
    True
    >>> c.set_spec("F g1 & G !obstacle").ok
    True
    >>> r = c.plan(stage="ltl")             # doctest: +SKIP
    """

    def __init__(self, scenario: Scenario | None = None, stage: str = "full"):
        self._ts_cache: dict = {}
        self._trackers: dict = {}  # milp.Tracker per re-timed reference (pipeline.run keeps the last four)
        self._inflated_cache: dict = {}
        self._map_cache: dict = {}
        self._reference_cache: dict = {}
        self.last_result: PlaygroundResult | None = None
        self.status = Status("ready")
        self.plans_done = 0
        self._failed_state: dict | None = None  # the state the last failed Plan was for
        self.stage = "full" if stage == "milp" else stage
        if self.stage not in STAGES:
            raise ConfigError(f"unknown stage {stage!r}; use one of {', '.join(STAGES)}")
        self.load_scenario(scenario if scenario is not None else paper_scenario("simple"))

    # -- state ---------------------------------------------------------------------------------
    def load_scenario(self, scenario: Scenario) -> None:
        """Replace the whole state by ``scenario``'s.

        Parameters
        ----------
        scenario : Scenario
            Its name, raw map, inflation radius, start, regions, spec and controller settings are
            copied; the shown result is cleared and the spec re-checked.
        """
        self.name = scenario.name
        self.cell_size = scenario.grid_map.cell_size
        self._occupied = np.array(scenario.grid_map.occupied, dtype=bool)
        self.inflate_radius = float(scenario.inflate_radius)
        self.start = (float(scenario.start[0]), float(scenario.start[1]))
        self.regions: dict[str, Region] = dict(scenario.regions)
        self.spec = scenario.spec
        self.controller = scenario.controller
        self.last_result = None
        self._failed_state = None
        self.spec_feedback = self.check_spec(self.spec)

    @property
    def grid_map(self) -> GridMap:
        """The raw (non-inflated) map as edited so far (the same object until the next edit).

        Keeping the object lets its distance-field caches serve every re-plan on the same map.
        """
        key = (self._occupied.tobytes(), self._occupied.shape, self.cell_size)
        if self._map_cache.get("key") != key:
            self._map_cache.update(key=key, map=GridMap(self._occupied, self.cell_size))
        return self._map_cache["map"]

    @property
    def inflated_map(self) -> GridMap:
        """The edited map with walls grown by ``inflate_radius`` (cached)."""
        key = (self._occupied.tobytes(), self._occupied.shape, self.cell_size, self.inflate_radius)
        if key not in self._inflated_cache:
            self._inflated_cache.clear()
            self._inflated_cache[key] = self.grid_map.inflate(self.inflate_radius)
        return self._inflated_cache[key]

    def scenario(self, validate: bool = True) -> Scenario:
        """The current state as a :class:`Scenario` (validated unless ``validate=False``).

        Parameters
        ----------
        validate : bool, optional
            Check the scenario (:func:`tlnav_lib.world.scenario.validate_scenario`) before returning it
            (default True).

        Raises
        ------
        ScenarioError
            The start is inside a (possibly inflated) wall, a region is off the map or walled in.
        """
        s = Scenario(name=self.name, grid_map=self.grid_map, inflate_radius=self.inflate_radius,
                     inflated_map=self.inflated_map, start=self.start, regions=dict(self.regions),
                     spec=self.spec, controller=self.controller)
        if validate:
            validate_scenario(s, f"playground scenario '{self.name}'")
        return s

    def transition_system(self) -> TransitionSystem:
        """The transition system of the current scenario (cached until map, start or regions change)."""
        from ..planning.transition_system import build_transition_system

        s = self.scenario()
        key = (s.inflated_map, s.start_cell, tuple((r.name, r.box) for r in s.regions.values()))
        if key not in self._ts_cache:
            self._ts_cache.clear()
            self._ts_cache[key] = build_transition_system(s)
        return self._ts_cache[key]

    # -- maps ----------------------------------------------------------------------------------
    def load_paper_map(self, name: str) -> None:
        """Load the paper's ``"simple"`` or ``"complex"`` scenario (map, start, regions, spec).

        Parameters
        ----------
        name : str
            One of :data:`PAPER_MAPS` (case and surrounding spaces ignored); another name raises
            ScenarioError.
        """
        key = name.strip().lower()
        if key not in PAPER_MAPS:
            raise ScenarioError(f"no paper map named {name!r}; choose one of {', '.join(PAPER_MAPS)}")
        self.load_scenario(paper_scenario(key))

    def new_empty_map(self, nx: int, ny: int, cell_size: float = 1.0, border: bool = True) -> None:
        """Start over on an empty ``nx`` x ``ny`` grid (one-cell border wall unless ``border=False``).

        The start goes near the lower-left corner and one region ``g1`` near the upper-right
        corner, with the spec ``F g1 & G !obstacle``, so Plan works at once.

        Parameters
        ----------
        nx, ny : int
            Columns and rows of cells, each in 4..500 (a MapError otherwise).
        cell_size : float, optional
            Side of a cell in metres (default 1).
        border : bool, optional
            Make the outermost ring of cells walls (default True).
        """
        for v, what in ((nx, "nx"), (ny, "ny")):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 4 <= v <= 500:
                raise MapError(f"{what} must be an integer number of cells in 4..500, got {v!r}")
        occ = np.zeros((int(nx), int(ny)), dtype=bool)
        if border:
            occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        self._set_map(GridMap(occ, cell_size), name=f"Empty {nx} x {ny} grid")
        s = self.cell_size
        self.inflate_radius = min(self.inflate_radius, 1.0 * s)
        self.start = self._free_point(2, 2)
        gx, gy = int(nx) - 5, int(ny) - 5
        if gx > 2 and gy > 2:
            self.regions = {"g1": Region("g1", Box(gx * s, (gx + 2) * s, gy * s, (gy + 2) * s))}
            self.spec = "F g1 & G !obstacle"
        else:
            self.regions, self.spec = {}, "G !obstacle"
        self.spec_feedback = self.check_spec(self.spec)

    def load_map_file(self, data: bytes, kind: str, *, cell_size: float = 1.0,
                      shape: tuple[int, int] | None = None, name: str = "uploaded map") -> None:
        """Load an uploaded map file given as bytes.

        The start is kept if it is still free on the new map, otherwise moved to the free cell
        nearest to it; regions that no longer fit on the map are dropped.

        Parameters
        ----------
        data : bytes
            File contents.
        kind : {"image", "grid", "movingai"}
            Picture (dark pixels = walls), tlnav text grid (``#`` wall, ``.`` free) or a MovingAI
            ``.map`` file. :func:`guess_map_kind` picks one from a file name.
        cell_size : float, optional
            Side of a cell in metres (default 1).
        shape : (int, int), optional
            Columns and rows to resample an image to (default: one cell per pixel).
        name : str, optional
            The map's name, also used in error messages (the uploaded file's name); for an image
            its suffix tells Pillow the format (default ``"uploaded map"``, read as PNG).
        """
        if kind not in MAP_KINDS:
            raise MapError(f"unknown map kind {kind!r}; use one of {', '.join(MAP_KINDS)}")
        data = bytes(data)
        if kind == "grid":
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise MapError(f"{name}: a text grid must be UTF-8 text ({exc})") from None
            gm = parse_text_map(text, cell_size, source=name)
        else:
            suffix = ".map" if kind == "movingai" else Path(name).suffix or ".png"
            with tempfile.TemporaryDirectory() as tmp:
                p = Path(tmp) / f"upload{suffix}"
                p.write_bytes(data)
                try:
                    gm = (load_movingai_map(p, cell_size) if kind == "movingai"
                          else load_image_map(p, shape=shape, cell_size=cell_size))
                except MapError as exc:
                    raise MapError(str(exc).replace(str(p), name)) from None
        self._set_map(gm, name=name)

    def _set_map(self, gm: GridMap, name: str) -> None:
        self.name = name
        self.cell_size = gm.cell_size
        self._occupied = np.array(gm.occupied, dtype=bool)
        self.regions = {k: r for k, r in self.regions.items()
                        if r.box.x_max <= gm.width and r.box.y_max <= gm.height}
        x, y = self.start
        i = min(max(int(x // gm.cell_size), 0), gm.nx - 1)
        j = min(max(int(y // gm.cell_size), 0), gm.ny - 1)
        self.start = self._free_point(i, j)
        self.last_result = None
        self._failed_state = None
        self.spec_feedback = self.check_spec(self.spec)

    def _free_point(self, i: int, j: int) -> tuple[float, float]:
        """Centre of cell (i, j) if free on the inflated map, else of the nearest such cell."""
        inf = self.inflated_map
        i, j = min(max(i, 0), inf.nx - 1), min(max(j, 0), inf.ny - 1)
        if inf.occupied[i, j]:
            near = inf.nearest_free_cell(i, j) or self.grid_map.nearest_free_cell(i, j)
            if near is not None:
                i, j = near
        return inf.cell_center(i, j)

    # -- edits ---------------------------------------------------------------------------------
    def paint(self, cell: tuple[int, int], wall: bool = True) -> bool:
        """Set cell ``(i, j)`` to wall (or free with ``wall=False``); returns whether it changed.

        Parameters
        ----------
        cell : (int, int)
            Column and row ``(i, j)`` of the cell; off the grid raises MapError.
        wall : bool, optional
            True (default) paints a wall, False erases it.
        """
        i, j = int(cell[0]), int(cell[1])
        if not (0 <= i < self._occupied.shape[0] and 0 <= j < self._occupied.shape[1]):
            raise MapError(f"cell ({i}, {j}) is outside the {self._occupied.shape[0]} x "
                           f"{self._occupied.shape[1]} grid")
        if self._occupied[i, j] == wall:
            return False
        self._occupied[i, j] = wall
        return True

    def paint_segment(self, p0: tuple[float, float], p1: tuple[float, float], wall: bool = True) -> int:
        """Paint every cell the segment ``p0 -> p1`` (metres) crosses; returns how many changed.

        Mouse drags report sparse positions, so a stroke is drawn as segments between them.

        Parameters
        ----------
        p0, p1 : (float, float)
            End points ``(x, y)`` in metres; the parts of the segment outside the map are ignored.
        wall : bool, optional
            True (default) paints walls, False erases them.
        """
        a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
        n = max(2, int(math.ceil(np.abs(b - a).max() / (0.25 * self.cell_size))) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        gm = self.grid_map
        inside = (pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts[:, 0] < gm.width) & (pts[:, 1] < gm.height)
        cells = {tuple(c) for c in gm.cells_of(pts[inside]).tolist()}
        return sum(self.paint(c, wall) for c in cells)

    def set_start(self, x: float, y: float) -> None:
        """Move the start to ``(x, y)`` metres (must be inside the map and not in a raw wall).

        Parameters
        ----------
        x, y : float
            The new start in metres; outside the map or in a wall cell raises MapError.
        """
        gm = self.grid_map
        i, j = gm.cell_of(x, y)
        if gm.occupied[i, j]:
            raise MapError(f"start ({x:g}, {y:g}) m is inside a wall (cell [{i}, {j}])")
        self.start = (float(x), float(y))

    def add_region(self, name: str, box: Box | Sequence[float]) -> Region:
        """Add (or replace) the goal region ``name`` covering ``box`` (Box or [x0, x1, y0, y1] m).

        Parameters
        ----------
        name : str
            The region's name, a proposition of the spec (surrounding spaces removed); it must be
            a valid identifier and not a reserved word (ScenarioError otherwise).
        box : Box or sequence of 4 float
            A :class:`~tlnav_lib.world.maps.Box`, or ``[x0, x1, y0, y1]`` in metres in either order per
            axis; it must overlap the map and contain at least one cell centre.
        """
        name = str(name).strip()
        problem = region_name_problem(name)  # the spec parser's identifier rule, one rule everywhere
        if problem:
            raise ScenarioError(problem)
        if not isinstance(box, Box):
            x0, x1, y0, y1 = (float(v) for v in box)
            box = Box(min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1))
        gm = self.grid_map
        if box.x_max <= 0 or box.y_max <= 0 or box.x_min >= gm.width or box.y_min >= gm.height:
            raise ScenarioError(f"region '{name}' {box.as_list()} lies outside the map "
                                f"[0, {gm.width:g}] x [0, {gm.height:g}] m")
        if len(gm.cells_in_box(box)) == 0:
            raise ScenarioError(f"region '{name}' {box.as_list()} contains no cell centre; make it "
                                f"at least one cell ({gm.cell_size:g} m) wide")
        self.regions[name] = Region(name, box)
        return self.regions[name]

    def add_region_cells(self, name: str, cell_a: tuple[int, int], cell_b: tuple[int, int]) -> Region:
        """Add region ``name`` spanning the cells ``cell_a`` to ``cell_b`` (corners, inclusive).

        Parameters
        ----------
        name : str
            The region's name (see :meth:`add_region`).
        cell_a, cell_b : (int, int)
            Opposite corner cells ``(i, j)``, in any order; the region is the box of cell edges
            that covers both.
        """
        s = self.cell_size
        (i0, i1), (j0, j1) = sorted((cell_a[0], cell_b[0])), sorted((cell_a[1], cell_b[1]))
        return self.add_region(name, Box(i0 * s, (i1 + 1) * s, j0 * s, (j1 + 1) * s))

    def remove_region(self, name: str) -> None:
        """Delete region ``name`` (the spec may then name an unknown proposition).

        Parameters
        ----------
        name : str
            An existing region's name; an unknown one raises ScenarioError.
        """
        if name not in self.regions:
            raise ScenarioError(f"no region named {name!r}; regions: {', '.join(self.regions) or '(none)'}")
        del self.regions[name]

    def next_region_name(self) -> str:
        """The first unused name ``g1``, ``g2``, ..."""
        k = 1
        while f"g{k}" in self.regions:
            k += 1
        return f"g{k}"

    def set_param(self, name: str, value: float) -> None:
        """Set a controller setting (``rho_min q1 q2 dt u_max v_max``) or ``inflate_radius``, metres/seconds.

        Parameters
        ----------
        name : str
            A key of :data:`PARAMS` (``inflation`` is read as ``inflate_radius``); another name
            raises ScenarioError.
        value : float
            The new value in the setting's unit (:data:`PARAM_LABELS`: ``rho_min`` and
            ``inflate_radius`` m, ``dt`` s, ``u_max`` m/s², ``v_max`` m/s, ``q1``, ``q2`` weights):
            finite, non-negative, and positive for ``dt``, ``u_max``, ``v_max``.
        """
        if name == "inflation":
            name = "inflate_radius"
        if name not in PARAMS:
            raise ScenarioError(f"unknown parameter {name!r}; known: {', '.join(PARAMS)}")
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not math.isfinite(value):
            raise ScenarioError(f"parameter {name} must be a finite number, got {value!r}")
        value = float(value)
        if value < 0 or (PARAMS[name] and value == 0):
            raise ScenarioError(f"parameter {name} must be {'positive' if PARAMS[name] else 'non-negative'}, "
                                f"got {value:g}")
        if name == "inflate_radius":
            self.inflate_radius = value
        else:
            # (through the constructor, as dataclasses.replace does: the settings are validated again)
            self.controller = ControllerSettings(**(asdict(self.controller) | {name: value}))

    def get_param(self, name: str) -> float:
        """Current value of a parameter of :data:`PARAMS` (or ``inflation``).

        Parameters
        ----------
        name : str
            ``inflate_radius`` (or ``inflation``), or a controller setting's name.
        """
        if name in ("inflation", "inflate_radius"):
            return self.inflate_radius
        return float(getattr(self.controller, name))

    # -- spec ----------------------------------------------------------------------------------
    def set_spec(self, text: str) -> SpecFeedback:
        """Store the spec and check it: syntax, names, vacuity, reachability of its regions.

        Parameters
        ----------
        text : str
            The LTL (or timed) spec in tlnav's syntax; it is stored even when invalid, and the
            returned feedback says why.
        """
        self.spec = text
        self.spec_feedback = self.check_spec(text)
        return self.spec_feedback

    def check_spec(self, text: str, advice: bool = True) -> SpecFeedback:
        """Check ``text`` against the current regions without storing it.

        Parameters
        ----------
        text : str
            The LTL (or timed) spec in tlnav's syntax, over the current regions and ``obstacle``.
        advice : bool, optional
            True (default) also gives the vacuity and reachability warnings; False checks syntax
            and names only.
        """
        from ..logic import automata, ltl

        props = tuple(self.regions) + (OBSTACLE,)
        if not text.strip():
            return SpecFeedback(text, False, errors=("the spec is empty; e.g. F g1 & G !obstacle",))
        try:
            from ..logic.timed import is_timed, parse_timed_spec

            # a timed spec (F[a,b], G[a,b], U[a,b] in seconds): checked by the timed parser, then
            # the rest of the advice is given on its untimed LTL abstraction
            f = ltl.parse_ltl(parse_timed_spec(text, tuple(self.regions), float(self.controller.dt)).untimed
                              if is_timed(text) else text, props)
        except SpecSyntaxError as exc:
            return SpecFeedback(text, False, errors=(str(exc),), line=exc.line, column=exc.column)
        except UnknownPropositionError as exc:
            name = getattr(exc, "name", None)
            if not self.regions:
                hint = ("this map has no goal regions yet: choose the mouse mode 'region' and drag a "
                        f"rectangle on the map (it is named {name or 'g1'})")
            elif name is not None and region_name_problem(name) is None:
                hint = (f"to define {name}, choose the mouse mode 'region', type {name} as the region "
                        "name and drag a rectangle on the map")
            else:
                hint = ""
            return SpecFeedback(text, False, errors=(str(exc),), hints=(hint,) if hint else ())
        if not advice:
            return SpecFeedback(text, True, formula=str(f))
        warnings = []
        try:
            vac = automata.vacuous_propositions(f)
        except TlnavError as exc:  # the check is advice only
            vac, warnings = (), [f"vacuity check failed: {exc}"]
        seen: dict[str, list[str]] = {}
        for name, value in vac:
            seen.setdefault(name, []).append(value)
        for name, values in seen.items():
            if len(values) == 2:
                warnings.append(f"{name} does not influence the spec at all (vacuous)")
            else:
                warnings.append(f"{name} is vacuous: replacing it by {values[0]} leaves the spec unchanged")
        warnings += self._reachability_warnings(f.atoms())
        return SpecFeedback(text, True, formula=str(f), warnings=tuple(warnings))

    def _reachability_warnings(self, atoms: Iterable[str]) -> list[str]:
        from scipy.sparse import csgraph

        try:
            ts = self.transition_system()
        except TlnavError as exc:
            return [f"no plan: {exc}"]
        _, comp = csgraph.connected_components(ts.csr, directed=True, connection="strong")
        reach = comp == comp[ts.start_index]
        out = []
        for name in sorted(atoms):
            if name == OBSTACLE or name not in ts.propositions:
                continue
            has = ((ts.labels >> ts.propositions.index(name)) & 1).astype(bool)
            if not has.any():
                out.append(f"no plan: {name} has no free cell after inflating the walls by "
                           f"{self.inflate_radius:g} m")
            elif not (has & reach).any():
                out.append(f"no plan: {name} unreachable from the start")
        return out

    # -- planning ------------------------------------------------------------------------------
    def reference_plan(self, ts: TransitionSystem | None = None, spec: str | None = None) -> ReferencePlan:
        """The LTL stage's reference plan of ``spec`` on ``ts`` (default: the current ones), cached.

        The reference depends only on the transition system (inflated map, start cell, regions)
        and the spec, not on the controller settings (q1, q2, ρ_min, dt, ...): a re-plan after a
        slider move reuses it. The cache is dropped when the transition system changes.

        Parameters
        ----------
        ts : TransitionSystem, optional
            The transition system to plan on; default :meth:`transition_system`.
        spec : str, optional
            The LTL spec; default the controller's ``spec``.

        Raises
        ------
        SpecSyntaxError, UnknownPropositionError, NoPlanError
        """
        from ..planning.product import plan_reference

        system = self.transition_system() if ts is None else ts
        spec = self.spec if spec is None else spec
        cache = self._reference_cache
        if cache.get("ts") is not system:
            cache.clear()
            cache["ts"] = system
        plans = cache.setdefault("plans", {})
        if spec not in plans:
            plans[spec] = plan_reference(system, spec)
        return plans[spec]

    def start_plan(self, stage: str | None = None, milp_settings: MilpSettings | None = None) -> PlanJob:
        """Take what a plan needs from the current state (call from the thread that edits it).

        The returned :class:`PlanJob` holds immutable values only (the validated scenario, the
        cached transition system, the state it was taken from), so :meth:`run_plan` may run it
        in another thread while the user keeps editing.

        Parameters
        ----------
        stage : {"ltl", "full"}, optional
            What the plan runs (as :meth:`set_stage`); default the current stage.
        milp_settings : MilpSettings, optional
            Options of the tracking MILP, passed to :func:`tlnav_lib.pipeline.run`; default
            ``MilpSettings(warm_start=True)``: a re-plan starts from the previous solution (J within
            the MIP gap as always; the trajectory may differ from a fresh run's within it).

        Raises
        ------
        ScenarioError
            The start is inside a (possibly inflated) wall, a region is off the map or walled in.
        """
        if milp_settings is None:
            from ..tracking.milp import MilpSettings

            milp_settings = MilpSettings(warm_start=True)
        if stage is not None:
            self.set_stage(stage)
        t0 = time.perf_counter()
        state = self.state()
        try:
            scen = self.scenario()
            ts = self.transition_system()
        except Exception:
            self._failed_state = state
            raise
        return PlanJob(self.stage, scen, ts, state, milp_settings, t0, time.perf_counter() - t0)

    def run_plan(self, job: PlanJob, preview: bool = False) -> PlanOutcome | None:
        """Run ``job`` through :func:`tlnav_lib.pipeline.run`; never raises (errors are in the outcome).

        Safe to call from a worker thread: it reads only ``job``, the reference cache and the
        MILP trackers (plans run one at a time).

        Parameters
        ----------
        job : PlanJob
            What :meth:`start_plan` took from the state.
        preview : bool
            Only the quick preview after a change of q1, q2 or ρ_min
            (:func:`tlnav_lib.pipeline.preview`: the last MILP solution's boxes
            re-optimised as an LP, safe and spec-checked, not proven optimal). Returns None when
            there is no preview (nothing solved before for this reference, another change, an
            LTL-only stage, a timed spec, the old boxes do not fit, or its solve was cancelled:
            :mod:`tlnav_lib.tracking.highs`); the caller then runs the full plan, as it does after a preview.
            A cancelled full plan's outcome carries :class:`~tlnav_lib.errors.SolveCancelledError`.
        """
        from .. import pipeline
        from ..errors import TlnavError
        from ..logic.timed import is_timed

        if preview:
            if job.stage == "ltl" or not self._trackers or is_timed(job.scenario.spec):
                return None
            t_ref = time.perf_counter()
            try:
                ref = self.reference_plan(job.ts, job.scenario.spec)
                ref_s = time.perf_counter() - t_ref
                pr = pipeline.preview(job.scenario, ts=job.ts, milp_settings=job.milp_settings, reference=ref,
                                      trackers=self._trackers)
            except SpecViolationError as exc:  # the preview failed its independent check: show it
                res = None if exc.result is None else self._result(job, exc.result, True, ref_s)
                return PlanOutcome(res, exc)
            except (TlnavError, SolveCancelledError):  # the full plan reports it (or is cancelled too)
                return None
            return None if pr is None else PlanOutcome(self._result(job, pr, True, ref_s), None)

        t_ref = time.perf_counter()
        stage = "ltl" if job.stage == "ltl" else "full"
        try:
            scen = job.scenario
            timed = is_timed(scen.spec)  # a timed spec's route depends on the speeds: not cached
            cached = not timed and "plans" in self._reference_cache and self._reference_cache.get("ts") is job.ts \
                and scen.spec in self._reference_cache["plans"]
            known = None if timed else self.reference_plan(job.ts, scen.spec)
            ref_s = time.perf_counter() - t_ref
            try:
                # the MILP stage keeps its compiled problems in self._trackers: a q1, q2 or rho_min
                # change re-solves them instead of building and compiling again
                pr = pipeline.run(scen, stage=stage, ts=job.ts, milp_settings=job.milp_settings, reference=known,
                                  reroute=True, trackers=self._trackers)
            except SpecViolationError as exc:
                res = None if exc.result is None else self._result(job, exc.result, cached, ref_s)
                return PlanOutcome(res, exc)
        except Exception as exc:  # noqa: BLE001 - the outcome carries it to finish_plan / plan
            return PlanOutcome(None, exc)
        return PlanOutcome(self._result(job, pr, cached, ref_s), None)

    def finish_plan(self, job: PlanJob, outcome: PlanOutcome) -> Status:
        """Show a finished job: keep its result (a failure keeps the last good one) and write the status.

        A preview's result is kept and shown the same way (its status says it is a preview being
        refined); it is not counted in ``plans_done``.

        Parameters
        ----------
        job : PlanJob
            The job that ran.
        outcome : PlanOutcome
            What :meth:`run_plan` returned for it.
        """
        if outcome.result is not None:
            self.last_result = outcome.result
        if outcome.error is not None:
            self._failed_state = job.state
            self.status = self._error_status("plan", outcome.error)
        else:
            assert outcome.result is not None  # an outcome without an error has a result
            self._failed_state = None
            if not outcome.result.preview:
                self.plans_done += 1
            self.status = self.result_status(outcome.result)
        return self.status

    def plan(self, stage: str | None = None, milp_settings: MilpSettings | None = None) -> PlaygroundResult:
        """Run the pipeline on the current scenario up to ``stage`` (``"ltl"`` or ``"full"``).

        Calls :func:`tlnav_lib.pipeline.run` with the cached transition system and the cached
        reference path (:meth:`reference_plan`; with re-routing, as a fresh run would). A failure
        keeps the last good result in ``last_result`` (it is then out of date: :meth:`stale_reasons`).

        Parameters
        ----------
        stage : {"ltl", "full"}, optional
            Reference path only, or reference path + MILP tracking + unicycle (``"milp"`` is
            accepted as a synonym of ``"full"``); default :attr:`stage`. It becomes :attr:`stage`.
        milp_settings : MilpSettings, optional
            Options of :func:`tlnav_lib.tracking.milp.track`.

        Returns
        -------
        PlaygroundResult
            Also kept in ``last_result``.

        Raises
        ------
        ScenarioError, SpecSyntaxError, UnknownPropositionError, NoPlanError, InfeasibleError, SolverError
        SpecViolationError
            The result failed its independent spec check (a bug in tlnav); ``last_result`` then
            holds that result, so the failing trajectory can be looked at.
        """
        job = self.start_plan(stage, milp_settings)
        outcome = self.run_plan(job)
        assert outcome is not None  # only a preview may have no outcome
        if outcome.error is not None:
            if outcome.result is not None:
                self.last_result = outcome.result
            self._failed_state = job.state
            raise outcome.error
        assert outcome.result is not None  # an outcome without an error has a result
        self._failed_state = None
        self.plans_done += 1
        self.last_result = outcome.result
        return outcome.result

    def _result(self, job: PlanJob, pr: PipelineResult, cached: bool = False, ref_s: float = 0.0) -> PlaygroundResult:
        stage, scen, ts = job.stage, job.scenario, job.ts
        reference, tracking = pr.plan, pr.tracking
        xy = tracking.positions if tracking is not None else np.asarray(pr.reference, dtype=float)
        d = pr.rho.distances  # of xy, measured once by the pipeline (stl.phi_robustness)
        uni = getattr(tracking, "unicycle", None)
        curve = None
        if uni is not None and len(uni.t):
            # the plot is a few hundred pixels wide: exact distances, but not of all ~10 samples per step
            k = np.unique(np.r_[np.arange(0, len(uni.t), max(1, -(-len(uni.t) // CURVE_SAMPLES))), len(uni.t) - 1])
            curve = (np.asarray(uni.t, float)[k],
                     scen.grid_map.signed_distance(np.column_stack([np.asarray(uni.x)[k], np.asarray(uni.y)[k]])))
        metrics: dict[str, float | int | str | bool | None] = {"ρ [m]": float(pr.rho.safety), "ρ_min [m]": float(scen.controller.rho_min),
                   "spec satisfied": pr.spec_satisfied,
                   "path length [m]": float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0,
                   "path moves": reference.num_moves, "automaton states": reference.automaton_states,
                   "TS states": ts.num_states, "TS build [s]": job.ts_s,
                   "LTL time [s]": ref_s + float(pr.timings.get("ltl_s", 0.0)),
                   "reference reused": bool(cached)}
        if "check_s" in pr.timings:
            metrics["spec check time [s]"] = pr.timings["check_s"]
        if tracking is not None:
            metrics.update(_tracking_metrics(tracking))
        metrics["total time [s]"] = time.perf_counter() - job.t0
        return PlaygroundResult(stage, scen, reference, tracking, xy, d, float(pr.rho.safety), metrics,
                                pipeline=pr, state=job.state, unicycle_curve=curve)

    def set_stage(self, stage: str) -> None:
        """Choose what Plan runs: ``"ltl"`` (reference path) or ``"full"`` (``"milp"``: the same).

        Parameters
        ----------
        stage : {"ltl", "full", "milp"}
            Another value raises ConfigError.
        """
        stage = "full" if stage == "milp" else stage
        if stage not in STAGES:
            raise ConfigError(f"unknown stage {stage!r}; use one of {', '.join(STAGES)}")
        self.stage = stage

    # -- what the user sees ----------------------------------------------------------------------
    def state(self) -> dict:
        """The editable state as comparable values (what a result depends on)."""
        c = self.controller
        return {"map": (self.name, self._occupied.shape, self.cell_size),
                "walls": self._occupied.tobytes(), "inflate_radius": self.inflate_radius,
                "start": self.start, "regions": tuple((r.name, r.box) for r in self.regions.values()),
                "spec": self.spec, "stage": self.stage,
                **{k: float(getattr(c, k)) for k in ("rho_min", "q1", "q2", "dt", "u_max", "v_max")}}

    def stale_reasons(self) -> tuple[str, ...]:
        """What changed since :attr:`last_result` was planned, for people (empty: up to date).

        >>> c = PlaygroundController(); c.last_result = None; c.stale_reasons()
        ()
        """
        res = self.last_result
        if res is None or not res.state:
            return ()
        old, new = res.state, self.state()
        out = []
        if old["map"] != new["map"]:
            out.append("another map")
        elif old["walls"] != new["walls"]:
            out.append("walls edited")
        for k in ("inflate_radius", "rho_min", "q1", "q2", "dt", "u_max", "v_max"):
            if old[k] != new[k]:
                label, unit = PARAM_LABELS[k]
                out.append(f"{label} {format_number(old[k])} → {format_number(new[k], unit=unit)}")
        if old["start"] != new["start"]:
            out.append(f"start moved to {format_point(new['start'])}")
        if old["regions"] != new["regions"]:
            was, now = dict(old["regions"]), dict(new["regions"])
            added = [n for n in now if n not in was]
            removed = [n for n in was if n not in now]
            moved = [n for n in now if n in was and now[n] != was[n]]
            parts = ([f"{', '.join(added)} added"] if added else []) + \
                    ([f"{', '.join(removed)} removed"] if removed else []) + \
                    ([f"{', '.join(moved)} redrawn"] if moved else [])
            out.append("regions: " + "; ".join(parts))
        if old["spec"] != new["spec"]:
            out.append("spec edited")
        if old["stage"] != new["stage"]:
            out.append(f"stage {STAGE_LABELS[old['stage']]} → {STAGE_LABELS[new['stage']]}")
        return tuple(out)

    @property
    def is_stale(self) -> bool:
        """Whether a result is shown and the settings changed since it was planned."""
        return bool(self.stale_reasons())

    def stale_message(self) -> str:
        """The out-of-date badge ("" when the shown result is current or there is none)."""
        reasons = self.stale_reasons()
        if not reasons:
            return ""
        what = "; ".join(reasons)
        if self._failed_state is not None and self._failed_state == self.state():
            return f"result out of date ({what}): the last Plan failed, see the status line"
        return f"settings changed ({what}): the result shown is out of date, press Plan"

    def plan_blocker(self) -> str | None:
        """Why Plan is disabled (None: it is not); today, an invalid spec."""
        fb = self.spec_feedback
        if fb.text != self.spec:
            fb = self.spec_feedback = self.check_spec(self.spec)
        if not fb.ok:
            first = fb.errors[0].splitlines()[0] if fb.errors else "invalid"
            return f"fix the spec first: {first}"
        return None

    def act(self, action: str, *args, **kwargs) -> Status:
        """Run one user action by name and write its status line (also kept in :attr:`status`).

        ``action`` is a method name (``plan``, ``paint_segment``, ``set_start``, ``add_region``,
        ``add_region_cells``, ``remove_region``, ``set_param``, ``set_stage``, ``set_spec``,
        ``load_paper_map``, ``new_empty_map``, ``load_map_file``, ``save_toml``, ``save_smv``).
        The library's errors become an error status instead of an exception; the state is left
        as it was. Every action writes a status, so no earlier message sticks.

        Parameters
        ----------
        action : str
            The method to run (one of the names above, or ``paint``); an unknown one raises
            ValueError. ``plan`` is refused with an error status while :meth:`plan_blocker` says why.
        *args, **kwargs
            The method's own arguments.
        """
        if action not in _ACTIONS:
            raise ValueError(f"unknown playground action {action!r}; known: {', '.join(_ACTIONS)}")
        if action == "plan":
            blocker = self.plan_blocker()
            if blocker:
                self.status = Status(f"not planned: {blocker}", "error", action)
                return self.status
        try:
            out = getattr(self, action)(*args, **kwargs)
        except Exception as exc:
            if action != "plan" and not isinstance(exc, TlnavError):
                raise
            self.status = self._error_status(action, exc)
        else:
            self.status = _ACTIONS[action](self, out, *args, **kwargs)
        return self.status

    @staticmethod
    def _error_status(action: str, exc: BaseException) -> Status:
        """The status line of a failed action: the library's errors in words, anything else as a bug."""
        if isinstance(exc, SpecViolationError):
            text = str(exc)
            if not text.startswith("internal error"):
                text = f"internal error (please report): {text}"
            return Status(text, "error", action)
        if isinstance(exc, TimeLimitError):
            return Status(f"MILP time limit reached without a solution: {exc}. The last good result "
                          "is kept; try the LTL path stage, a larger dt or a smaller ρ_min.", "error", action)
        if isinstance(exc, InfeasibleError):
            return Status(f"no safe tracking: {exc}", "error", action)
        if isinstance(exc, NoPlanError):
            text = str(exc)
            return Status(text if text.startswith("no plan") else f"no plan: {text}", "error", action)
        if isinstance(exc, SolverError):
            return Status(f"MILP solver failed: {exc}", "error", action)
        if isinstance(exc, TlnavError):
            return Status(str(exc), "error", action)
        # a bug: say so in the UI instead of a lost traceback
        return Status(f"internal error (please report): {type(exc).__name__}: {exc}", "error", action)

    def stroke_status(self, changed: int, wall: bool = True) -> Status:
        """The status after a paint/erase stroke that changed ``changed`` cells (also stored).

        Parameters
        ----------
        changed : int
            How many cells the stroke changed (0: "nothing changed").
        wall : bool, optional
            True (default) for a painting stroke, False for an erasing one.
        """
        verb = "painted" if wall else "erased"
        if changed:
            self.status = Status(f"{verb} {changed} wall cell{'s' if changed != 1 else ''}", "info", "paint")
        else:
            self.status = Status("nothing changed: those cells were already "
                                 + ("walls" if wall else "free"), "info", "paint")
        return self.status

    def result_status(self, result: PlaygroundResult | None = None) -> Status:
        """The status line of a finished plan: ρ against ρ_min, J, the verdict and the warnings.

        Parameters
        ----------
        result : PlaygroundResult, optional
            The result to describe; default :attr:`last_result` (none yet: "no plan yet").
        """
        r = result if result is not None else self.last_result
        if r is None:
            return Status("no plan yet: press Plan")
        rho_min = r.scenario.controller.rho_min
        safe = r.rho >= rho_min - 1e-6
        gap = None if r.tracking is None else r.tracking.lp_gap
        if r.preview:
            bound = "no bound on J" if gap is None else f"J within {format_number(100 * gap, 2)} % of the bound"
            first = f"preview ({bound}) in {format_seconds(r.metrics['total time [s]'])}"
        else:
            first = f"plan #{self.plans_done} ({STAGE_LABELS[r.stage]}) done in {format_seconds(r.metrics['total time [s]'])}"
        parts = [first,
                 f"ρ = {format_number(r.rho)} m {'≥' if safe else '<'} ρ_min = {format_number(rho_min)} m"]
        if r.tracking is not None:
            parts.append(f"J = {format_number(r.tracking.J)}")
        sat = r.spec_satisfied
        if sat is not None:
            parts.append("spec satisfied" if sat else "spec NOT satisfied")
        if r.warnings:
            parts.append(f"{len(r.warnings)} warning{'s' if len(r.warnings) != 1 else ''} (below)")
        if r.preview:
            parts.append("refining with the full MILP…")
        kind = "ok" if safe and sat is not False else "warning"
        if r.preview and kind == "ok":
            kind = "busy"  # the refinement runs
        return Status(": ".join(parts[:2]) + (", " + ", ".join(parts[2:]) if len(parts) > 2 else ""), kind, "plan")

    # -- export --------------------------------------------------------------------------------
    def save_toml(self, path: str | os.PathLike) -> tuple[Path, Path]:
        """Write the scenario as TOML at ``path`` and its map beside it (``<stem>_map.txt``).

        Returns the two paths; :func:`tlnav_lib.io.scenario_toml.load_scenario` reads the TOML back.

        Parameters
        ----------
        path : path-like
            The TOML file to write (folders created); the map goes to ``<stem>_map.txt`` in the
            same folder.

        Raises
        ------
        ScenarioError
            Nothing is written when the scenario is invalid: the spec does not parse or names
            a region that does not exist, the start is in a wall, a region is off the map.
        """
        path = Path(path)
        fb = self.check_spec(self.spec, advice=False)
        if not fb.ok:
            raise ScenarioError(f"not saved: the spec {self.spec.strip()!r} is not valid for this scenario: "
                                f"{fb.errors[0].splitlines()[0]}")
        try:
            scen = self.scenario()
        except ScenarioError as exc:
            raise ScenarioError(f"not saved: {exc}") from None
        map_path = path.with_name(f"{path.stem}_map.txt")
        path.parent.mkdir(parents=True, exist_ok=True)
        save_text_map(scen.grid_map, map_path)
        path.write_text(scenario_to_toml(scen, map_file=map_path.name), encoding="utf-8")
        return path, map_path

    def export_smv(self) -> str:
        """The NuSMV model of the current scenario and spec (text of a ``.smv`` file)."""
        from ..planning.nusmv import to_smv

        fb = self.check_spec(self.spec, advice=False)
        if not fb.ok:
            raise ScenarioError(f"no NuSMV model: the spec {self.spec.strip()!r} is not valid for this "
                                f"scenario: {fb.errors[0].splitlines()[0]}")
        return to_smv(self.transition_system(), self.spec)

    def save_smv(self, path: str | os.PathLike) -> Path:
        """Write :meth:`export_smv` to ``path`` (folders created); returns the path.

        Parameters
        ----------
        path : path-like
            The ``.smv`` file to write.
        """
        path = Path(path)
        text = self.export_smv()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        return path


def _param_status(c: PlaygroundController, _out: object, name: str, value: float) -> Status:
    name = "inflate_radius" if name == "inflation" else name
    label, unit = PARAM_LABELS[name]
    return Status(f"{label} = {format_number(c.get_param(name), unit=unit)}", "info", "set_param")


def _spec_status(c: PlaygroundController, fb: SpecFeedback, *_a: object, **_k: object) -> Status:
    # the spec box shows the details; the status line only clears what came before
    return Status("", "info", "set_spec")


#: Action name -> the status line it leaves: ``f(controller, action's return value, *args, **kwargs)``.
_ACTIONS: dict[str, Callable[..., Status]] = {
    "plan": lambda c, r, *a, **k: c.result_status(r),
    "paint": lambda c, changed, cell, wall=True: Status(
        f"cell ({int(cell[0])}, {int(cell[1])}) is now {'a wall' if wall else 'free'}" if changed
        else "nothing changed", "info", "paint"),
    "paint_segment": lambda c, n, p0, p1, wall=True: c.stroke_status(n, wall),
    "set_start": lambda c, _o, x, y: Status(f"start = {format_point((x, y))}", "info", "set_start"),
    "add_region": lambda c, r, *a, **k: Status(f"region {r.name} = {format_box(r.box)}", "ok", "add_region"),
    "add_region_cells": lambda c, r, *a, **k: Status(f"region {r.name} = {format_box(r.box)}", "ok",
                                                     "add_region_cells"),
    "remove_region": lambda c, _o, name: Status(f"removed region {name}", "info", "remove_region"),
    "set_param": _param_status,
    "set_stage": lambda c, _o, stage: Status(f"stage: {STAGE_LABELS[c.stage]}", "info", "set_stage"),
    "set_spec": _spec_status,
    "load_paper_map": lambda c, *_a, **_k: Status(f"loaded {c.name}", "ok", "load_paper_map"),
    "new_empty_map": lambda c, *_a, **_k: Status(f"loaded {c.name}", "ok", "new_empty_map"),
    "load_map_file": lambda c, *_a, **_k: Status(
        f"loaded {c.name}: {c.grid_map.nx} x {c.grid_map.ny} cells"
        + ("" if c.regions else "; no goal regions yet: drag one with the mouse mode 'region'"),
        "ok", "load_map_file"),
    "save_toml": lambda c, paths, *a, **k: Status(
        f"saved {display_path(paths[0])} and {paths[1].name}", "ok", "save_toml"),
    "save_smv": lambda c, path, *a, **k: Status(f"saved {display_path(path)}", "ok", "save_smv"),
}


def _tracking_metrics(tr: TrackingResult) -> dict[str, float | int | str]:
    """The MILP result's numbers for the metrics table."""
    out: dict[str, float | int | str] = {"J": tr.J, "Σ‖u‖₁ [m/s²]": tr.sum_u1, "Σ‖y−τ‖₁ [m]": tr.tracking_error}
    if tr.preview and tr.lp_gap is not None:
        out["preview gap [%]"] = 100 * tr.lp_gap
    out["ρ unicycle [m]"] = tr.rho.unicycle_safety
    out["ρ goal [m]"] = tr.rho.goal
    out["MILP status"] = tr.status
    out["Algorithm 1 rounds"] = tr.iterations
    size = tr.sizes
    out.update({"MILP variables": size.variables, "MILP binaries": size.binaries,
                "MILP constraints": size.constraints, "MILP horizon": size.horizon})
    t = tr.timings
    out.update({"compile time [s]": t.compile_s, "solve time [s]": t.solve_s, "milp time [s]": t.milp_s})
    return out


def _when(t: float | None, k: int | None) -> str:
    if t is not None:
        return f"t = {format_number(float(t), 3)} s"
    if k is not None:
        return f"step {int(k)}"
    return "never"


def verdict_text(verdict: SpecVerdict | None) -> str:
    """The independent spec check in one short line: yes/no and the witnesses.

    ``spec satisfied: yes (F g1 at t = 42 s)`` or
    ``spec satisfied: NO (G !obstacle fails at t = 3.5 s)``.

    Parameters
    ----------
    verdict : SpecVerdict or None
        The check (:class:`~tlnav_lib.check.spec_check.SpecVerdict`); None gives ``not checked``.
    """
    if verdict is None:
        return "not checked"
    if verdict.satisfied:
        found = [text if t is None and k is None else f"{text} at {_when(t, k)}"
                 for text, t, k in verdict.witnesses]
        return "yes" + (f" ({'; '.join(found)})" if found else "")
    why = [f"{text} fails at {_when(t, k)}" for text, t, k in verdict.invariant_failures]
    why += [f"{text} never reached" for text, t, _ in verdict.witnesses if t is None and _ is None]
    return "NO" + (f" ({'; '.join(why)})" if why else "")


def result_summary(result: PlaygroundResult) -> list[tuple[str, str, str]]:
    """The rows a researcher reads first: ``(name, value text, kind)``, kind ``ok``/``fail``/``""``.

    ρ against ρ_min (pass or fail), the spec verdict, J, the total time and the path length.

    Parameters
    ----------
    result : PlaygroundResult
        A finished plan (its ``metrics`` must hold ``total time [s]`` and ``path length [m]``).
    """
    m = result.metrics
    rho_min = result.scenario.controller.rho_min
    safe = result.rho >= rho_min - 1e-6
    rows = [("ρ (safety)", f"{format_number(result.rho)} m {'≥' if safe else '<'} ρ_min "
             f"{format_number(rho_min)} m: {'pass' if safe else 'FAIL'}", "ok" if safe else "fail")]
    sat = result.spec_satisfied
    rows.append(("spec satisfied", verdict_text(result.verdict),
                 "" if sat is None else ("ok" if sat else "fail")))
    if result.tracking is not None:
        rows.append(("J", format_number(result.tracking.J), ""))
        goal = m.get("ρ goal [m]")
        if goal is not None:
            rows.append(("goal depth", format_number(goal, unit="m"), ""))
    rows.append(("total time", format_seconds(m["total time [s]"]), ""))
    label = "trajectory length" if result.tracking is not None else "path length"
    rows.append((label, format_number(m["path length [m]"], unit="m"), ""))
    if result.tracking is not None:
        rows.append(("duration", format_number(float(result.tracking.t[-1]), unit="s"), ""))
    return rows


#: Detail rows: metric key -> (label, formatter).
_DETAILS = (
    ("path moves", "LTL path moves", format_number),
    ("automaton states", "automaton states", format_number),
    ("TS states", "transition system states", format_number),
    ("TS build [s]", "transition system build", format_seconds),
    ("LTL time [s]", "LTL stage", format_seconds),
    ("spec check time [s]", "spec check", format_seconds),
    ("ρ unicycle [m]", "ρ of the unicycle", lambda v: format_number(v, unit="m")),
    ("Σ‖u‖₁ [m/s²]", "Σ‖u‖₁", lambda v: format_number(v, unit="m/s²")),
    ("Σ‖y−τ‖₁ [m]", "Σ‖y−τ‖₁", lambda v: format_number(v, unit="m")),
    ("MILP status", "MILP status", str),
    ("preview gap [%]", "preview: J above the LP bound", lambda v: f"≤ {format_number(v, 2)} %"),
    ("Algorithm 1 rounds", "Algorithm 1 rounds", format_number),
    ("MILP horizon", "MILP horizon (steps)", format_number),
    ("MILP variables", "MILP variables", format_number),
    ("MILP binaries", "MILP binaries", format_number),
    ("MILP constraints", "MILP constraints", format_number),
    ("compile time [s]", "MILP compile", format_seconds),
    ("solve time [s]", "MILP solve", format_seconds),
    ("milp time [s]", "MILP stage", format_seconds),
)


def result_details(result: PlaygroundResult) -> list[tuple[str, str]]:
    """The internals (sizes, stage times, MILP status) as ``(name, value text)``, for a fold-out.

    Parameters
    ----------
    result : PlaygroundResult
        A finished plan; only the metrics it has are listed.
    """
    m = result.metrics
    return [(label, fmt(m[key])) for key, label, fmt in _DETAILS if key in m]


class _Cancellable(Protocol):
    """What a scheduler's ``call_later`` returns (e.g. an ``asyncio.TimerHandle``)."""

    def cancel(self) -> object: ...


class Debouncer:
    """Coalesce bursts of requests into one call of the last one, ``delay_s`` after the burst.

    The spec box uses it so a fast burst of keystrokes is checked once, and auto re-plan so three
    slider steps plan once, with the last value. ``call_later(delay, fn)`` schedules ``fn`` and
    returns a handle with ``cancel()`` (the kernel's asyncio loop in a notebook); without one
    (no running event loop: scripts, tests) or with ``delay_s = 0`` the call runs at once.

    Parameters
    ----------
    delay_s : float
        Seconds of quiet before the call.
    call_later : callable, optional
        ``call_later(delay_s, fn) -> handle``; default: the running asyncio loop's, if any.

    Examples
    --------
    >>> calls = []
    >>> d = Debouncer(0.0)
    >>> d.request(lambda: calls.append(1)); calls
    [1]
    """

    def __init__(self, delay_s: float, call_later: Callable[[float, Callable[[], None]], _Cancellable] | None = None):
        self.delay_s = float(delay_s)
        self._call_later = call_later
        self._handle: _Cancellable | None = None  # what the scheduler returned (an asyncio.TimerHandle)
        self._fn: Callable[[], object] | None = None
        self.calls = 0  # calls actually run, for tests and the UI

    def _scheduler(self) -> Callable[[float, Callable[[], None]], _Cancellable] | None:
        if self._call_later is not None:
            return self._call_later
        import asyncio

        try:
            return asyncio.get_running_loop().call_later
        except RuntimeError:
            return None

    @property
    def pending(self) -> bool:
        """Whether a call is waiting."""
        return self._fn is not None

    def request(self, fn: Callable[[], object]) -> None:
        """Ask for ``fn()``: it replaces any waiting call and runs after ``delay_s`` of quiet.

        Parameters
        ----------
        fn : callable
            Called with no arguments; at once when ``delay_s`` is 0 or no scheduler is running.
        """
        self.cancel()
        sched = self._scheduler() if self.delay_s > 0 else None
        self._fn = fn
        if sched is None:
            self.flush()
        else:
            self._handle = sched(self.delay_s, self.flush)

    def cancel(self) -> None:
        """Drop the waiting call, if any."""
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self._fn = None

    def flush(self) -> None:
        """Run the waiting call now (nothing if none is waiting)."""
        fn = self._fn
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self._fn = None
        if fn is not None:
            self.calls += 1
            fn()


def guess_map_kind(filename: str) -> str:
    """Map kind from a file name: ``.map`` -> movingai, ``.txt``/``.grid`` -> grid, else image.

    Parameters
    ----------
    filename : str
        The file's name or path; only its suffix (any case) is read.

    Returns
    -------
    {"image", "grid", "movingai"}
        A kind :meth:`PlaygroundController.load_map_file` reads.
    """
    suffix = Path(filename).suffix.lower()
    if suffix == ".map":
        return "movingai"
    if suffix in (".txt", ".grid"):
        return "grid"
    return "image"


__all__ = ["PlaygroundController", "PlaygroundResult", "PlanJob", "PlanOutcome", "SpecFeedback", "Status", "Debouncer",
           "guess_map_kind", "format_number", "format_seconds", "format_point", "format_box",
           "display_path", "verdict_text", "result_summary", "result_details", "STAGES", "STAGE_LABELS",
           "PARAMS", "PARAM_LABELS", "PAPER_MAPS", "MAP_KINDS", "CURVE_SAMPLES"]
