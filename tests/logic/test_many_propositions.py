"""Specs over many propositions: letters stay symbolic (issue: 20 avoid regions took 11.8 s, 24 did
not finish in 60 s, a 36-region disjunction took 18 GB, 39-40 gave MemoryError).

Letter sets were truth tables over all 2^n letters (``_var_masks`` built ``1 << (1 << n)``-bit
ints); above a few propositions they are now BDDs, and :meth:`Automaton.step` evaluates the edges'
letter sets per letter on demand. Oracles: Spot (``spot.are_equivalent`` on our HOA), the
truth-table construction (the BDD one must print the same automaton), and breadth-first search on
the grid for the plan.
"""

from __future__ import annotations

import random
import time
from collections import deque

import numpy as np
import pytest

spot = pytest.importorskip("spot")

from tlnav_lib import Box, GridMap, Region, Scenario, build_transition_system  # noqa: E402
from tlnav_lib.errors import SpecError  # noqa: E402
from tlnav_lib.logic import guards  # noqa: E402
from tlnav_lib.logic.automata import equivalent, is_satisfiable, translate  # noqa: E402
from tlnav_lib.logic.ltl import Formula  # noqa: E402
from tlnav_lib.planning.product import search_product  # noqa: E402

N = 40
AVOID = "F r0 & " + " & ".join(f"G !r{i}" for i in range(1, N))
EITHER = " | ".join(f"F r{i}" for i in range(36))
PATROL = "G F r0 & G F r1 & " + " & ".join(f"G !r{i}" for i in range(2, 30))


def same_as_spot(spec: str) -> bool:
    aut = translate(spec)
    ours = spot.automaton(aut.to_hoa())
    assert ours.num_states() == aut.num_states and ours.num_edges() == aut.num_edges
    return spot.are_equivalent(ours, spot.translate(spot.formula(spec)))


@pytest.mark.parametrize("spec", [AVOID, EITHER, PATROL], ids=["avoid39", "or36", "patrol30"])
def test_many_propositions_translate_quickly_to_spots_language(spec):
    t0 = time.perf_counter()
    aut = translate(spec)
    assert time.perf_counter() - t0 < 20  # was MemoryError / 18 GB; about 0.1 s now
    assert aut.num_states <= 3
    assert same_as_spot(spec)


def test_step_over_many_propositions_follows_the_guards():
    aut = translate(AVOID)
    rng = random.Random(3)
    for _ in range(200):
        letter = rng.getrandbits(N) if rng.random() < 0.5 else 1 << rng.randrange(N)
        true_props = {p for k, p in enumerate(aut.propositions) if letter >> k & 1}
        for q in range(aut.num_states):
            want = {(e.dst, sum(1 << i for i in e.acc)) for e in aut.edges
                    if e.src == q and _holds(e.guard, true_props)}
            assert set(aut.step(q, letter)) == want


def _holds(g: Formula, true_props: set[str]) -> bool:
    if g.op in ("true", "false"):
        return g.op == "true"
    if g.op == "ap":
        return g.name in true_props
    if g.op == "!":
        return not _holds(g.children[0], true_props)
    a, b = (_holds(c, true_props) for c in g.children)
    return a and b if g.op == "&" else a or b


def _random_formula(rng: random.Random, size: int, props: list[str]) -> Formula:
    if size <= 0:
        return Formula("ap", (), rng.choice(props))
    if rng.random() < 0.4:
        return Formula(rng.choice(["!", "X", "F", "G"]), (_random_formula(rng, size - 1, props),))
    k = rng.randint(0, size - 1)
    return Formula(rng.choice(["&", "|", "->", "<->", "U", "R", "W", "M"]),
                   (_random_formula(rng, k, props), _random_formula(rng, size - 1 - k, props)))


def test_bdd_letter_sets_give_the_truth_tables_automaton(monkeypatch):
    """The same states, edges, guards and step answers with BDD letter sets as with truth tables."""
    rng = random.Random(28)
    specs = [_random_formula(rng, rng.randint(1, 9), ["a", "b", "c", "d"][:rng.randint(2, 4)])
             for _ in range(250)]
    specs += ["F g1 & F g2 & F g3 & F g4 & F g5", "F(g1 U (g2 U g3))", "G F g1 & G F g2 & G !obstacle",
              "F g1 & F g2 & G !obstacle", "F(g1 & F(g2 & F g3))"]
    tables = [translate(f) for f in specs]
    monkeypatch.setattr(guards, "_TRUTH_TABLE_MAX", -1)  # BDDs from the first proposition on
    for f, a in zip(specs, tables):
        b = translate(f)
        assert b.to_hoa() == a.to_hoa(), str(f)
        assert b.deterministic == a.deterministic
        for q in range(a.num_states):
            for letter in range(1 << len(a.propositions)):
                assert b.step(q, letter) == a.step(q, letter)


