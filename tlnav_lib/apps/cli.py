"""The ``tlnav`` command line.

Subcommands::

    tlnav plan SCENARIO.toml [--stage ltl|full] [--spec LTL] [--out result.json]
    tlnav plan SCENARIO.toml --planner stl-milp [--horizon H] [--time-limit S] [--out r.json]
    tlnav smv SCENARIO.toml [--spec LTL] [--chunk]      # the authors' NuSMV model (Figure 1)
    tlnav hoa "FORMULA"                                 # the spec's Büchi automaton, HOA v1
    tlnav reproduce [--out figures]                     # the paper's Figures 1-5 and Table 1

Exit status: 0 success (the result passed its independent spec check), 1 no plan (a
NoSolutionError: NoPlanError, InfeasibleError, a solver time limit without a solution), 2 bad
input (any other TlnavError, a missing file), 3 a result that failed its own spec check (a bug in tlnav: SpecViolationError; the
JSON is still written, with ``spec_satisfied: false``). Errors are printed to stderr as one
readable line, no traceback (a spec error adds the spec's line with a caret under the
place); a bug in tlnav (a RuntimeError, an AssertionError) is not bad input and keeps its
traceback. ``--planner stl-milp`` (the monolithic STL MILP,
:mod:`tlnav_lib.tracking.stl_milp`) keeps these codes: an infeasible problem or a time limit without an
incumbent exits 1, and with ``--out`` its JSON is still written (``status: infeasible`` or
``no_solution``).

Each subcommand is one ``_add_<name>(subparsers)`` function that registers its parser and sets
``func``; adding a subcommand means writing one such function and listing it in
:data:`SUBCOMMANDS`. The planners (cvxpy, scipy, networkx) are imported inside the subcommands
that need them, so ``tlnav --version`` and ``tlnav hoa`` start fast.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..errors import (
    ConfigError,
    InfeasibleError,
    NoSolutionError,
    ScenarioError,
    SpecError,
    SpecViolationError,
    TimeLimitError,
    TlnavError,
)
from ..logic.automata import translate
from ..logic.ltl import parse_ltl
from . import bench, bench_jobs

if TYPE_CHECKING:
    from ..pipeline import PipelineTimings
    from ..planning.product import ReferencePlan
    from ..world.scenario import Scenario

__all__ = ["EXIT_OK", "EXIT_NO_PLAN", "EXIT_BAD_INPUT", "EXIT_SPEC_VIOLATED", "SUBCOMMANDS", "plan_to_json",
           "build_parser", "main"]

EXIT_OK, EXIT_NO_PLAN, EXIT_BAD_INPUT, EXIT_SPEC_VIOLATED = 0, 1, 2, 3


def plan_to_json(scenario: Scenario, plan: ReferencePlan) -> dict:
    """JSON-serialisable dictionary of an LTL-stage result (``tlnav plan --stage ltl``).

    Parameters
    ----------
    scenario : Scenario
        The scenario planned on (its name is recorded).
    plan : ReferencePlan
        The LTL stage's result (:func:`tlnav_lib.planning.product.plan_reference`).
    """
    return {
        "scenario": scenario.name,
        "stage": "ltl",
        "spec": plan.spec,
        "reference_path": np.asarray(plan.path, dtype=float).tolist(),
        "reference_cells": [[int(i), int(j)] for i, j in plan.cells],
        "loop_start": plan.loop_start,
        "cosafe": bool(plan.cosafe),
        "automaton_states": int(plan.automaton_states),
        "product_states_explored": int(plan.product_states_explored),
        "region_visits": [[name, int(k)] for name, k in plan.region_visits],
        "warnings": list(plan.warnings),
        "timings": {k: float(v) for k, v in plan.timings.items()},
    }


def _milp_settings(args):
    from ..tracking.milp import MilpSettings  # cvxpy: only for the planners that solve the MILP

    kw = {}
    if args.goal_margin is not None:
        kw["goal_margin_m"] = args.goal_margin
    if args.time_limit is not None:
        kw["time_limit_s"] = args.time_limit
    return MilpSettings(**kw) if kw else None


def _scenario_file(path: str) -> Path:
    """The file of a scenario argument: a path, or the name of a scenario shipped with the package
    (``simple``, ``complex``, …; ``tlnav plan`` and ``tlnav sweep`` alike)."""
    from ..io.paths import data_path

    p = Path(path)
    if not p.is_file():
        shipped = data_path("scenarios")
        if p.suffix == "" and len(p.parts) == 1 and (shipped / f"{path}.toml").is_file():
            return shipped / f"{path}.toml"
        names = ", ".join(sorted(q.stem for q in shipped.glob("*.toml")))
        raise FileNotFoundError(f"scenario file {path} does not exist (the shipped scenarios, by name: {names})")
    return p


def _load(path: str):
    """A scenario file, or the name of a scenario shipped with the package (:func:`_scenario_file`)."""
    from ..io.scenario_toml import load_scenario  # scipy (maps): not for --version or hoa

    return load_scenario(_scenario_file(path))


def _check_out(out: str | None, scenario) -> None:
    """Refuse an ``--out`` that names the scenario file read (it would be overwritten by the output)."""
    if out is None or scenario.source is None:
        return
    o, src = Path(out), Path(scenario.source)
    try:
        same = o.exists() and o.samefile(src)
    except OSError:
        same = False
    if same or o.resolve() == src.resolve():
        raise ConfigError(f"--out {out} is the scenario file itself: it would be overwritten; write the output "
                          "to another file")


def _write(text: str, out: str | None) -> None:
    if out is None or out == "-":
        sys.stdout.write(text)
    else:
        Path(out).write_text(text)


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------- option values
class _Parser(argparse.ArgumentParser):
    """argparse's parser with its errors as one line (``tlnav bench: error: argument --workers: …``), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _range_problem(v: float, low: float | None, high: float | None, low_open: bool = False,
                   high_open: bool = False, unit: str = "", integer: bool = False) -> str | None:
    """Why ``v`` is outside the interval (None: inside); NaN and infinities never are."""
    if isinstance(v, float) and not math.isfinite(v):
        return "must be a finite number"
    if (low is not None and (v <= low if low_open else v < low)) or (
            high is not None and (v >= high if high_open else v > high)):
        if high is None:
            return f"must be {'an integer' if integer else 'a number'} {'>' if low_open else '>='} {low:g}{unit}"
        lo = "-inf" if low is None else f"{low:g}"
        return f"must lie in {'(' if low_open else '['}{lo}, {high:g}{')' if high_open else ']'}{unit}"
    return None


