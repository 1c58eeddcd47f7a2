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
with numpy frontier expansion on the CSR adjacency and per-(state, letter) successor tables.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence, TYPE_CHECKING

import numpy as np
from scipy.sparse import csgraph, csr_matrix

from ..logic import automata, ltl
from ..errors import ConfigError, NoPlanError, UnknownPropositionError
from ..logic.ltl import OBSTACLE
from .reference import ReferencePlan

if TYPE_CHECKING:
    from ..logic.automata import Automaton
    from .transition_system import TransitionSystem
    import networkx as nx

__all__ = [
    "ENGINES", "MEMORY_LIMIT_BYTES", "ReferencePlan", "SearchResult", "letter_map", "build_product_graph",
    "LASSO_WORK_FACTOR", "product_memory_estimate", "MAX_ACCEPTANCE_SETS", "search_product",
    "region_visits", "plan_reference",
]

ENGINES = ("compiled", "networkx")

#: Memory budget of a product search, bytes: a product whose estimate
#: (:func:`product_memory_estimate`) exceeds it is refused up front with a NoPlanError.
MEMORY_LIMIT_BYTES = 4 * 2**30


@dataclass(frozen=True)
class SearchResult:
    """Raw result of a product search: TS node indices of the path and the loop start."""

    nodes: tuple
    loop_start: int | None
    explored: int
    optimality_gap: int = 0  # moves the lasso may exceed the shortest by (0: exact)


# --------------------------------------------------------------------------------------------
# letters and successor tables


def letter_map(ts: TransitionSystem, aut: Automaton) -> np.ndarray:
    """Automaton letter read at each TS node.

    Parameters
    ----------
    ts : TransitionSystem
        Its ``labels`` are bitmasks over ``ts.propositions``.
    aut : Automaton
        Its letters are bitmasks over ``aut.propositions``.

    Returns
    -------
    ndarray of int, shape (n,)
        ``letters[k]`` = the automaton letter of TS node ``k``.
    """
    ts_props = tuple(ts.propositions)
    unknown = [p for p in aut.propositions if p not in ts_props]
    if unknown:
        raise UnknownPropositionError(
            f"the automaton uses proposition(s) {', '.join(unknown)} that the transition system "
            f"does not define (defined: {', '.join(ts_props)})"
        )
    labels = np.asarray(ts.labels, dtype=np.int64)
    letters = np.zeros_like(labels)
    for bit, name in enumerate(aut.propositions):
        letters |= ((labels >> ts_props.index(name)) & 1) << bit
    return letters


def _adjacency(ts):
    """CSR arrays ``(indptr, indices)`` of the TS with a self-loop on cells without any move."""
    csr = ts.csr.tocsr()
    n = csr.shape[0]
    indptr = np.asarray(csr.indptr, dtype=np.int64)
    indices = np.asarray(csr.indices, dtype=np.int64)
    deg = np.diff(indptr)
    if np.all(deg > 0):
        return indptr, indices
    # NuSMV's `TRUE : state`: an isolated cell keeps its state.
    new_deg = np.where(deg > 0, deg, 1)
    new_indptr = np.concatenate([[0], np.cumsum(new_deg)]).astype(np.int64)
    new_indices = np.empty(int(new_indptr[-1]), dtype=np.int64)
    src = np.repeat(np.arange(n, dtype=np.int64), deg)
    new_indices[new_indptr[src] + np.arange(indices.size) - indptr[src]] = indices
    isolated = np.flatnonzero(deg == 0)
    new_indices[new_indptr[isolated]] = isolated
    return new_indptr, new_indices