def test_a_long_until_chain_has_one_state_per_suffix():
    """``r0 U (r1 U (... U r19))``: the residuals were the 2^19 disjunctions of its suffixes (refused
    as too large); ``b`` implies ``a U b``, so each is its longest suffix: 20 states, as Spot's."""
    spec = " U ".join(f"r{i}" for i in range(20))
    aut = translate(spec)
    assert aut.num_states == 20
    small = " U ".join(f"r{i}" for i in range(7))
    assert same_as_spot(small) and translate(small).num_states == spot.translate(small).num_states()


def test_twenty_ordered_goals_have_one_state_per_goal():
    """``F(r0 & F(r1 & ...))``: the residuals held every remaining tail (14 s for 20 goals); ``F(a &
    F b)`` implies ``F b``, so each is its shortest tail: 21 states, 231 transitions."""
    spec = "F(r0" + "".join(f" & F(r{i}" for i in range(1, 20)) + ")" * 20
    aut = translate(spec)
    assert (aut.num_states, aut.num_edges) == (21, 231)
    small = "F(r0" + "".join(f" & F(r{i}" for i in range(1, 6)) + ")" * 6
    assert same_as_spot(small) and same_as_spot("F(a & F(b & F c)) | F c | (b U F(a & F c))")


def test_satisfiable_and_equivalent_over_many_propositions():
    n = 24
    each = " & ".join(f"G !r{i}" for i in range(n))
    whole = "G !(" + " | ".join(f"r{i}" for i in range(n)) + ")"
    assert equivalent(each, whole)
    assert not equivalent(each, "G !(" + " | ".join(f"r{i}" for i in range(n - 1)) + ")")
    assert is_satisfiable(AVOID)
    assert not is_satisfiable(AVOID + " & G !r0")


@pytest.mark.parametrize("spec", [" & ".join(f"F p{i}" for i in range(25)),
                                  " & ".join(f"G F p{i}" for i in range(20))], ids=["F25", "GF20"])
def test_an_inherently_exponential_automaton_is_refused_at_once(spec):
    """3^25 transitions (2^25 states) / 2^20 transitions: no letter encoding helps; a clear error."""
    t0 = time.perf_counter()
    with pytest.raises(SpecError, match="too large for an explicit automaton"):
        translate(spec)
    assert time.perf_counter() - t0 < 20  # was over 90 s and gigabytes


def test_a_plan_over_thirty_regions_is_the_shortest_safe_path():
    """``F r0 & G !r1 & ... & G !r29`` on a grid: the product's lasso reaches r0 as soon as BFS around
    the forbidden cells does, then loops (two moves) on allowed cells."""
    rng = np.random.default_rng(5)
    nx = ny = 12
    occ = np.zeros((nx, ny), dtype=bool)
    cells = [tuple(int(v) for v in c) for c in np.argwhere(~occ)]
    pick = [cells[k] for k in rng.choice(len(cells), size=31, replace=False)]
    start, targets = pick[0], pick[1:]
    regions = {f"r{k}": Region(f"r{k}", Box(i + 0.1, i + 0.9, j + 0.1, j + 0.9))
               for k, (i, j) in enumerate(targets)}
    spec = "F r0 & " + " & ".join(f"G !r{k}" for k in range(1, 30))
    gm = GridMap(occ, 1.0)
    sc = Scenario(name="thirty", grid_map=gm, inflate_radius=0.0, inflated_map=gm,
                  start=(start[0] + 0.5, start[1] + 0.5), regions=regions, spec=spec)
    ts = build_transition_system(sc)
    res = search_product(ts, translate(spec, ts.propositions))
    forbidden = set(targets[1:])
    dist = {start: 0}
    todo = deque([start])
    while todo:
        i, j = todo.popleft()
        for c in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= c[0] < nx and 0 <= c[1] < ny and c not in forbidden and c not in dist:
                dist[c] = dist[i, j] + 1
                todo.append(c)
    assert targets[0] in dist  # the seed gives a reachable goal
    path = [tuple(int(v) for v in ts.cells[k]) for k in res.nodes]
    assert path.index(targets[0]) == dist[targets[0]]
    assert len(path) - 1 == dist[targets[0]] + 2 and path[-1] == path[res.loop_start]
    assert not forbidden & set(path)
