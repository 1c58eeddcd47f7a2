"""Product search against independent oracles.

Oracles: Spot's automata (``spot.translate``) in an explicit product built here with plain
dictionaries from the occupancy grid (not from our transition system's arrays), brute-force
breadth-first search on it, and a direct recursive LTL evaluator on lasso words.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

spot = pytest.importorskip("spot")
import buddy  # noqa: E402  (ships with spot)

from tlnav_lib import Box, GridMap, NoPlanError, Region, Scenario, build_transition_system, paper_scenario  # noqa: E402
from tlnav_lib.planning.product import build_product_graph, plan_reference, search_product  # noqa: E402

PROPS = ("g1", "g2", "g3")

COSAFE_SPECS = [
    "F g1",
    "F g1 & F g2",
    "F(g1 & F g2)",
    "!g2 U g1",
    "F g1 & F g2 & F g3",
    "F(g1 & F(g2 & F g3))",
    "(F g1 | F g2) & F g3",
    "F g1 & G !obstacle",
]
GENERAL_SPECS = [
    "G F g1",
    "G F g1 & G F g2",
    "F G g1",
    "G(g1 -> F g2) & F g1",
    "G !g3 & G F g1",
    "G F g1 & G F g2 & G !g3",
    "F g1 & G F g2",
    "G F g1 & G F g2 & G F g3",
]


# ------------------------------------------------------------------------------ fixtures
def random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    nx, ny = rng.integers(6, 11, size=2)
    occ = rng.random((nx, ny)) < 0.25
    free = np.argwhere(~occ)
    pick = free[rng.choice(len(free), size=min(4, len(free)), replace=False)]
    start = tuple(pick[0] + 0.5)
    regions = {}
    for name, (i, j) in zip(PROPS, pick[1:]):
        w, h = rng.integers(0, 2, size=2)  # 1 or 2 cells wide / high
        regions[name] = Region(name, Box(i + 0.2, i + w + 0.8, j + 0.2, j + h + 0.8))
    gm = GridMap(occ, 1.0)
    return Scenario(name=f"random{seed}", grid_map=gm, inflate_radius=0.0, inflated_map=gm,
                    start=start, regions=regions, spec="F g1")


class SpotAutomaton:
    """Spot automaton seen through tlnav's Automaton interface (letters over ``propositions``)."""

    def __init__(self, text: str, propositions):
        f = spot.formula(text)
        self.cosafe = f.is_syntactic_guarantee()
        opts = ("deterministic", "complete") if self.cosafe else ()
        self.a = spot.translate(f, *opts)
        self.propositions = tuple(propositions)
        self.num_states = self.a.num_states()
        self.initial = self.a.get_init_state_number()
        self.num_acceptance_sets = self.a.num_sets()
        self._var = {p: buddy.bdd_ithvar(self.a.register_ap(p)) for p in self.propositions}
        self._cache = {}
        self.final = frozenset(q for q in range(self.num_states) if self.cosafe and self._universal(q))

    def _universal(self, q):
        b = spot.automaton(self.a.to_str("hoa"))
        b.set_init_state(q)
        return spot.complement(b).is_empty()

    def step(self, q, letter):
        if (q, letter) not in self._cache:
            m = buddy.bddtrue
            for k, p in enumerate(self.propositions):
                m = m & (self._var[p] if letter >> k & 1 else buddy.bdd_not(self._var[p]))
            self._cache[q, letter] = tuple(
                (e.dst, sum(1 << s for s in e.acc.sets()))
                for e in self.a.out(q) if (e.cond & m) != buddy.bddfalse
            )
        return self._cache[q, letter]


def grid_model(sc: Scenario):
    """Neighbours and labels straight from the occupancy grid (independent of TransitionSystem)."""
    occ = sc.inflated_map.occupied
    nx, ny = occ.shape
    free = {(i, j) for i in range(nx) for j in range(ny) if not occ[i, j]}
    nbrs = {}
    for i, j in free:
        nb = [c for c in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)) if c in free]
        nbrs[i, j] = nb or [(i, j)]  # NuSMV's TRUE : state
    label = {c: frozenset(n for n, r in sc.regions.items()
                          if r.box.contains([c[0] + 0.5, c[1] + 0.5])[0]) for c in free}
    return nbrs, label, sc.inflated_map.cell_of(*sc.start)