class _Tables:
    """Per-(automaton state, letter class) successor tables of the product.

    Most cells share a few labels (usually the empty one), so letters are grouped in classes:
    ``cls[k]`` is the class of TS node ``k`` and ``succ_q[q, c, m]`` (``-1`` padded) /
    ``succ_acc[q, c, m]`` list the automaton successors and their acceptance bitmasks.
    """

    def __init__(self, ts, aut):
        self.n = int(ts.csr.shape[0])
        self.nq = int(aut.num_states)
        self.num_sets = int(aut.num_acceptance_sets)
        self.full = (1 << self.num_sets) - 1
        letters = letter_map(ts, aut)
        self.class_letters, self.cls = np.unique(letters, return_inverse=True)
        self.cls = self.cls.astype(np.int64)
        steps = [[aut.step(q, int(a)) for a in self.class_letters] for q in range(self.nq)]
        width = max([len(s) for row in steps for s in row] + [1])
        nc = len(self.class_letters)
        self.succ_q = np.full((self.nq, nc, width), -1, dtype=np.int64)
        self.succ_acc = np.zeros((self.nq, nc, width), dtype=np.int64)
        for q, row in enumerate(steps):
            for c, succ in enumerate(row):
                for m, (q2, acc) in enumerate(succ):
                    self.succ_q[q, c, m] = q2
                    self.succ_acc[q, c, m] = acc
        self.indptr, self.indices = _adjacency(ts)
        self.cells = ts.cells
        s0 = int(ts.start_index)
        c0 = int(self.cls[s0])
        self.initial = np.unique(
            [int(q2) * self.n + s0 for q2 in self.succ_q[aut.initial, c0] if q2 >= 0]
        ).astype(np.int64)
        self.final = np.zeros(self.nq, dtype=bool)
        for q in getattr(aut, "final", ()) or ():
            self.final[q] = True

    def expand(self, states: np.ndarray):
        """All product edges out of ``states`` (product indices ``q * n + k``).

        Returns
        -------
        pos, dst, acc : ndarray of int, shape (E,)
            For each edge: the position in ``states`` of its source, its target product index
            and its acceptance bitmask.
        """
        n = self.n
        k = states % n
        q = states // n
        starts = self.indptr[k]
        deg = self.indptr[k + 1] - starts
        total = int(deg.sum())
        if total == 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, empty
        first = np.repeat(np.cumsum(deg) - deg, deg)
        offs = np.arange(total, dtype=np.int64) - first + np.repeat(starts, deg)
        nb = self.indices[offs]
        src = np.repeat(np.arange(states.size, dtype=np.int64), deg)
        qrep = np.repeat(q, deg)
        c = self.cls[nb]
        q2 = self.succ_q[qrep, c]  # (E, M)
        acc = self.succ_acc[qrep, c]
        ok = q2 >= 0
        width = q2.shape[1]
        dst = (q2 * n + nb[:, None])[ok]
        src = np.broadcast_to(src[:, None], (total, width))[ok]
        return src, dst, acc[ok]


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
    parent = {start: None}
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
# compiled engine


