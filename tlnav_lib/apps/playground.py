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
(``PlaygroundController.start_plan`` / ``run_plan`` /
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

The controller is assembled from three rooms: :mod:`~tlnav_lib.apps.playground_state` (the
editable state and its edits, :class:`ScenarioEditor`), :mod:`~tlnav_lib.apps.playground_jobs`
(plan jobs, :class:`PlanRunner`, :class:`Debouncer`) and :mod:`~tlnav_lib.apps.playground_text`
(numbers for people); this module adds what the playground says (status lines, the stale marker,
:meth:`PlaygroundController.act`) and exports. Every name is importable from here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from ..errors import (
    ConfigError,
    InfeasibleError,
    NoPlanError,
    ScenarioError,
    SolverError,
    SpecViolationError,
    TimeLimitError,
    TlnavError,
)
from ..io.scenario_toml import paper_scenario, scenario_to_toml
from ..world.maps import save_text_map
from ..world.scenario import Scenario
from .playground_jobs import CURVE_SAMPLES, Debouncer, PlanRunner
from .playground_state import (
    MAP_KINDS,
    PAPER_MAPS,
    PARAM_LABELS,
    PARAMS,
    STAGE_LABELS,
    STAGES,
    PlanJob,
    PlanOutcome,
    PlaygroundResult,
    SpecFeedback,
    guess_map_kind,
)
from .playground_text import (
    display_path,
    format_box,
    format_number,
    format_point,
    format_seconds,
    result_details,
    result_summary,
    verdict_text,
)

if TYPE_CHECKING:
    from ..tracking.milp import MilpSettings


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


class PlaygroundController(PlanRunner):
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
        The LTL spec as last set (possibly invalid: ``set_spec`` reports why).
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

    def finish_plan(self, job: PlanJob, outcome: PlanOutcome) -> Status:
        """Show a finished job: keep its result (a failure keeps the last good one) and write the status.

        A preview's result is kept and shown the same way (its status says it is a preview being
        refined); it is not counted in ``plans_done``.

        Parameters
        ----------
        job : PlanJob
            The job that ran.
        outcome : PlanOutcome
            What ``run_plan`` returned for it.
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
        reference path (``reference_plan``; with re-routing, as a fresh run would). A failure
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

    # -- what the user sees ----------------------------------------------------------------------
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


__all__ = ["PlaygroundController", "PlaygroundResult", "PlanJob", "PlanOutcome", "SpecFeedback", "Status", "Debouncer",
           "guess_map_kind", "format_number", "format_seconds", "format_point", "format_box",
           "display_path", "verdict_text", "result_summary", "result_details", "STAGES", "STAGE_LABELS",
           "PARAMS", "PARAM_LABELS", "PAPER_MAPS", "MAP_KINDS", "CURVE_SAMPLES"]
