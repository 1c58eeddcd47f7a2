"""Product of the transition system with the spec's Büchi automaton, and the shortest counterexample.

This replaces the NuSMV call of the paper: NuSMV checks ``! spec`` on the grid model and prints a
counterexample, i.e. a run of the grid that satisfies ``spec``. We build the product of the
4-connected grid transition system with a transition-based generalized Büchi automaton of ``spec``
and search it directly for the *shortest* such run.

Semantics (the same as NuSMV's): a run ``s0 s1 s2 ...`` of the transition system is read by the
automaton letter by letter, starting with the label of ``s0`` read from the automaton's initial
state. A product state ``(cell, q)`` means "the robot is at ``cell`` and the automaton is in ``q``
after reading the labels of every cell visited so far, this one included". So

* the initial product states are ``(s0, q)`` for every ``q`` in ``step(initial, L(s0))``;
* ``(s, q) -> (s', q')`` is a product edge iff ``s -> s'`` is a move of the grid and
  ``q' in step(q, L(s'))``; the edge carries that automaton edge's acceptance marks.

A cell without any move (an isolated free cell) stays where it is, as NuSMV's ``TRUE : state``
default does, so every run is infinite.

Results:

* co-safe spec: the fewest moves from the start to a product state whose automaton state is in
  ``Automaton.final`` (every continuation is accepted); ``loop_start`` is ``None``.
* general spec: the lasso ``prefix + cycle`` with the fewest total moves ``|prefix| + |cycle|``
  whose cycle carries every acceptance mark. The path lists the prefix, then the cycle, and ends
  with the cell the cycle started at (as NuSMV's trace does); ``loop_start`` is the index of that
  cell's first occurrence, so ``cells[loop_start] == cells[-1]``. Among lassos of equal total
  length the compiled engine returns its greedy upper bound when that is already shortest, else
  the first cycle its search closes (ties: the cycle start of shortest prefix, then of lowest
  product-state index); the tie-break is deterministic.
  "Shortest" is over lassos of the product with the automaton used: a grid cycle that needs
  several turns to close a cycle of the automaton counts all those turns, so another automaton of
  the same formula may give a different length (the good prefixes of co-safe specs do not have
  this issue: the co-safe automata are deterministic and ``final`` is exact).

Two engines give the same lengths: ``"networkx"`` builds the explicit product graph
(:func:`build_product_graph`, readable reference) and ``"compiled"`` runs breadth-first searches
with numpy frontier expansion on the CSR adjacency and per-(state, letter) successor tables
(:mod:`tlnav_lib.planning.lasso`).
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np
from scipy.sparse import csgraph

from ..errors import ConfigError, NoPlanError, UnknownPropositionError
from ..logic import automata, ltl
from ..logic.ltl import OBSTACLE
from .lasso import _COMPLETION_MAX_SETS, SearchResult, _adjacency, _search_compiled, letter_map
from .reference import ReferencePlan

if TYPE_CHECKING:
    import networkx as nx

    from ..logic.automata import Automaton
    from .transition_system import TransitionSystem

__all__ = [
    "ENGINES", "MEMORY_LIMIT_BYTES", "ReferencePlan", "SearchResult", "letter_map", "build_product_graph",
    "LASSO_WORK_FACTOR", "product_memory_estimate", "MAX_ACCEPTANCE_SETS", "search_product",
    "region_visits", "plan_reference",
]

ENGINES = ("compiled", "networkx")

#: Memory budget of a product search, bytes: a product whose estimate
#: (:func:`product_memory_estimate`) exceeds it is refused up front with a NoPlanError.
MEMORY_LIMIT_BYTES = 4 * 2**30
#: Augmented states (product state x acceptance marks seen) that the lasso search may touch,
#: as a multiple of the augmented accepting part; past it the best lasso found is returned with
#: its proven gap to the shortest (see ``tlnav_lib.planning.lasso._lasso_compiled``).
LASSO_WORK_FACTOR = 40


# --------------------------------------------------------------------------------------------
# the explicit product graph (reference engine)


def build_product_graph(ts: TransitionSystem, aut: Automaton) -> nx.DiGraph:
    """The reachable product of the transition system and the automaton as a networkx graph.

    Parameters
    ----------
    ts : TransitionSystem
    aut : Automaton

    Returns
    -------
    networkx.DiGraph
        Nodes ``(cell, q)`` (``cell = (i, j)``) with attribute ``final`` (``q`` in
        ``aut.final``); edges carry ``accs``, the tuple of acceptance bitmasks of the automaton
        edges realising them (several automaton edges may join the same two states).
        ``G.graph["initial"]`` lists the initial product states ``(s0, q)``, ``q`` in
        ``step(initial, L(s0))``; ``G.graph["num_acceptance_sets"]`` is copied from ``aut``.
        See the module docstring for the semantics.
    """
    import networkx as nx  # the reference engine only: the compiled one needs no graph objects

    letters = letter_map(ts, aut)
    cells = [tuple(int(v) for v in c) for c in np.asarray(ts.cells)]
    indptr, indices = _adjacency(ts)
    final = frozenset(getattr(aut, "final", ()) or ())
    s0 = int(ts.start_index)
    initial = sorted({(s0, q) for q, _ in aut.step(aut.initial, int(letters[s0]))})
    g = nx.DiGraph()
    g.graph["initial"] = [(cells[k], q) for k, q in initial]
    g.graph["num_acceptance_sets"] = int(aut.num_acceptance_sets)
    seen = set(initial)
    todo = deque(initial)
    for k, q in initial:
        g.add_node((cells[k], q), final=q in final, index=k)
    while todo:
        k, q = todo.popleft()
        for k2 in indices[indptr[k] : indptr[k + 1]]:
            k2 = int(k2)
            for q2, acc in aut.step(q, int(letters[k2])):
                u, v = (cells[k], q), (cells[k2], q2)
                if (k2, q2) not in seen:
                    seen.add((k2, q2))
                    todo.append((k2, q2))
                    g.add_node(v, final=q2 in final, index=k2)
                if g.has_edge(u, v):
                    accs = g.edges[u, v]["accs"]
                    if acc not in accs:
                        g.edges[u, v]["accs"] = accs + (acc,)
                else:
                    g.add_edge(u, v, accs=(acc,))
    return g


def _bfs_layers(g, sources):
    """Breadth-first distances and parents on ``g`` from several sources."""
    dist = {s: 0 for s in sources}
    parent = {s: None for s in sources}
    todo = deque(sources)
    while todo:
        u = todo.popleft()
        for v in g.successors(u):
            if v not in dist:
                dist[v] = dist[u] + 1
                parent[v] = u
                todo.append(v)
    return dist, parent


def _chain(parent, v):
    out = []
    while v is not None:
        out.append(v)
        v = parent[v]
    return out[::-1]


def _search_networkx(ts, aut, cosafe: bool) -> SearchResult:
    g = build_product_graph(ts, aut)
    index = {v: d["index"] for v, d in g.nodes(data=True)}
    init = sorted(g.graph["initial"], key=lambda v: index[v])
    if cosafe:
        dist, parent = _bfs_layers(g, init)
        goals = [v for v in dist if g.nodes[v]["final"]]
        if not goals:
            return SearchResult((), None, g.number_of_nodes())
        best = min(goals, key=lambda v: dist[v])
        return SearchResult(tuple(index[v] for v in _chain(parent, best)), None, g.number_of_nodes())
    full = (1 << g.graph["num_acceptance_sets"]) - 1
    dist, parent = _bfs_layers(g, init)
    best_total, best = None, None
    for v in sorted(dist, key=lambda v: dist[v]):
        limit: int | None = None if best_total is None else best_total - dist[v] - 1
        if limit is not None and limit < 1:
            break
        cyc = _shortest_accepting_cycle(g, v, full, limit)
        if cyc is not None and (best_total is None or dist[v] + len(cyc) - 1 < best_total):
            best_total, best = dist[v] + len(cyc) - 1, (v, cyc)
    if best is None:
        return SearchResult((), None, g.number_of_nodes())
    v, cyc = best
    prefix = _chain(parent, v)
    nodes = [index[u] for u in prefix] + [index[u] for u in cyc[1:]]
    return SearchResult(tuple(nodes), len(prefix) - 1, g.number_of_nodes())


def _shortest_accepting_cycle(g, v, full, limit):
    """Shortest cycle ``v -> ... -> v`` (>= 1 move) whose edges carry every acceptance mark.

    Breadth-first search on (product state, marks seen) pairs, at most ``limit`` moves.
    Returns the list of product states from ``v`` to ``v`` or ``None``.
    """
    start = (v, -1)  # the -1 mark set keeps the start distinct from (v, 0) reached again
    parent: dict[tuple, tuple | None] = {start: None}
    frontier = [start]
    depth = 0
    while frontier and (limit is None or depth < limit):
        depth += 1
        nxt = []
        for u, marks in frontier:
            m0 = 0 if marks < 0 else marks
            for w in g.successors(u):
                for acc in g.edges[u, w]["accs"]:
                    s = (w, m0 | acc)
                    if s in parent:
                        continue
                    parent[s] = (u, marks)
                    if s == (v, full):
                        return [x for x, _ in _chain(parent, s)]
                    nxt.append(s)
        frontier = nxt
    return None


# --------------------------------------------------------------------------------------------
# the planner


def product_memory_estimate(num_cells: int, num_automaton_states: int, num_acceptance_sets: int,
                            cosafe: bool, engine: str = "compiled") -> tuple[int, int]:
    """Peak memory of a product search: ``(bytes, bytes per product state)``.

    The compiled engine keeps two int32 arrays per product state (BFS parent and distance) plus
    the widest frontier's edges; a lasso search also holds the reachable product's edge list,
    its SCC labels, the accepting part's tables, one distance array per acceptance set and, for
    at most four sets, the completion tables (two int32 per set and marks subset) with the
    layered graph they are searched on. The networkx engine stores Python objects (about 1 kB
    per product state with its edges).

    Parameters
    ----------
    num_cells : int
        States of the transition system.
    num_automaton_states : int
        States of the automaton.
    num_acceptance_sets : int
        Acceptance sets of the automaton.
    cosafe : bool
        A reachability search (True) or a lasso search (False).
    engine : {"compiled", "networkx"}
        The search engine (``ENGINES``).
    """
    k = int(num_acceptance_sets)
    if engine == "networkx":
        per = 1024
    elif cosafe:
        per = 48
    else:
        per = 320 + 16 * k + ((8 * k + 32) << k if 0 < k <= _COMPLETION_MAX_SETS else 0)
    return int(num_cells) * int(num_automaton_states) * per, per


#: Acceptance sets are bits of an int64 mask in the compiled search.
MAX_ACCEPTANCE_SETS = 62


def _check_memory(ts, aut, cosafe: bool, engine: str) -> None:
    n, nq = int(ts.csr.shape[0]), int(aut.num_states)
    k = int(aut.num_acceptance_sets)
    if k > MAX_ACCEPTANCE_SETS:
        raise NoPlanError(
            f"the spec's automaton has {k} acceptance sets (one per F/U obligation that must recur), "
            f"more than the {MAX_ACCEPTANCE_SETS} the product search supports; split the spec or use fewer "
            "nested F/G"
        )
    need, per = product_memory_estimate(n, nq, aut.num_acceptance_sets, cosafe, engine)
    if need > MEMORY_LIMIT_BYTES:
        raise NoPlanError(
            f"the product is too big to search: {n} cells x {nq} automaton states = {n * nq} "
            f"product states x {per} bytes = {need / 2**30:.1f} GiB, over the limit of "
            f"{MEMORY_LIMIT_BYTES / 2**30:.1f} GiB (tlnav_lib.planning.product.MEMORY_LIMIT_BYTES); "
            f"use fewer goals in one spec, a coarser map or a smaller region of it"
        )


def search_product(ts: TransitionSystem, aut: Automaton, *, cosafe: bool | None = None, engine: str = "compiled") -> SearchResult:
    """Shortest run of ``ts`` accepted by ``aut`` (see the module docstring for the semantics).

    Parameters
    ----------
    ts : TransitionSystem
    aut : Automaton
        Anything with ``propositions``, ``num_states``, ``initial``, ``num_acceptance_sets``,
        ``step(q, letter)`` and, for co-safe search, ``final``.
    cosafe : bool, optional
        Search a shortest good prefix (``True``) or a shortest accepting lasso (``False``).
        Defaults to ``aut.cosafe``.
    engine : {"compiled", "networkx"}

    Returns
    -------
    SearchResult
        ``nodes`` = TS node indices of the path (empty if there is none), ``loop_start``,
        ``optimality_gap`` (0 unless the lasso search hit its work limit).

    Raises
    ------
    NoPlanError
        The product's memory estimate exceeds :data:`MEMORY_LIMIT_BYTES` (checked before any
        allocation; the message gives the estimate).
    """
    if cosafe is None:
        cosafe = bool(aut.cosafe)
    if engine in ENGINES:
        _check_memory(ts, aut, cosafe, engine)
    if engine == "compiled":
        return _search_compiled(ts, aut, cosafe, LASSO_WORK_FACTOR)
    if engine == "networkx":
        return _search_networkx(ts, aut, cosafe)
    raise ConfigError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")


def _constant_propositions(ts, atoms) -> dict:
    """Propositions of ``atoms`` that hold at no TS node (-> False) or at every node (-> True)."""
    labels = np.asarray(ts.labels, dtype=np.int64)
    out = {}
    for name in sorted(atoms):
        if name not in ts.propositions:
            continue
        bit = (labels >> ts.propositions.index(name)) & 1
        if not bit.any():
            out[name] = False
        elif bit.all():
            out[name] = True
    return out


def _ordered_suggestion(f):
    """``f`` with every ``a U b`` read as "a, then later b" (``a & F b``), or ``None`` if no ``U``.

    ``F(g1 U (g2 U g3))`` -> ``F(g1 & F(g2 & F g3))``: the ordered visit the paper meant.
    """
    if not _has_until(f):
        return None

    def rw(g):
        if g.op == "U":
            a, b = (rw(c) for c in g.children)
            return ltl.Formula("&", (a, ltl.Formula("F", (b,))))
        if not g.children:
            return g
        return ltl.Formula(g.op, tuple(rw(c) for c in g.children))

    return rw(f)


def _has_until(f) -> bool:
    return f.op == "U" or any(_has_until(c) for c in f.children)


def _tidy(f):
    """Fold ``F F a`` -> ``F a`` and ``G G a`` -> ``G a`` (substitution can leave them)."""
    if not f.children:
        return f
    kids = tuple(_tidy(c) for c in f.children)
    if f.op in ("F", "G") and kids[0].op == f.op:
        return kids[0]
    return ltl.Formula(f.op, kids, f.name)


def _vacuity_warnings(f) -> list[str]:
    """Warn about propositions the spec's language does not depend on (``vacuous_propositions``)."""
    vac = automata.vacuous_propositions(f)
    if not vac:
        return []
    values: dict[str, list[str]] = {}
    for name, value in vac:
        values.setdefault(name, []).append(value)
    names = sorted(values)
    # a constant that leaves the language unchanged may replace the proposition
    g = _tidy(f.substitute({name: values[name][0] == "true" for name in names}))
    msg = f"the plan does not depend on {', '.join(names)}: {f} is equivalent to {g}"
    hint = _ordered_suggestion(f)
    if hint is not None and hint != f and not automata.vacuous_propositions(hint):
        msg += f"; did you mean {hint}?"
    return [msg]


