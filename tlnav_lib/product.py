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

import time
from collections import deque
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.sparse import csgraph

from . import ltl
from .errors import NoPlanError, UnknownPropositionError

ENGINES = ("compiled", "networkx")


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
    lists = np.split(indices, indptr[1:-1])
    lists = [lst if len(lst) else np.array([k]) for k, lst in enumerate(lists)]
    new_deg = np.array([len(lst) for lst in lists], dtype=np.int64)
    indptr = np.concatenate([[0], np.cumsum(new_deg)])
    return indptr, np.concatenate(lists).astype(np.int64) if n else indices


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


class _CycleBounds:
    """Grid-distance lower bounds for accepting cycles (automaton states ignored, so valid).

    ``T_i`` = cells where an automaton edge with acceptance mark ``i`` can be taken (the letter
    read is the entered cell's). A cycle through cell ``v`` carrying marks ``i`` and ``j`` visits
    some ``x`` in ``T_i`` and ``y`` in ``T_j``, so it has at least
    ``d(v, T_i) + d(T_i, T_j) + d(T_j, v)`` moves (either order); ``d`` = grid distance.
    """

    def __init__(self, t: _Tables):
        from scipy.sparse import csr_matrix

        n, k = t.n, t.num_sets
        self.adj = csr_matrix((np.ones(t.indices.size), t.indices, t.indptr), shape=(n, n))
        self.radj = self.adj.T.tocsr()
        self.to_set = np.zeros((k, n))  # d(u -> T_i)
        self.from_set = np.zeros((k, n))  # d(T_i -> u)
        self.empty = False
        for i in range(k):
            has = ((t.succ_acc >> i) & 1).astype(bool) & (t.succ_q >= 0)  # (nq, C, M)
            targets = np.flatnonzero(has.any(axis=(0, 2))[t.cls])
            if targets.size == 0:
                self.empty = True
                return
            self.from_set[i] = csgraph.dijkstra(self.adj, unweighted=True, indices=targets, min_only=True)
            self.to_set[i] = csgraph.dijkstra(self.radj, unweighted=True, indices=targets, min_only=True)
        lb = np.ones(n)
        for i in range(k):
            lb = np.maximum(lb, self.to_set[i] + self.from_set[i])
            for j in range(i + 1, k):
                ij = np.min(np.where(self.from_set[i] == 0, self.to_set[j], np.inf))  # d(T_i -> T_j)
                ji = np.min(np.where(self.from_set[j] == 0, self.to_set[i], np.inf))
                both = np.minimum(
                    self.to_set[i] + ij + self.from_set[j], self.to_set[j] + ji + self.from_set[i]
                )
                lb = np.maximum(lb, both)
        self.cell_lb = lb

    def back(self, cell: int) -> np.ndarray:
        """Grid distance ``d(u -> cell)`` for every node ``u``."""
        return csgraph.dijkstra(self.radj, unweighted=True, indices=[cell], min_only=True)


def _lasso_compiled(t: _Tables, parent, dist, explored) -> SearchResult:
    n, size = t.n, t.nq * t.n
    bounds = _CycleBounds(t)
    if bounds.empty:
        return SearchResult((), None, explored)
    reach = np.flatnonzero(dist >= 0)
    d0 = dist[reach].astype(np.int64)
    lb = bounds.cell_lb[reach % n]
    keep = np.isfinite(lb)
    reach, d0, lb = reach[keep], d0[keep], lb[keep].astype(np.int64)
    # rank: order by (prefix length, index); a cycle is searched only from its lowest-ranked
    # state, which is also its best anchor, so later searches may skip lower-ranked states.
    rank = np.full(size, -1, dtype=np.int64)
    rank[reach[np.lexsort((reach, d0))]] = np.arange(reach.size)
    order = np.lexsort((reach, d0, d0 + lb))
    nsets = 1 << t.num_sets
    seen = np.full(nsets * size, -1, dtype=np.int64)  # stamp = candidate number
    aparent = np.zeros(nsets * size, dtype=np.int64)
    best_total, best = None, None
    for num, pos in enumerate(order):
        v, dv = int(reach[pos]), int(d0[pos])
        if best_total is not None and dv + int(lb[pos]) >= best_total:
            break
        limit = None if best_total is None else best_total - dv - 1
        cyc, touched = _cycle_compiled(t, bounds, v, rank, seen, aparent, num, limit)
        explored += touched
        if cyc is not None and (best_total is None or dv + len(cyc) - 1 < best_total):
            best_total, best = dv + len(cyc) - 1, (v, cyc)
    if best is None:
        return SearchResult((), None, explored)
    v, cyc = best
    prefix = _trace(parent, v)
    nodes = [p % n for p in prefix] + [p % n for p in cyc[1:]]
    return SearchResult(tuple(int(k) for k in nodes), len(prefix) - 1, explored)


def _cycle_compiled(t: _Tables, bounds: _CycleBounds, v, rank, seen, aparent, stamp, limit):
    """Shortest accepting cycle from product state ``v`` over states ranked >= ``v``'s.

    Breadth-first search on augmented states ``marks * size + p`` (marks = acceptance sets seen
    since leaving ``v``), at most ``limit`` moves; states that cannot still close an accepting
    cycle within ``limit`` (grid-distance bound) are pruned, which keeps the search exact.
    Returns (list of product states from ``v`` to ``v`` or ``None``, augmented states reached).
    """
    size, n = t.nq * t.n, t.n
    if limit is not None:
        vcell = v % n
        back = bounds.back(vcell)
        via = bounds.to_set + bounds.from_set[:, vcell][:, None]  # (k, n): u -> T_i -> v
    rv = rank[v]
    target = t.full * size + v
    front_p = np.array([v], dtype=np.int64)
    front_m = np.zeros(1, dtype=np.int64)
    front_id = np.array([-1], dtype=np.int64)  # the start is not stored: it may be reached again
    depth = 0
    touched = 0
    while front_p.size and (limit is None or depth < limit):
        depth += 1
        pos, dst, acc = t.expand(front_p)
        ok = rank[dst] >= rv
        aug = ((front_m[pos] | acc) * size + dst)[ok]
        src = front_id[pos][ok]
        new = seen[aug] != stamp
        if limit is not None:
            u = aug % n
            marks = aug // size
            h = back[u]
            for i in range(t.num_sets):
                h = np.maximum(h, np.where((marks >> i) & 1, 0.0, via[i, u]))
            new &= depth + h <= limit
        aug, first = np.unique(aug[new], return_index=True)
        seen[aug] = stamp
        aparent[aug] = src[new][first]
        touched += int(aug.size)
        if aug.size and seen[target] == stamp:
            out = [target]
            while aparent[out[-1]] >= 0:
                out.append(int(aparent[out[-1]]))
            return [v] + [a % size for a in out[::-1]], touched
        front_p, front_m, front_id = aug % size, aug // size, aug
    return None, touched


# --------------------------------------------------------------------------------------------
# the planner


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
        ``nodes`` = TS node indices of the path (empty if there is none), ``loop_start``.
    """
    if cosafe is None:
        cosafe = bool(aut.cosafe)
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