def _search_compiled(ts, aut, cosafe: bool) -> SearchResult:
    t = _Tables(ts, aut)
    size = t.nq * t.n
    dtype = np.int32 if size < 2**31 - 1 else np.int64
    parent = np.full(size, -2, dtype=dtype)  # -2 = not reached, -1 = initial
    dist = np.full(size, -1, dtype=dtype)
    frontier = t.initial
    parent[frontier] = -1
    dist[frontier] = 0
    depth = 0
    explored = int(frontier.size)
    while frontier.size:
        if cosafe:
            hit = frontier[t.final[frontier // t.n]]
            if hit.size:
                nodes = _trace(parent, int(hit.min()))
                return SearchResult(tuple(int(p % t.n) for p in nodes), None, explored)
        pos, dst, _ = t.expand(frontier)
        new = parent[dst] == -2
        dst, pos = dst[new], pos[new]
        # dedupe without sorting: write each edge's number, keep the edges whose write survived
        edge = np.arange(dst.size, dtype=parent.dtype)
        parent[dst] = edge
        keep = parent[dst] == edge
        dst = dst[keep]
        parent[dst] = frontier[pos[keep]]
        dist[dst] = depth + 1
        depth += 1
        explored += int(dst.size)
        frontier = dst
    if cosafe:
        return SearchResult((), None, explored)
    return _lasso_compiled(t, parent, dist, explored)


def _trace(parent, p):
    out = [p]
    while parent[p] >= 0:
        p = int(parent[p])
        out.append(p)
    return out[::-1]


def _csr_expand(indptr, indices, states):
    """Edges out of ``states`` in a CSR graph: (position in ``states`` of the source, edge slot)."""
    starts = indptr[states]
    deg = indptr[states + 1] - starts
    total = int(deg.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    first = np.repeat(np.cumsum(deg) - deg, deg)
    slot = np.arange(total, dtype=np.int64) - first + np.repeat(starts, deg)
    return np.repeat(np.arange(states.size, dtype=np.int64), deg), slot


def _bfs_distances(graph, sources) -> np.ndarray:
    """Multi-source breadth-first distances on a CSR graph (unreached: a large int)."""
    return _bfs_tree(np.asarray(graph.indptr, dtype=np.int64), graph.indices, sources)[0]


_FAR = 1 << 40  # "unreachable" in integer distance arrays (sums of a few stay far below int64 limits)


def _bfs_tree(indptr, indices, sources):
    """Multi-source breadth-first search on CSR arrays: ``(dist, parent)``.

    ``dist`` counts moves from the nearest source (``_FAR`` if unreached); ``parent`` is the
    previous node on a shortest path (-1 at sources and unreached nodes). scipy's C traversal
    from a virtual source joined to every source (:func:`_bfs_from_root`).
    """
    n = int(indptr.size - 1)
    src = np.unique(np.asarray(sources, dtype=np.int64))
    if src.size == 0:
        return np.full(n, _FAR, dtype=np.int64), np.full(n, -1, dtype=np.int64)
    ip = np.concatenate([indptr, [indptr[-1] + src.size]])
    ix = np.concatenate([indices, src.astype(indices.dtype)])
    g = csr_matrix((np.ones(ix.size, dtype=np.float64), ix, ip), shape=(n + 1, n + 1))
    del ip, ix
    dist, parent = _bfs_from_root(g, n)
    dist = np.where(dist < _FAR, dist - 1, _FAR)[:n]
    parent = np.where(parent == n, -1, parent)[:n]
    return dist, parent


def _bfs_from_root(g, root):
    """Breadth-first search of the CSR matrix ``g`` from ``root``: ``(dist, parent)`` arrays
    (``_FAR`` / -1 where unreached, parent -1 at the root).

    scipy's traversal returns the visiting order and the tree; the order is first-in first-out,
    so the parents' positions in it never decrease, and each level ends where the parents of
    the previous level end (one binary search per level). Pointer jumping if that ever fails.
    """
    n = g.shape[0]
    order, pred = csgraph.breadth_first_order(g, root, directed=True, return_predecessors=True)
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(order.size)
    ppos = pos[pred[order[1:]]]  # position of the parent of order[1:]
    depth = np.zeros(order.size, dtype=np.int64)
    if ppos.size and np.all(ppos[1:] >= ppos[:-1]):
        ends = [1]
        while ends[-1] < order.size:
            ends.append(1 + int(np.searchsorted(ppos, ends[-1], side="left")))
        depth = np.repeat(np.arange(len(ends), dtype=np.int64), np.diff([0] + ends))
    elif ppos.size:
        up = np.concatenate([[-1], ppos])
        depth = (up >= 0).astype(np.int64)
        while True:  # pointer jumping: each round doubles the jumps
            live = up >= 0
            if not live.any():
                break
            u = np.maximum(up, 0)
            depth = depth + np.where(live, depth[u], 0)
            up = np.where(live, up[u], -1)
    dist = np.full(n, _FAR, dtype=np.int64)
    dist[order] = depth
    parent = np.full(n, -1, dtype=np.int64)
    parent[order[1:]] = pred[order[1:]]
    return dist, parent


class _AcceptingPart:
    """The accepting strongly connected components of the reachable product, for the lasso search.

    A lasso's cycle lies inside one strongly connected component (SCC) of the product, and it is
    accepting only if that SCC's inner edges carry every acceptance mark. The states of those
    SCCs are renumbered ``0 .. m-1`` (``states[p]`` = product index) and their inner edges kept
    as CSR arrays (``indptr``, ``indices``, ``acc``): every cycle search runs on them only.

    Lower bounds on the shortest accepting cycle through each state, all from breadth-first
    searches of this graph (linear time): for every set ``i``, with ``S_i``/``T_i`` the sources
    and targets of its edges, a cycle through ``p`` has at least
    ``to_src[i][p] + 1 + from_dst[i][p]`` moves (``p -> S_i``, the marked edge, ``T_i -> p``),
    and for two sets the same with the shortest ``T_i -> S_j`` link in between, in the better
    order. On a grid (every move changes one coordinate by one) every cycle that is not a
    self-loop of an isolated cell has an even number of moves, so bounds are rounded up to even,
    and the Manhattan distance to ``p`` bounds the way back during a search. The completion
    tables (:func:`_completion_tables`) bound the rest of a cycle from any (state, marks) pair.
    """

    def __init__(self, t, dist):
        size = t.nq * t.n
        reach = np.flatnonzero(dist >= 0)
        pos, dst, acc = t.expand(reach)
        loc = np.full(size, -1, dtype=np.int64)
        loc[reach] = np.arange(reach.size)
        src, dst = pos, loc[dst]
        del loc
        adj = csr_matrix((np.ones(src.size, dtype=np.int32), (src, dst)), shape=(reach.size,) * 2)
        ncomp, comp = csgraph.connected_components(adj, directed=True, connection="strong")
        del adj
        inner = comp[src] == comp[dst]
        good = np.zeros(ncomp, dtype=bool)
        good[comp[src[inner]]] = True  # non-trivial
        for i in range(t.num_sets):
            has = np.zeros(ncomp, dtype=bool)
            hit = inner & ((acc >> i) & 1).astype(bool)
            has[comp[src[hit]]] = True
            good &= has
        keep = inner & good[comp[src]]
        member = good[comp]
        self.states = reach[member]
        self.comp = comp[member]
        m = self.m = int(self.states.size)
        renum = np.full(reach.size, -1, dtype=np.int64)
        renum[member] = np.arange(m)
        s, d, a = renum[src[keep]], renum[dst[keep]], acc[keep]
        del src, dst, acc, pos, renum
        order = np.argsort(s, kind="stable")
        s, self.indices, self.acc = s[order], d[order], a[order]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(s, minlength=m))]).astype(np.int64)
        self.inner_edges = int(s.size)
        # the same edges as a padded neighbour table (padding: the extra state m)
        deg = np.diff(self.indptr)
        width = int(deg.max()) if m else 1
        col = np.arange(s.size, dtype=np.int64) - np.repeat(self.indptr[:-1], deg)
        self.table = np.full((m + 1, width), m, dtype=np.int64)
        self.acc_table = np.zeros((m + 1, width), dtype=np.int64)
        self.table[s, col] = self.indices
        self.acc_table[s, col] = self.acc
        del col
        # the reverse graph, for distances *to* a set
        rorder = np.argsort(self.indices, kind="stable")
        rindices = s[rorder]
        rindptr = np.concatenate([[0], np.cumsum(np.bincount(self.indices, minlength=m))]).astype(np.int64)
        del s
        k = t.num_sets
        self.to_src = np.zeros((k, m), dtype=np.int64)  # p -> S_i
        self.from_dst = np.zeros((k, m), dtype=np.int64)  # T_i -> p
        src_of = np.repeat(np.arange(m, dtype=np.int64), np.diff(self.indptr))
        marked = [((self.acc >> i) & 1).astype(bool) for i in range(k)]
        if k and not all(mk.all() for mk in marked):
            fwd = csr_matrix((np.ones(self.indices.size, dtype=np.int8), self.indices, self.indptr),
                             shape=(m, m))
            rev = csr_matrix((np.ones(rindices.size, dtype=np.int8), rindices, rindptr), shape=(m, m))
        for i in range(k):
            if marked[i].all():  # every inner edge carries set i (reach-avoid): 0 everywhere
                continue
            self.to_src[i] = _bfs_distances(rev, src_of[marked[i]])
            self.from_dst[i] = _bfs_distances(fwd, self.indices[marked[i]])
        lb = np.ones(m, dtype=np.int64)
        for i in range(k):
            lb = np.maximum(lb, self.to_src[i] + 1 + self.from_dst[i])
        for i in range(k):
            for j in range(k):
                if i >= j:
                    continue
                link = {}
                for x, y in ((i, j), (j, i)):
                    # shortest T_x -> S_y link per SCC (0 moves and no extra edge when one edge
                    # carries both marks)
                    best = np.full(ncomp, _FAR, dtype=np.int64)
                    np.minimum.at(best, self.comp[self.indices[marked[x]]],
                                  self.to_src[y][self.indices[marked[x]]] + 1)
                    both = marked[x] & marked[y]
                    best[self.comp[src_of[both]]] = np.minimum(best[self.comp[src_of[both]]], 0)
                    link[x, y] = best[self.comp]
                lb = np.maximum(lb, np.minimum(
                    self.to_src[i] + 1 + link[i, j] + self.from_dst[j],
                    self.to_src[j] + 1 + link[j, i] + self.from_dst[i]))
        self.complete = self.complete_parent = None  # built on demand: add_completion_tables
        del src_of
        cells = np.asarray(t.cells, dtype=np.int64)
        self.grid = _is_unit_grid(t, cells)
        if self.grid:
            cell = cells[self.states % t.n]
            self.ci, self.cj = cell[:, 0].copy(), cell[:, 1].copy()
            isolated = (np.diff(t.indptr) == 1) & (t.indices[t.indptr[:-1]] == np.arange(t.n))
            even = ~isolated[self.states % t.n]
            lb[even] += lb[even] % 2
            self.even = even  # cycles through an isolated cell may stay there any number of steps
        self.lb = lb