def oracle_length(sc: Scenario, text: str, cosafe: bool, rest: bool = False):
    """Shortest good prefix (co-safe) or shortest accepting lasso (moves) by brute force; None if none.

    ``rest``: without a lasso, the shortest prefix after which resting is accepted (plan_reference's
    fallback; search_product itself only searches lassos of moves).
    """
    props = PROPS + ("obstacle",)
    aut = SpotAutomaton(text, props)
    nbrs, label, s0 = grid_model(sc)

    def letter(c):
        return sum(1 << k for k, p in enumerate(props) if p in label[c])

    init = [(s0, q) for q, _ in aut.step(aut.initial, letter(s0))]

    def succ(state):
        c, q = state
        for c2 in nbrs[c]:
            for q2, acc in aut.step(q, letter(c2)):
                yield (c2, q2), acc

    dist = {v: 0 for v in init}
    todo = deque(init)
    while todo:
        u = todo.popleft()
        for w, _ in succ(u):
            if w not in dist:
                dist[w] = dist[u] + 1
                todo.append(w)
    if cosafe:
        assert aut.cosafe
        hits = [d for (c, q), d in dist.items() if q in aut.final]
        return min(hits) if hits else None
    full = (1 << aut.num_acceptance_sets) - 1
    best = None
    for v, dv in dist.items():
        seen = {}
        frontier = [(w, acc) for w, acc in succ(v)]
        depth = 1
        found = None
        while frontier and found is None:
            nxt = []
            for w, m in frontier:
                if (w, m) in seen:
                    continue
                seen[w, m] = depth
                if w == v and m == full:
                    found = depth
                    break
                nxt += [(x, m | a) for x, a in succ(w)]
            frontier = nxt
            depth += 1
        if found is not None and (best is None or dv + found < best):
            best = dv + found
    if best is None and rest:
        # no cycle of moves: the shortest prefix after which staying in its last cell for ever
        # (reading that cell's letter for ever) is accepted
        rests = [d for (c, q), d in dist.items() if accepts_forever(aut, q, letter(c))]
        return min(rests) if rests else None
    return best


def accepts_forever(aut, q, a) -> bool:
    """Whether ``aut`` accepts the one-letter word ``a^ω`` from ``q`` (brute force on (state, marks))."""
    full = (1 << aut.num_acceptance_sets) - 1
    reach, todo = {q}, [q]
    while todo:
        u = todo.pop()
        for w, _ in aut.step(u, a):
            if w not in reach:
                reach.add(w)
                todo.append(w)
    for v in reach:
        seen, todo = set(), [(w, m) for w, m in aut.step(v, a)]
        while todo:
            w, m = todo.pop()
            if w == v and m == full:
                return True
            if (w, m) in seen:
                continue
            seen.add((w, m))
            todo += [(x, m | b) for x, b in aut.step(w, a)]
    return False


