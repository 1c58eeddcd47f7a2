"""Baselines: A* against scipy's Dijkstra on the same 8-connected graph; RRT* paths checked on the map."""

import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from tlnav_lib import paper_scenario
from tlnav_lib.check.metrics import heading_changes
from tlnav_lib.errors import NoPlanError
from tlnav_lib.planning.baselines import (
    RRTStarSettings,
    astar_grid,
    path_length,
    plan_astar,
    resample_path,
    rrt_star,
    segment_collision,
)
from tlnav_lib.world.maps import GridMap


def dijkstra_oracle(occ, start, goal):
    """Shortest 8-connected distance with the no-corner-cutting rule, via scipy's Dijkstra."""
    nx_, ny_ = occ.shape
    idx = lambda i, j: i * ny_ + j  # noqa: E731
    rows, cols, w = [], [], []
    for i in range(nx_):
        for j in range(ny_):
            if occ[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di, dj) == (0, 0) or not (0 <= a < nx_ and 0 <= b < ny_) or occ[a, b]:
                        continue
                    if di and dj and (occ[a, j] or occ[i, b]):
                        continue
                    rows.append(idx(i, j))
                    cols.append(idx(a, b))
                    w.append(math.hypot(di, dj))
    g = sp.csr_array((w, (rows, cols)), shape=(nx_ * ny_, nx_ * ny_))
    return dijkstra(g, indices=idx(*start))[idx(*goal)]


def check_moves(occ, cells):
    total = 0.0
    for (i, j), (a, b) in zip(cells[:-1], cells[1:]):
        di, dj = a - i, b - j
        assert max(abs(di), abs(dj)) == 1, "consecutive cells must be 8-neighbours"
        assert not occ[a, b]
        if di and dj:
            assert not occ[a, j] and not occ[i, b], "diagonal move cuts a wall corner"
        total += math.hypot(di, dj)
    return total


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 12), st.integers(4, 12), st.floats(0.0, 0.45), st.integers(0, 2**31 - 1))
def test_astar_optimal_against_dijkstra(nx_, ny_, density, seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((nx_, ny_)) < density
    free = np.argwhere(~occ)
    if len(free) < 2:
        return
    s, g = (tuple(int(v) for v in free[k]) for k in rng.choice(len(free), 2, replace=False))
    expected = dijkstra_oracle(occ, s, g)
    if not np.isfinite(expected):
        with pytest.raises(NoPlanError):
            astar_grid(occ, s, g)
        return
    cells, cost, _ = astar_grid(occ, s, g)
    assert cells[0] == s and cells[-1] == g
    assert math.isclose(check_moves(occ, cells), cost, rel_tol=1e-12)
    assert math.isclose(cost, expected, rel_tol=1e-9, abs_tol=1e-9)


def test_astar_no_corner_cutting():
    # free cells (0,0) and (1,1) touch only diagonally, the two side cells are walls
    occ = np.array([[False, True], [True, False]])
    with pytest.raises(NoPlanError):
        astar_grid(occ, (0, 0), (1, 1))


def test_astar_rejects_wall_start():
    occ = np.zeros((3, 3), bool)
    occ[0, 0] = True
    with pytest.raises(NoPlanError, match=r"start cell \[0, 0\]"):
        astar_grid(occ, (0, 0), (2, 2))


def test_plan_astar_visits_goals_in_order():
    sc = paper_scenario("complex")
    res = plan_astar(sc, ["g1", "g2", "g3"])
    gm = sc.inflated_map
    cells = [gm.cell_of(*p) for p in res.path]
    check_moves(gm.occupied, cells)
    for name, k in zip(res.goals, res.goal_indices):
        assert sc.regions[name].box.contains(res.path[k])[0]
    assert list(res.goal_indices) == sorted(res.goal_indices)
    assert res.goal_indices[-1] == len(res.path) - 1


def fine_collision_free(grid_map, path, step=0.005):
    """Brute force: sample every segment every 5 mm, all samples in free cells inside the map."""
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0, 1, n + 1):
            x, y = a + t * (b - a)
            i, j = int(np.floor(x / grid_map.cell_size)), int(np.floor(y / grid_map.cell_size))
            if not (0 <= i < grid_map.nx and 0 <= j < grid_map.ny) or grid_map.occupied[i, j]:
                return False
    return True


@pytest.fixture(scope="module")
def rrt_simple():
    sc = paper_scenario("simple")
    cfg = RRTStarSettings(iterations_after_solution=1500)
    return sc, cfg, rrt_star(sc, ["g1"], settings=cfg)


def test_rrt_star_path_valid_on_inflated_map(rrt_simple):
    sc, cfg, res = rrt_simple
    assert fine_collision_free(sc.inflated_map, res.path)
    assert np.allclose(res.path[0], sc.start)
    goal = np.array(sc.regions["g1"].box.center)
    assert np.linalg.norm(res.path[-1] - goal) <= cfg.goal_threshold_m + 1e-9
    steps = np.linalg.norm(np.diff(res.path, axis=0), axis=1)
    assert steps.max() <= cfg.range_m + 1e-9
    # an RRT* path can be no shorter than the straight line
    assert res.length >= np.linalg.norm(goal - np.array(sc.start)) - cfg.goal_threshold_m


def test_rrt_star_seeded_is_deterministic(rrt_simple):
    sc, cfg, res = rrt_simple
    again = rrt_star(sc, ["g1"], settings=cfg)
    assert np.array_equal(again.path, res.path)


def test_rrt_star_goal_in_wall_is_no_plan():
    sc = paper_scenario("simple")
    blocked = sc.inflated_map.with_cells(sc.inflated_map.cells_in_box(sc.regions["g1"].box).tolist())
    with pytest.raises(NoPlanError, match="goal point"):
        rrt_star(sc, ["g1"], grid_map=blocked, settings=RRTStarSettings(fresh_process=False))


def test_segment_collision_finds_thin_corner_cut():
    occ = np.zeros((4, 4), bool)
    occ[2, 2] = True
    gm = GridMap(occ, 1.0)
    # passes 0.02 m inside the corner (2, 2) of the wall cell
    assert segment_collision(gm, np.array([[1.0, 3.04], [3.04, 1.0]])) is not None
    assert segment_collision(gm, np.array([[0.5, 0.5], [3.5, 0.5]])) is None


def test_resample_path_spacing_and_goals():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.5], [0.5, 2.5]])
    out, idx = resample_path(path, 1.0, (2, 3))
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-12
    assert np.allclose(out[idx[0]], path[2]) and np.allclose(out[idx[1]], path[3])
    assert np.allclose(out[0], path[0])
    # chords never exceed the polyline; samples lie on it (x = 3 or y = 0 or y = 2.5)
    assert path_length(out) <= path_length(path) + 1e-12
    on = np.isclose(out[:, 0], 3.0) | np.isclose(out[:, 1], 0.0) | np.isclose(out[:, 1], 2.5)
    assert on.all()
    assert len(out) - 1 == 6 + 3  # ceil(5.5) steps to the first goal, ceil(2.5) to the second


def test_heading_changes_counts_turns():
    assert heading_changes(np.array([[0, 0], [1, 0], [2, 0], [3, 0]])) == 0
    assert heading_changes(np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2]])) == 3
    # standing still does not count, a U-turn does
    assert heading_changes(np.array([[0, 0], [1, 0], [1, 0], [0, 0]])) == 1