def _number(kind: type = float, low: float | None = None, high: float | None = None, low_open: bool = False,
            high_open: bool = False, unit: str = ""):
    """An argparse ``type``: a finite ``kind`` (int or float) in the interval, else exit 2 naming the
    option and the value. Every numeric option of every subcommand is read by one of these."""

    def convert(text: str):
        try:
            v = int(text) if kind is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, "
                                             f"got {text!r}") from None
        problem = _range_problem(v, low, high, low_open, high_open, unit, integer=kind is int)
        if problem:
            raise argparse.ArgumentTypeError(f"{problem}, got {text!r}")
        return v

    convert.__name__ = kind.__name__
    return convert


def _setting(name: str):
    """An argparse ``type`` for a [controller] setting: its range is the scenario's own
    (:data:`~tlnav_lib.world.scenario.CONTROLLER_RANGES`, imported when an option is given)."""

    def convert(text: str) -> float:
        from ..world.scenario import CONTROLLER_RANGES  # scipy (maps): not at import

        low, high, low_open, high_open, unit = CONTROLLER_RANGES[name]
        return _number(float, low, high, low_open, high_open, unit.strip() and " " + unit.strip())(text)

    convert.__name__ = "float"
    return convert


def _grid(name: str):
    """An argparse ``type`` for a swept setting: the text of a grid (:func:`~tlnav_lib.apps.sweep.parse_grid`:
    START:STOP:STEP or a list, finite values) whose least and largest values lie in the setting's
    range (:func:`_setting`). Its values are made only after the whole grid's size is checked."""

    def convert(text: str) -> str:
        try:
            _, low, high = bench.grid_extent(text, name)
        except bench.BenchError as e:
            raise argparse.ArgumentTypeError(f"{str(e).split(': ', 1)[1]}, got {text!r}") from None
        check = _setting(name)
        for v in (low, high):
            try:
                check(repr(v))
            except argparse.ArgumentTypeError as e:
                got = f"{v:g}" if text.strip() == f"{v:g}" else f"{v:g} (in {text.strip()!r})"
                raise argparse.ArgumentTypeError(f"{str(e).rsplit(', got', 1)[0]}, got {got}") from None
        return text

    convert.__name__ = "grid"
    return convert


def _scheduler_address(text: str) -> str:
    """An argparse ``type``: a Dask scheduler address, ``[PROTOCOL://]HOST:PORT``."""
    m = re.fullmatch(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):(\d{1,5})", text.strip())
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a Dask scheduler address [tcp://]HOST:PORT (PORT 1-65535), "
                                         f"got {text!r}")
    return text.strip()