#: Completion tables (:func:`_completion_tables`) are built for at most this many acceptance sets
#: (they take ``8 * sets * 2^sets`` bytes per state).
_COMPLETION_MAX_SETS = 4
_FAR32 = 1 << 30  # "unreachable" in the int32 completion tables


def _completion_tables(m, k, src_of, dst, acc):
    """Moves from each (state, marks seen) pair to the first edge that completes the marks.

    For every acceptance set ``j``: ``complete[j][marks * m + p]`` is the fewest moves from state
    ``p`` with ``marks`` seen (``j`` not among them) to the end of an edge that carries ``j`` and
    completes every mark, ``j`` not seen on the way (``_FAR32`` if none; ``marks`` containing ``j``:
    ``_FAR32``). The completing edge carries some mark not seen before it, so a cycle through an
    anchor ``a`` has, from ``(p, marks)``, at least ``min_j complete[j] + from_dst[j][a]`` moves
    left: the visits of the missing sets stay together, in the best order, unlike the
    per-set bounds. ``complete_parent[j]`` is the next pair on such a shortest way (-1 at the
    pair the completing edge leaves). One breadth-first search per set on ``2^(k-1)`` layers.

    Returns ``(None, None)`` without acceptance sets or above ``_COMPLETION_MAX_SETS`` of them.
    """
    if k == 0 or k > _COMPLETION_MAX_SETS:
        return None, None
    nsets = 1 << k
    full = nsets - 1
    complete = np.full((k, nsets * m), _FAR32, dtype=np.int32)
    parent = np.full((k, nsets * m), -1, dtype=np.int32)
    if np.all(acc == full):  # every inner edge completes (reach-avoid): one move to go
        for j in range(k):
            for marks in range(nsets):
                if not (marks >> j) & 1:
                    complete[j][marks * m : (marks + 1) * m] = 1
        return complete, parent
    size = nsets * m
    for j in range(k):
        # the reverse layered graph (heads -> tails) plus a virtual root -> the pairs the
        # completing edges leave; int32 indices keep it small
        rows, cols = [], []
        without = ((acc >> j) & 1) == 0
        for marks in range(nsets):
            if (marks >> j) & 1:
                continue
            rows.append(((marks | acc[without]) * m + dst[without]).astype(np.int32))
            cols.append((marks * m + src_of[without]).astype(np.int32))
            done = src_of[~without & ((marks | acc) == full)]
            rows.append(np.full(done.size, size, dtype=np.int32))
            cols.append((marks * m + done).astype(np.int32))
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        g = csr_matrix((np.ones(rows.size, dtype=np.float64), (rows, cols)), shape=(size + 1,) * 2)
        del rows, cols
        d, par = _bfs_from_root(g, size)
        del g
        reached = d[:size] < _FAR
        complete[j][reached] = d[:size][reached]  # the root counts as the completing edge
        parent[j] = np.where(par[:size] == size, -1, par[:size])
    return complete, parent


