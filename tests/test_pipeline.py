"""pipeline.run: the LTL stage and the MILP stage as one call, and its JSON output."""

import json
import math

import numpy as np
import pytest

from tlnav_lib import build_transition_system, paper_scenario
from tlnav_lib.errors import TlnavError
from tlnav_lib.pipeline import RHO_DEFINITIONS, run

from oracles import brute_force_wall_distance


@pytest.fixture(scope="module")
def simple():
    return paper_scenario("simple")


@pytest.fixture(scope="module")
def full(simple):
    return run(simple)


def test_ltl_stage_only(simple):
    res = run(simple, stage="ltl")
    assert res.tracking is None
    cells = np.array(res.plan.cells)
    assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)  # 4-connected moves
    assert simple.regions["g1"].box.contains(res.plan.path[-1])[0]
    d = brute_force_wall_distance(simple.grid_map, res.plan.path)
    assert math.isclose(res.rho.safety, d.min(), abs_tol=1e-9)
    assert math.isclose(res.rho.margin, d.min() - simple.controller.rho_min, abs_tol=1e-9)
    out = res.to_json()
    assert out["trajectory"] is None and out["J"] is None and out["milp"] is None


def test_full_pipeline_is_safe_and_reaches_goal(simple, full):
    pos = full.tracking.positions
    d = brute_force_wall_distance(simple.grid_map, pos)
    assert d.min() >= simple.controller.rho_min - 1e-6
    assert math.isclose(full.rho.safety, d.min(), abs_tol=1e-6)
    assert simple.regions["g1"].box.contains(pos[-1])[0]
    assert np.allclose(pos[0], simple.start)
    assert full.timings["total_s"] >= full.timings["ltl_s"] + full.timings["milp_s"] - 1e-9


def test_to_json_keys_and_serialisable(full):
    out = full.to_json()
    for key in ("reference_path", "reference_cells", "loop_start", "spec", "automaton_states",
                "product_states_explored", "warnings", "trajectory", "unicycle", "rho", "rho_definitions",
                "J", "timings", "milp"):
        assert key in out, key
    assert set(out["trajectory"]) == {"t", "x", "y", "vx", "vy", "ax", "ay"}
    assert set(out["unicycle"]) == {"t", "x", "y", "theta", "v", "omega"}
    assert set(out["rho"]) == {"safety", "margin", "goal"} == set(out["rho_definitions"])
    assert set(out["timings"]) == {"ltl_s", "milp_s", "check_s", "total_s"}
    assert out["spec_satisfied"] is True and out["verdict"]["satisfied"] is True
    assert set(out["milp"]) == {"variables", "binaries", "constraints", "status", "iterations"}
    assert out["rho_definitions"] == RHO_DEFINITIONS
    text = json.dumps(out)  # plain JSON, no numpy types
    back = json.loads(text)
    assert len(back["reference_path"]) == len(back["reference_cells"])
    assert len(back["trajectory"]["ax"]) == len(back["trajectory"]["x"]) - 1


def test_cached_transition_system_gives_same_plan(simple):
    ts = build_transition_system(simple)
    a = run(simple, stage="ltl", ts=ts)
    b = run(simple, stage="ltl", ts=ts)
    fresh = run(simple, stage="ltl")
    assert a.plan.cells == b.plan.cells == fresh.plan.cells


def test_other_spec_on_same_system():
    cx = paper_scenario("complex")
    ts = build_transition_system(cx)
    res = run(cx, stage="ltl", ts=ts, spec=cx.alt_specs["ordered"])
    assert [n for n, _ in res.plan.region_visits] == ["g1", "g2", "g3"]
    assert [g[0] for g in res.goals] == ["g1", "g2", "g3"]


def test_unknown_stage_is_our_error(simple):
    with pytest.raises(TlnavError, match="unknown pipeline stage"):
        run(simple, stage="milp-only")