# ---------------------------------------------------------------------------------- plan
#: ``tlnav plan`` options that override the scenario's [controller] settings.
_CONTROLLER_OPTIONS = (("rho_min", "m, minimum distance to the walls"), ("q1", "weight of sum |u|_1"),
                       ("q2", "weight of sum |y - ref|_1"), ("dt", "s, sampling period"),
                       ("u_max", "m/s^2, acceleration bound per axis"), ("v_max", "m/s, speed bound per axis"))


def _cmd_plan(args) -> int:
    t_start = time.perf_counter()
    stl_milp = getattr(args, "planner", "two-stage") == "stl-milp"
    from ..logic.timed import is_timed
    from ..pipeline import run, verify_result  # the scenario, maps and transition system too
    from ..planning.product import plan_reference
    from ..planning.reference import check_milp_estimate
    from ..planning.transition_system import build_transition_system

    milp_settings = _milp_settings(args) if args.stage == "full" and not stl_milp else None  # imports cvxpy
    parts = {"import_s": time.perf_counter() - t_start}
    t0 = time.perf_counter()
    scenario = _load(args.scenario)
    _check_out(args.out, scenario)
    changes = {k: getattr(args, k) for k, _ in _CONTROLLER_OPTIONS if getattr(args, k) is not None}
    if changes or args.inflate_radius is not None:
        scenario = scenario.with_changes(
            **({"controller": changes} if changes else {}),
            **({"inflate_radius": args.inflate_radius} if args.inflate_radius is not None else {}))
    parts["load_s"] = time.perf_counter() - t0
    if stl_milp:
        return _plan_stl_milp(args, scenario)
    _check_two_stage(args, scenario)
    spec = args.spec if args.spec is not None else scenario.spec
    if args.stage == "full" or is_timed(spec):  # the MILP's horizon must fit, refused before anything is built
        check_milp_estimate(scenario.controller, scenario.grid_map.cell_size)
    t0 = time.perf_counter()
    ts = build_transition_system(scenario)
    parts["transition_system_s"] = time.perf_counter() - t0
    if args.stage == "ltl" and is_timed(spec):  # a timed spec: the route and its schedule, no MILP
        res = run(scenario, stage="ltl", spec=args.spec, ts=ts)
        result = res.to_json()
        result["ltl_timings"] = _ltl_timings(res.plan)
        result["timings"] = _timings(parts | _stage_parts(res.timings), t_start)
    elif args.stage == "ltl":
        t0 = time.perf_counter()
        plan = plan_reference(ts, spec)
        parts["ltl_s"] = time.perf_counter() - t0
        result = plan_to_json(scenario, plan)
        t0 = time.perf_counter()
        verdict = verify_result(scenario, plan.spec, np.asarray(plan.path, float), None, plan.loop_start)
        parts["check_s"] = time.perf_counter() - t0
        result["spec_satisfied"] = bool(verdict.satisfied)
        result["verdict"] = verdict.to_json()
        result["ltl_timings"] = _ltl_timings(plan)
        result["timings"] = _timings(parts, t_start)
        if not verdict.satisfied:
            _write(json.dumps(_json_safe(result), indent=1) + "\n", args.out)
            raise SpecViolationError(f"internal error (please report): the reference path does not satisfy "
                                     f"the spec '{plan.spec}': {verdict.describe()}")
    else:
        try:
            res = run(scenario, stage="full", spec=args.spec, ts=ts, milp_settings=milp_settings)
        except SpecViolationError as e:
            if e.result is not None:
                bad = e.result.to_json()
                bad["ltl_timings"] = _ltl_timings(e.result.plan)
                bad["timings"] = _timings(parts | _stage_parts(e.result.timings), t_start)
                _write(json.dumps(_json_safe(bad), indent=1) + "\n", args.out)
            raise
        result = res.to_json()
        result["ltl_timings"] = _ltl_timings(res.plan)
        result["timings"] = _timings(parts | _stage_parts(res.timings), t_start)
    _emit(result, args.out)
    return EXIT_OK


def _stage_parts(timings: PipelineTimings) -> dict[str, float]:
    """The pipeline's disjoint stage times (its ``total_s`` also counts the bookkeeping between them)."""
    parts = {"ltl_s": float(timings["ltl_s"]), "milp_s": float(timings["milp_s"])}
    if "check_s" in timings:
        parts["check_s"] = float(timings["check_s"])
    return parts


def _ltl_timings(plan) -> dict:
    """Where the LTL stage's time went (parts of ``timings.ltl_s``)."""
    return {k: float(v) for k, v in plan.timings.items() if k != "ltl_s"}