def _add_completion_tables(part) -> None:
    """Build ``part.complete`` and ``part.complete_parent`` (:func:`_completion_tables`)."""
    k = part.to_src.shape[0]
    src_of = np.repeat(np.arange(part.m, dtype=np.int64), np.diff(part.indptr))
    part.complete, part.complete_parent = _completion_tables(part.m, k, src_of, part.indices,
                                                             part.acc)


def _is_unit_grid(t, cells) -> bool:
    """Whether every move of the TS changes one cell coordinate by exactly one (or is the
    self-loop of an isolated cell): then grid cycles are even and Manhattan distance bounds."""
    if cells.ndim != 2 or cells.shape != (t.n, 2):
        return False
    src = np.repeat(np.arange(t.n), np.diff(t.indptr))
    ci, cj = cells[:, 0], cells[:, 1]
    step = np.abs(ci[src] - ci[t.indices]) + np.abs(cj[src] - cj[t.indices])
    loop = src == t.indices
    return bool(np.all((step == 1) | (loop & (np.diff(t.indptr)[src] == 1))))


#: Augmented states (product state x acceptance marks seen) that the lasso search may touch,
#: as a multiple of the augmented accepting part; past it the best lasso found is returned with
#: its proven gap to the shortest (see ``_lasso_compiled``).
LASSO_WORK_FACTOR = 40
#: Bytes of one round's "seen" array (one byte per anchor x marks x state); more anchors than
#: fit are searched in several passes.
_BATCH_BYTES = 256 * 2**20
#: Anchors (lowest keys first) whose greedy cycle (:func:`_greedy_cycle`) may give the first
#: upper bound.
_GREEDY_TRIES = 2
#: A threshold round goes straight to ``upper - 1`` when that is at most this far above the
#: lower bound; otherwise thresholds grow from the lower bound by 2, 4, 8, ... moves.
_DIRECT_SLACK = 8


