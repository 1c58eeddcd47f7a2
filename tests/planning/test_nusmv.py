"""NuSMV interchange: the authors' model format and real NuSMV 2.6.0 output (tests/data)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.sparse as sp

from tlnav_lib import GridMap, NuSMVError, paper_scenario
from tlnav_lib.errors import UnknownPropositionError
from tlnav_lib.planning.nusmv import cell_number, number_cell, parse_trace, run_nusmv, to_smv
from tlnav_lib.planning.product import plan_reference
from tlnav_lib.planning.transition_system import TransitionSystem, build_transition_system


def _data(name):
    from pathlib import Path

    return (Path(__file__).parents[1] / "data" / name).read_text()


def parse_model(text):
    """Oracle: states, init, next-case list and LTL atoms of a model, read with regexes."""
    states = [int(v) for v in re.search(r"state\s*:\s*\{([^}]*)\}", text).group(1).split(",")]
    init = int(re.search(r"init\(state\)\s*:=\s*(\d+)", text).group(1))
    nxt = {int(a): [int(v) for v in b.split(",")]
           for a, b in re.findall(r"state = (\d+) : \{([^}]*)\};", text)}
    spec = re.search(r"LTLSPEC(.*)", text).group(1)
    return states, init, nxt, spec


def successors(nxt, s):
    return nxt.get(s, [s])  # TRUE : state


SAMPLES = {  # name: (width, expected states, loop_start)
    "small_test": (3, (1, 2, 3, 6, 9, 6, 3, 6), 5),
    "small_test2": (3, (1, 2, 3, 3, 3), 3),
    "small_test3": (3, (1, 2, 3, 6, 5, 4, 1, 4, 1), 6),
}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_parse_small_samples(name):
    width, states, loop = SAMPLES[name]
    tr = parse_trace(_data(f"{name}.out"), width)
    assert tr.states == states
    assert tr.loop_start == loop
    assert tr.states[tr.loop_start] == tr.states[-1]
    _, init, nxt, _ = parse_model(_data(f"{name}.smv"))
    assert tr.states[0] == init
    for a, b in zip(tr.states, tr.states[1:]):
        assert b in successors(nxt, a)
    assert tr.cells[0] == number_cell(tr.states[0], width)


def test_parse_authors_complex_trace():
    text = _data("authors_complex_3goals.smv")
    states, init, nxt, spec = parse_model(text)
    goals = [int(v) for v in re.findall(r"x\.state = (\d+)", spec)]
    assert goals == [4459, 5248, 2921]
    tr = parse_trace(_data("authors_complex_3goals.out"), 104)
    assert len(tr.states) == 238  # "-> State: 1.1" .. "1.238"
    assert tr.states[0] == init
    assert tr.loop_start is not None and tr.states[tr.loop_start] == tr.states[-1]
    state_set = set(states)
    for a, b in zip(tr.states, tr.states[1:]):
        assert b in successors(nxt, a)  # valid on the authors' own transition relation
        (i, j), (i2, j2) = number_cell(a, 104), number_cell(b, 104)
        assert abs(i - i2) + abs(j - j2) == 1  # 4-connected
        assert b in state_set
    assert set(goals) <= set(tr.states)
    # our planner on the same model: never longer than NuSMV's prefix covering all three goals
    ts = ts_from_model(states, init, nxt, {"g1": 4459, "g2": 5248, "g3": 2921}, 104)
    plan = plan_reference(ts, "F g1 & F g2 & F g3")
    nusmv_prefix = max(tr.states.index(g) for g in goals)
    assert plan.num_moves <= nusmv_prefix
    for a, b in zip(plan.cells, plan.cells[1:]):
        assert cell_number(b, 104) in successors(nxt, cell_number(a, 104))
    assert {cell_number(c, 104) for c in plan.cells} >= set(goals)


def ts_from_model(states, init, nxt, goal_cells, width):
    """A TransitionSystem with exactly the model's transition relation."""
    states = sorted(states)
    idx = {s: k for k, s in enumerate(states)}
    cells = np.array([number_cell(s, width) for s in states], dtype=np.int64)
    ny = int(cells[:, 1].max()) + 1
    occ = np.ones((width, ny), dtype=bool)
    occ[cells[:, 0], cells[:, 1]] = False
    rows, cols = [], []
    for s in states:
        for t in successors(nxt, s):
            rows.append(idx[s])
            cols.append(idx[t])
    csr = sp.csr_array((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(len(states),) * 2)
    props = tuple(goal_cells) + ("obstacle",)
    labels = np.zeros(len(states), dtype=np.int64)
    for b, name in enumerate(goal_cells):
        labels[idx[goal_cells[name]]] |= 1 << b
    index = np.full(occ.shape, -1, dtype=np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(states))
    return TransitionSystem(grid_map=GridMap(occ, 1.0), propositions=props, regions=(), cells=cells,
                            csr=csr, labels=labels, start_index=idx[init], _index=index)


def test_to_smv_round_trip_simple():
    sc = paper_scenario("simple")
    ts = build_transition_system(sc)
    text = to_smv(ts, sc.spec)
    states, init, nxt, spec = parse_model(text)
    nx = ts.grid_map.nx
    assert text.startswith("MODULE main\nVAR\nx : grid;\nLTLSPEC ! (")
    assert "MODULE grid" in text and "TRUE : state;" in text and text.rstrip().endswith("esac;")
    assert init == cell_number(ts.start_cell, nx)
    free = {cell_number(c, nx) for c in np.argwhere(~ts.grid_map.occupied)}
    assert set(states) == free
    for s, nb in nxt.items():  # next(state) = the 4-neighbours among free cells
        i, j = number_cell(s, nx)
        expect = {cell_number(c, nx) for c in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))
                  if 0 <= c[0] < nx and 0 <= c[1] < ts.grid_map.ny and cell_number(c, nx) in free}
        assert set(nb) == expect
    g1 = {cell_number(ts.cells[k], nx) for k in ts.states_with("g1")}
    assert {int(v) for v in re.findall(r"x\.state = (\d+)", spec)} == g1
    # obstacle holds at no cell: G !obstacle is true on every run and drops out, as in the authors' files
    assert "obstacle" not in spec and "FALSE" not in spec and " G " not in spec
    # a NuSMV-style trace of our own plan, parsed back, gives the plan's cells
    plan = plan_reference(ts, sc.spec)
    fake = "Trace Type: Counterexample\n" + "".join(
        f"  -> State: 1.{k + 1} <-\n" + (f"    x.state = {cell_number(c, nx)}\n" if k == 0 or c != plan.cells[k - 1] else "")
        for k, c in enumerate(plan.cells))
    assert parse_trace(fake, nx).cells == plan.cells


