"""Issue 9, false refusals and limits of the tracking stage: one regression test per reported case.

The oracles are independent of the MILP: brute-force distances to every wall square, plain box
tests on densely resampled ZOH arcs, and Spot for the spec on the flown label word.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tlnav_lib.apps import cli
from tlnav_lib.errors import InfeasibleError, TimeLimitError
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import load_scenario, paper_scenario
from tlnav_lib.pipeline import run
from tlnav_lib.tracking.labels import label_bounds, labels_of
from tlnav_lib.tracking.milp import MilpSettings
from tlnav_lib.world.maps import Box

from oracles import brute_force_wall_distance, dense_zoh, edge_distance, make_scenario, spot, spot_holds

scenario = make_scenario


def dense(tr, per_step=40) -> np.ndarray:
    """Positions on the exact ZOH arcs, ``per_step`` points per step plus the samples."""
    dt = float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 1.0
    return dense_zoh(tr, dt, per_step)[0]


def wall_distance(grid_map, points) -> np.ndarray:
    """Distance (m) from each point to the nearest wall square or the map's edge (brute force)."""
    return np.minimum(brute_force_wall_distance(grid_map, points), edge_distance(grid_map, points))


def spot_accepts(spec: str, word) -> bool:
    """Spot's verdict on the flown lasso word (every atom of the spec valued in every letter)."""
    return spot_holds(spec, word, sorted(str(a) for a in spot.atomic_prop_collect(spot.formula(spec))))


# ---- label bounds: the reference itself satisfies them ------------------------------------------
def test_label_bounds_hold_the_reference_and_pin_its_labels():
    rng = np.random.default_rng(9)
    regions = {"a": Box(2, 5, 2, 6), "b": Box(5, 9, 0, 3), "c": Box(7, 8, 5, 9)}
    path = [(0.5, 0.5)]
    for _ in range(120):  # a random 4-connected walk on a 10 x 10 grid of unit cells
        x, y = path[-1]
        dx, dy = [(1, 0), (-1, 0), (0, 1), (0, -1)][rng.integers(4)]
        nx_, ny_ = min(max(x + dx, 0.5), 9.5), min(max(y + dy, 0.5), 9.5)
        if (nx_, ny_) != (x, y):
            path.append((nx_, ny_))
    ref = np.array(path)
    lb = label_bounds(ref, regions)
    s = lb.sample
    assert np.all((ref[:, 0] >= s[:, 0]) & (ref[:, 0] <= s[:, 1]) & (ref[:, 1] >= s[:, 2]) & (ref[:, 1] <= s[:, 3]))
    # any point inside a sample's bounds has exactly the waypoint's label
    for k in range(len(ref)):
        lo = np.maximum(s[k, [0, 2]], -1.0)
        hi = np.minimum(s[k, [1, 3]], 11.0)
        pts = lo + rng.random((200, 2)) * (hi - lo)
        assert (labels_of(pts, regions) == lb.labels[k]).all()


# ---- 4. goal depth adapts and can be set -------------------------------------------------------
def test_issue9_goal_margin_never_more_than_the_region_allows():
    """A 1 m wide goal can be entered at most 0.5 m deep: the default margin 0.5 is kept, a 0.8 m
    request is cut down to what the region allows instead of refusing."""
    occ = np.zeros((12, 3), bool)
    sc = scenario(occ, (1.5, 1.5), {"g": [8, 9, 0, 3]}, "F g", rho_min=0.2)

    res = run(sc, milp_settings=MilpSettings(goal_margin_m=0.8))
    x = res.tracking.x[-1]
    assert 8.0 <= x <= 9.0
    assert min(x - 8.0, 9.0 - x) > 0.45  # as deep as a 1 m box allows (0.5 m), not refused
    assert spot_accepts(sc.spec, res.verdict.word)


