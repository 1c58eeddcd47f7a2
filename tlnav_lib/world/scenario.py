"""Scenario files: a map, a start, named goal regions, an LTL spec and the controller settings.

Scenarios are TOML files (read with ``tomllib``), one per paper example in ``data/scenarios/``::

    name = "Simple environment, Example A"
    [map]
    image = "../maps/simpleMap.jpg"   # or: grid = "x.txt"  or: movingai = "x.map" (relative to this file)
    shape = [54, 52]                  # columns, rows (images only)
    cell_size = 1.0                   # metres
    inflate = 1.5                     # metres, walls grown for the symbolic planner
    [start]
    position = [7.0, 5.0]             # metres
    [regions]
    g1 = [44.0, 48.0, 6.0, 10.0]      # box x_min, x_max, y_min, y_max in metres
    [spec]
    ltl = "F g1 & G !obstacle"
    [controller]
    dt = 1.0
    u_max = 1.0
    rho_min = 1.0
    q1 = 7.0
    q2 = 0.4

Optional keys: ``[map] upsample`` (split every image cell into k x k), ``threshold`` (grey level
below which an image cell is a wall), ``fix_walls`` / ``fix_free`` (lists of ``[i, j]`` cells set by
hand after loading, as the authors did); ``[controller] v_max`` (m/s per axis); any other string in
``[spec]`` is kept in ``Scenario.alt_specs`` (e.g. the paper's printed formula).

The proposition ``obstacle`` is always defined: it holds on the walls of the inflated map.

For the monolithic STL MILP (:mod:`tlnav_lib.tracking.stl_milp`, ``tlnav plan --planner stl-milp``)::

    [world]
    bounds = [0.0, 10.0, 0.0, 10.0]   # instead of [map]: x_min, x_max, y_min, y_max in metres
    [spec]
    stl = "F[0,10] goal & G[0,10] !obs"   # next to, or instead of, ltl (bounds in seconds)
    [controller]
    discretization = "euler"          # or "zoh" (default)
    [stl_milp]
    horizon = 10                      # steps
    objective = "robustness"          # or "input"
    end_at_rest = false               # default true
    time_limit_s = 60.0               # optional
    min_robustness = 0.0              # optional, metres

A ``[world]`` has no grid: positions stay in its box and obstacles are regions of the spec; the
two-stage planner refuses it (it needs a grid). ``[spec] stl`` is parsed at load time over ``x``,
``y`` and the regions (:func:`tlnav_lib.logic.stl.parse_stl`), its bounds whole multiples of ``dt``.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError, MapError, ScenarioError, SpecError
from ..logic.ltl import IDENTIFIER_RULE, KEYWORDS, OBSTACLE, identifier_problem, parse_ltl
from .maps import Box, GridMap, check_cell_size, load_image_map, load_movingai_map, load_text_map
from ..logic.stl import parse_stl

__all__ = [
    "OBSTACLE", "MAX_REGIONS", "RESERVED_NAMES", "DISCRETIZATIONS", "STL_MILP_OBJECTIVES", "STL_MILP_KEYS",
    "data_path", "figures_path", "Region", "CONTROLLER_RANGES", "ControllerSettings", "controller_settings", "NoGridMap",
    "Scenario", "load_scenario", "scenario_from_dict", "region_name_problem", "validate_scenario",
    "paper_scenario", "scenario_to_toml",
]

#: Most regions a scenario may have: the transition system labels each state with an int64
#: bitmask over the regions and ``obstacle``, and bits 0..62 are what int64 holds without its sign.
MAX_REGIONS = 62
#: Names a region may not take (the obstacle proposition and every LTL keyword).
RESERVED_NAMES = frozenset({OBSTACLE}) | KEYWORDS
#: ``[controller] discretization``: exact zero-order hold, or forward Euler (stlpy's DoubleIntegrator).
DISCRETIZATIONS = ("zoh", "euler")
#: ``[stl_milp] objective``: maximise the robustness, or minimise q1 Σ‖u‖₁ subject to robustness >= bound.
STL_MILP_OBJECTIVES = ("robustness", "input")
#: Keys of the ``[stl_milp]`` table.
STL_MILP_KEYS = ("horizon", "objective", "end_at_rest", "time_limit_s", "min_robustness")


def data_path(*parts: str) -> Path:
    """Path inside the data shipped with the package (``tlnav_lib/data``: scenarios, maps, paper figures).

    The data are package data, found with ``importlib.resources``, so they are there after a
    normal (non-editable) install as well as in a checkout (where ``data/`` links to them).
    ``TLNAV_DATA`` names another folder to use instead.
    """
    root = os.environ.get("TLNAV_DATA")
    base = Path(root) if root else _package_data()
    return base.joinpath(*parts)


def _package_data() -> Path:
    data = resources.files("tlnav_lib") / "data"
    if not isinstance(data, Path):  # e.g. imported from a zip file, which pip never installs
        raise ScenarioError(f"the package data of tlnav_lib are not a folder on disk ({data}); "
                            "install tlnav with pip or set TLNAV_DATA")
    return data


def figures_path(*parts: str) -> Path:
    """Path inside the folder for figures and tables, created if needed.

    That folder is ``TLNAV_FIGURES`` when set; else the ``figures/`` folder of the source checkout
    the package is imported from; else (an installed package) ``figures/`` in the current directory.
    """
    root = os.environ.get("TLNAV_FIGURES")
    if root:
        base = Path(root)
    else:
        checkout = Path(__file__).resolve().parents[2]
        in_checkout = (checkout / "pyproject.toml").is_file() and (checkout / "figures").is_dir()
        base = checkout / "figures" if in_checkout else Path.cwd() / "figures"
    base.mkdir(parents=True, exist_ok=True)
    return base.joinpath(*parts)


@dataclass(frozen=True)
class Region:
    """A named goal region: an axis-aligned box in metres."""

    name: str
    box: Box

    @property
    def center(self) -> tuple[float, float]:
        return self.box.center


#: Allowed ranges of the controller settings: name -> (low, high, low open?, high open?, unit).
CONTROLLER_RANGES = {
    "dt": (0.0, 60.0, True, False, " s"),
    "u_max": (0.0, 1e3, True, False, " m/s²"),
    "v_max": (0.0, 1e3, True, False, " m/s"),
    "rho_min": (0.0, 1e3, False, True, " m"),
    "q1": (0.0, 1e6, False, False, ""),
    "q2": (0.0, 1e6, False, False, ""),
}


@dataclass(frozen=True)
class ControllerSettings:
    """Settings of the tracking MILP (the paper's and the authors' defaults).

    Attributes
    ----------
    dt : float
        Sampling period in seconds (the authors' code: 1 s).
    u_max : float
        Bound on each acceleration component ``|a_x|``, ``|a_y|`` in m/s².
    rho_min : float
        Minimum distance to the walls of the non-inflated map, metres.
    q1, q2 : float
        Weights of Σ‖u_k‖₁ and Σ‖y_k − τ_k‖₁ in the cost J.
    v_max : float
        Bound on each velocity component ``|v_x|``, ``|v_y|`` in m/s.
    discretization : {"zoh", "euler"}
        The double integrator's discrete model for the STL MILP: exact zero-order hold (default,
        the tracking MILP's) or forward Euler ``p⁺ = p + dt v``, ``v⁺ = v + dt u`` (stlpy's).

    Every value is checked against :data:`CONTROLLER_RANGES` (dt in (0, 60] s, u_max and v_max
    in (0, 1000], rho_min in [0, 1000) m, q1 and q2 in [0, 10⁶]); a ScenarioError names the
    setting otherwise.
    """

    dt: float = 1.0
    u_max: float = 1.0
    rho_min: float = 1.0
    q1: float = 7.0
    q2: float = 0.4
    v_max: float = 2.0
    discretization: str = "zoh"

    def __post_init__(self):
        if self.discretization not in DISCRETIZATIONS:
            raise ScenarioError(f"controller setting discretization must be one of "
                                f"{', '.join(repr(d) for d in DISCRETIZATIONS)}, got {self.discretization!r}")
        for name, (low, high, low_open, high_open, unit) in CONTROLLER_RANGES.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"controller setting {name} must be a number, got {v!r}")
            if name in ("dt", "u_max", "v_max") and v <= 0:
                raise ScenarioError(f"controller setting {name} must be positive, got {v:g}")
            if v < 0:
                raise ScenarioError(f"controller setting {name} must not be negative, got {v:g}")
            if (v <= low if low_open else v < low) or (v >= high if high_open else v > high):
                interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
                raise ScenarioError(
                    f"controller setting {name} = {v:g}{unit} is out of range: it must lie in "
                    f"{interval}{unit} (larger values make the tracking MILP numerically meaningless)"
                )


def controller_settings(controller: Any) -> ControllerSettings:
    """``controller`` as :class:`ControllerSettings`, validated once.

    A ControllerSettings is returned as is: it was checked when it was made. Any other object
    with the attributes ``dt, u_max, v_max, rho_min, q1, q2`` (and optionally ``discretization``)
    is copied into one, which checks every value.

    Parameters
    ----------
    controller : ControllerSettings or object
        The settings.

    Raises
    ------
    ConfigError
        A setting is missing.
    ScenarioError
        A setting is out of range (the message names it).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> controller_settings(SimpleNamespace(dt=0.5, u_max=1, v_max=2, rho_min=0.5, q1=7, q2=0.4)).dt
    0.5
    """
    if isinstance(controller, ControllerSettings):
        return controller
    names = [n for n in ControllerSettings.__dataclass_fields__ if n != "discretization"]
    missing = [n for n in names if not hasattr(controller, n)]
    if missing:
        raise ConfigError(f"controller settings have no {', '.join(repr(n) for n in missing)} "
                          f"(need {', '.join(names)})")
    kw = {n: getattr(controller, n) for n in names}
    if hasattr(controller, "discretization"):
        kw["discretization"] = controller.discretization
    return ControllerSettings(**kw)


@dataclass(frozen=True)
class NoGridMap:
    """The map of a scenario with a ``[world]`` box and no ``[map]`` grid.

    It stands in for ``Scenario.grid_map`` and ``inflated_map``: any use (the transition system, the
    tracking MILP, plots of the grid) raises a ScenarioError that says the scenario needs
    ``--planner stl-milp``, instead of failing somewhere deep in the two-stage planner.
    """

    source: str = "<scenario>"

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        raise ScenarioError(
            f"{self.source}: this scenario has a [world] box and no [map] grid, and the two-stage planner "
            "(LTL on the grid, then the tracking MILP) needs a grid: plan it with `tlnav plan --planner stl-milp` "
            "(tlnav_lib.tracking.stl_milp.synthesize_scenario), or give a [map]")

    def __bool__(self) -> bool:
        return False


@dataclass(frozen=True)
class Scenario:
    """A planning problem: raw and inflated map, start, regions, spec and controller settings.

    ``world`` is the position box of a scenario without a grid (``[world] bounds``; then
    ``grid_map`` and ``inflated_map`` are :class:`NoGridMap`), ``stl`` the ``[spec] stl`` text (or
    None), ``stl_milp`` the validated ``[stl_milp]`` table. ``spec`` (the LTL) is ``""`` when the
    file gives only ``stl``. ``spec`` may be a timed spec (bounded ``F[a,b]``, ``G[a,b]``,
    ``U[a,b]`` in seconds, :mod:`tlnav_lib.logic.timed`); ``min_robustness`` (``[spec] min_robustness``, m)
    is then the robustness required of each timed operator (None: the default of
    :data:`tlnav_lib.logic.timed.DEFAULT_MIN_ROBUSTNESS`).
    """

    name: str
    grid_map: GridMap
    inflate_radius: float
    inflated_map: GridMap
    start: tuple[float, float]
    regions: Mapping[str, Region]
    spec: str
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    alt_specs: Mapping[str, str] = field(default_factory=dict)
    source: Path | None = None
    world: Box | None = None
    stl: str | None = None
    stl_milp: Mapping[str, Any] = field(default_factory=dict)
    min_robustness: float | None = None

    @property
    def has_grid(self) -> bool:
        """Whether the scenario has a grid map (else a ``[world]`` box: STL MILP only)."""
        return self.world is None

    @property
    def start_cell(self) -> tuple[int, int]:
        return self.grid_map.cell_of(*self.start)

    @property
    def propositions(self) -> tuple[str, ...]:
        """Region names in file order, then ``obstacle``."""
        return tuple(self.regions) + (OBSTACLE,)

    def goal_cell(self, name: str) -> tuple[int, int]:
        """The cell of a region's rounded centroid (the authors' goal cell).

        Parameters
        ----------
        name : str
            A region name.
        """
        cx, cy = self.regions[name].center
        return self.grid_map.cell_of(cx, cy)

    def with_changes(self, **changes: Any) -> "Scenario":
        """A validated copy with some fields replaced (``inflate_radius`` re-inflates the map)."""
        if "controller" in changes and isinstance(changes["controller"], Mapping):
            changes["controller"] = replace(self.controller, **changes["controller"])
        if "grid_map" in changes or "inflate_radius" in changes:
            gm = changes.get("grid_map", self.grid_map)
            changes["inflated_map"] = gm.inflate(changes.get("inflate_radius", self.inflate_radius))
        new = replace(self, **changes)
        validate_scenario(new)
        return new


# ---- reading ------------------------------------------------------------------------------------
class _Reader:
    """Typed access to a TOML table, with errors that name the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, msg: str):
        raise ScenarioError(f"{self.source}: key '{key}': {msg}")

    def table(self, doc: Mapping, key: str, required: bool = True) -> Mapping:
        if key not in doc:
            if required:
                raise ScenarioError(f"{self.source}: missing table [{key}]")
            return {}
        if not isinstance(doc[key], Mapping):
            self.fail(key, f"expected a table [{key}], got {type(doc[key]).__name__}")
        return doc[key]

    def number(self, t: Mapping, key: str, prefix: str, default: float | None = None,
               positive: bool = False, nonneg: bool = False) -> float:
        full = f"{prefix}.{key}"
        if key not in t:
            if default is None:
                raise ScenarioError(f"{self.source}: missing key '{full}' (a number)")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(full, f"expected a number, got {v!r}")
        if positive and v <= 0:
            self.fail(full, f"must be positive, got {v}")
        if nonneg and v < 0:
            self.fail(full, f"must not be negative, got {v}")
        return float(v)

    def numbers(self, t: Mapping, key: str, prefix: str, n: int, what: str) -> list[float]:
        full = f"{prefix}.{key}" if prefix else key
        if key not in t:
            raise ScenarioError(f"{self.source}: missing key '{full}' ({what})")
        v = t[key]
        if (not isinstance(v, list) or len(v) != n
                or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)):
            self.fail(full, f"expected {what} (a list of {n} numbers), got {v!r}")
        if not all(math.isfinite(a) for a in v):
            self.fail(full, f"expected {what} (finite numbers), got {v!r}")
        return [float(a) for a in v]

    def string(self, t: Mapping, key: str, prefix: str) -> str:
        full = f"{prefix}.{key}" if prefix else key
        if key not in t:
            raise ScenarioError(f"{self.source}: missing key '{full}' (a string)")
        if not isinstance(t[key], str):
            self.fail(full, f"expected a string, got {t[key]!r}")
        return t[key]

    def cells(self, t: Mapping, key: str, prefix: str) -> list[tuple[int, int]]:
        full = f"{prefix}.{key}"
        v = t.get(key, [])
        if not isinstance(v, list) or any(
            not isinstance(c, list) or len(c) != 2 or not all(isinstance(a, int) and not isinstance(a, bool) for a in c)
            for c in v
        ):
            self.fail(full, f"expected a list of [i, j] integer cells, got {v!r}")
        return [tuple(c) for c in v]


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The scenario TOML file (paths in it are relative to its folder).

    Raises
    ------
    ScenarioError
        Missing file, bad TOML, missing or mistyped keys, regions outside the map or inside
        walls, a start inside a wall after inflation (with the nearest free cell).
    MapError
        The map file it names is missing or malformed.
    """
    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read ({exc})") from None
    return scenario_from_dict(doc, base_dir=path.parent, source=path)


def scenario_from_dict(doc: Mapping[str, Any], base_dir: Path | None = None,
                       source: Path | str | None = None, grid_map: GridMap | None = None) -> Scenario:
    """Build a scenario from the TOML document ``doc`` (paths relative to ``base_dir``).

    ``grid_map`` may be given instead of a map file (then ``[map]`` needs only ``inflate``).

    Parameters
    ----------
    doc : mapping
        The parsed TOML document.
    base_dir : Path, optional
        Folder the document's file paths are relative to (default: the current folder).
    source : Path or str, optional
        Where the document came from, named in error messages and kept as ``Scenario.source``.
    grid_map : GridMap, optional
        The raw map, instead of the ``[map]`` file.
    """
    src = str(source) if source is not None else "<scenario>"
    r = _Reader(src)
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    name = doc.get("name", Path(src).stem)
    if not isinstance(name, str):
        r.fail("name", f"expected a string, got {name!r}")

    world = None
    the_map: Any  # a GridMap, or the NoGridMap standing in for it
    if "world" in doc and ("map" in doc or grid_map is not None):
        raise ScenarioError(f"{src}: give either [map] (a grid) or [world] (a box with no grid), not both")
    if "world" in doc:
        world = _read_world(r, r.table(doc, "world"))
        the_map = NoGridMap(src)
        inflate = 0.0
    else:
        if "map" not in doc:
            raise ScenarioError(f"{src}: missing table [map] (or [world] bounds = [x_min, x_max, y_min, y_max] "
                                "for a world with no grid, planned with --planner stl-milp)")
        m = r.table(doc, "map")
        cell_size = r.number(m, "cell_size", "map", default=1.0, positive=True)
        try:
            check_cell_size(cell_size)
        except MapError as exc:
            r.fail("map.cell_size", str(exc).removeprefix("map: "))
        inflate = r.number(m, "inflate", "map", default=0.0, nonneg=True)
        the_map = grid_map if grid_map is not None else _load_map(r, m, base_dir, cell_size)
        fixes_wall = r.cells(m, "fix_walls", "map")
        fixes_free = r.cells(m, "fix_free", "map")
        for key, cells in (("fix_walls", fixes_wall), ("fix_free", fixes_free)):
            for i, j in cells:
                if not the_map.in_bounds(i, j):
                    r.fail(f"map.{key}", f"cell [{i}, {j}] is outside the {the_map.nx} x {the_map.ny} grid")
        if fixes_wall:
            the_map = the_map.with_cells(fixes_wall, True)
        if fixes_free:
            the_map = the_map.with_cells(fixes_free, False)

    st = r.table(doc, "start")
    sx, sy = r.numbers(st, "position", "start", 2, "[x, y] in metres")
    start = (sx, sy)

    regions: dict[str, Region] = {}
    for rname, value in r.table(doc, "regions").items():
        problem = region_name_problem(rname)
        if problem:
            r.fail(f"regions.{rname}", problem)
        xmin, xmax, ymin, ymax = r.numbers({rname: value}, rname, "regions", 4,
                                           "[x_min, x_max, y_min, y_max] in metres")
        if not (xmin < xmax and ymin < ymax):
            r.fail(f"regions.{rname}", f"box {value} is empty: need x_min < x_max and y_min < y_max")
        regions[rname] = Region(rname, Box(xmin, xmax, ymin, ymax))

    sp = r.table(doc, "spec")
    stl = r.string(sp, "stl", "spec") if "stl" in sp else None
    if stl is not None and "ltl" not in sp:
        spec = ""
    else:
        try:
            spec = r.string(sp, "ltl", "spec")
        except ScenarioError as exc:
            if "missing key" not in str(exc):
                raise
            raise ScenarioError(f"{exc} or 'spec.stl' (an STL string)") from None
    alt = {k: v for k, v in sp.items() if k not in ("ltl", "stl") and isinstance(v, str)}
    min_rob = r.number(sp, "min_robustness", "spec", nonneg=True) if "min_robustness" in sp else None

    c = r.table(doc, "controller", required=False)
    defaults = ControllerSettings()
    known = {"dt", "u_max", "rho_min", "q1", "q2", "v_max", "discretization"}
    for k in c:
        if k not in known:
            r.fail(f"controller.{k}", f"unknown key; known keys: {', '.join(sorted(known))}")
    try:  # the reader names the key of a mistyped value, ControllerSettings one out of range
        controller = ControllerSettings(
            dt=r.number(c, "dt", "controller", defaults.dt, positive=True),
            u_max=r.number(c, "u_max", "controller", defaults.u_max, positive=True),
            rho_min=r.number(c, "rho_min", "controller", defaults.rho_min, nonneg=True),
            q1=r.number(c, "q1", "controller", defaults.q1, nonneg=True),
            q2=r.number(c, "q2", "controller", defaults.q2, nonneg=True),
            v_max=r.number(c, "v_max", "controller", defaults.v_max, positive=True),
            discretization=_read_choice(r, c, "discretization", "controller", DISCRETIZATIONS, defaults.discretization),
        )
    except ScenarioError as exc:
        if str(exc).startswith(src):
            raise
        raise ScenarioError(f"{src}: [controller] {exc}") from None
    stl_milp = _read_stl_milp(r, r.table(doc, "stl_milp", required=False))
    if stl is not None:
        _check_stl(r, stl, regions, controller.dt)
    scenario = Scenario(
        name=name,
        grid_map=the_map,
        inflate_radius=inflate,
        inflated_map=the_map if world is not None else the_map.inflate(inflate),
        start=start,
        regions=regions,
        spec=spec,
        controller=controller,
        alt_specs=alt,
        source=Path(source) if source is not None and not isinstance(source, str) else None,
        world=world,
        stl=stl,
        stl_milp=stl_milp,
        min_robustness=min_rob,
    )
    validate_scenario(scenario, src)
    if spec:
        # the file's spec must name only this file's propositions (a saved file stays plannable);
        # editing a loaded scenario may leave it stale for a while, so this is not in validate_scenario

        from ..logic.timed import is_timed, parse_timed_spec

        try:
            if is_timed(spec):  # bounded operators (seconds): the timed parser, then its untimed LTL
                parse_ltl(parse_timed_spec(spec, tuple(regions), controller.dt).untimed, scenario.propositions)
            else:
                parse_ltl(spec, scenario.propositions)
        except SpecError as exc:
            first = str(exc).splitlines()[0]  # the caret picture stays out of a one-line error
            raise ScenarioError(f"{src}: key 'spec.ltl': {first}: \"{spec}\"") from None
    return scenario


def _read_world(r: _Reader, w: Mapping) -> Box:
    for k in w:
        if k != "bounds":
            r.fail(f"world.{k}", "unknown key; [world] has only 'bounds'")
    x0, x1, y0, y1 = r.numbers(w, "bounds", "world", 4, "[x_min, x_max, y_min, y_max] in metres")
    if not (x0 < x1 and y0 < y1):
        r.fail("world.bounds", f"box {[x0, x1, y0, y1]} is empty: need x_min < x_max and y_min < y_max")
    return Box(x0, x1, y0, y1)


def _read_choice(r: _Reader, t: Mapping, key: str, prefix: str, choices, default: str) -> str:
    if key not in t:
        return default
    v = t[key]
    if v not in choices:
        r.fail(f"{prefix}.{key}", f"expected one of {', '.join(repr(c) for c in choices)}, got {v!r}")
    return v


def _read_stl_milp(r: _Reader, t: Mapping) -> dict[str, Any]:
    """The ``[stl_milp]`` table, validated (only the keys the file gives)."""
    out: dict[str, Any] = {}
    for k in t:
        if k not in STL_MILP_KEYS:
            r.fail(f"stl_milp.{k}", f"unknown key; known keys: {', '.join(STL_MILP_KEYS)}")
    if "horizon" in t:
        h = t["horizon"]
        if not isinstance(h, int) or isinstance(h, bool) or h < 1:
            r.fail("stl_milp.horizon", f"expected a positive whole number of steps, got {h!r}")
        out["horizon"] = h
    if "objective" in t:
        out["objective"] = _read_choice(r, t, "objective", "stl_milp", STL_MILP_OBJECTIVES, "robustness")
    if "end_at_rest" in t:
        if not isinstance(t["end_at_rest"], bool):
            r.fail("stl_milp.end_at_rest", f"expected true or false, got {t['end_at_rest']!r}")
        out["end_at_rest"] = t["end_at_rest"]
    if "time_limit_s" in t:
        out["time_limit_s"] = r.number(t, "time_limit_s", "stl_milp", positive=True)
    if "min_robustness" in t:
        out["min_robustness"] = r.number(t, "min_robustness", "stl_milp")
    return out


def _check_stl(r: _Reader, text: str, regions: Mapping, dt: float) -> None:
    """``[spec] stl`` parses over x, y and the regions, its bounds whole multiples of ``dt``."""

    for name in ("x", "y"):
        if name in regions:
            r.fail(f"regions.{name}", f"region name {name!r} clashes with the position signal {name!r} "
                                      "that [spec] stl reads; choose another region name")
    try:
        parse_stl(text, set(regions) | {"x", "y"}, dt=dt)
    except SpecError as exc:
        r.fail("spec.stl", " ".join(part.strip() for part in str(exc).splitlines() if part.strip()))


def _load_map(r: _Reader, m: Mapping, base_dir: Path, cell_size: float) -> GridMap:
    kinds = [k for k in ("image", "grid", "movingai") if k in m]
    if len(kinds) != 1:
        raise ScenarioError(
            f"{r.source}: [map] needs exactly one of 'image', 'grid' or 'movingai' (a file path), "
            f"found {kinds or 'none'}"
        )
    kind = kinds[0]
    file = base_dir / r.string(m, kind, "map")
    try:
        if kind == "image":
            shape = None
            if "shape" in m:
                v = m["shape"]
                if not (isinstance(v, list) and len(v) == 2 and all(isinstance(a, int) and not isinstance(a, bool) and a > 0 for a in v)):
                    r.fail("map.shape", f"expected [columns, rows] as two positive integers, got {v!r}")
                shape = (v[0], v[1])
            up = m.get("upsample", 1)
            if not isinstance(up, int) or isinstance(up, bool) or up < 1:
                r.fail("map.upsample", f"expected a positive integer, got {up!r}")
            thr = r.number(m, "threshold", "map", default=0.5, positive=True)
            return load_image_map(file, shape=shape, cell_size=cell_size, threshold=thr, upsample=up)
        if kind == "grid":
            return load_text_map(file, cell_size)
        return load_movingai_map(file, cell_size)
    except MapError as exc:
        raise ScenarioError(f"{r.source}: [map] {exc}") from None


def region_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a region, or None if it can.

    The rule is the spec parser's (:data:`tlnav_lib.logic.ltl.IDENTIFIER_RULE`), so every region name
    reads back as itself in a spec; ``obstacle`` is taken by the inflated walls.

    Parameters
    ----------
    name : object
        The candidate region name.
    """
    if name == OBSTACLE:
        return (f"region name '{OBSTACLE}' is reserved (it is the proposition of the inflated "
                "walls); choose another region name")
    problem = identifier_problem(name)
    if problem:
        return f"region name {name!r} {problem}; a region name must be {IDENTIFIER_RULE}"
    return None