def _timings(parts: dict, t_start: float) -> dict:
    """``parts`` plus ``other_s`` (what no part names) and ``total_s``, which is their sum."""
    named = {k: float(v) for k, v in parts.items()}
    named["other_s"] = max(0.0, time.perf_counter() - t_start - sum(named.values()))
    named["total_s"] = sum(named.values())
    return named


def _emit(result: dict, out: str | None) -> None:
    """Write a plan's JSON (to ``out`` or stdout), its warnings on stderr (one line each, also when
    the JSON went to stdout, where no one reads them), and the summary line (:func:`_summary`)."""
    _write(json.dumps(_json_safe(result), indent=1) + "\n", out)
    for warning in result.get("warnings") or []:
        print(f"tlnav plan: warning: {' '.join(str(warning).split())}", file=sys.stderr)
    _summary(result, out)


def _summary(result: dict, out: str | None) -> None:
    """One line on stdout when the JSON went to a file: robustness, cost, times, the file."""
    if out is None or out == "-":
        return
    rho = result.get("rho") or {}
    t = result.get("timings") or {}
    bits = []
    if rho.get("safety") is not None:
        bits.append(f"rho = {rho['safety']:.3f} m (rho_min {result.get('rho_min', 0.0):g} m)")
    if rho.get("goal") is not None:
        bits.append(f"goal rho = {rho['goal']:.3f} m")
    if result.get("J") is not None:
        bits.append(f"J = {result['J']:.4g}")
    if result.get("reference_path") is not None:
        bits.append(f"reference {len(result['reference_path'])} waypoints")
    steps = [f"{name} {t[key]:.2f} s" for name, key in (("imports", "import_s"), ("LTL", "ltl_s"), ("MILP", "milp_s"),
                                                        ("check", "check_s"))
             if t.get(key) is not None]
    if t.get("total_s") is not None:
        bits.append(f"{t['total_s']:.2f} s" + (f" ({', '.join(steps)})" if steps else ""))
    ok = {True: "spec satisfied", False: "SPEC VIOLATED", None: "not checked"}[result.get("spec_satisfied")]
    print(f"tlnav plan: {ok}, {', '.join(bits)}; wrote {out}")


def _check_two_stage(args, scenario) -> None:
    """The keys of a scenario that only the STL MILP reads, refused by the two-stage planner by name."""
    src = scenario.source or scenario.name
    if not scenario.has_grid:
        raise ScenarioError(f"{src}: the scenario has a [world] box and no [map] grid; the two-stage planner needs "
                            "a grid: use --planner stl-milp")
    if args.horizon is not None:
        raise ConfigError("--horizon is an option of --planner stl-milp (the two-stage tracking horizon follows "
                         "the reference path)")
    if not scenario.spec and args.spec is None:
        raise ScenarioError(f"{src}: the scenario has only [spec] stl; the two-stage planner needs an LTL spec "
                            "([spec] ltl or --spec): use --planner stl-milp for the STL one")
    if scenario.controller.discretization != "zoh":
        raise ScenarioError(f"{src}: [controller] discretization = {scenario.controller.discretization!r} is for "
                            "--planner stl-milp; the tracking MILP uses the exact ZOH model")