def _lasso_compiled(t: _Tables, parent, dist, explored) -> SearchResult:
    """Shortest accepting lasso ``prefix + cycle`` (fewest total moves), by threshold rounds
    over anchors.

    1. The reachable product is split into strongly connected components (SCCs, scipy, linear
       time); a cycle can only be accepting inside an SCC whose inner edges carry every mark,
       so only the states of those SCCs are anchors (:class:`_AcceptingPart`). Each anchor
       ``p`` has the key ``dist[p] + lb[p]`` (prefix length from the forward breadth-first
       search plus a lower bound on its cycle); the smallest key bounds every lasso from below.
    2. A first, small round (step 3) at the lower bound, with the per-set bounds only and a
       work cap of a quarter of the accepting part: on open maps the bound is often met. Else
       the completion tables (:func:`_completion_tables`) are built and give an upper bound, the
       greedy cycle of the lowest-key anchors (the shortest way to complete every mark, then the
       shortest way back, :func:`_greedy_cycle`), entered at its state of shortest prefix. If it
       meets the lower bound it is the answer (reach-avoid: the shortest good prefix and a
       2-cycle to a neighbouring safe cell).
    3. Otherwise rounds with a threshold ``F`` (below the upper bound): every anchor with key
       ``<= F`` searches its cycle on (state, marks) pairs in one breadth-first search where
       anchor ``p`` starts at time ``dist[p]`` (:func:`_lasso_round`), so time is the lasso's
       total length and the first closed cycle is the shortest lasso of at most ``F`` moves.
       States whose time plus a lower bound on the rest exceeds ``F`` are pruned, which keeps
       the search exact. A round without a lasso raises the lower bound past ``F``; the loop
       ends when a round finds a lasso or the lower bound meets the upper one.
    4. A cycle is searched only over states ranked no lower than its anchor (rank = (prefix
       length, index)): a cycle through a lower-ranked state is a better lasso from there.

    Reach-avoid and every "co-safe part & G safety part": the automaton's accepting SCC is the
    state reached once the co-safe obligations are met, where every edge that keeps the safety
    part is accepting. The lasso is then the shortest good prefix (obligations met, safety never
    violated) followed by the shortest cycle that keeps the safety part; on a grid without
    self-loops that is a 2-cycle to a neighbouring safe cell and back (grid cycles are even), so
    the first round of step 2 finds it after two moves.

    If the rounds touch more than ``LASSO_WORK_FACTOR`` times the augmented accepting part
    (``2^sets`` x its states) and an upper bound is known, the loop stops with that lasso and
    ``SearchResult.optimality_gap`` is the proven bound on how many moves longer it may be than
    the shortest (0 = exact).
    """
    n = t.n
    part = _AcceptingPart(t, dist)
    m = part.m
    if m == 0:
        return SearchResult((), None, explored)
    d0 = dist[part.states].astype(np.int64)
    key = d0 + part.lb
    rank = np.empty(m + 1, dtype=np.int64)
    by_rank = np.lexsort((part.states, d0))
    rank[by_rank] = np.arange(m)
    rank[m] = -1  # the padding state of the neighbour table: never entered
    order = np.lexsort((rank[:m], key))  # anchors by key, then rank
    nsets = 1 << t.num_sets
    budget = LASSO_WORK_FACTOR * nsets * max(m, 2500)
    lower = int(key[order[0]])
    best_total: int | None = None
    best = None  # the cycle (accepting-part states) from its junction
    cap = max(1, _BATCH_BYTES // (nsets * (m + 1)))
    seen = np.zeros(min(cap, int(np.sum(key == lower))) * nsets * (m + 1), dtype=np.uint8)
    # a first, small round at the lower bound with the per-set bounds only: on open maps the
    # bound is often met, and the completion tables are not needed
    firsts = order[key[order] == lower][:cap]
    firsts = firsts[np.argsort(rank[firsts], kind="stable")]
    cyc, touched_all, pruned = _lasso_round(part, firsts, d0[firsts], lower, rank, seen, 1,
                                            max(m // 4, 2500))
    stamp = 1
    if cyc:
        best_total, best = int(d0[cyc[0]]) + len(cyc) - 1, cyc
    elif cyc is None and firsts.size == int(np.sum(key == lower)):
        rest = order[key[order] > lower]
        lower = max(lower + 1, min(pruned, int(key[rest[0]]) if rest.size else _FAR))
    if best is None:
        _add_completion_tables(part)
    if best is None and (part.complete is not None or t.num_sets == 0):
        for p in order[:_GREEDY_TRIES].tolist():
            cyc = _greedy_cycle(part, p)
            j = min(range(len(cyc) - 1), key=lambda i: rank[cyc[i]])  # enter at the best prefix
            cyc = cyc[j:-1] + cyc[: j + 1]
            total = int(d0[cyc[0]]) + len(cyc) - 1
            if best_total is None or total < best_total:
                best_total, best = total, cyc
            if best_total <= lower:
                break
    step, gap = 2, 0
    while best_total is None or lower < best_total:
        if best_total is not None and touched_all > budget:
            gap = best_total - lower
            break
        if best_total is not None and best_total - 1 - lower <= _DIRECT_SLACK:
            limit = best_total - 1
        else:
            limit = lower + step
            if best_total is not None:
                limit = min(limit, best_total - 1)
            step *= 2
        chosen = order[key[order] <= limit]
        chosen = chosen[np.argsort(rank[chosen], kind="stable")]  # by prefix length
        found, floor, aborted = False, _FAR, False
        for lo in range(0, chosen.size, cap):
            anchors = chosen[lo : lo + cap]
            need = anchors.size * nsets * (m + 1)
            if seen.size < need:
                seen = np.zeros(need, dtype=np.uint8)
                stamp = 0
            if stamp == 255:
                seen[:] = 0
                stamp = 0
            stamp += 1
            allowance = None if best_total is None else budget - touched_all
            cyc, touched, pruned = _lasso_round(part, anchors, d0[anchors], limit, rank, seen,
                                                stamp, allowance)
            touched_all += touched
            floor = min(floor, pruned)
            if cyc is False:
                aborted = True
                break
            if cyc is not None:
                total = int(d0[cyc[0]]) + len(cyc) - 1
                best_total, best, found = total, cyc, True
                limit = total - 1  # later passes look for a strictly shorter lasso
        if found:
            assert best_total is not None
            lower = best_total  # every shorter lasso would have been found
        elif not aborted:
            rest = order[key[order] > limit]
            floor = min(floor, int(key[rest[0]]) if rest.size else _FAR)
            lower = max(limit + 1, floor)  # no lasso of at most `limit` moves
            if best_total is None and lower >= _FAR:
                break
    explored += touched_all
    if best is None:
        return SearchResult((), None, explored)
    prefix = _trace(parent, int(part.states[best[0]]))
    nodes = [q % n for q in prefix] + [int(part.states[c]) % n for c in best[1:]]
    return SearchResult(tuple(int(k) for k in nodes), len(prefix) - 1, explored, gap)


def _greedy_cycle(part: _AcceptingPart, p: int) -> list:
    """An accepting cycle through accepting-part state ``p`` (``p`` first and last): the shortest
    way from ``p`` to an edge completing every mark (completion tables, the completing set ``j``
    chosen by the bound ``complete[j][p] + from_dst[j][p]``), then a shortest way back to ``p``.
    An upper bound for the lasso search, exact when the marks and the way back do not compete.
    """
    m = part.m
    k = part.to_src.shape[0]
    full = (1 << k) - 1
    path = [p]
    if k:
        j = min(range(k), key=lambda i: (int(part.complete[i][p]) + int(part.from_dst[i][p]), i))
        x = p
        while part.complete_parent[j][x] >= 0:
            x = int(part.complete_parent[j][x])
            path.append(x % m)
        u, marks = x % m, x // m
        e = np.arange(part.indptr[u], part.indptr[u + 1])
        e = e[(((part.acc[e] >> j) & 1) == 1) & ((marks | part.acc[e]) == full)]
        w = int(part.indices[e[0]])
    else:
        w = int(part.indices[part.indptr[p]])  # no marks: any inner edge, then back
    _, par = _bfs_tree(part.indptr, part.indices, [w])
    back = [p]
    while back[-1] != w:
        back.append(int(par[back[-1]]))
    return path + back[::-1]


def _lasso_round(part: _AcceptingPart, anchors, start, limit, rank, seen, stamp, allowance):
    """Shortest lasso of at most ``limit`` moves whose cycle starts at one of ``anchors``.

    One breadth-first search on augmented states ``((b * 2^sets + marks) * (m + 1) + p)``
    (``b`` = slot of the anchor, marks = acceptance sets seen since leaving it) over the inner
    edges of the accepting part and states ranked no lower than the anchor. Anchor ``b`` enters
    at time ``start[b]`` (its prefix length; ``anchors`` sorted by it), so the time of a state
    is the length of the lasso so far and the first anchor to close its cycle with every mark
    gives the shortest lasso. A state is pruned when its time plus a lower bound on the moves
    back to its anchor with the missing marks (Manhattan distance on grids, the per-set bounds
    of :class:`_AcceptingPart`, the completion tables) exceeds ``limit``.

    Returns
    -------
    cycle : list, None or False
        Accepting-part states of the cycle from its anchor back to it; ``None`` if no lasso of
        at most ``limit`` moves; ``False`` if the search touched more than ``allowance`` states.
    touched : int
        Augmented states reached.
    pruned : int
        The smallest time plus bound of a pruned state (a lower bound on any lasso missed).
    """
    m = part.m
    m1 = m + 1
    k = part.to_src.shape[0]
    nsets = 1 << k
    full = nsets - 1
    table, acc_table = part.table, part.acc_table
    width = table.shape[1]
    back = part.from_dst[:, anchors] + 1  # (k, B): marked edge + T_i -> anchor
    fd = part.from_dst[:, anchors]
    comp = part.complete
    rank_a = rank[anchors]
    if part.grid:
        ci_a, cj_a = part.ci[anchors], part.cj[anchors]
        even_a = part.even[anchors].astype(np.int64)
    reached, parents = {}, {}  # time -> sorted augmented states, their parents
    now = int(start[0])
    entered = 0
    front = np.zeros(0, dtype=np.int64)
    touched, pruned = 0, _FAR
    while True:
        # anchors whose prefix ends now start their cycle (their start state is not "seen":
        # the cycle comes back to it)
        upto = entered if entered == anchors.size else int(np.searchsorted(start, now, "right"))
        if upto > entered:
            slots = np.arange(entered, upto, dtype=np.int64)
            front = np.concatenate([front, slots * nsets * m1 + anchors[slots]])
            entered = upto
        if front.size == 0:
            if entered >= anchors.size:
                break
            now = int(start[entered])
            continue
        if now >= limit:
            break
        now += 1
        p = front % m1
        rest = front // m1
        b0 = rest // nsets
        # every edge out of the front as (front row, neighbour column), then the survivors
        dst = table[p]
        marks = (rest % nsets)[:, None] | acc_table[p]
        aug = (b0[:, None] * nsets + marks) * m1 + dst
        keep = (rank[dst] >= rank_a[b0][:, None]) & (seen[aug] != stamp)
        row = np.flatnonzero(keep) // width
        aug, dst, marks = aug[keep], dst[keep], marks[keep]
        b, src = b0[row], front[row]
        # lower bound on the moves still needed from dst back to the anchor with every mark
        if part.grid:
            manh = np.abs(part.ci[dst] - ci_a[b]) + np.abs(part.cj[dst] - cj_a[b])
            h = manh
        else:
            h = np.zeros(dst.size, dtype=np.int64)
        for i in range(k):
            h = np.maximum(h, np.where((marks >> i) & 1, 0, part.to_src[i][dst] + back[i][b]))
        if comp is not None:
            open_ = marks != full
            idx = np.where(open_, marks * m + dst, 0)
            c = comp[0][idx] + fd[0][b]
            for j in range(1, k):
                c = np.minimum(c, comp[j][idx] + fd[j][b])
            h = np.maximum(h, np.where(open_, c, 0))
        if part.grid:  # the way back has the parity of the Manhattan distance
            h = h + ((h - manh) & even_a[b])
        f = now + h
        fine = f <= limit
        if not fine.all():
            pruned = min(pruned, int(f[~fine].min()))
        aug, first = np.unique(aug[fine], return_index=True)
        src = src[fine][first]
        seen[aug] = stamp
        touched += int(aug.size)
        reached[now], parents[now] = aug, src
        closing = aug[(aug // m1) % nsets == full]  # every mark seen
        closing = closing[closing % m1 == anchors[(closing // m1) // nsets]]
        if closing.size:
            x = int(closing.min())  # ties: the lowest slot, i.e. the anchor of shortest prefix
            b0 = (x // m1) // nsets
            cyc, when = [x % m1], now
            while when > start[b0]:
                x = int(parents[when][np.searchsorted(reached[when], x)])
                when -= 1
                cyc.append(x % m1)
            return cyc[::-1], touched, pruned
        if allowance is not None and touched > allowance:
            return False, touched, pruned
        front = aug
    return None, touched, pruned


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
        return _search_compiled(ts, aut, cosafe)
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
