"""The playground's controller: an editable scenario plus the calls into the pipeline.

:class:`PlaygroundController` holds the state the interactive notebook edits (the raw map, the
start, the goal regions, the LTL spec and the controller settings) and turns it into a validated
:class:`~tlnav_lib.scenario.Scenario` when asked to plan. It knows nothing about widgets, so it
can be driven (and tested) without a browser; :mod:`tlnav_lib.widgets` is a thin layer over it.

The inflated map and the transition system are cached: editing the spec or the MILP settings and
re-planning does not rebuild them; painting a wall, moving the start or a region, or changing the
inflation radius does.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import (
    MapError,
    ScenarioError,
    SpecSyntaxError,
    TlnavError,
    UnknownPropositionError,
)
from .maps import Box, GridMap, load_image_map, load_movingai_map, parse_text_map, save_text_map
from .scenario import (
    RESERVED_NAMES,
    OBSTACLE,
    ControllerSettings,
    Region,
    Scenario,
    paper_scenario,
    scenario_to_toml,
    validate_scenario,
)

#: Stages :meth:`PlaygroundController.plan` can run.
STAGES = ("ltl", "milp")
#: Parameters :meth:`PlaygroundController.set_param` accepts, with their lower bounds
#: (``True`` = strictly positive, ``False`` = non-negative).
PARAMS = {"rho_min": False, "q1": False, "q2": False, "dt": True, "u_max": True, "v_max": True,
          "inflate_radius": False}
#: Paper maps offered by :meth:`PlaygroundController.load_paper_map`.
PAPER_MAPS = ("simple", "complex")
#: File kinds :meth:`PlaygroundController.load_map_file` reads.
MAP_KINDS = ("image", "grid", "movingai")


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
    """

    text: str
    ok: bool
    formula: str | None = None
    errors: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    line: int | None = None
    column: int | None = None

    @property
    def message(self) -> str:
        """All errors and warnings, one per line ("spec OK" when there are none)."""
        lines = [f"error: {e}" for e in self.errors] + [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines) if lines else f"spec OK: {self.formula}"