def _plan_stl_milp(args, scenario) -> int:
    """``tlnav plan --planner stl-milp``: the whole task as one STL MILP (:func:`tlnav_lib.tracking.stl_milp.synthesize_scenario`)."""
    from ..tracking.stl_milp import StlMilpSettings, scenario_formula, scenario_settings, synthesize

    if args.stage == "ltl":
        raise ConfigError("--stage ltl is the first stage of the two-stage planner; --planner stl-milp has no stages")
    if args.goal_margin is not None:
        raise ConfigError("--goal-margin is an option of the two-stage planner; for --planner stl-milp set "
                         "[stl_milp] min_robustness in the scenario")
    formula = scenario_formula(scenario, spec=args.spec)
    settings = scenario_settings(scenario, horizon=args.horizon, time_limit_s=args.time_limit, formula=formula)
    notes = []
    if args.horizon is None and "horizon" not in scenario.stl_milp and settings.horizon == StlMilpSettings.horizon:
        notes.append(f"no horizon given ([stl_milp] horizon or --horizon): H = {settings.horizon} steps")
    world = scenario.world
    head = {"scenario": scenario.name, "stage": "full", "planner": "stl-milp",
            "world": None if world is None else world.as_list(), "horizon": settings.horizon,
            "objective": settings.objective, "discretization": settings.discretization,
            "rho_min": float(scenario.controller.rho_min) if scenario.has_grid else 0.0}
    try:
        res = synthesize(formula, regions=scenario.regions, start=scenario.start, controller=scenario.controller,
                         settings=settings, grid_map=scenario.grid_map if scenario.has_grid else None,
                         bounds=None if world is None else world.as_list())
    except InfeasibleError as e:
        if args.out is not None:
            result = head | {"status": "infeasible", "spec": str(formula), "robustness": None, "trajectory": None,
                             "milp": None, "spec_satisfied": None, "warnings": notes + [_one_line(e)]}
            _write(json.dumps(_json_safe(result), indent=1) + "\n", args.out)
        raise
    result = head | res.to_json()
    result["warnings"] = notes + result["warnings"]
    result.update(reference_path=None, loop_start=None, spec_satisfied=None, verdict=None)
    if not res.solved:
        if args.out is not None:
            _write(json.dumps(_json_safe(result), indent=1) + "\n", args.out)
        if res.status == "infeasible":
            raise InfeasibleError(f"the STL MILP is infeasible: no trajectory satisfies the spec within H = "
                                  f"{settings.horizon} steps of {scenario.controller.dt:g} s (a longer --horizon may help)")
        raise TimeLimitError(f"the STL MILP found no solution within {settings.time_limit_s:g} s "
                             f"(status {res.status}); raise --time-limit")
    # independent checks: the robustness of the returned samples, and the LTL label word of the ZOH arcs
    satisfied = bool(res.robustness_check >= -1e-5)
    ltl = args.spec if args.spec is not None else (scenario.spec if not scenario.stl else None)
    from ..logic.timed import is_timed, parse_timed_spec

    if ltl is not None and is_timed(ltl):  # the flown label word is judged against the timed spec's untimed abstraction
        ltl = parse_timed_spec(ltl, tuple(scenario.regions), float(scenario.controller.dt)).untimed
    if ltl and settings.discretization == "zoh":
        from ..check.spec_check import verify_trajectory  # scipy (maps)

        verdict = verify_trajectory(ltl, res.trajectory, scenario.regions, grid_map=scenario.grid_map if scenario.has_grid else None,
                                    rho_min=float(scenario.controller.rho_min) if scenario.has_grid else 0.0,
                                    dt=float(scenario.controller.dt))
        result["verdict"] = verdict.to_json()
        satisfied = satisfied and bool(verdict.satisfied)
    result["spec_satisfied"] = satisfied
    _emit(result, args.out)
    if not satisfied:
        raise SpecViolationError(f"internal error (please report): the STL MILP's trajectory fails its independent "
                                 f"check (robustness of the samples {res.robustness_check:.4g} m)")
    return EXIT_OK


def _add_plan(sub) -> None:
    p = sub.add_parser("plan", help="plan a reference path (LTL) and track it (MILP)")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--stage", choices=("ltl", "full"), default="full",
                   help="ltl: reference path only; full (default): also the tracking MILP")
    p.add_argument("--spec", default=None, help="LTL spec instead of the scenario's")
    p.add_argument("--out", default=None, help="JSON output file (default: stdout)")
    for name, what in _CONTROLLER_OPTIONS:
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=_setting(name), default=None,
                       help=f"override the scenario's {name} ({what})")
    p.add_argument("--inflate-radius", "--inflate", dest="inflate_radius", type=_number(float, 0.0), default=None,
                   help="override the scenario's inflate_radius ([map] inflate): walls grown for the symbolic "
                        "planner (m)")
    p.add_argument("--goal-margin", dest="goal_margin", type=_number(float, 0.0), default=None,
                   help="how deep (m) every goal visit must be entered (default 0.5; less where the region is "
                        "smaller, relaxed to the solver tolerance when infeasible)")
    p.add_argument("--time-limit", dest="time_limit", type=_number(float, 0.0, low_open=True), default=None,
                   help="HiGHS time limit per MILP solve, seconds (default 30; stl-milp: [stl_milp] time_limit_s, "
                        "else 60)")
    p.add_argument("--planner", choices=("two-stage", "stl-milp"), default="two-stage",
                   help="two-stage (default): LTL reference path, then the tracking MILP; stl-milp: the whole task "
                        "as one STL MILP (needed for a [world] scenario or an STL spec)")
    p.add_argument("--horizon", type=_number(int, 1), default=None,
                   help="stl-milp: steps (default [stl_milp] horizon, else the STL spec's own horizon, else 40)")
    p.set_defaults(func=_cmd_plan)


# ---------------------------------------------------------------------------------- smv
def _cmd_smv(args) -> int:
    from ..planning.nusmv import to_smv  # builds a transition system (scipy)

    scenario = _load(args.scenario)
    _check_out(args.out, scenario)
    spec = args.spec if args.spec is not None else scenario.spec
    _write(to_smv(scenario, spec, chunk=True if args.chunk else None, margin=args.margin), args.out)
    return EXIT_OK


