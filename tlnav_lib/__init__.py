"""tlnav: Temporal Logic Guided Safe Navigation (Parameshwaran & Wang, IFAC 2024), reproduced.

The package is laid out as the pipeline it runs, one subpackage per stage (a stage imports only the
stages below it, and only their public names; ``tests/test_layout.py`` enforces it)::

    world (maps, regions, scenario types) -> logic (LTL, automata, STL, timed specs)
      -> planning (transition system, product and lasso search, the reference, NuSMV, A*, RRT*)
      -> tracking (corridor, labels, the tracking MILP, the STL MILP; vehicle: dynamics, Trajectory)
      -> check (the independent spec check, metrics) -> pipeline -> io (scenario files) -> apps

``pipeline.run(scenario)`` runs both stages; ``tlnav`` (``apps/cli.py``) is the command line. Every
name below except the exceptions is imported from its module when first used, so
``import tlnav_lib`` loads none of numpy, scipy, networkx, cvxpy or matplotlib; ``__all__``,
``dir(tlnav_lib)`` and the ``TYPE_CHECKING`` block show the names to IDEs, mypy and notebook
tab-completion.

Examples
--------
>>> import tlnav_lib
>>> tlnav_lib.parse_ltl("F g1 & G !obstacle").atoms() == {"g1", "obstacle"}
True
>>> "plan_reference" in dir(tlnav_lib)
True
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

from .errors import (
    ConfigError,
    InfeasibleError,
    MapError,
    NoPlanError,
    NoSolutionError,
    NuSMVError,
    ScenarioError,
    SolveCancelledError,
    SolverError,
    SpecError,
    SpecSyntaxError,
    SpecViolationError,
    TimeLimitError,
    TimingError,
    TlnavError,
    UnknownPropositionError,
)

if TYPE_CHECKING:  # what _LAZY imports on first use, spelled out for type checkers and IDEs
    from .apps.evaluate import evaluate_planners, table1
    from .apps.playground import PlaygroundController, SpecFeedback
    from .apps.plotting import plot_map
    from .apps.reproduce import run_all
    from .check.spec_check import SpecVerdict, check_spec, label_word, verify_trajectory
    from .io.paths import data_path, figures_path
    from .io.scenario_toml import load_scenario, paper_scenario, scenario_from_dict, scenario_to_toml
    from .logic.automata import Automaton, Edge, equivalent, is_satisfiable, translate, vacuous_propositions
    from .logic.ltl import Formula, atom, is_syntactically_cosafe, parse_ltl, to_nnf
    from .logic.stl import (
        Robustness,
        SafetyRobustness,
        goal_robustness,
        parse_stl,
        phi_robustness,
        robustness,
        robustness_signal,
        safety_robustness,
    )
    from .logic.words import LabelWord, holds
    from .pipeline import PipelineResult, run
    from .planning.baselines import RRTStarSettings, plan_astar, rrt_star
    from .planning.nusmv import parse_trace, run_nusmv, to_smv
    from .planning.product import plan_reference
    from .planning.reference import Goal, ReferencePlan
    from .planning.transition_system import TransitionSystem, build_transition_system
    from .tracking.labels import LabelBounds, label_bounds
    from .tracking.milp import MilpSettings, TrackingResult, track
    from .vehicle.dynamics import (
        UnicycleTrajectory,
        accelerations_from_unicycle,
        continuous_double_integrator,
        feedback_linearize,
        linear_rollout,
        simulate_unicycle,
        zoh_double_integrator,
    )
    from .world.maps import (
        Box,
        GridMap,
        load_image_map,
        load_movingai_map,
        load_text_map,
        parse_text_map,
        save_text_map,
    )
    from .world.scenario import ControllerSettings, Region, Scenario

#: module -> the names it provides, imported on first use (keeps ``import tlnav_lib`` fast).
_MODULES = {
    "world.maps": ("Box", "GridMap", "load_image_map", "load_movingai_map", "load_text_map", "parse_text_map",
             "save_text_map"),
    "world.scenario": ("ControllerSettings", "Region", "Scenario"),
    "io.scenario_toml": ("load_scenario", "paper_scenario", "scenario_from_dict", "scenario_to_toml"),
    "io.paths": ("data_path", "figures_path"),
    "planning.transition_system": ("TransitionSystem", "build_transition_system"),
    "logic.ltl": ("Formula", "atom", "is_syntactically_cosafe", "parse_ltl", "to_nnf"),
    "logic.automata": ("Automaton", "Edge", "equivalent", "is_satisfiable", "translate", "vacuous_propositions"),
    "planning.product": ("plan_reference",),
    "planning.reference": ("ReferencePlan", "Goal"),
    "planning.nusmv": ("to_smv", "parse_trace", "run_nusmv"),
    "vehicle.dynamics": ("zoh_double_integrator", "continuous_double_integrator", "feedback_linearize",
                 "accelerations_from_unicycle", "linear_rollout", "simulate_unicycle", "UnicycleTrajectory"),
    "logic.stl": ("parse_stl", "robustness", "robustness_signal", "safety_robustness", "SafetyRobustness",
            "goal_robustness", "phi_robustness", "Robustness"),
    "tracking.milp": ("track", "MilpSettings", "TrackingResult"),
    "pipeline": ("run", "PipelineResult"),
    "check.spec_check": ("check_spec", "verify_trajectory", "label_word", "SpecVerdict"),
    "logic.words": ("holds", "LabelWord"),
    "tracking.labels": ("label_bounds", "LabelBounds"),
    "apps.reproduce": ("run_all",),
    "apps.plotting": ("plot_map",),
    "planning.baselines": ("plan_astar", "rrt_star", "RRTStarSettings"),
    "apps.evaluate": ("evaluate_planners", "table1"),
    "apps.playground": ("PlaygroundController", "SpecFeedback"),
}
#: name -> module, for names imported on first use.
_LAZY = {name: module for module, names in _MODULES.items() for name in names}

#: The version, in this one place (pyproject.toml, the docs and ``tlnav --version`` read it).
__version__ = "0.2.0.dev0"

#: Spelled out (not built from _LAZY) so that static tools read it; a test keeps the two equal.
__all__ = [
    "ConfigError", "InfeasibleError", "MapError", "NoPlanError", "NoSolutionError", "NuSMVError",
    "ScenarioError", "SolveCancelledError", "SolverError", "SpecError", "SpecSyntaxError", "SpecViolationError", "TimeLimitError",
    "TimingError",    "TlnavError", "UnknownPropositionError", "Box", "GridMap", "load_image_map", "load_movingai_map",
    "load_text_map", "parse_text_map", "save_text_map", "ControllerSettings", "Region", "Scenario",
    "data_path", "figures_path", "load_scenario", "paper_scenario", "scenario_from_dict",
    "scenario_to_toml", "TransitionSystem", "build_transition_system", "Formula", "atom",
    "is_syntactically_cosafe", "parse_ltl", "to_nnf", "Automaton", "Edge", "equivalent", "is_satisfiable",
    "translate", "vacuous_propositions", "plan_reference", "ReferencePlan", "to_smv", "parse_trace",
    "run_nusmv", "zoh_double_integrator", "continuous_double_integrator", "feedback_linearize",
    "accelerations_from_unicycle", "linear_rollout", "simulate_unicycle", "UnicycleTrajectory", "parse_stl",
    "robustness", "robustness_signal", "safety_robustness", "SafetyRobustness", "goal_robustness",
    "phi_robustness", "Robustness", "track", "MilpSettings", "TrackingResult", "run", "PipelineResult", "check_spec",
    "verify_trajectory", "label_word", "holds", "SpecVerdict", "LabelWord", "label_bounds", "LabelBounds", "Goal",
    "run_all", "plot_map", "plan_astar", "rrt_star", "RRTStarSettings", "evaluate_planners", "table1",
    "PlaygroundController", "SpecFeedback",
]


#: The stage subpackages and top-level modules (``tlnav_lib.world`` etc. work without importing them first).
_SUBMODULES = frozenset({"world", "logic", "planning", "vehicle", "tracking", "check", "io", "apps", "errors", "pipeline"})


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return import_module(f".{name}", __name__)
    raise AttributeError(f"module 'tlnav_lib' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