@dataclass(frozen=True)
class PlaygroundResult:
    """One run of the pipeline from the playground.

    Attributes
    ----------
    stage : str
        ``"ltl"`` (reference path only) or ``"milp"`` (reference path, MILP tracking, unicycle).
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
        The full result of :func:`tlnav_lib.pipeline.run` (warnings, goals, ρ margin and goal).
    """

    stage: str
    scenario: Scenario
    reference: object
    tracking: object | None
    trajectory: np.ndarray
    distances: np.ndarray
    rho: float
    metrics: dict = field(default_factory=dict)
    pipeline: object = None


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
        The last successful :meth:`plan`.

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

    def __init__(self, scenario: Scenario | None = None):
        self._ts_cache: dict = {}
        self._inflated_cache: dict = {}
        self._map_cache: dict = {}
        self.last_result: PlaygroundResult | None = None
        self.load_scenario(scenario if scenario is not None else paper_scenario("simple"))

    # -- state ---------------------------------------------------------------------------------
    def load_scenario(self, scenario: Scenario) -> None:
        """Replace the whole state by ``scenario``'s."""
        self.name = scenario.name
        self.cell_size = scenario.grid_map.cell_size
        self._occupied = np.array(scenario.grid_map.occupied, dtype=bool)
        self.inflate_radius = float(scenario.inflate_radius)
        self.start = (float(scenario.start[0]), float(scenario.start[1]))
        self.regions: dict[str, Region] = dict(scenario.regions)
        self.spec = scenario.spec
        self.controller = scenario.controller
        self.last_result = None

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

    def transition_system(self):
        """The transition system of the current scenario (cached until map, start or regions change)."""
        from .transition_system import build_transition_system

        s = self.scenario()
        key = (s.inflated_map, s.start_cell, tuple((r.name, r.box) for r in s.regions.values()))
        if key not in self._ts_cache:
            self._ts_cache.clear()
            self._ts_cache[key] = build_transition_system(s)
        return self._ts_cache[key]

    # -- maps ----------------------------------------------------------------------------------
    def load_paper_map(self, name: str) -> None:
        """Load the paper's ``"simple"`` or ``"complex"`` scenario (map, start, regions, spec)."""
        key = name.strip().lower()
        if key not in PAPER_MAPS:
            raise ScenarioError(f"no paper map named {name!r}; choose one of {', '.join(PAPER_MAPS)}")
        self.load_scenario(paper_scenario(key))

    def new_empty_map(self, nx: int, ny: int, cell_size: float = 1.0, border: bool = True) -> None:
        """Start over on an empty ``nx`` x ``ny`` grid (one-cell border wall unless ``border=False``).

        The start goes near the lower-left corner and one region ``g1`` near the upper-right
        corner, with the spec ``F g1 & G !obstacle``, so Plan works at once.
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

    def load_map_file(self, data: bytes, kind: str, *, cell_size: float = 1.0,
                      shape: tuple[int, int] | None = None, name: str = "uploaded map") -> None:
        """Load an uploaded map file given as bytes.

        Parameters
        ----------
        data : bytes
            File contents.
        kind : {"image", "grid", "movingai"}
            Picture (dark pixels = walls), tlnav text grid (``#`` wall, ``.`` free) or a MovingAI
            ``.map`` file. :func:`guess_map_kind` picks one from a file name.
        shape : (int, int), optional
            Columns and rows to resample an image to (default: one cell per pixel).

        The start is kept if it is still free on the new map, otherwise moved to the free cell
        nearest to it; regions that no longer fit on the map are dropped.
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
    def paint(self, cell, wall: bool = True) -> bool:
        """Set cell ``(i, j)`` to wall (or free with ``wall=False``); returns whether it changed."""
        i, j = int(cell[0]), int(cell[1])
        if not (0 <= i < self._occupied.shape[0] and 0 <= j < self._occupied.shape[1]):
            raise MapError(f"cell ({i}, {j}) is outside the {self._occupied.shape[0]} x "
                           f"{self._occupied.shape[1]} grid")
        if self._occupied[i, j] == wall:
            return False
        self._occupied[i, j] = wall
        return True

    def paint_segment(self, p0, p1, wall: bool = True) -> int:
        """Paint every cell the segment ``p0 -> p1`` (metres) crosses; returns how many changed.

        Mouse drags report sparse positions, so a stroke is drawn as segments between them.
        """
        p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
        n = max(2, int(math.ceil(np.abs(p1 - p0).max() / (0.25 * self.cell_size))) + 1)
        pts = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0)
        gm = self.grid_map
        inside = (pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts[:, 0] < gm.width) & (pts[:, 1] < gm.height)
        cells = {tuple(c) for c in gm.cells_of(pts[inside]).tolist()}
        return sum(self.paint(c, wall) for c in cells)

    def set_start(self, x: float, y: float) -> None:
        """Move the start to ``(x, y)`` metres (must be inside the map and not in a raw wall)."""
        gm = self.grid_map
        i, j = gm.cell_of(x, y)
        if gm.occupied[i, j]:
            raise MapError(f"start ({x:g}, {y:g}) m is inside a wall (cell [{i}, {j}])")
        self.start = (float(x), float(y))

    def add_region(self, name: str, box) -> Region:
        """Add (or replace) the goal region ``name`` covering ``box`` (Box or [x0, x1, y0, y1] m)."""
        name = str(name).strip()
        if not name.isidentifier():
            raise ScenarioError(f"region name {name!r} must be an identifier (letters, digits, _)")
        if name in RESERVED_NAMES:
            raise ScenarioError(f"region name {name!r} is reserved; choose another name")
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

    def add_region_cells(self, name: str, cell_a, cell_b) -> Region:
        """Add region ``name`` spanning the cells ``cell_a`` to ``cell_b`` (corners, inclusive)."""
        s = self.cell_size
        (i0, i1), (j0, j1) = sorted((cell_a[0], cell_b[0])), sorted((cell_a[1], cell_b[1]))
        return self.add_region(name, Box(i0 * s, (i1 + 1) * s, j0 * s, (j1 + 1) * s))

    def remove_region(self, name: str) -> None:
        """Delete region ``name`` (the spec may then name an unknown proposition)."""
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
        """Set a controller setting (``rho_min q1 q2 dt u_max v_max``) or ``inflate_radius``, metres/seconds."""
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
            self.controller = replace(self.controller, **{name: value})

    def get_param(self, name: str) -> float:
        """Current value of a parameter of :data:`PARAMS` (or ``inflation``)."""
        if name in ("inflation", "inflate_radius"):
            return self.inflate_radius
        return float(getattr(self.controller, name))

    # -- spec ----------------------------------------------------------------------------------
    def set_spec(self, text: str) -> SpecFeedback:
        """Store the spec and check it: syntax, names, vacuity, reachability of its regions."""
        from . import ltl

        self.spec = text
        props = tuple(self.regions) + (OBSTACLE,)
        if not text.strip():
            return SpecFeedback(text, False, errors=("the spec is empty; e.g. F g1 & G !obstacle",))
        try:
            f = ltl.parse_ltl(text, props)
        except SpecSyntaxError as exc:
            return SpecFeedback(text, False, errors=(str(exc),), line=exc.line, column=exc.column)
        except UnknownPropositionError as exc:
            return SpecFeedback(text, False, errors=(str(exc),))
        warnings = []
        try:
            vac = ltl.vacuous_propositions(f)
        except TlnavError as exc:  # the check is advice only
            vac, warnings = (), [f"vacuity check failed: {exc}"]
        seen = {}
        for name, value in vac:
            seen.setdefault(name, []).append(value)
        for name, values in seen.items():
            if len(values) == 2:
                warnings.append(f"{name} does not influence the spec at all (vacuous)")
            else:
                warnings.append(f"{name} is vacuous: replacing it by {values[0]} leaves the spec unchanged")
        warnings += self._reachability_warnings(f.atoms())
        return SpecFeedback(text, True, formula=str(f), warnings=tuple(warnings))

    def _reachability_warnings(self, atoms) -> list[str]:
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
    def plan(self, stage: str = "milp", milp_settings=None) -> PlaygroundResult:
        """Run the pipeline on the current scenario up to ``stage`` (``"ltl"`` or ``"milp"``).

        Calls :func:`tlnav_lib.pipeline.run` with the cached transition system.

        Parameters
        ----------
        stage : {"ltl", "milp"}
            Reference path only, or reference path + MILP tracking + unicycle (``"full"`` is
            accepted as a synonym of ``"milp"``).
        milp_settings : MilpSettings, optional
            Options of :func:`tlnav_lib.milp.track`.

        Returns
        -------
        PlaygroundResult
            Also kept in ``last_result``.

        Raises
        ------
        ScenarioError, SpecSyntaxError, UnknownPropositionError, NoPlanError, InfeasibleError, SolverError
        """
        if stage == "full":
            stage = "milp"
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; use one of {', '.join(STAGES)}")
        from .pipeline import run

        t0 = time.perf_counter()
        scen = self.scenario()
        ts = self.transition_system()
        ts_s = time.perf_counter() - t0
        pr = run(scen, stage="full" if stage == "milp" else "ltl", ts=ts, milp_settings=milp_settings)
        reference, tracking = pr.plan, pr.tracking
        xy = tracking.positions if tracking is not None else np.asarray(pr.reference, dtype=float)
        d = scen.grid_map.signed_distance(xy)
        metrics = {"ρ [m]": float(pr.rho["safety"]), "ρ_min [m]": scen.controller.rho_min,
                   "path moves": reference.num_moves, "automaton states": reference.automaton_states,
                   "TS states": ts.num_states, "TS build [s]": ts_s,
                   "LTL time [s]": reference.timings.get("ltl_s", float("nan"))}
        if tracking is not None:
            metrics.update(_tracking_metrics(tracking))
        metrics["total time [s]"] = time.perf_counter() - t0
        self.last_result = PlaygroundResult(stage, scen, reference, tracking, xy, d,
                                            float(d.min()), metrics, pipeline=pr)
        return self.last_result

    # -- export --------------------------------------------------------------------------------
    def save_toml(self, path) -> tuple[Path, Path]:
        """Write the scenario as TOML at ``path`` and its map beside it (``<stem>_map.txt``).

        Returns the two paths; :func:`tlnav_lib.scenario.load_scenario` reads the TOML back.
        """
        path = Path(path)
        scen = self.scenario()
        map_path = path.with_name(f"{path.stem}_map.txt")
        path.parent.mkdir(parents=True, exist_ok=True)
        save_text_map(scen.grid_map, map_path)
        path.write_text(scenario_to_toml(scen, map_file=map_path.name), encoding="utf-8")
        return path, map_path

    def export_smv(self) -> str:
        """The NuSMV model of the current scenario and spec (text of a ``.smv`` file)."""
        from .nusmv import to_smv

        return to_smv(self.transition_system(), self.spec)