def test_issue9_goal_margin_from_the_command_line(tmp_path):
    toml = tmp_path / "s.toml"
    grid = tmp_path / "g.txt"
    grid.write_text("\n".join(["." * 12] * 4) + "\n")
    toml.write_text(f'name = "t"\n[map]\ngrid = "{grid.name}"\ncell_size = 1.0\ninflate = 0.0\n'
                    '[start]\nposition = [1.5, 1.5]\n[regions]\ng = [8.0, 11.0, 0.0, 4.0]\n[spec]\nltl = "F g"\n'
                    '[controller]\nrho_min = 0.2\n')
    out = tmp_path / "r.json"
    assert cli.main(["plan", str(toml), "--goal-margin", "1.2", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    x, y = d["trajectory"]["x"][-1], d["trajectory"]["y"][-1]
    assert min(x - 8.0, 11.0 - x, y, 4.0 - y) >= 1.2 - 1e-6
    assert d["spec_satisfied"] is True


# ---- 5. the horizon follows dt ------------------------------------------------------------------
@pytest.mark.slow
def test_issue9_short_dt_is_re_timed_not_refused(tmp_path):
    """simple.toml --dt 0.1 used to ask for 10 m/s; the reference is now split into steps."""
    out = tmp_path / "r.json"
    assert cli.main(["plan", str(data_path("scenarios", "simple.toml")), "--dt", "0.1", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    t = np.asarray(d["trajectory"]["t"])
    assert np.allclose(np.diff(t), 0.1)
    v = np.hypot(d["trajectory"]["vx"], d["trajectory"]["vy"])
    assert np.abs(d["trajectory"]["vx"]).max() <= 2.0 + 1e-6 and np.abs(d["trajectory"]["vy"]).max() <= 2.0 + 1e-6
    assert v.max() > 0.3  # it really moves
    sc = paper_scenario("simple")
    p = np.stack([d["trajectory"]["x"], d["trajectory"]["y"]], 1)
    assert wall_distance(sc.grid_map, p).min() >= sc.controller.rho_min - 1e-6
    assert sc.regions["g1"].box.contains(p[-1])[0]
    assert any("re-timed" in w for w in d["warnings"])


# ---- 6. the map's edge is a wall everywhere -----------------------------------------------------
def test_issue9_map_edge_counts_in_rho_and_in_the_error():
    occ = np.zeros((10, 10), bool)
    sc = scenario(occ, (0.5, 5.5), {"g": [6, 9, 4, 7]}, "F g", rho_min=0.6)
    assert sc.grid_map.signed_distance(np.array([[0.5, 5.5]]))[0] == pytest.approx(0.5)
    with pytest.raises(InfeasibleError, match="edge|wall"):
        run(sc)
    ok = scenario(occ, (1.5, 5.5), {"g": [6, 9, 4, 7]}, "F g", rho_min=0.6)
    res = run(ok)
    d = wall_distance(ok.grid_map, dense(res.tracking))
    assert d.min() >= 0.6 - 1e-6
    assert res.rho.safety == pytest.approx(wall_distance(ok.grid_map, res.tracking.positions).min(), abs=1e-9)


# ---- 7. re-routing around a passage too narrow for rho_min ---------------------------------------
def test_issue9_reroutes_around_a_too_narrow_gap():
    """Shortest route through a 1 m gap, another through a 2 m gap; rho_min = 0.6 needs 1.2 m."""
    occ = np.zeros((20, 11), bool)
    occ[10, :] = True
    occ[10, 2] = False  # 1 m gap on the short route
    occ[10, 7:9] = False  # 2 m gap
    sc = scenario(occ, (2.5, 2.5), {"g1": [16, 19, 1, 4]}, "F g1", rho_min=0.6)
    res = run(sc)
    assert any("re-planned" in w and "(10, 2)" in w for w in res.warnings)
    pts = dense(res.tracking)
    assert wall_distance(sc.grid_map, pts).min() >= 0.6 - 1e-6
    crossing = pts[np.argmin(np.abs(pts[:, 0] - 10.5))]
    assert 7.0 <= crossing[1] <= 9.0  # through the wide gap
    assert spot_accepts(sc.spec, res.verdict.word)


def test_issue9_no_other_route_names_the_blocked_passage():
    occ = np.zeros((20, 11), bool)
    occ[10, :] = True
    occ[10, 2] = False
    sc = scenario(occ, (2.5, 2.5), {"g1": [16, 19, 1, 4]}, "F g1", rho_min=0.6)
    with pytest.raises(InfeasibleError, match="leaves no other route"):
        run(sc)


# ---- resource limits of the tracking stage ------------------------------------------------------
def test_issue9_time_limit_without_solution_is_no_plan(monkeypatch, tmp_path):
    """A time-out is exit 1 (no plan) naming --time-limit, not exit 2 (bad input)."""
    from tlnav_lib.tracking import windows

    def no_solution(*a, **k):
        raise TimeLimitError("HiGHS stopped with status 'user_limit' without a usable solution: raise the time "
                             "limit (tlnav plan --time-limit)")

    monkeypatch.setattr(windows, "_solve_window_once", no_solution)
    rc = cli.main(["plan", str(data_path("scenarios", "simple.toml")), "--time-limit", "0.01",
                   "--out", str(tmp_path / "r.json")])
    assert rc == cli.EXIT_NO_PLAN


def test_issue9_task_true_at_the_start_stays_at_rest():
    occ = np.zeros((8, 8), bool)
    sc = scenario(occ, (3.5, 3.5), {"g": [2, 5, 2, 5]}, "F g", rho_min=0.5)
    res = run(sc)
    assert len(res.tracking.t) == 1 and res.tracking.J == 0.0
    assert res.spec_satisfied and spot_accepts("F g", res.verdict.word)


# ---- lassos: the cycle is flown when staying would not do ---------------------------------------
def test_issue9_patrol_lasso_is_flown_and_repeatable():
    occ = np.zeros((12, 6), bool)
    sc = scenario(occ, (1.5, 1.5), {"a": [0, 3, 0, 3], "b": [8, 12, 2, 6]}, "G F a & G F b", rho_min=0.3)
    res = run(sc)
    tr, m = res.tracking, res.loop_start
    assert m is not None
    assert np.allclose([tr.x[m], tr.y[m]], [tr.x[-1], tr.y[-1]], atol=1e-6)
    assert abs(tr.vx[m]) + abs(tr.vy[m]) + abs(tr.vx[-1]) + abs(tr.vy[-1]) < 1e-6
    cyc = dense(tr)[m * 40:]
    assert labels_of(cyc, {"a": Box(0, 3, 0, 3)}).any() and labels_of(cyc, {"b": Box(8, 12, 2, 6)}).any()
    assert spot_accepts(sc.spec, res.verdict.word)


# ---- the reported Paris task -------------------------------------------------------------------
@pytest.mark.slow
def test_issue9_paris_3goals_is_feasible():
    """../shared/movingai/paris_3goals_regression.toml: the windowed MILP refused goal 'b'."""
    sc = load_scenario(data_path("scenarios", "paris_3goals_regression.toml"))
    res = run(sc)
    pts = dense(res.tracking, per_step=8)
    assert wall_distance(sc.grid_map, pts).min() >= sc.controller.rho_min - 1e-6
    assert spot_accepts(sc.spec.replace("G !obstacle", "true"), res.verdict.word)
    for name in ("a", "b", "c"):
        assert sc.regions[name].box.contains(res.tracking.positions).any()


def test_issue9_start_near_a_diagonal_wall_corner():
    """The start is 0.707 m from a wall corner with rho_min = 0.5: every axis-aligned free box
    holds it exactly rho_min from its edge; the solver tolerance must not push it out."""
    occ = np.zeros((8, 8), bool)
    occ[1, 4] = True
    sc = scenario(occ, (2.5, 3.5), {"g1": [5, 7, 1, 3]}, "F g1", inflate=0.5, rho_min=0.5)
    res = run(sc)
    assert wall_distance(sc.grid_map, dense(res.tracking)).min() >= 0.5 - 1e-6
    assert spot_accepts(sc.spec, res.verdict.word)