def validate_scenario(s: Scenario, source: str | None = None) -> None:
    """Check the region names, start and regions against the maps; raise ScenarioError naming the problem.

    Parameters
    ----------
    s : Scenario
        The scenario to check.
    source : str, optional
        Where it came from, named in the messages.
    """
    src = source or (str(s.source) if s.source else f"scenario '{s.name}'")
    if len(s.regions) > MAX_REGIONS:
        raise ScenarioError(
            f"{src}: {len(s.regions)} regions, but at most {MAX_REGIONS} are supported (each state's "
            "propositions are bits of one 64-bit label); merge regions or split the task"
        )
    for key, reg in s.regions.items():
        problem = region_name_problem(reg.name)
        if problem:
            raise ScenarioError(f"{src}: {problem}")
        if key != reg.name:
            raise ScenarioError(f"{src}: region '{reg.name}' is stored under the different key {key!r}")
    if s.world is not None:
        _validate_world(s, src)
        return
    gm, inf = s.grid_map, s.inflated_map
    x, y = s.start
    if not (0 <= x < gm.width and 0 <= y < gm.height):
        raise ScenarioError(
            f"{src}: start ({x:g}, {y:g}) m is outside the map [0, {gm.width:g}) x [0, {gm.height:g}) m"
        )
    i, j = gm.cell_of(x, y)
    if gm.occupied[i, j]:
        near = gm.nearest_free_cell(i, j)
        raise ScenarioError(
            f"{src}: start ({x:g}, {y:g}) m is inside a wall (cell [{i}, {j}])"
            + (f"; the nearest free cell is [{near[0]}, {near[1]}] at {gm.cell_center(*near)} m" if near else "")
        )
    if inf.occupied[i, j]:
        near = inf.nearest_free_cell(i, j)
        raise ScenarioError(
            f"{src}: start ({x:g}, {y:g}) m (cell [{i}, {j}]) is inside a wall after inflating the walls "
            f"by {s.inflate_radius:g} m"
            + (f"; the nearest free cell is [{near[0]}, {near[1]}], centre {gm.cell_center(*near)} m"
               if near else "; the inflated map has no free cell")
        )
    for reg in s.regions.values():
        b = reg.box
        if b.x_max <= 0 or b.y_max <= 0 or b.x_min >= gm.width or b.y_min >= gm.height:
            raise ScenarioError(
                f"{src}: region '{reg.name}' {b.as_list()} lies outside the map "
                f"[0, {gm.width:g}] x [0, {gm.height:g}] m"
            )
        cells = inf.cells_in_box(b)
        if len(cells) == 0:
            raise ScenarioError(
                f"{src}: region '{reg.name}' {b.as_list()} contains no cell centre; make it at least "
                f"one cell ({gm.cell_size:g} m) wide"
            )
        if inf.occupied[cells[:, 0], cells[:, 1]].all():
            raw_free = (~gm.occupied[cells[:, 0], cells[:, 1]]).any()
            raise ScenarioError(
                f"{src}: region '{reg.name}' {b.as_list()} lies entirely inside walls"
                + (f" after inflating them by {s.inflate_radius:g} m" if raw_free else "")
            )