def test_to_smv_chunk_complex():
    sc = paper_scenario("complex")
    ts = build_transition_system(sc)
    full = to_smv(ts, sc.spec)
    chunk = to_smv(ts, sc.spec, chunk=True)
    s_full, _, _, _ = parse_model(full)
    s_chunk, init, nxt, _ = parse_model(chunk)
    assert set(s_chunk) < set(s_full)
    assert init in s_chunk
    assert all(set(v) <= set(s_chunk) for v in nxt.values())
    with pytest.raises(NuSMVError, match="does not contain the start"):
        to_smv(ts, sc.spec, chunk=(50, 60, 50, 60))


def test_bad_specs():
    ts = build_transition_system(paper_scenario("simple"))
    with pytest.raises(UnknownPropositionError):
        to_smv(ts, "F g7")
    with pytest.raises(NuSMVError, match="specification .* true"):
        parse_trace("-- specification !( F x.state = 9)  is true\n", 3)
    with pytest.raises(NuSMVError, match="no counterexample trace"):
        parse_trace("*** This is NuSMV 2.6.0\n", 3)


def test_run_nusmv_missing(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("TLNAV_NUSMV", raising=False)
    with pytest.raises(NuSMVError, match=r"NuSMV is not installed \(put NuSMV on PATH or set TLNAV_NUSMV\)"):
        run_nusmv("MODULE main\n")


def _stand_in_nusmv(tmp_path, body):
    """An executable named by TLNAV_NUSMV that behaves like NuSMV for the plumbing under test."""
    exe = tmp_path / "NuSMV"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(0o755)
    return exe


def test_run_nusmv_runs_the_executable_on_the_model(tmp_path, monkeypatch):
    """run_nusmv writes the model to a file, runs $TLNAV_NUSMV on it and returns what it printed:
    the stand-in replays real NuSMV output only if it was given the small_test model."""
    recorded = tmp_path / "small_test.out"
    recorded.write_text(_data("small_test.out"))
    exe = _stand_in_nusmv(tmp_path, f'grep -q "init(state) := 1" "$1" && cat "{recorded}"\n')
    monkeypatch.setenv("TLNAV_NUSMV", str(exe))
    out = run_nusmv(_data("small_test.smv"))
    assert parse_trace(out, 3).states == SAMPLES["small_test"][1]
    with pytest.raises(NuSMVError, match="exit code 1"):
        run_nusmv("MODULE main\n")  # the stand-in's grep fails on another model


def test_run_nusmv_reports_failure_and_timeout(tmp_path, monkeypatch):
    monkeypatch.setenv("TLNAV_NUSMV", str(_stand_in_nusmv(tmp_path, 'echo "file model.smv: line 3: syntax error" >&2; exit 2\n')))
    with pytest.raises(NuSMVError, match=r"NuSMV failed with exit code 2: file model.smv: line 3: syntax error"):
        run_nusmv("MODULE main\n")
    monkeypatch.setenv("TLNAV_NUSMV", str(_stand_in_nusmv(tmp_path, "sleep 5\n")))
    with pytest.raises(NuSMVError, match=r"did not finish within 0.5 s"):
        run_nusmv("MODULE main\n", timeout=0.5)
