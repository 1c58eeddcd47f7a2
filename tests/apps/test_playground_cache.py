"""The playground's caches between re-plans (issue 10): what is kept, and that it is dropped in time.

Oracle: :func:`tlnav_lib.pipeline.run` on the controller's current scenario, called directly (it
builds its own transition system and plans the reference from scratch; no cache of the
controller is involved). After every edit the controller's re-plan must give what that fresh
computation gives.
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.apps.playground import PlaygroundController
from tlnav_lib.errors import ScenarioError
from tlnav_lib.pipeline import run


def fresh(c: PlaygroundController, stage: str):
    """The oracle: the whole pipeline from scratch on the controller's current scenario."""
    return run(c.scenario(), stage="full" if stage == "milp" else stage)


def same_plan(got, want) -> None:
    """The controller's result and the oracle's are the same plan."""
    assert [tuple(map(int, c)) for c in got.reference.cells] == [tuple(map(int, c)) for c in want.plan.cells]
    if want.tracking is None:
        assert got.tracking is None
        return
    # the same MILP on the same data: the same trajectory (HiGHS is deterministic, 1 thread)
    assert got.tracking.J == pytest.approx(want.tracking.J, rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(got.tracking.positions, want.tracking.positions, atol=1e-6)
    assert got.rho == pytest.approx(float(want.rho.safety), abs=1e-9)


@pytest.fixture
def room():
    """A 20 x 12 room (border walls) with a low wall stub in the middle, no inflation, start left, g1 right."""
    c = PlaygroundController()
    c.new_empty_map(20, 12)
    c.set_param("inflate_radius", 0.0)
    for j in (1, 2, 3):
        c.paint((9, j))
    c.set_start(2.5, 2.5)
    c.add_region("g1", [16.0, 18.0, 2.0, 4.0])
    assert c.set_spec("F g1 & G !obstacle").ok
    return c


def test_controller_settings_reuse_the_reference_and_match_a_fresh_run(room):
    c = room
    first = c.plan(stage="milp")
    assert first.metrics["reference reused"] is False
    for name, value in (("q1", 4.0), ("q2", 2.0), ("rho_min", 0.6), ("dt", 0.5)):
        c.set_param(name, value)
        got = c.plan()
        assert got.metrics["reference reused"] is True, name
        assert got.reference is first.reference  # the very same object: no LTL search ran
        assert got.scenario.controller == c.controller
        same_plan(got, fresh(c, "milp"))
    # a different q1 really changes the trajectory (the cache did not freeze the MILP)
    c.set_param("q1", 0.1)
    low = c.plan()
    c.set_param("q1", 15.0)
    high = c.plan()
    assert low.tracking.sum_u1 > high.tracking.sum_u1 + 1e-6


@pytest.mark.parametrize("edit", ["wall", "spec", "inflation", "start", "region", "map"])
def test_every_edit_drops_the_cached_reference(room, edit):
    c = room
    before = c.plan(stage="ltl")
    c.set_param("q1", 3.0)
    assert c.plan().metrics["reference reused"] is True
    if edit == "wall":
        for j in range(1, 9):  # a wall across the straight route, open at the top
            c.paint((9, j))
    elif edit == "spec":
        c.add_region("g2", [9.0, 11.0, 8.0, 10.0])
        assert c.set_spec("F (g2 & F g1) & G !obstacle").ok
    elif edit == "inflation":
        c.set_param("inflate_radius", 1.0)
    elif edit == "start":
        c.set_start(2.5, 8.5)
    elif edit == "region":
        c.add_region("g1", [16.0, 18.0, 8.0, 10.0])
    else:
        c.load_paper_map("simple")
    got = c.plan()
    assert got.metrics["reference reused"] is False
    want = fresh(c, "ltl")
    same_plan(got, want)
    assert got.reference.cells != before.reference.cells  # the edit mattered
    # and going back to an earlier state is planned again, not served stale
    again = c.plan()
    assert again.metrics["reference reused"] is True and again.reference is got.reference


def test_rerouting_still_runs_with_the_cached_reference():
    """ρ_min too large for a short narrow passage: the pipeline blocks it and re-plans the LTL stage."""
    c = PlaygroundController()
    c.new_empty_map(24, 14)
    c.set_param("inflate_radius", 0.0)
    # a wall across the room with a 2-cell gap near the bottom (the short way) and a wide gap at
    # the top (the long way round)
    for j in range(1, 13):
        if j not in (3, 4) and j < 9:
            c.paint((12, j))
    c.set_start(3.5, 3.5)
    c.add_region("g1", [19.0, 21.0, 3.0, 5.0])
    assert c.set_spec("F g1 & G !obstacle").ok
    c.set_param("rho_min", 0.5)
    narrow_ok = c.plan(stage="milp")
    assert any(tuple(cell) == (12, 3) or tuple(cell) == (12, 4) for cell in narrow_ok.reference.cells)
    c.set_param("rho_min", 1.2)  # the 2 m gap leaves at most 1 m: too narrow now
    got = c.plan()
    want = fresh(c, "milp")
    assert any("re-planned" in w for w in want.warnings)  # the oracle re-routed ...
    assert any("re-planned" in w for w in got.warnings)   # ... and so did the cached path
    assert [tuple(x) for x in got.pipeline.plan.cells] == [tuple(x) for x in want.plan.cells]
    assert got.rho >= 1.2 - 1e-6
    np.testing.assert_allclose(got.tracking.positions, want.tracking.positions, atol=1e-6)


def test_background_job_api_matches_plan(room):
    """start_plan / run_plan / finish_plan (what the widgets run in a worker) = plan()."""
    import threading

    c = room
    c.set_stage("milp")
    job = c.start_plan()
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("o", c.run_plan(job)))
    t.start()
    c.set_param("q1", 9.0)  # the user keeps editing while it runs
    t.join()
    st = c.finish_plan(job, out["o"])
    assert st.kind == "ok" and c.plans_done == 1
    res = c.last_result
    assert res.scenario.controller.q1 != 9.0 and c.is_stale  # planned from the job's snapshot
    assert "q1" in c.stale_message()
    c.set_param("q1", job.scenario.controller.q1)
    assert not c.is_stale
    same_plan(res, fresh(c, "milp"))
    # an error ends in the status, the last good result is kept
    c.remove_region("g1")
    c.add_region("g1", [0.0, 1.0, 0.0, 1.0])  # the corner cell: a wall
    try:
        job = c.start_plan()
    except ScenarioError as exc:  # validation refuses it before any work
        assert "g1" in str(exc)
    else:
        st = c.finish_plan(job, c.run_plan(job))
        assert st.kind == "error"
    assert c.last_result is res


def test_unicycle_curve_is_exact_at_its_samples():
    """The plot's unicycle robustness curve: a subset of the simulated samples, distances exact."""
    from tlnav_lib.apps.playground import CURVE_SAMPLES

    from oracles import brute_force_wall_distance, edge_distance

    c = PlaygroundController()  # the paper's Simple map: ~10 unicycle samples per MILP step
    r = c.plan(stage="milp")
    uni = r.tracking.unicycle
    t, d = r.unicycle_curve
    assert len(t) <= CURVE_SAMPLES + 1 and len(uni.t) > len(t) > 20
    idx = np.searchsorted(uni.t, t)
    np.testing.assert_array_equal(uni.t[idx], t)
    assert idx[-1] == len(uni.t) - 1 and idx[0] == 0
    pts = np.column_stack([uni.x[idx], uni.y[idx]])
    want = np.minimum(brute_force_wall_distance(c.grid_map, pts), edge_distance(c.grid_map, pts))
    np.testing.assert_allclose(d, want, atol=1e-9)
    assert d.min() >= r.tracking.rho.unicycle_safety - 1e-12
