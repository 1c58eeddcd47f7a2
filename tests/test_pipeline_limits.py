"""The MILP's horizon and memory are estimated before anything is built (issue 28, R16)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tlnav_lib import pipeline
from tlnav_lib.errors import ConfigError
from tlnav_lib.io.scenario_toml import scenario_from_dict
from tlnav_lib.planning.reference import (
    MAX_PLAN_MEMORY_BYTES,
    Goal,
    check_milp_estimate,
    hold_steps,
    milp_estimate,
    milp_reference,
    steps_per_move,
)
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings


def _scenario(**controller):
    doc = {"map": {"inflate": 0.0}, "start": {"position": [0.5, 0.5]}, "regions": {"a": [3.0, 4.0, 2.0, 3.0]},
           "spec": {"ltl": "F a"}, "controller": {"rho_min": 0.0, **controller}}
    return scenario_from_dict(doc, grid_map=GridMap(np.zeros((5, 4), bool), 1.0))


@pytest.mark.parametrize("controller", [{"dt": 1e-9}, {"u_max": 1e-12}, {"v_max": 1e-12}, {"dt": 1e-9, "u_max": 1e-3}])
def test_settings_whose_milp_cannot_fit_are_refused_up_front(controller):
    # dt = 1e-9 took 15 GB and then a traceback; u_max or v_max = 1e-12 hung: refused at once, with the
    # horizon and the memory they would need.
    s = _scenario(**controller)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"horizon of [0-9,.e+]+ steps and about .* GB of memory, over the limit") as info:
        pipeline.run(s)
    assert time.perf_counter() - t0 < 1.0
    assert "\n" not in str(info.value)
    e = milp_estimate(s.controller, 1.0)
    assert not e.fits and e.memory_bytes > MAX_PLAN_MEMORY_BYTES


@pytest.mark.parametrize("dt, v_max, u_max, cell", [(1.0, 2.0, 1.0, 1.0), (0.5, 2.0, 1.0, 1.0), (0.1, 0.7, 0.3, 2.0),
                                                    (0.3, 5.0, 2.0, 0.5)])
@pytest.mark.parametrize("goals, loop", [(0, False), (2, False), (1, True)])
def test_the_estimate_is_the_horizon_the_reference_gets(dt, v_max, u_max, cell, goals, loop):
    # Oracle: the re-timed reference itself (milp_reference), on a straight path of 7 moves.
    c = ControllerSettings(dt=dt, v_max=v_max, u_max=u_max)
    ref = np.array([[cell * (k + 0.5), cell * 0.5] for k in range(8)])
    gl = tuple(Goal(f"g{n}", Box(0.0, 1.0, 0.0, 1.0), 2 + 2 * n) for n in range(goals))
    n, hold = steps_per_move(ref, c), hold_steps(c)
    r = milp_reference(ref, gl, 3 if loop else None, np.zeros((len(ref), 0), bool), n, hold)
    e = check_milp_estimate(c, cell, moves=7, goals=goals, loop=loop)
    assert (e.steps_per_move, e.hold_steps) == (n, hold)
    assert e.horizon == len(r.waypoints)