def _validate_world(s: Scenario, src: str) -> None:
    w = s.world
    assert w is not None  # called for world scenarios only
    if not isinstance(s.grid_map, NoGridMap):
        raise ScenarioError(f"{src}: a scenario with a [world] box has no grid map")
    x, y = s.start
    if not (w.x_min <= x <= w.x_max and w.y_min <= y <= w.y_max):
        raise ScenarioError(f"{src}: start ({x:g}, {y:g}) m is outside the [world] bounds {w.as_list()}")
    for reg in s.regions.values():
        b = reg.box
        if b.x_max <= w.x_min or b.y_max <= w.y_min or b.x_min >= w.x_max or b.y_min >= w.y_max:
            raise ScenarioError(f"{src}: region '{reg.name}' {b.as_list()} lies outside the [world] bounds {w.as_list()}")


def paper_scenario(name: str) -> Scenario:
    """The paper's scenarios: ``"simple"`` (Example A) or ``"complex"`` (Example B).

    Parameters
    ----------
    name : {"simple", "complex"}
        Which example.
    """
    path = data_path("scenarios", f"{name}.toml")
    if not path.exists():
        known = sorted(p.stem for p in data_path("scenarios").glob("*.toml"))
        raise ScenarioError(f"no scenario named '{name}'; the project has: {', '.join(known)}")
    return load_scenario(path)