def _tracking_metrics(tr) -> dict:
    """The MILP result's numbers for the metrics table."""
    rho = dict(getattr(tr, "rho", {}) or {})
    out = {"J": tr.J, "Σ‖u‖₁ [m/s²]": tr.sum_u1, "Σ‖y−τ‖₁ [m]": tr.tracking_error}
    if "unicycle_safety" in rho:
        out["ρ unicycle [m]"] = rho["unicycle_safety"]
    if "goal" in rho:
        out["ρ goal [m]"] = rho["goal"]
    out["MILP status"] = tr.status
    out["Algorithm 1 rounds"] = tr.iterations
    sizes = dict(getattr(tr, "sizes", {}) or {})
    for k in ("variables", "binaries", "constraints", "horizon"):
        if k in sizes:
            out[f"MILP {k}"] = sizes[k]
    timings = dict(getattr(tr, "timings", {}) or {})
    for k in ("compile_s", "solve_s", "milp_s"):
        if k in timings:
            out[f"{k[:-2]} time [s]"] = timings[k]
    return out


def guess_map_kind(filename: str) -> str:
    """Map kind from a file name: ``.map`` -> movingai, ``.txt``/``.grid`` -> grid, else image."""
    suffix = Path(filename).suffix.lower()
    if suffix == ".map":
        return "movingai"
    if suffix in (".txt", ".grid"):
        return "grid"
    return "image"


__all__ = ["PlaygroundController", "PlaygroundResult", "SpecFeedback", "guess_map_kind", "STAGES",
           "PARAMS", "PAPER_MAPS", "MAP_KINDS"]