def _no_plan_reason(ts, f, g, constants) -> str:
    """Explain why no run satisfies ``f`` (``g`` = ``f`` simplified on the map)."""
    _, comp = csgraph.connected_components(ts.csr, directed=True, connection="weak")
    reach = comp == comp[ts.start_index]
    reasons = []
    labels = np.asarray(ts.labels, dtype=np.int64)
    si, sj = ts.start_cell
    for name in sorted(f.atoms()):
        if name == OBSTACLE or name not in ts.propositions:
            continue
        has = ((labels >> ts.propositions.index(name)) & 1).astype(bool)
        if not has.any():
            reasons.append(f"region {name} has no free cell on the inflated map")
        elif not (has & reach).any():
            reasons.append(
                f"region {name} is not reachable from the start cell [{si}, {sj}] on the inflated "
                f"map (its {int(has.sum())} free cell(s) lie in another connected component)"
            )
    if reasons:
        return f"no path satisfies {f}: " + "; ".join(reasons)
    return f"no path of the transition system from the start cell [{si}, {sj}] satisfies {f}"


def region_visits(ts: TransitionSystem, nodes: Sequence[int], names: Iterable[str]) -> tuple:
    """(name, index) of each proposition in ``names`` visited along ``nodes``, by first entry.

    Parameters
    ----------
    ts : TransitionSystem
        The transition system the path runs on.
    nodes : sequence of int
        State numbers along the path.
    names : iterable of str
        The propositions looked for.
    """
    labels = np.asarray(ts.labels, dtype=np.int64)[list(nodes)]
    out = []
    for name in names:
        if name not in ts.propositions:
            continue
        hit = np.flatnonzero((labels >> ts.propositions.index(name)) & 1)
        if hit.size:
            out.append((name, int(hit[0])))
    return tuple(sorted(out, key=lambda t: (t[1], t[0])))


