"""The grid transition system has exactly the 4-neighbour moves between free inflated cells."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tlnav_lib import GridMap, ScenarioError, build_transition_system, paper_scenario, scenario_from_dict


def scenario_on(occ, start_cell, regions=None, inflate=0.0):
    gm = GridMap(occ, 1.0)
    doc = {
        "map": {"inflate": inflate},
        "start": {"position": [start_cell[0] + 0.5, start_cell[1] + 0.5]},
        "regions": regions or {},
        "spec": {"ltl": "true"},
    }
    return scenario_from_dict(doc, grid_map=gm)


@settings(max_examples=80, deadline=None)
@given(occ=arrays(np.bool_, st.tuples(st.integers(1, 8), st.integers(1, 8)), elements=st.booleans()),
       data=st.data())
def test_edges_are_exactly_the_free_4_neighbours(occ, data):
    free = np.argwhere(~occ)
    if len(free) == 0:
        return
    start = tuple(free[data.draw(st.integers(0, len(free) - 1))])
    ts = build_transition_system(scenario_on(occ, start))
    g = ts.graph
    nx_, ny_ = occ.shape
    want_nodes = {(i, j) for i in range(nx_) for j in range(ny_) if not occ[i, j]}
    want_edges = {((i, j), (i + di, j + dj)) for (i, j) in want_nodes
                  for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)) if (i + di, j + dj) in want_nodes}
    assert set(g.nodes) == want_nodes
    assert set(g.edges) == want_edges
    assert ts.num_states == len(want_nodes) and ts.num_edges == len(want_edges)
    # the compiled arrays describe the same graph
    rows, cols = ts.csr.nonzero()
    assert {(tuple(ts.cells[a]), tuple(ts.cells[b])) for a, b in zip(rows, cols)} == want_edges
    assert ts.start_cell == tuple(int(v) for v in start)
    # row-major numbering from the bottom-left (the authors' NuSMV cell numbers, 0-based)
    numbers = [int(j) * nx_ + int(i) for i, j in ts.cells]
    assert numbers == sorted(numbers)


def test_labels_are_the_regions_containing_the_cell_centre():
    occ = np.zeros((6, 5), bool)
    s = scenario_on(occ, (0, 0), regions={"a": [1.0, 3.0, 1.0, 2.0], "b": [2.0, 3.0, 0.0, 5.0]})
    ts = build_transition_system(s)
    assert ts.propositions == ("a", "b", "obstacle")
    g = ts.graph
    for (i, j), data in g.nodes(data=True):
        cx, cy = i + 0.5, j + 0.5
        want = set()
        if 1 <= cx <= 3 and 1 <= cy <= 2:
            want.add("a")
        if 2 <= cx <= 3 and 0 <= cy <= 5:
            want.add("b")
        assert data["props"] == want, (i, j)
        assert data["pos"] == (cx, cy) and data["cell"] == (i, j)
    assert "obstacle" not in set().union(*(d["props"] for _, d in g.nodes(data=True)))
    assert sorted(map(tuple, ts.cells[ts.states_with("a")])) == [(1, 1), (2, 1)]


def test_inflated_walls_are_not_states():
    s = paper_scenario("simple")
    ts = build_transition_system(s)
    free_inflated = {tuple(c) for c in np.argwhere(~s.inflated_map.occupied)}
    assert set(ts.graph.nodes) == free_inflated
    # every state's centre is at least inflate_radius away from the raw walls
    d = s.grid_map.signed_distance(ts.positions)
    assert d.min() >= s.inflate_radius
    ts_c = build_transition_system(paper_scenario("complex"))
    assert ts_c.num_states == int((~paper_scenario("complex").inflated_map.occupied).sum())


def test_start_on_a_wall_of_an_edited_map_is_reported():
    s = scenario_on(np.zeros((4, 4), bool), (1, 1))
    edited = s.grid_map.with_cells([(1, 1)])
    with pytest.raises(ScenarioError, match=r"start .* is a wall of the planning map; the nearest free cell is"):
        build_transition_system(s, grid_map=edited)
