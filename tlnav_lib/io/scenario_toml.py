"""Scenario files: a map, a start, named goal regions, an LTL spec and the controller settings.

This module reads them into the world types of :mod:`tlnav_lib.world.scenario` (validating the
file, its specs and the scenario once, here) and writes them back as TOML.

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
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

from ..errors import MapError, ScenarioError, SpecError
from ..logic.ltl import parse_ltl
from ..logic.stl import parse_stl
from ..world.maps import (
    Box,
    GridMap,
    check_cell_size,
    load_image_map,
    load_movingai_map,
    load_text_map,
    read_limited_text,
)
from ..world.scenario import (
    DISCRETIZATIONS,
    STL_MILP_KEYS,
    STL_MILP_OBJECTIVES,
    ControllerSettings,
    NoGridMap,
    Region,
    Scenario,
    region_name_problem,
    validate_scenario,
)
from .paths import data_path

__all__ = ["TABLES", "TOP_LEVEL_KEYS", "MAX_TOML_INT", "MAX_SCENARIO_FILE_BYTES", "load_scenario", "scenario_from_dict",
           "scenario_with_changes", "paper_scenario", "scenario_to_toml"]

#: The tables a scenario file may have (any other, e.g. a misspelt ``[controler]``, is refused).
TABLES = ("map", "world", "start", "regions", "spec", "controller", "stl_milp")
#: The keys a scenario file may have outside its tables.
TOP_LEVEL_KEYS = ("name",)
#: Largest integer (in absolute value) a scenario file may hold: 2**53, the last of the run of
#: integers a float represents exactly. Every number is checked at load time (integers within
#: this bound, floats finite: no ``inf`` or ``nan``), with the key that holds it named.
MAX_TOML_INT = 2**53
#: Largest scenario file read, bytes (10 MB); checked, like a map file, before it is opened
#: (not a regular file, e.g. a FIFO or a device: refused).
MAX_SCENARIO_FILE_BYTES = 10_000_000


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
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
            self.fail(full, f"expected a number, got {_show(v)}")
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
            self.fail(full, f"expected {what} (a list of {n} numbers), got {_show(v)}")
        if not all(_finite(a) for a in v):
            self.fail(full, f"expected {what} (finite numbers), got {_show(v)}")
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
        text = read_limited_text(path, MAX_SCENARIO_FILE_BYTES, "scenario file")
    except MapError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML (nested too deeply)") from None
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
    if not isinstance(doc, Mapping):
        raise ScenarioError(f"{src}: a scenario document must be a mapping of tables, got {type(doc).__name__}")
    _check_numbers(r, doc, "")
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    name = doc.get("name", Path(src).stem)
    if not isinstance(name, str):
        r.fail("name", f"expected a string, got {name!r}")
    world, the_map, inflate = _read_map_or_world(r, doc, base_dir, grid_map)
    st = r.table(doc, "start")
    sx, sy = r.numbers(st, "position", "start", 2, "[x, y] in metres")
    start = (sx, sy)
    regions = _read_regions(r, r.table(doc, "regions"))
    spec, stl, alt, min_rob = _read_spec(r, r.table(doc, "spec"))
    controller = _read_controller(r, r.table(doc, "controller", required=False))
    stl_milp = _read_stl_milp(r, r.table(doc, "stl_milp", required=False))
    if stl is not None:
        _check_stl(r, stl, regions, controller.dt)
    _check_tables(r, doc)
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
        _check_ltl(src, spec, scenario)
    return scenario


def _read_map_or_world(r: _Reader, doc: Mapping[str, Any], base_dir: Path,
                       grid_map: GridMap | None) -> tuple[Box | None, Any, float]:
    """``[world]`` or ``[map]``: the world box (or None), the raw map and the inflation radius.

    The map is a GridMap, or the NoGridMap standing in for it in a ``[world]`` scenario.
    """
    src = r.source
    if "world" in doc and ("map" in doc or grid_map is not None):
        raise ScenarioError(f"{src}: give either [map] (a grid) or [world] (a box with no grid), not both")
    if "world" in doc:
        return _read_world(r, r.table(doc, "world")), NoGridMap(src), 0.0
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
    return None, the_map, inflate


def _read_regions(r: _Reader, table: Mapping[str, Any]) -> dict[str, Region]:
    """The ``[regions]`` table: each name checked, each box non-empty, in file order."""
    regions: dict[str, Region] = {}
    for rname, value in table.items():
        problem = region_name_problem(rname)
        if problem:
            r.fail(f"regions.{rname}", problem)
        xmin, xmax, ymin, ymax = r.numbers({rname: value}, rname, "regions", 4,
                                           "[x_min, x_max, y_min, y_max] in metres")
        if not (xmin < xmax and ymin < ymax):
            r.fail(f"regions.{rname}", f"box {value} is empty: need x_min < x_max and y_min < y_max")
        regions[rname] = Region(rname, Box(xmin, xmax, ymin, ymax))
    return regions


def _read_spec(r: _Reader, sp: Mapping[str, Any]) -> tuple[str, str | None, dict[str, str], float | None]:
    """The ``[spec]`` table: the LTL (``""`` if only ``stl``), the STL (or None), the other strings, min_robustness."""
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
    return spec, stl, alt, min_rob


def _read_controller(r: _Reader, c: Mapping[str, Any]) -> ControllerSettings:
    """The ``[controller]`` table over the defaults of :class:`ControllerSettings`."""
    src = r.source
    defaults = ControllerSettings()
    known = {"dt", "u_max", "rho_min", "q1", "q2", "v_max", "discretization"}
    for k in c:
        if k not in known:
            r.fail(f"controller.{k}", f"unknown key; known keys: {', '.join(sorted(known))}")
    try:  # the reader names the key of a mistyped value, ControllerSettings one out of range
        return ControllerSettings(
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


def _finite(v: int | float) -> bool:
    """Whether the number ``v`` is finite and, an integer, at most :data:`MAX_TOML_INT` in absolute value."""
    if isinstance(v, int):
        return abs(v) <= MAX_TOML_INT
    return math.isfinite(v)


def _show(v: object) -> str:
    """``repr(v)``, a huge integer shown by its number of digits (a 400-digit literal stays out of the message)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_TOML_INT:
        return f"an integer of {len(str(abs(v)))} digits"
    if isinstance(v, list):
        return "[" + ", ".join(_show(a) for a in v) + "]"
    text = repr(v)
    return text if len(text) <= 200 else text[:200] + "..."