def plan_reference(ts: TransitionSystem, spec: str | ltl.Formula, *, engine: str = "compiled") -> ReferencePlan:
    """Shortest grid path of ``ts`` that satisfies the LTL ``spec`` (the paper's LTL stage).

    Parameters
    ----------
    ts : TransitionSystem
        Grid transition system on the inflated map (:func:`~tlnav_lib.planning.transition_system.build_transition_system`).
    spec : str or ltl.Formula
        LTL over ``ts.propositions`` (region names and ``obstacle``).
    engine : {"compiled", "networkx"}
        Fast numpy search or the explicit networkx product (same lengths).

    Returns
    -------
    ReferencePlan

    Raises
    ------
    SpecSyntaxError, UnknownPropositionError
        The spec does not parse or names an undefined proposition.
    NoPlanError
        The spec is unsatisfiable, a region it needs is unreachable, or no run satisfies it.

    Notes
    -----
    Before translating, propositions that hold at no state (``obstacle``: wall cells are not
    states) are replaced by false, and those that hold at every state by true. This is sound:
    every run of ``ts`` gives them that value. ``F g1 & G !obstacle`` so becomes the co-safe
    ``F g1``; the plan's ``warnings`` record the replacement.
    """
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")
    t0 = time.perf_counter()
    f = spec if not isinstance(spec, str) else ltl.parse_ltl(spec, ts.propositions)
    if isinstance(spec, str) is False:
        unknown = sorted(set(f.atoms()) - set(ts.propositions))
        if unknown:
            raise UnknownPropositionError(
                f"spec {f} names undefined proposition(s) {', '.join(unknown)} "
                f"(defined: {', '.join(ts.propositions)})"
            )
    notes = _vacuity_warnings(f)
    constants = _constant_propositions(ts, f.atoms())
    g = f.substitute(constants) if constants else f
    if constants:
        parts = [
            f"{name} holds at {'every' if v else 'no'} state of the transition system, so it "
            f"was replaced by {'true' if v else 'false'} (sound: it has that value on every run)"
            for name, v in constants.items()
        ]
        notes.append("; ".join(parts) + f": planning for {g}")
    t1 = time.perf_counter()
    aut = automata.translate(g)
    t2 = time.perf_counter()
    res = search_product(ts, aut, cosafe=bool(aut.cosafe), engine=engine) if not aut.is_empty() else None
    t3 = time.perf_counter()
    if res is None or not res.nodes:
        if not automata.is_satisfiable(f):
            raise NoPlanError(f"the specification {f} is unsatisfiable: no path can satisfy it")
        raise NoPlanError(_no_plan_reason(ts, f, g, constants))
    if res.optimality_gap:
        notes.append(
            f"the lasso search stopped at its work limit (tlnav_lib.planning.product.LASSO_WORK_FACTOR): "
            f"this lasso of {len(res.nodes) - 1} moves is at most {res.optimality_gap} moves "
            f"longer than the shortest"
        )
    nodes = list(res.nodes)
    cells = tuple(tuple(int(v) for v in ts.cells[k]) for k in nodes)
    path = np.asarray(ts.grid_map.cell_centers(np.asarray(ts.cells)[nodes]), dtype=float)
    path.setflags(write=False)
    names = [p for p in sorted(f.atoms()) if p != OBSTACLE]
    return ReferencePlan(
        spec=str(f),
        formula=f,
        cells=cells,
        path=path,
        loop_start=res.loop_start,
        region_visits=region_visits(ts, nodes, names),
        cosafe=bool(aut.cosafe),
        automaton_states=int(aut.num_states),
        product_states_explored=int(res.explored),
        warnings=tuple(notes),
        timings={"translate_s": t2 - t1, "search_s": t3 - t2, "ltl_s": time.perf_counter() - t0},
    )
