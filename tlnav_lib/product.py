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
  length the compiled engine returns the first one found in order of (lower bound, prefix length,
  product-state index), i.e. it prefers short prefixes; the tie-break is deterministic.
  "Shortest" is over lassos of the product with the automaton used: a grid cycle that needs
  several turns to close a cycle of the automaton counts all those turns, so another automaton of
  the same formula may give a different length (the good prefixes of co-safe specs do not have
  this issue: the co-safe automata are deterministic and ``final`` is exact).

Two engines give the same lengths: ``"networkx"`` builds the explicit product graph
(:func:`build_product_graph`, readable reference) and ``"compiled"`` runs breadth-first searches
with numpy frontier expansion on the CSR adjacency and per-(state, letter) successor tables.
"""

from __future__ import annotations

import heapq
import time
from collections import deque
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.sparse import csgraph, csr_matrix

from . import ltl
from .errors import NoPlanError, UnknownPropositionError

ENGINES = ("compiled", "networkx")

#: Memory budget of a product search, bytes: a product whose estimate
#: (:func:`product_memory_estimate`) exceeds it is refused up front with a NoPlanError.
MEMORY_LIMIT_BYTES = 4 * 2**30


@dataclass(frozen=True)
class ReferencePlan:
    """The symbolic planner's result: a grid path that satisfies the spec.

    Attributes
    ----------
    spec : str
        The specification as parsed (printed back in tlnav's ASCII syntax).
    formula : ltl.Formula
        The parsed specification (before simplification with respect to the map).
    cells : tuple of (int, int)
        Grid cells ``(i, j)`` of the path, the start first; 4-connected consecutive cells.
    path : ndarray, shape (N, 2)
        Cell centres in metres (the reference path for the tracking MILP).
    loop_start : int or None
        Index into ``cells`` where the lasso's cycle starts (``cells[loop_start] == cells[-1]``);
        ``None`` for a co-safe spec, whose plan is a finite good prefix.
    region_visits : tuple of (str, int)
        Each proposition of the spec that the path visits, in order of first entry, with the index
        into ``cells`` of that first entry.
    cosafe : bool
        Whether the (simplified) spec was co-safe, so a finite prefix suffices.
    automaton_states : int
        Number of states of the Büchi automaton searched.
    product_states_explored : int
        Product states reached by the searches (a size measure of the work done).
    warnings : tuple of str
        Notes for the user: vacuous propositions, simplifications made with respect to the map.
    timings : dict
        Seconds: ``translate_s`` (LTL -> automaton), ``search_s`` (product search), ``ltl_s``
        (the whole call, parsing and checks included).
    """

    spec: str
    formula: object
    cells: tuple
    path: np.ndarray
    loop_start: int | None
    region_visits: tuple
    cosafe: bool
    automaton_states: int
    product_states_explored: int
    warnings: tuple = ()
    timings: dict = field(default_factory=dict)

    @property
    def num_moves(self) -> int:
        """Number of moves along the path (``len(cells) - 1``)."""
        return len(self.cells) - 1

    @property
    def prefix(self) -> tuple:
        """Cells before the cycle (all cells for a co-safe plan)."""
        return self.cells if self.loop_start is None else self.cells[: self.loop_start]

    @property
    def cycle(self) -> tuple:
        """Cells of the cycle, from ``loop_start`` up to the last cell excluded (empty if co-safe)."""
        return () if self.loop_start is None else self.cells[self.loop_start : -1]


@dataclass(frozen=True)
class SearchResult:
    """Raw result of a product search: TS node indices of the path and the loop start."""

    nodes: tuple
    loop_start: int | None
    explored: int
    optimality_gap: int = 0  # moves the lasso may exceed the shortest by (0: exact)


# --------------------------------------------------------------------------------------------
# letters and successor tables


def letter_map(ts, aut) -> np.ndarray:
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


def build_product_graph(ts, aut) -> nx.DiGraph:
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
    index = nx.get_node_attributes(g, "index")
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
        limit = None if best_total is None else best_total - dist[v] - 1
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
    if len(sources) == 0:
        return np.full(graph.shape[0], _FAR, dtype=np.int64)
    d = csgraph.dijkstra(graph, unweighted=True, indices=np.unique(sources), min_only=True)
    return np.where(np.isfinite(d), d, _FAR).astype(np.int64)


_FAR = 1 << 40  # "unreachable" in integer distance arrays (sums of a few stay far below int64 limits)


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
    and the Manhattan distance to ``p`` bounds the way back during a search.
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
        del src_of
        cells = np.asarray(t.cells, dtype=np.int64)
        self.grid = _is_unit_grid(t, cells)
        if self.grid:
            cell = cells[self.states % t.n]
            self.ci, self.cj = cell[:, 0].copy(), cell[:, 1].copy()
            isolated = (np.diff(t.indptr) == 1) & (t.indices[t.indptr[:-1]] == np.arange(t.n))
            even = ~isolated[self.states % t.n]
            lb[even] += lb[even] % 2
        self.lb = lb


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
#: its proven gap to the shortest (see :func:`_lasso_compiled`).
LASSO_WORK_FACTOR = 40
#: Bytes for the per-search arrays of one batch of anchors searched together.
_BATCH_BYTES = 256 * 2**20
_BATCH_MAX = 16


def _lasso_compiled(t: _Tables, parent, dist, explored) -> SearchResult:
    """Shortest accepting lasso ``prefix + cycle`` (fewest total moves), by best-first search
    over anchors.

    1. The reachable product is split into strongly connected components (SCCs, scipy, linear
       time); a cycle can only be accepting inside an SCC whose inner edges carry every mark,
       so only the states of those SCCs are anchors (:class:`_AcceptingPart`).
    2. Each anchor ``p`` has the key ``dist[p] + lb[p]`` (prefix length from the forward
       breadth-first search plus a lower bound on its cycle). Anchors are taken from a heap in
       key order, a batch at a time; the cycle through each is searched breadth-first on
       (state, marks) inside its SCC, pruned by ``depth + bound(rest) <= limit``. A search that
       fails within ``limit < best - dist[p]`` raises ``lb[p]`` to ``limit + 1`` and puts ``p``
       back (deepening: the bound first, then a quarter more per round), so long cycles never
       cost an unbounded search. The loop stops when the smallest key reaches the best lasso
       found: the result is then the shortest lasso (exact).
    3. A cycle is searched only over states ranked no lower than its anchor (rank = (prefix
       length, index)): a cycle through a lower-ranked state is a better lasso from there.

    Reach-avoid and every "co-safe part & G safety part": the automaton's accepting SCC is the
    state reached once the co-safe obligations are met, where every edge that keeps the safety
    part is accepting. The lasso is then the shortest good prefix (obligations met, safety never
    violated) followed by the shortest cycle that keeps the safety part; on a grid without
    self-loops that is a 2-cycle to a neighbouring safe cell and back (any safe neighbour will
    do, and grid cycles are even), so the bound 2 is met by the first anchor searched.

    If the searches touch more than ``LASSO_WORK_FACTOR`` times the augmented accepting part
    (``2^sets`` x its states), the loop stops with the best lasso found and
    ``SearchResult.optimality_gap`` is the proven bound on how many moves longer it may be than
    the shortest (0 = exact).
    """
    n = t.n
    part = _AcceptingPart(t, dist)
    m = part.m
    if m == 0:
        return SearchResult((), None, explored)
    d0 = dist[part.states].astype(np.int64)
    lb = part.lb.copy()
    rank = np.empty(m + 1, dtype=np.int64)
    rank[np.lexsort((part.states, d0))] = np.arange(m)
    rank[m] = -1  # the padding state of the neighbour table: never entered
    nsets = 1 << t.num_sets
    width = max(1, min(_BATCH_MAX, _BATCH_BYTES // (12 * nsets * (m + 1))))
    seen = np.full(width * nsets * (m + 1), -1, dtype=np.int32)  # stamp = batch number
    aparent = np.zeros(width * nsets * (m + 1), dtype=np.int64)
    budget = LASSO_WORK_FACTOR * nsets * max(m, 2500)
    order = np.lexsort((part.states, d0, d0 + lb))  # anchors by initial key, pushed lazily
    heap: list = []
    best_total, best, batches, touched_all, gap = None, None, 0, 0, 0
    tried: dict = {}  # anchor -> the last limit searched without success
    nxt = 0
    while heap or nxt < m:
        if nxt < m and (len(heap) < width or d0[order[nxt]] + lb[order[nxt]] <= heap[0][0]):
            for p in order[nxt : nxt + 4096].tolist():
                heapq.heappush(heap, (int(d0[p] + lb[p]), int(d0[p]), int(part.states[p]), p))
            nxt = min(m, nxt + 4096)
            continue
        if best_total is not None and heap[0][0] >= best_total:
            break
        if touched_all > budget and best_total is not None:
            gap = best_total - heap[0][0]
            break
        batch = []
        while heap and len(batch) < width and (best_total is None or heap[0][0] < best_total):
            batch.append(heapq.heappop(heap))
        limits = []
        for _, dv, _, p in batch:
            cur = int(lb[p])
            limit = cur if p not in tried else max(cur, tried[p] + max(2, tried[p] // 4))
            if best_total is not None:
                limit = min(limit, best_total - dv - 1)
            limits.append(limit)
        anchors = np.array([p for *_, p in batch], dtype=np.int64)
        cycles, touched = _cycle_search(part, anchors, np.array(limits, dtype=np.int64), rank,
                                        seen, aparent, batches)
        batches += 1
        touched_all += touched
        for (key, dv, _, p), limit, cyc in zip(batch, limits, cycles):
            if cyc is not None:
                total = dv + len(cyc) - 1
                if best_total is None or (total, key) < (best_total, best[2]):
                    best_total, best = total, (p, cyc, key)
            elif best_total is None or limit < best_total - dv - 1:
                # no cycle within `limit` moves: that is a better lower bound
                tried[p] = limit
                lb[p] = limit + (2 if part.grid and limit % 2 == 0 else 1)
                heapq.heappush(heap, (int(dv + lb[p]), dv, int(part.states[p]), p))
    explored += touched_all
    if best is None:
        return SearchResult((), None, explored)
    p, cyc, _ = best
    prefix = _trace(parent, int(part.states[p]))
    nodes = [q % n for q in prefix] + [int(part.states[c]) % n for c in cyc[1:]]
    return SearchResult(tuple(int(k) for k in nodes), len(prefix) - 1, explored, gap)


def _cycle_search(part: _AcceptingPart, anchors, limits, rank, seen, aparent, stamp):
    """Shortest accepting cycle through each of ``anchors`` of at most ``limits`` moves.

    One breadth-first search for the whole batch, on augmented states
    ``((b * 2^sets + marks) * (m + 1) + p)`` (``b`` = slot of the anchor, marks = acceptance
    sets seen since leaving it) over the inner edges of the anchor's SCC and states ranked no
    lower than the anchor. States that cannot close an accepting cycle within the anchor's limit
    (lower bounds of :class:`_AcceptingPart`) are pruned, which keeps each search exact.

    Returns
    -------
    cycles : list
        Per anchor: the accepting-part states of its cycle from the anchor back to it, or None.
    touched : int
        Augmented states reached.
    """
    m1 = part.m + 1
    k = part.to_src.shape[0]
    nsets = 1 << k
    full = nsets - 1
    nb_table, acc_table = part.table, part.acc_table
    width = nb_table.shape[1]
    cycles = [None] * anchors.size
    done = np.zeros(anchors.size, dtype=bool)
    targets = (np.arange(anchors.size) * nsets + full) * m1 + anchors
    front_p = anchors.copy()
    front_b = np.arange(anchors.size, dtype=np.int64)
    front_m = np.zeros(anchors.size, dtype=np.int64)
    front_id = np.full(anchors.size, -1, dtype=np.int64)  # starts are not stored: reached again
    rank_a = rank[anchors]
    back = part.from_dst[:, anchors] + 1 if k else None  # (k, B): marked edge + T_i -> anchor
    depth = 0
    touched = 0
    top = int(limits.max()) if limits.size else 0
    while front_p.size and depth < top:
        depth += 1
        dst = nb_table[front_p].ravel()
        marks = (np.repeat(front_m, width) | acc_table[front_p].ravel())
        b = np.repeat(front_b, width)
        src = np.repeat(front_id, width)
        v = anchors[b]
        ok = rank[dst] >= rank_a[b]
        dst, marks, b, src, v = dst[ok], marks[ok], b[ok], src[ok], v[ok]
        aug = (b * nsets + marks) * m1 + dst
        new = seen[aug] != stamp
        aug, marks, dst, b, src, v = aug[new], marks[new], dst[new], b[new], src[new], v[new]
        # lower bound on the moves still needed from dst back to the anchor with every mark
        if part.grid:
            h = np.abs(part.ci[dst] - part.ci[v]) + np.abs(part.cj[dst] - part.cj[v])
            manh = h
        else:
            h = np.zeros(dst.size, dtype=np.int64)
        for i in range(k):
            need = ((marks >> i) & 1) == 0
            h = np.maximum(h, np.where(need, part.to_src[i][dst] + back[i][b], 0))
        if part.grid:
            h = h + ((h - manh) & 1)  # the way back has the parity of the Manhattan distance
        fine = depth + h <= limits[b]
        aug, src = aug[fine], src[fine]
        # dedupe without sorting: the last write of each state wins
        slot = np.arange(aug.size, dtype=np.int64)
        aparent[aug] = slot
        keep = aparent[aug] == slot
        aug, src = aug[keep], src[keep]
        seen[aug] = stamp
        aparent[aug] = src
        touched += int(aug.size)
        if aug.size:
            hit = np.flatnonzero(~done & (seen[targets] == stamp))
            for bi in hit.tolist():
                out = [int(targets[bi])]
                while aparent[out[-1]] >= 0:
                    out.append(int(aparent[out[-1]]))
                cycles[bi] = [int(anchors[bi])] + [a % m1 for a in out[::-1]]
                done[bi] = True
            if hit.size:
                live = ~done[(aug // m1) // nsets]
                aug = aug[live]
        front_p = aug % m1
        rest = aug // m1
        front_b, front_m, front_id = rest // nsets, rest % nsets, aug
    return cycles, touched


# --------------------------------------------------------------------------------------------
# the planner


def product_memory_estimate(num_cells: int, num_automaton_states: int, num_acceptance_sets: int,
                            cosafe: bool, engine: str = "compiled") -> tuple[int, int]:
    """Peak memory of a product search: ``(bytes, bytes per product state)``.

    The compiled engine keeps two int32 arrays per product state (BFS parent and distance) plus
    the widest frontier's edges; a lasso search also holds the reachable product's edge list,
    its SCC labels, the accepting part's tables and one distance array per acceptance set. The
    networkx engine stores Python objects (about 1 kB per product state with its edges).
    """
    if engine == "networkx":
        per = 1024
    elif cosafe:
        per = 48
    else:
        per = 320 + 16 * int(num_acceptance_sets)
    return int(num_cells) * int(num_automaton_states) * per, per


def _check_memory(ts, aut, cosafe: bool, engine: str) -> None:
    n, nq = int(ts.csr.shape[0]), int(aut.num_states)
    need, per = product_memory_estimate(n, nq, aut.num_acceptance_sets, cosafe, engine)
    if need > MEMORY_LIMIT_BYTES:
        raise NoPlanError(
            f"the product is too big to search: {n} cells x {nq} automaton states = {n * nq} "
            f"product states x {per} bytes = {need / 2**30:.1f} GiB, over the limit of "
            f"{MEMORY_LIMIT_BYTES / 2**30:.1f} GiB (tlnav_lib.product.MEMORY_LIMIT_BYTES); "
            f"use fewer goals in one spec, a coarser map or a smaller region of it"
        )


def search_product(ts, aut, *, cosafe: bool | None = None, engine: str = "compiled") -> SearchResult:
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
    raise ValueError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")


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
    vac = ltl.vacuous_propositions(f)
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
    if hint is not None and hint != f and not ltl.vacuous_propositions(hint):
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
        if name == "obstacle" or name not in ts.propositions:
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


def region_visits(ts, nodes, names) -> tuple:
    """(name, index) of each proposition in ``names`` visited along ``nodes``, by first entry."""
    labels = np.asarray(ts.labels, dtype=np.int64)[list(nodes)]
    out = []
    for name in names:
        if name not in ts.propositions:
            continue
        hit = np.flatnonzero((labels >> ts.propositions.index(name)) & 1)
        if hit.size:
            out.append((name, int(hit[0])))
    return tuple(sorted(out, key=lambda t: (t[1], t[0])))


def plan_reference(ts, spec, *, engine: str = "compiled") -> ReferencePlan:
    """Shortest grid path of ``ts`` that satisfies the LTL ``spec`` (the paper's LTL stage).

    Parameters
    ----------
    ts : TransitionSystem
        Grid transition system on the inflated map (:func:`build_transition_system`).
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
        raise ValueError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")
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
    aut = ltl.translate(g)
    t2 = time.perf_counter()
    res = search_product(ts, aut, cosafe=bool(aut.cosafe), engine=engine) if not aut.is_empty() else None
    t3 = time.perf_counter()
    if res is None or not res.nodes:
        if not ltl.is_satisfiable(f):
            raise NoPlanError(f"the specification {f} is unsatisfiable: no path can satisfy it")
        raise NoPlanError(_no_plan_reason(ts, f, g, constants))
    if res.optimality_gap:
        notes.append(
            f"the lasso search stopped at its work limit (tlnav_lib.product.LASSO_WORK_FACTOR): "
            f"this lasso of {len(res.nodes) - 1} moves is at most {res.optimality_gap} moves "
            f"longer than the shortest"
        )
    nodes = list(res.nodes)
    cells = tuple(tuple(int(v) for v in ts.cells[k]) for k in nodes)
    path = np.asarray(ts.grid_map.cell_centers(np.asarray(ts.cells)[nodes]), dtype=float)
    path.setflags(write=False)
    names = [p for p in sorted(f.atoms()) if p != "obstacle"]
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