# ------------------------------------------------------------------------------ LTL evaluator
def holds(f, word, loop):
    """Set of positions of the lasso word (``word[k]`` = set of props) where spot formula ``f`` holds.

    Positions ``0..M-1``; the successor of ``M-1`` is ``loop``. Fixpoints for U/R/F/G/W/M.
    """
    m = len(word)
    nxt = [k + 1 if k + 1 < m else loop for k in range(m)]
    pos = frozenset(range(m))

    def pre(s):
        return frozenset(k for k in range(m) if nxt[k] in s)

    def lfp(fn):
        s = frozenset()
        while True:
            t = fn(s)
            if t == s:
                return s
            s = t

    def gfp(fn):
        s = pos
        while True:
            t = fn(s)
            if t == s:
                return s
            s = t

    def ev(g):
        k = g.kind()
        if k == spot.op_tt:
            return pos
        if k == spot.op_ff:
            return frozenset()
        if k == spot.op_ap:
            return frozenset(i for i in range(m) if g.ap_name() in word[i])
        ch = [g[i] for i in range(g.size())]
        if k == spot.op_Not:
            return pos - ev(ch[0])
        if k == spot.op_And:
            out = pos
            for c in ch:
                out &= ev(c)
            return out
        if k == spot.op_Or:
            out = frozenset()
            for c in ch:
                out |= ev(c)
            return out
        if k == spot.op_Implies:
            return (pos - ev(ch[0])) | ev(ch[1])
        if k == spot.op_Equiv:
            a, b = ev(ch[0]), ev(ch[1])
            return (a & b) | ((pos - a) & (pos - b))
        if k == spot.op_X:
            return pre(ev(ch[0]))
        if k == spot.op_F:
            b = ev(ch[0])
            return lfp(lambda s: b | pre(s))
        if k == spot.op_G:
            a = ev(ch[0])
            return gfp(lambda s: a & pre(s))
        a, b = ev(ch[0]), ev(ch[1])
        if k == spot.op_U:
            return lfp(lambda s: b | (a & pre(s)))
        if k == spot.op_W:
            return gfp(lambda s: b | (a & pre(s)))
        if k == spot.op_R:
            return gfp(lambda s: b & (a | pre(s)))
        if k == spot.op_M:
            return lfp(lambda s: b & (a | pre(s)))
        raise AssertionError(f"operator {g.kind()} not handled")

    return ev(f)


def satisfies(text, labels, loop):
    return 0 in holds(spot.formula(text), labels, loop)


def check_path(sc: Scenario, plan, text: str):
    """Independent checks of a plan: start, 4-connected, free cells, formula holds."""
    occ = sc.inflated_map.occupied
    cells = [tuple(c) for c in plan.cells]
    assert cells[0] == sc.inflated_map.cell_of(*sc.start)
    for a, b in zip(cells, cells[1:]):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 or a == b
    for i, j in cells:
        assert not occ[i, j]
    assert np.allclose(plan.path, np.asarray(cells) + 0.5)
    _, label, _ = grid_model(sc)
    word = [label[c] for c in cells]
    if plan.loop_start is None and not plan.cosafe:
        # no cycle of moves: the plan rests in its last cell for ever
        assert satisfies(text, word, len(word) - 1)
    elif plan.loop_start is None:
        # a good prefix: every continuation satisfies the formula; try a few continuations
        for tail in (word[-1], frozenset(), frozenset(PROPS)):
            assert satisfies(text, word + [tail], len(word))
    else:
        assert cells[plan.loop_start] == cells[-1]
        assert satisfies(text, word[:-1], plan.loop_start)


# ------------------------------------------------------------------------------ tests
def test_evaluator_sanity():
    w = [frozenset(), frozenset({"g1"}), frozenset({"g2"})]
    assert satisfies("F g1", w, 1)
    assert satisfies("G F g2", w, 1)
    assert satisfies("G F g2", w, 0)
    assert not satisfies("G F g1", [frozenset({"g1"}), frozenset(), frozenset()], 1)
    assert not satisfies("X g2", w, 1)
    assert not satisfies("F G g1", w, 1)
    assert satisfies("!g2 U g1", w, 2)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("engine", ["compiled", "networkx"])
def test_shortest_lengths_match_spot_oracle(seed, engine):
    sc = random_scenario(seed)
    ts = build_transition_system(sc)
    rng = np.random.default_rng(100 + seed)
    specs = [COSAFE_SPECS[i] for i in rng.choice(len(COSAFE_SPECS), 3, replace=False)]
    specs += [GENERAL_SPECS[i] for i in rng.choice(len(GENERAL_SPECS), 3, replace=False)]
    for text in specs:
        # obstacle holds at no free cell: the oracle may use that too (spot's 0 = false)
        oracle_text = str(spot.formula(text.replace("obstacle", "0")))
        cosafe = spot.formula(oracle_text).is_syntactic_guarantee()
        want = oracle_length(sc, oracle_text, cosafe, rest=True)
        if want is None:
            with pytest.raises(NoPlanError):
                plan_reference(ts, text, engine=engine)
            continue
        plan = plan_reference(ts, text, engine=engine)
        assert plan.cosafe == cosafe, text
        check_path(sc, plan, text)
        if cosafe:
            # the shortest good prefix does not depend on the (deterministic) automaton used
            assert plan.num_moves == want, (seed, text)
        else:
            # the shortest product lasso depends on the automaton (a cycle of the grid may need
            # several turns to close a cycle of the automaton): ours is a valid lasso no longer
            # than Spot's, and our search on Spot's own automaton finds exactly the brute force
            assert plan.num_moves <= want, (seed, text)
            res = search_product(ts, SpotAutomaton(oracle_text, ts.propositions), cosafe=False,
                                 engine=engine)
            if plan.loop_start is None:  # resting: no lasso of moves exists, the prefix is exact
                assert not res.nodes and plan.num_moves == want, (seed, text)
            else:
                assert len(res.nodes) - 1 == want, (seed, text)


