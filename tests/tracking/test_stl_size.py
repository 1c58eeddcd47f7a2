"""The monolithic STL MILP keeps its time limit and refuses what cannot fit (issue 28)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tlnav_lib.errors import ConfigError
from tlnav_lib.tracking.stl_milp import StlMilpSettings, synthesize, wall_rectangles
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings


@pytest.fixture(scope="module")
def pillars():
    """A 60 x 60 m hall with 361 one-cell pillars: hundreds of wall rectangles, as on a street map."""
    occ = np.zeros((60, 60), bool)
    occ[2::3, 2::3] = True
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return GridMap(occ, 1.0)


def _solve(gm, H, time_limit_s):
    return synthesize(f"F[0,{H}] a", regions={"a": Box(50.0, 52.0, 50.0, 52.0)}, start=(1.5, 1.5),
                      controller=ControllerSettings(rho_min=0.2), grid_map=gm,
                      settings=StlMilpSettings(horizon=H, time_limit_s=time_limit_s))


def test_the_time_limit_counts_the_build_and_the_size_is_refused_before_it(pillars):
    # berlin_3goals --planner stl-milp --horizon 400 --time-limit 20 ran 156 s at 7.2 GB: the rows were
    # built without looking at the clock, and their number was never estimated.
    assert len(wall_rectangles(pillars)) > 300
    t0 = time.perf_counter()
    r = _solve(pillars, 30, 0.3)
    took = time.perf_counter() - t0
    assert took < 0.3 + 1.5, took
    assert r.status == "no_solution" and not r.solved
    assert any("time limit of 0.3 s passed while building" in w for w in r.warnings)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"horizon of 3000 steps .* wall rows and need about .* GB of memory, "
                                          r"over the limit"):
        _solve(pillars, 3000, 600.0)
    with pytest.raises(ConfigError, match="horizon of 10,000,000 steps"):
        _solve(pillars, 10**7, 600.0)
    assert time.perf_counter() - t0 < 5.0
