"""Satisfiable tasks the tracking used to refuse (issue 28's false refusals), one test per cause.

- Regions not aligned with the cells: a re-timed in-between waypoint takes its nearer cell's
  label, so it can lie inside a box its label is out of; the label bounds read their sides off it
  and refused "a region between two waypoints although neither is in it".
- A start exactly ``rho_min`` from a wall (``inflate = rho_min``): refused as closer than
  ``rho_min`` + tolerance, although the start is given exactly.
- A start on a region's edge (``a U g`` with the reference along ``a``'s edge): step 0's control
  point is the start, but the label bounds wanted it the solver tolerance inside ``a``.
- A goal visited from rest (``G F a``: the loop point at rest right before the goal): its depth
  was asked for on the first copy of the deepest waypoint, too soon, and relaxed to 1 mm.

Every plan is checked with oracles that share nothing with the planner: the grid oracle (a region
holding a free cell centre can be visited on the grid), Spot on the flown word, and brute-force
wall distances over densely resampled ZOH arcs (tests/oracles.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.planning.reference import retime
from tlnav_lib.tracking.labels import label_bounds, labels_of
from tlnav_lib.world.maps import Box

from oracles import brute_force_wall_distance, dense_zoh, edge_distance, make_scenario, spot_holds


def _walk(rng, n, size=10):
    path = [(0.5 + rng.integers(size), 0.5 + rng.integers(size))]
    while len(path) < n:
        x, y = path[-1]
        dx, dy = [(1, 0), (-1, 0), (0, 1), (0, -1)][rng.integers(4)]
        p = (min(max(x + dx, 0.5), size - 0.5), min(max(y + dy, 0.5), size - 0.5))
        if p != (x, y):
            path.append(p)
    return np.array(path, float)


def _offgrid_regions(rng, k, size=10, apart=0.0):
    """``k`` boxes at least one cell wide, their edges on quarter cells (not only on the cells' edges),
    at least ``apart`` (m, L-infinity) from each other."""
    out: dict = {}
    while len(out) < k:
        w, h = rng.integers(4, 13, size=2) / 4.0
        x0 = rng.integers(0, 4 * (size - w)) / 4.0
        y0 = rng.integers(0, 4 * (size - h)) / 4.0
        b = Box(float(x0), float(x0 + w), float(y0), float(y0 + h))
        if all(max(o.x_min - b.x_max, b.x_min - o.x_max, o.y_min - b.y_max, b.y_min - o.y_max) >= apart
               for o in out.values()):
            out[f"r{len(out)}"] = b
    return out


@pytest.mark.parametrize("seed", range(40))
def test_offgrid_regions_give_label_bounds_that_some_point_meets(seed):
    """Random walks on the grid, re-timed into 2-4 steps per move with their cells' labels (as the
    pipeline does), and random regions with edges on quarter cells: the label bounds exist (no
    refusal) and every sample's and control point's bounds hold a point with exactly its label
    (closed boxes, plain numpy)."""
    rng = np.random.default_rng(seed)
    regions = _offgrid_regions(rng, 3)
    path = _walk(rng, 14)
    n = int(rng.integers(2, 5))
    tref, tlab = retime(path, n, labels_of(path, regions))
    lb = label_bounds(tref, regions, tol=1e-6, labels=tlab)  # raised "neither is in it" before
    for k, b in enumerate(lb.sample):
        assert b[0] <= b[1] and b[2] <= b[3], f"sample {k}: empty bounds {b}"
        p = np.array([[0.5 * (max(b[0], -1e3) + min(b[1], 1e3)), 0.5 * (max(b[2], -1e3) + min(b[3], 1e3))]])
        assert (labels_of(p, regions)[0] == tlab[k]).all(), f"sample {k}: a point in its bounds has another label"
    for k, b in enumerate(lb.control):
        assert b[0] <= b[1] and b[2] <= b[3], f"control point {k}: empty bounds {b}"


def _certified(sc, res):
    """The flown arcs: Spot on the flown word, and brute-force clearance >= rho_min."""
    assert res.spec_satisfied is True
    tr = res.tracking
    pts, _ = dense_zoh(tr, float(sc.controller.dt), per_step=50)
    d = np.minimum(brute_force_wall_distance(sc.grid_map, pts), edge_distance(sc.grid_map, pts))
    assert d.min() >= float(sc.controller.rho_min) - 1e-6
    atoms = sorted(sc.regions)
    assert spot_holds(sc.spec, res.verdict.word, atoms)
    return pts


def _open_grid_oracle(sc, names) -> bool:
    """Each region holds a cell centre of the inflated map's free cells (open map, 4-connected):
    then ``F r`` for each, and ``G F r``, are satisfiable on the grid."""
    inf = sc.inflated_map
    s = inf.cell_size
    ii, jj = np.nonzero(~inf.occupied)
    centres = np.stack([(ii + 0.5) * s, (jj + 0.5) * s], axis=1)
    return all(labels_of(centres, {n: sc.regions[n].box})[:, 0].any() for n in names)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_offgrid_regions_on_an_open_map_are_planned(seed):
    """The campaign's kind of task: an open map, regions off the cells' edges, dt 0.5 (re-timed
    moves). Where the grid oracle says the spec is satisfiable, tlnav plans it, certified. The
    regions are a cell apart: one grid move never changes two labels (moves that do are the
    reference's concern, tested with the planning stage)."""
    from tlnav_lib.pipeline import run

    rng = np.random.default_rng(100 + seed)
    occ = np.zeros((12, 10), bool)
    regions = {n: (b.x_min, b.x_max, b.y_min, b.y_max) for n, b in _offgrid_regions(rng, 2, size=9, apart=1.0).items()}
    spec = ["G F r0", "F r0 & F r1", "G F r0 & G F r1"][seed % 3]
    sc = make_scenario(occ, (0.5 + rng.integers(12), 0.5 + rng.integers(10)), regions, spec, rho_min=0.3,
                       inflate=0.3, dt=0.5, u_max=0.5, v_max=2.0)
    if not _open_grid_oracle(sc, ["r0", "r1"] if "r1" in spec else ["r0"]):
        pytest.skip("the grid oracle says unsatisfiable")
    _certified(sc, run(sc))


def test_the_quarter_cell_region_of_the_campaign_is_planned():
    """R1's scenario: ``G F a``, a 2 x 5 m region offset by a quarter cell, dt 0.5."""
    from tlnav_lib.pipeline import run

    sc = make_scenario(np.zeros((12, 10), bool), (6.5, 8.5), {"a": (6.75, 8.75, 1.75, 6.75)}, "G F a",
                       rho_min=0.3, inflate=0.3, dt=0.5, u_max=0.5, v_max=2.0)
    _certified(sc, run(sc))


def test_a_start_exactly_rho_min_from_a_wall_is_planned():
    """R2: inflate = rho_min and the start in a cell next to the map's edge: exactly rho_min away."""
    from tlnav_lib.pipeline import run

    occ = np.zeros((10, 10), bool)
    occ[3:6, 2] = True
    sc = make_scenario(occ, (0.5, 4.5), {"a": (8, 10, 6, 8)}, "F a", rho_min=0.5, inflate=0.5, dt=1.0,
                       u_max=1.0, v_max=2.0)
    assert float(sc.grid_map.signed_distance(np.array([sc.start]))[0]) == pytest.approx(0.5)
    pts = _certified(sc, run(sc))
    assert np.allclose(pts[0], sc.start)


def test_until_with_the_reference_along_the_regions_edge_is_planned():
    """R8: ``a U g`` in a 3 m corridor, rho_min 1: the only safe row is a's edge (y = 1.5), the start on it."""
    from tlnav_lib.pipeline import run

    sc = make_scenario(np.zeros((30, 3), bool), (2.5, 1.5), {"a": (0, 20, 0, 1.5), "g": (19.5, 22, 0, 3)}, "a U g",
                       rho_min=1.0, inflate=1.0, dt=1.0, u_max=1.0, v_max=2.0)
    pts = _certified(sc, run(sc))
    a, g = sc.regions["a"].box, sc.regions["g"].box
    in_g = np.flatnonzero(labels_of(pts, {"g": g})[:, 0])
    assert len(in_g) and labels_of(pts[: in_g[0]], {"a": a})[:, 0].all()  # a holds until g (dense, numpy)


def test_a_goal_entered_from_rest_gets_its_margin():
    """R6: ``G F a`` on an open map, the lasso's loop point (at rest) one step before the goal: the
    goal is entered goal_margin_m deep (it was 1 mm, "deeper is infeasible")."""
    from tlnav_lib.pipeline import run
    from tlnav_lib.tracking.milp import MilpSettings

    sc = make_scenario(np.zeros((12, 10), bool), (6.5, 8.5), {"a": (7, 9, 2, 7)}, "G F a", rho_min=0.3,
                       inflate=0.3, dt=0.5, u_max=0.5, v_max=2.0)
    res = run(sc)
    pts = _certified(sc, res)
    b = sc.regions["a"].box
    depth = np.minimum.reduce([pts[:, 0] - b.x_min, b.x_max - pts[:, 0], pts[:, 1] - b.y_min, b.y_max - pts[:, 1]])
    assert depth.max() >= MilpSettings().goal_margin_m - 1e-3
    assert not any("relaxed" in w for w in res.warnings)
