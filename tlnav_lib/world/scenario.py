"""The scenario's domain types: regions, controller settings, the scenario itself, and their constants.

A :class:`Scenario` is a map (raw and inflated, or a :class:`NoGridMap` for a ``[world]`` box), a
start, named goal :class:`Region` boxes, a spec and the :class:`ControllerSettings`. The types check
their own invariants (:func:`validate_scenario`: region names, the start and the regions against
the map); reading and writing scenario files, and checking their specs, is
:mod:`tlnav_lib.io.scenario_toml`'s. This module imports only :mod:`tlnav_lib.errors` and
:mod:`tlnav_lib.world.maps`.

Examples
--------
>>> ControllerSettings().rho_min
1.0
>>> region_name_problem("g1") is None
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError, ScenarioError
from .maps import Box, GridMap
from .names import IDENTIFIER_RULE, KEYWORDS, OBSTACLE, RESERVED_NAMES, identifier_problem

__all__ = [
    "OBSTACLE", "MAX_REGIONS", "KEYWORDS", "IDENTIFIER_RULE", "RESERVED_NAMES", "DISCRETIZATIONS",
    "STL_MILP_OBJECTIVES", "STL_MILP_KEYS", "Region", "CONTROLLER_RANGES", "ControllerSettings",
    "controller_settings", "NoGridMap", "Scenario", "identifier_problem", "region_name_problem", "validate_scenario",
]

#: Most regions a scenario may have: the transition system labels each state with an int64
#: bitmask over the regions and ``obstacle``, and bits 0..62 are what int64 holds without its sign.
MAX_REGIONS = 62

#: ``[controller] discretization``: exact zero-order hold, or forward Euler (stlpy's DoubleIntegrator).
DISCRETIZATIONS = ("zoh", "euler")
#: ``[stl_milp] objective``: maximise the robustness, or minimise q1 Σ‖u‖₁ subject to robustness >= bound.
STL_MILP_OBJECTIVES = ("robustness", "input")
#: Keys of the ``[stl_milp]`` table.
STL_MILP_KEYS = ("horizon", "objective", "end_at_rest", "time_limit_s", "min_robustness")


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


def region_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a region, or None if it can.

    The rule is the spec parser's (``IDENTIFIER_RULE``, the same as
    ``tlnav_lib.logic.ltl.IDENTIFIER_RULE``), so every region name reads back as itself in a
    spec; ``obstacle`` is taken by the inflated walls.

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

    The scenario reader (:func:`tlnav_lib.io.scenario_toml.scenario_from_dict`) and
    :meth:`Scenario.with_changes` call it; the specs are the reader's to check.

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