def _add_smv(sub) -> None:
    p = sub.add_parser("smv", help="print the NuSMV model of a scenario (the authors' format)")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--spec", default=None, help="LTL spec instead of the scenario's")
    p.add_argument("--chunk", action="store_true",
                   help="model only the bounding box of the start and the spec's regions")
    p.add_argument("--margin", type=_number(int, 0), default=1, help="cells around the chunk (default 1)")
    p.add_argument("--out", default=None, help="output file (default: stdout)")
    p.set_defaults(func=_cmd_smv)


# ---------------------------------------------------------------------------------- hoa
def _cmd_hoa(args) -> int:
    f = parse_ltl(args.formula)
    _write(translate(f).to_hoa().rstrip("\n") + "\n", args.out)
    return EXIT_OK


def _add_hoa(sub) -> None:
    p = sub.add_parser("hoa", help="print the Büchi automaton of an LTL formula (HOA v1)")
    p.add_argument("formula", help='LTL formula, e.g. "F g1 & F g2"')
    p.add_argument("--out", default=None, help="output file (default: stdout)")
    p.set_defaults(func=_cmd_hoa)


def _cmd_reproduce(args) -> int:
    bench.require_extra("baselines", "tlnav reproduce (RRT*, a baseline of Table 1 and Figures 2-3)")  # before the imports
    from . import reproduce  # matplotlib, pandas, cvxpy

    if sys.stderr.isatty():
        from tqdm import tqdm

        with tqdm(total=reproduce.NUM_STEPS, desc="reproduce", unit="step", file=sys.stderr) as bar:
            def progress(text: str) -> None:
                bar.set_postfix_str(text)
                bar.update(1)

            res = reproduce.run_all(args.out, progress=progress)
    else:  # a CI log: one plain line per step, no carriage returns
        t_start, done = time.perf_counter(), [0]

        def progress(text: str) -> None:
            done[0] += 1
            print(f"reproduce: {done[0]}/{reproduce.NUM_STEPS} {text} ({time.perf_counter() - t_start:.0f} s)",
                  file=sys.stderr, flush=True)

        res = reproduce.run_all(args.out, progress=progress)
    print(reproduce.to_markdown(reproduce.table1_display(res.table)), end="")
    print(f"\nwrote {len(res.files)} files to {Path(args.out) if args.out else res.files[0].parent} "
          f"in {res.timings['total_s']:.1f} s (notes: table1_notes.md)")
    return EXIT_OK


def _add_reproduce(sub) -> None:
    p = sub.add_parser("reproduce", help="regenerate the paper's Figures 1-5 and Table 1")
    p.add_argument("--out", default=None, help="output folder (default: TLNAV_FIGURES if set, else figures/ of the checkout, else ./figures)")
    p.set_defaults(func=_cmd_reproduce)


# ---------------------------------------------------------------------------------- bench / sweep
def _progress(what: str):
    """A ``progress(done, total, row)`` callback: a tqdm bar on a terminal, else a line every 10 s."""
    state: dict[str, Any] = {"bar": None, "t": 0.0, "failed": 0}
    t_start = time.perf_counter()

    def progress(done: int, total: int, row) -> None:
        if row is not None and not row["success"]:
            state["failed"] += 1
        if sys.stderr.isatty():
            from tqdm import tqdm  # only on a terminal

            if state["bar"] is None:
                state["bar"] = tqdm(total=total, desc=what, unit="row", file=sys.stderr)
            if row is not None:
                state["bar"].update(1)
                state["bar"].set_postfix_str(f"{state['failed']} failed")
            if done == total and state["bar"] is not None:
                state["bar"].close()
            return
        now = time.perf_counter()
        if row is None or done == total or now - state["t"] >= 10.0:
            state["t"] = now
            print(f"{what}: {done}/{total} rows ({state['failed']} failed), {now - t_start:.0f} s",
                  file=sys.stderr, flush=True)

    return progress


def _finish_run(args, report, kind: str) -> int:
    out = Path(args.out)
    rows = bench.read_results(report.results)
    by = ("map", "planner", "setting")  # a sweep's map is one, but the summary names it
    summary = bench.write_summary(report.results, by=by)
    files = [] if args.no_plots else (bench.plot_bench(rows, out) if kind == "bench" else bench.plot_sweep(rows, out))
    print(f"tlnav {kind}: {report.submitted} rows run ({report.failed} failed), {report.skipped} already done, "
          f"{report.wall_s:.1f} s on {report.workers} worker(s)")
    print(f"wrote {report.results}, {summary}" + (f" and {len(files)} plots in {out}" if files else ""))
    print(bench.summarize(rows, by).to_string(index=False, max_colwidth=60))
    return EXIT_OK


