"""The live preview of a slider re-plan (issue 10): the last MILP solution's boxes, re-optimised as an LP.

Oracles, none of them tlnav's own numbers: the brute-force distance to every wall cell and to the
map's edge on densely resampled ZOH arcs (tests/oracles.py), the ZOH double integrator written out
in numpy, the same MILP solved to a 1e-6 gap (the optimum, up to 1e-6), HiGHS's proven MIP bound
of the full solve, and a fresh :func:`tlnav_lib.pipeline.run` without any cache.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tlnav_lib import paper_scenario
from tlnav_lib.errors import ConfigError
from tlnav_lib.pipeline import preview, run
from tlnav_lib.tracking.milp import MilpSettings

from oracles import brute_force_wall_distance, dense_zoh, edge_distance


def with_controller(sc, **change):
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, **change))


def assert_safe_and_feasible(tr, sc):
    """Every sample, chord and ZOH arc >= rho_min from the walls and the edge; ZOH dynamics; limits."""
    c = sc.controller
    pts, _ = dense_zoh(tr, float(c.dt))
    d = np.minimum(brute_force_wall_distance(sc.grid_map, pts), edge_distance(sc.grid_map, pts))
    assert d.min() >= c.rho_min - 1e-9
    x, y, vx, vy = (np.asarray(getattr(tr, k)) for k in ("x", "y", "vx", "vy"))
    ax, ay, dt = np.asarray(tr.ax), np.asarray(tr.ay), float(c.dt)
    assert np.abs(x[1:] - (x[:-1] + vx[:-1] * dt + 0.5 * ax * dt ** 2)).max() <= 1e-6
    assert np.abs(y[1:] - (y[:-1] + vy[:-1] * dt + 0.5 * ay * dt ** 2)).max() <= 1e-6
    assert np.abs(vx[1:] - (vx[:-1] + ax * dt)).max() <= 1e-6
    assert np.abs(np.r_[ax, ay]).max() <= c.u_max + 1e-7
    assert np.abs(np.r_[vx, vy]).max() <= c.v_max + 1e-7
    assert np.allclose([x[0], y[0]], sc.start, atol=1e-7) and abs(vx[-1]) + abs(vy[-1]) <= 1e-7
    # J is what the weights say of this trajectory
    J = c.q1 * np.abs(np.r_[ax, ay]).sum() + c.q2 * np.abs(tr.positions - tr.reference).sum()
    assert J == pytest.approx(tr.J, rel=1e-9)


def boxes_used(tr):
    return [tr.boxes[i] for i in tr.box_of_segment]


@pytest.fixture(scope="module", params=["simple", "complex"])
def planned(request):
    sc = paper_scenario(request.param)
    trackers: dict = {}
    first = run(sc, trackers=trackers)
    return sc, trackers, first, {"last": first}  # last: the full run the trackers hold the solution of


@pytest.mark.slow
@pytest.mark.parametrize("change", [{"q1": 8.0}, {"q2": 0.3}, {"rho_min": 1.1}])
def test_preview_is_safe_checked_bounded_and_refined_to_a_fresh_run(planned, change):
    sc0, trackers, first, kept = planned
    sc = with_controller(sc0, **change)
    pre = preview(sc, reference=first.plan, trackers=trackers)
    assert pre is not None and pre.tracking.preview and pre.tracking.status.startswith("preview")
    tr = pre.tracking
    assert pre.verdict is not None and pre.spec_satisfied  # the independent spec check ran on it
    assert_safe_and_feasible(tr, sc)
    if "rho_min" not in change:  # same margin: the very boxes of the previous solution
        assert boxes_used(tr) == boxes_used(kept["last"].tracking)
    # the refinement: the full MILP through the same trackers equals a run without any cache
    final = kept["last"] = run(sc, reference=first.plan, trackers=trackers, reroute=True)
    fresh = run(sc, reference=first.plan)
    assert not final.tracking.preview
    assert final.tracking.J == pytest.approx(fresh.tracking.J, rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(final.tracking.positions, fresh.tracking.positions, atol=1e-6)
    # a feasible point of the same MILP: not below HiGHS's proven bound on the optimum, nor the
    # LP bound; the LP bound is a bound (<= the MILP's J); the certified gap is what it says
    J = tr.J
    assert J >= fresh.tracking.mip_bound - 1e-6 * J
    assert tr.lp_bound <= J + 1e-6 * J and tr.lp_bound <= fresh.tracking.J + 1e-6 * J
    assert tr.lp_gap == pytest.approx((J - tr.lp_bound) / J, abs=1e-12)
    assert J >= fresh.tracking.J * (1 - MilpSettings().mip_gap) - 1e-6


def test_preview_J_against_the_optimum_of_a_tight_gap_solve():
    """On Simple, the preview is never better than the MILP's optimum (solved to a 1e-6 gap)."""
    sc0 = paper_scenario("simple")
    trackers: dict = {}
    first = run(sc0, trackers=trackers)
    sc = with_controller(sc0, q1=8.0)
    pre = preview(sc, reference=first.plan, trackers=trackers)
    tight = run(sc, reference=first.plan, milp_settings=MilpSettings(mip_gap=1e-6))
    assert pre.tracking.J >= tight.tracking.J - 1e-6 * tight.tracking.J
    assert pre.tracking.lp_bound <= tight.tracking.J + 1e-6


def test_no_preview_without_a_kept_solution_or_after_another_change():
    sc = paper_scenario("simple")
    trackers: dict = {}
    first = run(sc, reference=None, stage="ltl")
    assert preview(sc, reference=first.plan, trackers=trackers) is None  # nothing solved yet
    full = run(sc, reference=first.plan, trackers=trackers)
    assert preview(with_controller(sc, dt=0.5), reference=first.plan, trackers=trackers) is None
    with pytest.raises(ConfigError, match="preview"):
        preview(sc, reference=first.plan, trackers=None)  # type: ignore[arg-type]  # no trackers
    # the Tracker skips a preview whose boxes are no longer candidates (here: a box no segment has)
    tr = next(iter(trackers.values()))
    assert tr.has_solution
    boxes, goal = tr._assignment
    tr._assignment = (np.full_like(boxes, 10**6), goal)
    assert tr.preview(sc.controller) is None
    tr._assignment = (boxes, goal)
    again = tr.preview(sc.controller)
    assert again is not None and again.J == pytest.approx(full.tracking.J, rel=1e-2)


def test_controller_preview_then_refine():
    from tlnav_lib.apps.playground import PlaygroundController

    c = PlaygroundController(paper_scenario("simple"), stage="milp")
    assert c.run_plan(c.start_plan(), preview=True) is None  # nothing planned yet
    c.plan()
    c.set_param("q2", 0.6)
    job = c.start_plan()
    pre = c.run_plan(job, preview=True)
    assert pre.error is None and pre.result.preview
    status = c.finish_plan(job, pre)
    assert status.text.startswith("preview (J within ") and "refining" in status.text and c.plans_done == 1
    assert c.last_result is pre.result and not c.is_stale
    assert "preview gap [%]" in pre.result.metrics
    final = c.run_plan(job)
    c.finish_plan(job, final)
    assert not c.last_result.preview and c.plans_done == 2 and "plan #2" in c.status.text
    fresh = run(c.scenario())
    assert final.result.tracking.J == pytest.approx(fresh.tracking.J, rel=1e-6, abs=1e-6)
    assert pre.result.tracking.J >= fresh.tracking.mip_bound - 1e-6 * fresh.tracking.J