def scenario_to_toml(s: Scenario, map_file: str | None = None) -> str:
    """TOML text for ``s``, its map referenced as ``grid = map_file`` (default ``"<name>.txt"``).

    Write the map itself beside it with :func:`tlnav_lib.world.maps.save_text_map`; hand fixes are
    already part of that grid, so none are written.

    Parameters
    ----------
    s : Scenario
        The scenario.
    map_file : str, optional
        The file name written for ``grid`` (default ``"<name>.txt"``).
    """

    def fmt(v: float) -> str:
        return repr(float(v))

    mf = map_file or f"{_slug(s.name)}.txt"
    if s.world is not None:
        head = ["[world]", f"bounds = [{', '.join(fmt(v) for v in s.world.as_list())}]"]
    else:
        head = ["[map]", f"grid = {_toml_str(mf)}", f"cell_size = {fmt(s.grid_map.cell_size)}",
                f"inflate = {fmt(s.inflate_radius)}"]
    lines = [f"name = {_toml_str(s.name)}", "", *head, "",
             "[start]", f"position = [{fmt(s.start[0])}, {fmt(s.start[1])}]", "", "[regions]"]
    for reg in s.regions.values():
        lines.append(f"{reg.name} = [{', '.join(fmt(v) for v in reg.box.as_list())}]")
    lines += ["", "[spec]"]
    if s.spec or s.stl is None:
        lines.append(f"ltl = {_toml_str(s.spec)}")
    if s.stl is not None:
        lines.append(f"stl = {_toml_str(s.stl)}")
    for k, v in s.alt_specs.items():
        lines.append(f"{k} = {_toml_str(v)}")
    if s.min_robustness is not None:
        lines.append(f"min_robustness = {fmt(s.min_robustness)}")
    c = s.controller
    lines += ["", "[controller]"] + [f"{k} = {fmt(getattr(c, k))}" for k in ("dt", "u_max", "rho_min", "q1", "q2", "v_max")]
    if c.discretization != "zoh":
        lines.append(f"discretization = {_toml_str(c.discretization)}")
    if s.stl_milp:
        lines += ["", "[stl_milp]"]
        for k, v in s.stl_milp.items():
            text = _toml_str(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else repr(v)
            lines.append(f"{k} = {text}")
    return "\n".join(lines) + "\n"


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in text).strip("_").lower() or "scenario"