@pytest.mark.parametrize("seed", range(8, 20))
def test_compiled_equals_networkx(seed):
    sc = random_scenario(seed)
    ts = build_transition_system(sc)
    for text in ["F g1 & F g2 & F g3", "G F g1 & G F g3", "F(g2 & F g1)", "G(g1 -> X !g1) & G F g1"]:
        res = [search_product(ts, SpotAutomaton(text, ts.propositions), engine=e)
               for e in ("compiled", "networkx")]
        assert len(res[0].nodes) == len(res[1].nodes), text
        assert (res[0].loop_start is None) == (res[1].loop_start is None)


def test_product_graph_semantics():
    sc = random_scenario(3)
    ts = build_transition_system(sc)
    aut = SpotAutomaton("G F g1", ts.propositions)
    g = build_product_graph(ts, aut)
    # initial states read the start's label; every edge reads its target cell's label
    s0 = ts.start_cell
    assert all(c == s0 for c, _ in g.graph["initial"])
    nbrs, label, _ = grid_model(sc)
    for (c, q), (c2, q2), data in g.edges(data=True):
        assert c2 in nbrs[c]
        letter = sum(1 << k for k, p in enumerate(ts.propositions) if p in label[c2])
        assert {(q2, a) for a in data["accs"]} <= set(aut.step(q, letter))


@pytest.fixture(scope="module")
def complex_ts():
    sc = paper_scenario("complex")
    return sc, build_transition_system(sc)


def test_simple_map_paper_spec():
    sc = paper_scenario("simple")
    ts = build_transition_system(sc)
    plans = [plan_reference(ts, sc.spec, engine=e) for e in ("compiled", "networkx")]
    assert plans[0].num_moves == plans[1].num_moves
    # independent oracle: scipy BFS distance from the start to the nearest g1 cell
    from scipy.sparse.csgraph import dijkstra

    d = dijkstra(ts.csr, unweighted=True, indices=ts.start_index)
    assert plans[0].num_moves == int(d[ts.states_with("g1")].min())
    assert plans[0].cosafe and plans[0].loop_start is None
    assert any("obstacle" in w and "false" in w for w in plans[0].warnings)
    check_path(sc, plans[0], sc.spec)


@pytest.mark.slow
def test_complex_any_order_and_ordered(complex_ts):
    sc, ts = complex_ts
    anyo = [plan_reference(ts, sc.spec, engine=e) for e in ("compiled", "networkx")]
    ordered = [plan_reference(ts, sc.alt_specs["ordered"], engine=e) for e in ("compiled", "networkx")]
    assert anyo[0].num_moves == anyo[1].num_moves
    assert ordered[0].num_moves == ordered[1].num_moves
    assert anyo[0].num_moves <= ordered[0].num_moves
    assert [n for n, _ in ordered[0].region_visits] == ["g1", "g2", "g3"]
    assert {n for n, _ in anyo[0].region_visits} == {"g1", "g2", "g3"}
    for p, text in ((anyo[0], sc.spec), (ordered[0], sc.alt_specs["ordered"])):
        check_path(sc, p, text)
    assert anyo[0].automaton_states >= 8  # all subsets of three goals


