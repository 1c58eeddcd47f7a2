"""The compiled engine of the product search (:func:`tlnav_lib.planning.product.search_product`).

The product of the grid transition system and the spec's automaton is never built as a graph:
product states are integers ``q * n + k`` (automaton state ``q``, TS node ``k``), their edges
come from the CSR adjacency of the TS and per-(automaton state, letter class) successor tables
(:class:`_Tables`), and breadth-first searches expand whole frontiers with numpy. A co-safe spec
is a shortest path to a final state; a general spec the shortest accepting lasso, by threshold
rounds over the anchors of the accepting strongly connected components
(``_lasso_compiled``). The semantics are those of :mod:`tlnav_lib.planning.product`, whose
networkx engine gives the same lengths.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csgraph, csr_matrix

from ..errors import UnknownPropositionError

if TYPE_CHECKING:
    from ..logic.automata import Automaton
    from .transition_system import TransitionSystem

__all__ = ["SearchResult", "letter_map"]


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
# breadth-first search and the lasso search


def _search_compiled(ts, aut, cosafe: bool, work_factor: int) -> SearchResult:
    """Shortest good prefix (``cosafe``) or accepting lasso; ``work_factor``: see ``_lasso_compiled``."""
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
    return _lasso_compiled(t, parent, dist, explored, work_factor)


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
        heads, tails = np.concatenate(rows), np.concatenate(cols)
        del rows, cols
        g = csr_matrix((np.ones(heads.size, dtype=np.float64), (heads, tails)), shape=(size + 1,) * 2)
        del heads, tails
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


#: Bytes of one round's "seen" array (one byte per anchor x marks x state); more anchors than
#: fit are searched in several passes.
_BATCH_BYTES = 256 * 2**20
#: Anchors (lowest keys first) whose greedy cycle (:func:`_greedy_cycle`) may give the first
#: upper bound.
_GREEDY_TRIES = 2
#: A threshold round goes straight to ``upper - 1`` when that is at most this far above the
#: lower bound; otherwise thresholds grow from the lower bound by 2, 4, 8, ... moves.
_DIRECT_SLACK = 8


def _lasso_compiled(t: _Tables, parent, dist, explored, work_factor: int) -> SearchResult:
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

    If the rounds touch more than ``work_factor`` (:data:`tlnav_lib.planning.product.LASSO_WORK_FACTOR`)
    times the augmented accepting part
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
    budget = work_factor * nsets * max(m, 2500)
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
        complete, complete_parent = part.complete, part.complete_parent
        assert complete is not None and complete_parent is not None  # built before any greedy cycle
        j = min(range(k), key=lambda i: (int(complete[i][p]) + int(part.from_dst[i][p]), i))
        x = p
        while complete_parent[j][x] >= 0:
            x = int(complete_parent[j][x])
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
