"""The playground's editable state: map, start, regions, spec and settings, and their edits.

:class:`ScenarioEditor` is the part of :class:`~tlnav_lib.apps.playground.PlaygroundController`
that holds what the notebook edits (the raw map, the start, the goal regions, the spec and the
controller settings), applies the edits (painting walls, moving the start, drawing regions, uploaded
map files) and checks the spec; it turns the state into a validated
:class:`~tlnav_lib.world.scenario.Scenario`. The value types the playground hands around
(:class:`SpecFeedback`, :class:`PlaygroundResult`, :class:`PlanJob`, :class:`PlanOutcome`) live
here too. Everything is re-exported by :mod:`tlnav_lib.apps.playground`.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from ..errors import (
    ConfigError,
    MapError,
    ScenarioError,
    SpecSyntaxError,
    TlnavError,
    UnknownPropositionError,
)
from ..io.scenario_toml import paper_scenario
from ..world.maps import Box, GridMap, load_image_map, load_movingai_map, parse_text_map
from ..world.scenario import (
    OBSTACLE,
    ControllerSettings,
    Region,
    Scenario,
    region_name_problem,
    validate_scenario,
)

if TYPE_CHECKING:
    from ..check.spec_check import SpecVerdict
    from ..pipeline import PipelineResult
    from ..planning.product import ReferencePlan
    from ..planning.transition_system import TransitionSystem
    from ..tracking.milp import MilpSettings, TrackingResult

__all__ = ["STAGES", "PARAMS", "PAPER_MAPS", "MAP_KINDS", "STAGE_LABELS", "PARAM_LABELS", "SpecFeedback",
           "PlaygroundResult", "PlanJob", "PlanOutcome", "ScenarioEditor", "guess_map_kind"]

#: Stages ``PlaygroundController.plan`` can run.
STAGES = ("ltl", "full")  # the pipeline's words (pipeline.STAGES); "milp" is read as "full"
#: Parameters ``PlaygroundController.set_param`` accepts, with their lower bounds
#: (``True`` = strictly positive, ``False`` = non-negative).
PARAMS = {"rho_min": False, "q1": False, "q2": False, "dt": True, "u_max": True, "v_max": True,
          "inflate_radius": False}
#: Paper maps offered by ``PlaygroundController.load_paper_map``.
PAPER_MAPS = ("simple", "complex")
#: File kinds ``PlaygroundController.load_map_file`` reads.
MAP_KINDS = ("image", "grid", "movingai")
#: Labels of the stages for people.
STAGE_LABELS = {"ltl": "LTL path", "full": "LTL + MILP"}
#: Labels and units of the settings, for status lines and the stale marker.
PARAM_LABELS = {"rho_min": ("ρ_min", "m"), "q1": ("q1", ""), "q2": ("q2", ""), "dt": ("dt", "s"),
                "u_max": ("u_max", "m/s²"), "v_max": ("v_max", "m/s"),
                "inflate_radius": ("inflation", "m")}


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
        The editable state it was planned from (``PlaygroundController.state``), to tell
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
        """Whether this is a live preview (``PlaygroundController.run_plan`` with ``preview=True``):
        safe and checked, J certified within ``tracking.lp_gap`` of the optimum, the full MILP to follow."""
        return self.tracking is not None and self.tracking.preview


@dataclass(frozen=True)
class PlanJob:
    """One plan, taken from the controller's state by ``PlaygroundController.start_plan``.

    Attributes
    ----------
    stage : {"ltl", "full"}
    scenario : Scenario
        The validated (immutable) scenario to plan.
    ts : TransitionSystem
        Its transition system (the controller's cached one).
    state : dict
        ``PlaygroundController.state`` when the job was taken: a result is current while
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
    """What ``PlaygroundController.run_plan`` produced: a result, an error, or both.

    Both are set when the result failed its independent spec check (``SpecViolationError``):
    the offending result is kept so it can be looked at.
    """

    result: PlaygroundResult | None
    error: BaseException | None


def guess_map_kind(filename: str) -> str:
    """Map kind from a file name: ``.map`` -> movingai, ``.txt``/``.grid`` -> grid, else image.

    Parameters
    ----------
    filename : str
        The file's name or path; only its suffix (any case) is read.

    Returns
    -------
    {"image", "grid", "movingai"}
        A kind ``PlaygroundController.load_map_file`` reads.
    """
    suffix = Path(filename).suffix.lower()
    if suffix == ".map":
        return "movingai"
    if suffix in (".txt", ".grid"):
        return "grid"
    return "image"


class ScenarioEditor:
    """The editable scenario state and its edits (the base of :class:`~tlnav_lib.apps.playground.PlaygroundController`).

    It has no constructor of its own: the controller sets the caches and calls
    :meth:`load_scenario`. The attributes are documented on the controller.
    """

    name: str
    cell_size: float
    inflate_radius: float
    start: tuple[float, float]
    regions: dict[str, Region]
    spec: str
    controller: ControllerSettings
    stage: str
    spec_feedback: SpecFeedback
    last_result: PlaygroundResult | None
    _occupied: np.ndarray
    _failed_state: dict | None  # the state the last failed Plan was for
    _ts_cache: dict
    _inflated_cache: dict
    _map_cache: dict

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

    def state(self) -> dict:
        """The editable state as comparable values (what a result depends on)."""
        c = self.controller
        return {"map": (self.name, self._occupied.shape, self.cell_size),
                "walls": self._occupied.tobytes(), "inflate_radius": self.inflate_radius,
                "start": self.start, "regions": tuple((r.name, r.box) for r in self.regions.values()),
                "spec": self.spec, "stage": self.stage,
                **{k: float(getattr(c, k)) for k in ("rho_min", "q1", "q2", "dt", "u_max", "v_max")}}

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