def _check_numbers(r: _Reader, value: Any, key: str, item: str = "") -> None:
    """Every number in the document is finite and, an integer, within :data:`MAX_TOML_INT` (the key named,
    and for a list the item: ``item [1]`` is the second)."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            _check_numbers(r, v, f"{key}.{k}" if key else str(k))
    elif isinstance(value, list):
        for n, v in enumerate(value):
            _check_numbers(r, v, key, f"{item}[{n}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and not _finite(value):
        limit = f"integers within ±2**53 = ±{MAX_TOML_INT:,}" if isinstance(value, int) else "finite numbers (no inf or nan)"
        r.fail(key, f"{f'item {item}: ' if item else ''}expected a number within range, got {_show(value)}: "
                    f"scenario files hold {limit}")


def _check_tables(r: _Reader, doc: Mapping[str, Any]) -> None:
    """No table or top-level key the reader does not know (a misspelt ``[controler]`` is refused, not ignored)."""
    for k, v in doc.items():
        if k in TABLES or k in TOP_LEVEL_KEYS:
            continue
        if isinstance(v, Mapping):
            raise ScenarioError(f"{r.source}: unknown table [{k}]; the known tables are "
                                f"{', '.join(f'[{t}]' for t in TABLES)}")
        r.fail(k, f"unknown key; outside the tables a scenario file has only {', '.join(repr(t) for t in TOP_LEVEL_KEYS)} "
                  f"(the tables are {', '.join(f'[{t}]' for t in TABLES)})")


def _check_ltl(src: str, spec: str, scenario: Scenario) -> None:
    """The file's spec names only this file's propositions (a saved file stays plannable).

    Editing a loaded scenario may leave it stale for a while, so this is not in validate_scenario.
    """
    from ..logic.timed import is_timed, parse_timed_spec

    try:
        if is_timed(spec):  # bounded operators (seconds): the timed parser, then its untimed LTL
            parse_ltl(parse_timed_spec(spec, tuple(scenario.regions), scenario.controller.dt).untimed,
                      scenario.propositions)
        else:
            parse_ltl(spec, scenario.propositions)
    except SpecError as exc:
        first = str(exc).splitlines()[0]  # the caret picture stays out of a one-line error
        raise ScenarioError(f"{src}: key 'spec.ltl': {first}: \"{spec}\"") from None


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



def scenario_with_changes(scenario: Scenario, **changes: Any) -> Scenario:
    """:meth:`~tlnav_lib.world.scenario.Scenario.with_changes` that may also replace ``spec`` and ``stl``, checked as the reader checks them.

    The copy's specs are checked against its regions and ``dt`` (also when only those change): the
    LTL (or timed) spec names only its propositions, the STL parses with bounds whole multiples of
    ``dt``.

    Parameters
    ----------
    scenario : Scenario
        The scenario to copy.
    **changes
        Fields to replace (``controller`` may be a mapping of settings).

    Raises
    ------
    ScenarioError
        The copy is not a valid scenario, or a spec does not parse (the message names it).
    ConfigError
        A name that is not a field of Scenario.
    """
    specs = {k: changes.pop(k) for k in ("spec", "stl") if k in changes}
    src = str(scenario.source) if scenario.source else f"scenario '{scenario.name}'"
    r = _Reader(src)
    if "spec" in specs and not isinstance(specs["spec"], str):
        r.fail("spec.ltl", f"expected a string, got {_show(specs['spec'])}")
    if specs.get("stl") is not None and not isinstance(specs["stl"], str):
        r.fail("spec.stl", f"expected a string or None, got {_show(specs['stl'])}")
    new = scenario.with_changes(**changes) if changes else scenario
    if specs:
        new = replace(new, **specs)
    if not new.spec and new.stl is None:
        r.fail("spec.ltl", "the scenario needs a spec: an LTL string, or an STL one in 'stl'")
    if new.stl is not None:
        _check_stl(r, new.stl, new.regions, new.controller.dt)
    if new.spec:
        _check_ltl(src, new.spec, new)
    return new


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