def test_complex_patrol_lasso(complex_ts):
    sc, ts = complex_ts
    plan = plan_reference(ts, "G F g1 & G F g3 & G !obstacle")
    assert plan.loop_start is not None and not plan.cosafe
    check_path(sc, plan, "G F g1 & G F g3")
    # the cycle goes from g1 to g3 and back: at least twice their grid distance
    from scipy.sparse.csgraph import dijkstra

    d = dijkstra(ts.csr, unweighted=True, indices=ts.states_with("g1"), min_only=True)
    assert len(plan.cycle) >= 2 * int(d[ts.states_with("g3")].min())


def test_vacuity_warning(complex_ts):
    _, ts = complex_ts
    plan = plan_reference(ts, "F(g1 U (g2 U g3))")
    msg = " ".join(plan.warnings)
    assert "does not depend on g1, g2" in msg
    assert "equivalent to F g3" in msg
    assert "did you mean F(g1 & F(g2 & F g3))?" in msg
    # no ordered-visit hint where it does not fit
    plan = plan_reference(ts, "F g3 & (g1 | !g1)")
    assert not any("did you mean" in w for w in plan.warnings)


def test_no_plan_reasons():
    occ = np.zeros((7, 5), dtype=bool)
    occ[3, :] = True  # a wall splits the map
    gm = GridMap(occ, 1.0)
    regions = {"g1": Region("g1", Box(5.2, 5.8, 2.2, 2.8)), "g2": Region("g2", Box(0.2, 0.8, 0.2, 0.8))}
    sc = Scenario(name="split", grid_map=gm, inflate_radius=0.0, inflated_map=gm, start=(1.5, 2.5),
                  regions=regions, spec="F g1")
    ts = build_transition_system(sc)
    with pytest.raises(NoPlanError, match="region g1 is not reachable from the start"):
        plan_reference(ts, "F g1 & F g2")
    with pytest.raises(NoPlanError, match="unsatisfiable"):
        plan_reference(ts, "F g2 & G !g2")
    with pytest.raises(NoPlanError, match="obstacle"):
        plan_reference(ts, "F obstacle")
    plan = plan_reference(ts, "F g2")
    assert plan.region_visits == (("g2", plan.num_moves),)


# ------------------------------------------------------------------------------ reach-avoid (issue 17)
REACH_AVOID_SPECS = [
    "F g1 & G !g2",
    "F g1 & G !g2 & G !g3",
    "F g1 & F g3 & G !g2",
    "F(g1 & F g3) & G !g2 & G !obstacle",
    "(g3 U g1) & G !g2",
]


@pytest.mark.parametrize("seed", range(20, 32))
@pytest.mark.parametrize("engine", ["compiled", "networkx"])
def test_reach_avoid_lassos_match_brute_force(seed, engine):
    # oracle: Spot's automaton in an explicit product built from the occupancy grid, BFS from
    # the start and a cycle search from every reached state; the plan checked by the evaluator
    sc = random_scenario(seed)
    ts = build_transition_system(sc)
    for text in REACH_AVOID_SPECS:
        oracle_text = str(spot.formula(text.replace("obstacle", "0")))
        want = oracle_length(sc, oracle_text, cosafe=False)
        if want is None:
            with pytest.raises(NoPlanError):
                plan_reference(ts, text, engine=engine)
            continue
        plan = plan_reference(ts, text, engine=engine)
        assert not plan.cosafe and plan.loop_start is not None
        check_path(sc, plan, text)
        # reach-avoid: shortest good prefix, then the shortest safe cycle; both automata are
        # deterministic and exact here, so the length is the oracle's
        assert plan.num_moves == want, (seed, text)
        res = search_product(ts, SpotAutomaton(oracle_text, ts.propositions), cosafe=False,
                             engine=engine)
        assert len(res.nodes) - 1 == want, (seed, text)


