"""Typed results (issue 13): one Robustness computed once, typed sizes and timings, named goals.

The numbers are checked against independent oracles (the brute-force wall distance of
``oracles.py``, a brute-force sequenced reach over all visiting times, ``Box.contains`` scans of
the path), not against what the code printed before.
"""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from tlnav_lib import build_transition_system, paper_scenario, plan_reference
from tlnav_lib.logic.stl import Robustness
from tlnav_lib.pipeline import RHO_DEFINITIONS, run
from tlnav_lib.planning.reference import milp_goals, spec_regions
from tlnav_lib.tracking.labels import Goal
from tlnav_lib.tracking.milp import TrackingSizes, TrackingTimings

from oracles import brute_force_wall_distance, edge_distance


def _walls(grid_map, points) -> np.ndarray:
    """Brute-force distance (m) to the nearest wall square or the map's edge (a wall too)."""
    return np.minimum(brute_force_wall_distance(grid_map, points), edge_distance(grid_map, points))


@pytest.fixture(scope="module")
def simple():
    return paper_scenario("simple")


@pytest.fixture(scope="module")
def full(simple):
    return run(simple)


def _depth(box, p) -> float:
    """Signed depth (m) of point p in the box: distance to the nearest edge inside, minus the distance outside."""
    x, y = float(p[0]), float(p[1])
    inside = min(x - box.x_min, box.x_max - x, y - box.y_min, box.y_max - y)
    if inside >= 0:
        return inside
    return -math.hypot(max(box.x_min - x, 0.0, x - box.x_max), max(box.y_min - y, 0.0, y - box.y_max))


def _sequenced_reach(points, boxes) -> float:
    """max over visiting times t1 <= t2 <= ... of min_i depth_i(t_i): rho of F(g1 & F(g2 & ...)), by brute force."""
    depth = [[_depth(b, p) for p in points] for b in boxes]
    best = -math.inf
    for ts in itertools.combinations_with_replacement(range(len(points)), len(boxes)):
        best = max(best, min(depth[i][t] for i, t in enumerate(ts)))
    return best


def test_the_robustness_is_measured_once_and_matches_brute_force(simple, full):
    tr = full.tracking
    assert isinstance(full.rho, Robustness) and full.rho is tr.rho  # the pipeline does not measure again
    d = _walls(simple.grid_map, tr.positions)
    np.testing.assert_allclose(full.rho.distances, d, atol=1e-9)
    assert full.rho.safety == pytest.approx(d.min(), abs=1e-9)
    assert full.rho.margin == pytest.approx(d.min() - simple.controller.rho_min, abs=1e-9)
    assert full.rho.rho_min == simple.controller.rho_min
    boxes = [g.box for g in full.goals]
    assert boxes and full.rho.goal == pytest.approx(_sequenced_reach(tr.positions, boxes), abs=1e-9)
    # the unicycle's number is the exact minimum over its own fine samples
    uni = tr.unicycle
    du = _walls(simple.grid_map, np.stack([uni.x, uni.y], axis=1))
    assert full.rho.unicycle_safety == pytest.approx(du.min(), abs=1e-9)
    assert full.rho.unicycle_margin == pytest.approx(du.min() - simple.controller.rho_min, abs=1e-9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        full.rho.safety = 0.0


def test_the_ltl_stage_measures_the_reference_path(simple):
    res = run(simple, stage="ltl")
    d = _walls(simple.grid_map, res.reference)
    np.testing.assert_allclose(res.rho.distances, d, atol=1e-9)
    boxes = [g.box for g in res.goals]
    assert res.rho.goal == pytest.approx(_sequenced_reach(res.reference, boxes), abs=1e-9)
    assert math.isnan(res.rho.unicycle_safety)  # nothing simulated
    assert res.to_json()["rho"] == {"safety": res.rho.safety, "margin": res.rho.margin, "goal": res.rho.goal}


def test_the_json_reads_the_typed_values(full):
    out = full.to_json()
    assert out["rho"] == full.rho.to_json() and set(out["rho"]) == set(RHO_DEFINITIONS)
    size = full.tracking.sizes
    assert isinstance(size, TrackingSizes)
    assert (out["milp"]["variables"], out["milp"]["binaries"], out["milp"]["constraints"]) == \
        (size.variables, size.binaries, size.constraints)
    assert size.horizon == len(full.tracking.t) - 1 == len(full.reference) - 1 and size.windows == 1
    assert 0 < size.binaries < size.variables and size.pairs >= 1 and size.boxes >= 1
    assert list(out["timings"]) == ["ltl_s", "milp_s", "check_s", "total_s"]


def test_the_tracking_timings_are_parts_of_its_wall_clock(full):
    t = full.tracking.timings
    assert isinstance(t, TrackingTimings)
    parts = [t.boxes_s, t.compile_s, t.lp_relaxation_s, t.solve_s, t.simulate_s, t.lp_bound_s]
    assert min(parts) >= 0.0 and t.solve_s > 0.0
    assert sum(parts) <= t.milp_s + 1e-6 <= full.timings["milp_s"] + 1e-6


def test_goals_are_the_visits_where_the_reference_enters_each_region():
    sc = paper_scenario("complex")
    plan = plan_reference(build_transition_system(sc), sc.spec)
    ref, goals, _ = milp_goals(sc, plan)
    regions = spec_regions(sc, plan.spec)
    # brute force: every k where the path is in a region's closed box and was not at k - 1
    want = []
    for k, p in enumerate(ref):
        for name, box in regions.items():
            if box.contains(p)[0] and not (k and box.contains(ref[k - 1])[0]):
                want.append((k, name))
    assert [(g.step, g.name) for g in goals] == sorted(want)
    assert len({g.name for g in goals}) == 3
    for g in goals:
        assert isinstance(g, Goal) and g.box == sc.regions[g.name].box
        name, box, step = g  # still a (name, Box, step) triple for the MILP
        assert (name, box, step) == (g.name, g.box, g.step)


def test_the_tracked_goals_index_the_tracked_reference(simple, full):
    assert full.goals and all(isinstance(g, Goal) for g in full.goals)
    for g in full.goals:
        assert g.box.contains(full.reference[g.step])[0]
        assert g.step == 0 or not g.box.contains(full.reference[g.step - 1])[0]
