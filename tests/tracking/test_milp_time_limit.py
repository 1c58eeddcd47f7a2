"""A tracking MILP stopped by its time limit on a cluttered real map (random-64-64-20, issue 12).

There HiGHS stops with an incumbent far from its bound. What it returns must never be worse than
the LP with every segment in the fewest-change box sequence's box (``switch_steps = 0``: the same
boxes, no binaries, solved here separately), and must stay safe: checked by brute force over every
wall cell on densely resampled ZOH arcs (tests/oracles.py), not with the MILP's numbers.
"""

from __future__ import annotations

import pytest

from tlnav_lib import pipeline
from tlnav_lib.apps import bench
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import scenario_from_dict
from tlnav_lib.tracking.milp import MilpSettings

from oracles import brute_force_wall_distance, dense_zoh, edge_distance

pytestmark = pytest.mark.slow  # MILPs on a cluttered 64 x 64 map

RHO_MIN = 0.25


@pytest.fixture(scope="module")
def cluttered():
    task = bench.generate_tasks(data_path("maps", "movingai", "random-64-64-20.map"), 1, goals=3, seed=0,
                                inflate_radius=0.5, rho_min=RHO_MIN, region_size=2, min_spacing=20)[0]
    return scenario_from_dict(bench.task_scenario_doc(task), source=task.task_id)


def _clearance(grid_map, tr, dt) -> float:
    pts, _ = dense_zoh(tr, dt)
    return float(min(brute_force_wall_distance(grid_map, pts).min(), edge_distance(grid_map, pts).min()))


@pytest.mark.parametrize("limit_s", [0.05, 3.0])
def test_a_time_limited_solve_is_never_worse_than_the_box_sequence_lp(cluttered, limit_s):
    """0.05 s: HiGHS has at most its start (often none); 3 s: an incumbent far from the optimum."""
    lp = pipeline.run(cluttered, stage="full", milp_settings=MilpSettings(switch_steps=0))
    assert lp.tracking.sizes.binaries == 0  # the oracle really is an LP
    res = pipeline.run(cluttered, stage="full", milp_settings=MilpSettings(time_limit_s=limit_s, max_rounds=1))
    assert res.tracking.sizes.binaries > 100  # a hard MILP: a choice of box at most steps
    assert res.tracking.J <= lp.tracking.J * (1 + 1e-6) + 1e-6
    assert any("time limit" in w for w in res.warnings)
    assert _clearance(cluttered.grid_map, res.tracking, float(cluttered.controller.dt)) >= RHO_MIN - 1e-6
    assert res.spec_satisfied is True
    replaced = [w for w in res.warnings if "fewest-change box sequence" in w]
    if replaced:  # the kept solution is that LP's: the same J as solving it alone
        assert res.tracking.J == pytest.approx(lp.tracking.J, rel=1e-5)


def test_a_time_limit_is_the_status_and_leaves_no_raw_warning(cluttered):
    """The status of a solve stopped by HiGHS's time limit says so, with the gap, even where the kept
    solution is the box sequence's LP (solved to optimality); cvxpy's "Solution may be inaccurate"
    never reaches the caller: the result's warnings say what happened."""
    import math
    import re
    import warnings

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        res = pipeline.run(cluttered, stage="full", milp_settings=MilpSettings(time_limit_s=0.5, max_rounds=1))
    assert not [w for w in seen if "inaccurate" in str(w.message)]
    bound = res.tracking.mip_bound
    if bound is None or not math.isfinite(bound):  # a loaded machine: HiGHS stopped before its first bound
        assert res.tracking.status == "time limit (gap unknown)"
    else:
        m = re.fullmatch(r"time limit \(gap (\d+\.\d) %\)", res.tracking.status)
        assert m, res.tracking.status
        assert float(m.group(1)) == pytest.approx(100 * (res.tracking.J - bound) / res.tracking.J, abs=0.06)
    assert any("time limit" in w for w in res.warnings)