def test_reach_avoid_cycle_is_two_moves_to_a_safe_neighbour(complex_ts):
    sc, ts = complex_ts
    plan = plan_reference(ts, "F g1 & G !g2 & G !obstacle")
    check_path(sc, plan, "F g1 & G !g2")
    # the good prefix ends in g1's first cell; the cycle steps to a neighbour and back
    assert len(plan.cycle) == 2
    from scipy.sparse.csgraph import dijkstra

    d = dijkstra(ts.csr, unweighted=True, indices=ts.start_index)
    assert plan.num_moves == int(d[ts.states_with("g1")].min()) + 2


def test_too_big_product_is_refused_with_the_estimate(complex_ts, monkeypatch):
    from tlnav_lib.planning import product

    _, ts = complex_ts
    monkeypatch.setattr(product, "MEMORY_LIMIT_BYTES", 10**6)
    with pytest.raises(NoPlanError, match=r"too big.*4311 cells x 8 automaton states.*GiB"):
        plan_reference(ts, "F g1 & F g2 & F g3")
    with pytest.raises(NoPlanError, match="too big"):
        plan_reference(ts, "G F g1 & G F g3")


def test_lasso_work_limit_reports_its_gap(complex_ts, monkeypatch):
    from tlnav_lib.planning import product

    sc, ts = complex_ts
    exact = plan_reference(ts, "G F g1 & G F g3")
    monkeypatch.setattr(product, "LASSO_WORK_FACTOR", 0)
    plan = plan_reference(ts, "G F g1 & G F g3")
    check_path(sc, plan, "G F g1 & G F g3")
    gap = [w for w in plan.warnings if "longer than the shortest" in w]
    if plan.num_moves > exact.num_moves:
        assert gap, plan.warnings
    if gap:
        bound = int(gap[0].split("at most ")[1].split(" ")[0])
        assert exact.num_moves <= plan.num_moves <= exact.num_moves + bound


def test_many_goals_have_no_vacuous_proposition():
    from tlnav_lib.logic.automata import vacuous_propositions

    spec = " & ".join(f"F g{k}" for k in range(1, 9)) + " & G !obstacle"
    assert vacuous_propositions(spec) == ()


@pytest.mark.parametrize("seed", range(40, 46))
@pytest.mark.parametrize("greedy, direct, batch_bytes", [(0, 8, None), (4, 0, None), (0, 8, 1)])
def test_lasso_threshold_rounds_match_brute_force(seed, greedy, direct, batch_bytes, monkeypatch):
    # the threshold rounds alone (no greedy upper bound), the greedy bound with the smallest
    # steps, and one anchor per pass: each exact against the brute-force lasso on Spot's automaton
    from tlnav_lib.planning import lasso as product  # the lasso search's knobs live in planning.lasso

    monkeypatch.setattr(product, "_GREEDY_TRIES", greedy)
    monkeypatch.setattr(product, "_DIRECT_SLACK", direct)
    if batch_bytes is not None:
        monkeypatch.setattr(product, "_BATCH_BYTES", batch_bytes)
    sc = random_scenario(seed)
    ts = build_transition_system(sc)
    for text in GENERAL_SPECS:
        want = oracle_length(sc, text, cosafe=False)
        res = search_product(ts, SpotAutomaton(text, ts.propositions), cosafe=False)
        if want is None:
            assert not res.nodes, (seed, text)
            continue
        assert len(res.nodes) - 1 == want, (seed, text)
        assert res.optimality_gap == 0
        assert res.nodes[res.loop_start] == res.nodes[-1]


def test_bfs_tree_matches_csgraph():
    from scipy.sparse import random as sparse_random
    from scipy.sparse.csgraph import dijkstra

    from tlnav_lib.planning.lasso import _FAR, _bfs_tree

    for seed in range(5):
        g = sparse_random(300, 300, density=0.01, random_state=seed, format="csr")
        sources = [0, 7, 123]
        dist, parent = _bfs_tree(g.indptr.astype(np.int64), g.indices.astype(np.int64), sources)
        want = dijkstra(g, unweighted=True, indices=sources, min_only=True)
        assert np.array_equal(np.where(np.isfinite(want), want, _FAR).astype(np.int64), dist)
        tree = parent >= 0
        assert np.all(dist[tree] == dist[parent[tree]] + 1)
        assert np.all(g[parent[tree], np.flatnonzero(tree)] != 0)
