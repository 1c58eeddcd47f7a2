"""tlnav: Temporal Logic Guided Safe Navigation (Parameshwaran & Wang, IFAC 2024), reproduced.

The pipeline, one module per stage::

    maps -> transition_system -> ltl/automata -> product -> milp (dynamics, stl) -> metrics/plotting
"""

from .errors import (
    InfeasibleError,
    MapError,
    NoPlanError,
    NuSMVError,
    ScenarioError,
    SolverError,
    SpecError,
    SpecSyntaxError,
    TlnavError,
    UnknownPropositionError,
)
from .maps import Box, GridMap, load_image_map, load_movingai_map, load_text_map, parse_text_map, save_text_map
from .scenario import (
    ControllerSettings,
    Region,
    Scenario,
    data_path,
    figures_path,
    load_scenario,
    paper_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from .transition_system import TransitionSystem, build_transition_system

__version__ = "0.1.0"
