"""The planning stage's library entry points refuse bad arguments with the library's own errors.

``parse_trace(None)`` and ``plan_reference(ts, None)`` used to raise AttributeError from deep
inside, and ``parse_trace`` returned cells outside the map for state numbers beyond it.
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib import GridMap, build_transition_system, scenario_from_dict
from tlnav_lib.errors import ConfigError, NuSMVError
from tlnav_lib.planning.nusmv import parse_trace
from tlnav_lib.planning.product import plan_reference


def trace(*numbers):
    return "-- specification !(F g1) is false\nTrace Type: Counterexample\n" + "".join(
        f"  -> State: 1.{k + 1} <-\n    x.state = {n}\n" for k, n in enumerate(numbers))


def test_parse_trace_and_plan_reference_refuse_bad_arguments_naming_them():
    assert parse_trace(trace(1, 2, 12), 3, ny=4).cells == ((0, 0), (1, 0), (2, 3))
    for bad in (None, b"x.state = 1", 3):
        with pytest.raises(ConfigError, match="text"):
            parse_trace(bad, 3)
    for numbering in (None, 0, -2, 2.5, True):
        with pytest.raises(ConfigError, match="numbering"):
            parse_trace(trace(1), numbering)
    with pytest.raises(NuSMVError, match=r"x\.state = 0, which is not a cell of the map"):
        parse_trace(trace(1, 0), 3)
    with pytest.raises(NuSMVError, match=r"x\.state = 13, which is not a cell of the map \(a map of 3 x 4 cells"):
        parse_trace(trace(1, 13), 3, ny=4)
    doc = {"map": {"inflate": 0.0}, "start": {"position": [0.5, 0.5]},
           "regions": {"g1": [3.0, 4.0, 2.0, 3.0]}, "spec": {"ltl": "F g1"}}
    ts = build_transition_system(scenario_from_dict(doc, grid_map=GridMap(np.zeros((5, 4), bool), 1.0)))
    assert plan_reference(ts, "F g1").cells[-1] == (3, 2)
    for spec in (None, 3, ["F g1"]):
        with pytest.raises(ConfigError, match="plan_reference's argument spec"):
            plan_reference(ts, spec)
    with pytest.raises(ConfigError, match="plan_reference's argument ts"):
        plan_reference(None, "F g1")