def _run_options(p, out: str) -> None:
    p.add_argument("--out", default=out, help=f"output folder: results.csv, summary.csv, tasks/, plots (default {out})")
    p.add_argument("--scheduler", type=_scheduler_address, default=None,
                   help="address of a running Dask scheduler, [tcp://]HOST:PORT (default: start a LocalCluster)")
    p.add_argument("--workers", type=_number(int, 1), default=None, help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--max-rows", dest="max_rows", type=_number(int, 1), default=bench.MAX_ROWS,
                   help=f"refuse a run of more rows than this, before any work (default {bench.MAX_ROWS:,})")
    p.add_argument("--time-limit", dest="time_limit", type=_number(float, 0.0, low_open=True), default=None,
                   help="per-task limit, seconds (HiGHS limit per solve; a longer row is recorded 'timeout')")
    p.add_argument("--milp-time-limit", dest="milp_time_limit", type=_number(float, 0.0, low_open=True), default=None,
                   help="HiGHS limit per MILP solve, seconds (default --time-limit); a solve reaching it "
                        "returns HiGHS's incumbent, with its gap in the row's mip_gap")
    p.add_argument("--no-plots", dest="no_plots", action="store_true", help="write no figures")
    p.add_argument("--retry-failed", dest="retry_failed", action="store_true",
                   help="run the failed rows of an earlier run again (default: every row found is done)")


def _cmd_bench(args) -> int:
    if not args.map and not args.scen:
        raise bench.BenchError("give --map PATH.map (one or more) or --scen FILE.scen")
    for f in list(args.map or []) + ([args.scen] if args.scen else []):
        if not Path(f).is_file():
            raise bench.BenchError(f"file {f} does not exist")
    planners = bench_jobs._check_planners(args.planners.split(","))
    scen_rows = 0 if not args.scen else len(bench.read_scen(args.scen))
    scen_rows = scen_rows if args.limit is None else min(scen_rows, args.limit)
    bench.check_row_count((args.tasks * len(args.map or []) + scen_rows) * len(planners), args.max_rows,
                          f"the benchmark (({args.tasks:,} tasks x {len(args.map or [])} map(s)"
                          + (f" + {scen_rows:,} .scen problems" if args.scen else "") + f") x {len(planners)} planner(s))")
    bench.require_extra("bench", "tlnav bench (the runner on Dask)")
    tasks = []
    for m in args.map or []:
        tasks += bench.generate_tasks(m, args.tasks, goals=args.goals, seed=args.seed, kind=args.kind,
                                      region_size=args.region_size, min_spacing=args.min_spacing,
                                      inflate_radius=args.inflate_radius if args.inflate_radius is not None else 1.0,
                                      rho_min=args.rho_min if args.rho_min is not None else bench.BENCH_RHO_MIN)
    if args.scen:
        tasks += bench.scen_tasks(args.scen, limit=args.limit,
                                  inflate_radius=args.inflate_radius if args.inflate_radius is not None else 0.0,
                                  rho_min=args.rho_min if args.rho_min is not None else bench.BENCH_RHO_MIN)
    jobs = bench.make_jobs(tasks, planners, args.time_limit, args.milp_time_limit)
    bench.write_task_files(tasks, args.out)
    report = bench.run_jobs(jobs, args.out, scheduler=args.scheduler, workers=args.workers,
                            progress=_progress("bench"), retry_failed=args.retry_failed)
    return _finish_run(args, report, "bench")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmark planners on many tasks of real maps (on Dask, resumable)")
    p.add_argument("--map", action="append", default=None, help="MovingAI .map file (repeat for several maps)")
    p.add_argument("--scen", default=None, help="MovingAI .scen file: its single-goal problems as tasks")
    p.add_argument("--limit", type=_number(int, 1), default=None, help="only the first N problems of --scen")
    p.add_argument("--tasks", type=_number(int, 0), default=50, help="generated tasks per map (default 50)")
    p.add_argument("--goals", type=_number(int, 1), default=3, help="goal regions per task (default 3)")
    p.add_argument("--kind", choices=bench.SPEC_KINDS, default="any",
                   help="spec: any order (default), ordered, or patrol (G F, LTL stage only)")
    p.add_argument("--seed", type=_number(int, 0), default=0, help="task generator seed (default 0)")
    p.add_argument("--region-size", dest="region_size", type=_number(float, 0.0, low_open=True), default=4.0,
                   help="goal box side, m (default 4)")
    p.add_argument("--min-spacing", dest="min_spacing", type=_number(float, 0.0), default=40.0,
                   help="least distance between goal centres and from the start, m (default 40)")
    p.add_argument("--planners", default="ltl-milp,astar-milp,rrtstar-milp,ltl",
                   help=f"comma-separated, from {', '.join(bench.PLANNERS)} (default ltl-milp,astar-milp,rrtstar-milp,ltl)")
    p.add_argument("--inflate-radius", "--inflate", dest="inflate_radius", type=_number(float, 0.0), default=None,
                   help="walls grown for the symbolic planner, m (default 1; 0 for --scen)")
    p.add_argument("--rho-min", dest="rho_min", type=_setting("rho_min"), default=None,
                   help=f"required clearance, m (default {bench.BENCH_RHO_MIN:g})")
    _run_options(p, "bench")
    p.set_defaults(func=_cmd_bench)


def _cmd_sweep(args) -> int:
    texts = {k: getattr(args, k) for k in ("rho_min", "q1", "q2", "dt") if getattr(args, k)}
    if not texts:
        raise bench.BenchError("give at least one of --rho-min, --q1, --q2, --dt to sweep")
    planners = bench_jobs._check_planners(args.planners.split(","))
    sizes = {k: bench.grid_extent(t, k)[0] for k, t in texts.items()}
    bench.check_row_count(math.prod(sizes.values()) * len(planners), args.max_rows,
                          "the sweep (" + " x ".join(f"{n:,} {k}" for k, n in sizes.items())
                          + f" values x {len(planners)} planner{'s' if len(planners) > 1 else ''})")
    bench.require_extra("bench", "tlnav sweep (the runner on Dask)")
    task = bench.task_from_scenario_file(_scenario_file(args.scenario))
    grid = {k: bench.parse_grid(t, k, max_values=None) for k, t in texts.items()}
    jobs = bench.sweep_jobs(task, grid, planners, args.time_limit, args.milp_time_limit, max_rows=args.max_rows)
    bench.write_task_files([task], args.out)
    report = bench.run_jobs(jobs, args.out, scheduler=args.scheduler, workers=args.workers,
                            progress=_progress("sweep"), retry_failed=args.retry_failed)
    return _finish_run(args, report, "sweep")


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="run the pipeline over a grid of settings (on Dask, resumable)")
    p.add_argument("scenario", help="scenario TOML file with a [map] (a MovingAI map, an image or a text grid), "
                                    "or a shipped scenario's name (simple, complex, ...)")
    for name, what in (("rho_min", "m"), ("q1", "weight of sum |u|_1"), ("q2", "weight of sum |y - ref|_1"),
                       ("dt", "s")):
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=_grid(name), default=None,
                       help=f"values of {name} ({what}): START:STOP:STEP or v1,v2,...")
    p.add_argument("--planners", default="ltl-milp", help="comma-separated planners (default ltl-milp)")
    _run_options(p, "sweep")
    p.set_defaults(func=_cmd_sweep)


#: Functions registering one subcommand each (``tlnav reproduce`` is added the same way).
SUBCOMMANDS = [_add_plan, _add_smv, _add_hoa, _add_reproduce, _add_bench, _add_sweep]


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = _Parser(
        prog="tlnav", description="Temporal-logic guided safe navigation (LTL planning + STL-safe MILP tracking)."
    )
    parser.add_argument("--version", action="version", version=f"tlnav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def _message(err: BaseException) -> str:
    """The error message for stderr: one line, or for a spec error with a place its first line
    followed by the spec's line and a caret under the place, each on its own line."""
    lines = [part for part in (str(err) or type(err).__name__).splitlines() if part.strip()]
    if isinstance(err, SpecError) and len(lines) > 1 and lines[-1].strip() == "^":
        return "\n".join(lines)
    return _one_line(err)


def _one_line(err: BaseException) -> str:
    """The error message on one line (a spec error's caret picture becomes ``in "text"``)."""
    lines = [part for part in (str(err) or type(err).__name__).splitlines() if part.strip()]
    text = getattr(err, "text", None)
    if len(lines) > 1 and text:
        return f"{lines[0].strip()} in \"{text}\""
    return " ".join(part.strip() for part in lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``tlnav`` console script; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (default: ``sys.argv[1:]``).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SpecViolationError as e:
        print(f"tlnav {args.command}: SPEC VIOLATED: {_message(e)}", file=sys.stderr)
        return EXIT_SPEC_VIOLATED
    except NoSolutionError as e:
        print(f"tlnav {args.command}: no plan: {_message(e)}", file=sys.stderr)
        return EXIT_NO_PLAN
    except (TlnavError, OSError) as e:
        print(f"tlnav {args.command}: error: {_message(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
