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

:func:`plan_reference` searches this product for the *word the flown motion has*, which is the
word the independent check (:mod:`tlnav_lib.check.spec_check`) reads:

* **Letters passed between two cells.** A move whose straight segment crosses the edges of
  several regions at different points passes labels neither cell has
  (:attr:`~tlnav_lib.planning.transition_system.TransitionSystem.passing_labels`). The product
  edge of such a move reads those letters, in order, before the letter of its target
  (:func:`~tlnav_lib.planning.lasso.move_letters`); it is still one move.
* **X on the stutter-free word.** ``X`` means "at the next change of label". For a spec with
  ``X`` the automaton reads the label word with repeats removed: a move that keeps the letter
  does not advance it (:class:`LetterMemo`). A spec without ``X`` cannot tell the two words
  apart, so it is searched on the plain product above (the same plans).
* **Resting.** If no lasso with a moving cycle exists, the planner looks for the shortest
  prefix after which *staying in its last cell for ever* (reading that cell's letter for
  ever) is accepted, e.g. ``F G a`` on a one-cell region; the plan has ``loop_start = None``
  and the vehicle stops at its end.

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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..errors import ConfigError, NoPlanError, UnknownPropositionError
from ..logic import automata, ltl
from ..logic.ltl import OBSTACLE
from ..logic.words import format_letter
from .lasso import (
    _COMPLETION_MAX_SETS,
    SearchResult,
    _adjacency,
    _search_compiled,
    letter_map,
    move_letters,
    step_word,
)
from .reference import ReferencePlan

if TYPE_CHECKING:
    import networkx as nx

    from ..logic.automata import Automaton
    from .transition_system import TransitionSystem

__all__ = [
    "ENGINES", "MEMORY_LIMIT_BYTES", "ReferencePlan", "SearchResult", "letter_map", "build_product_graph",
    "LASSO_WORK_FACTOR", "product_memory_estimate", "MAX_ACCEPTANCE_SETS", "search_product",
    "region_visits", "plan_reference", "LetterMemo", "accepts_constant",
]

ENGINES = ("compiled", "networkx")

#: Memory budget of a product search, bytes: a product whose estimate
#: (:func:`product_memory_estimate`) exceeds it is refused up front with a NoPlanError.
MEMORY_LIMIT_BYTES = 4 * 2**30
#: Augmented states (product state x acceptance marks seen) that the lasso search may touch,
#: as a multiple of the augmented accepting part; past it the best lasso found is returned with
#: its proven gap to the shortest (see ``_lasso_compiled``).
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
        edges realising them (several automaton edges may join the same two states). A move
        that passes other letters reads them first (:func:`~tlnav_lib.planning.lasso.move_letters`).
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
    passing = move_letters(ts, aut)
    while todo:
        k, q = todo.popleft()
        for k2 in indices[indptr[k] : indptr[k + 1]]:
            k2 = int(k2)
            for q2, acc in step_word(aut, q, passing.get((k, k2), ()) + (int(letters[k2]),)):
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
# what the automaton reads: letters passed between cells, stutter-free words, resting

@dataclass(frozen=True, eq=False)
class _CentresOnly:
    """The transition system read at its cell centres only (no letters passed inside moves).

    Duck-types what the searches read of a
    :class:`~tlnav_lib.planning.transition_system.TransitionSystem`; used to explain a refusal.
    """

    propositions: tuple
    labels: np.ndarray
    csr: object
    cells: np.ndarray
    start_index: int
    passing_labels: dict


def accepts_constant(aut: Automaton, letter: int) -> np.ndarray:
    """``(num_states,)`` bool: from which states ``aut`` accepts ``letter`` read for ever.

    A run on ``letter^ω`` is accepted iff it reaches a cycle of ``letter``-edges that carries
    every acceptance mark: a non-trivial strongly connected component of the ``letter``-edges
    whose inner edges carry them all.

    Parameters
    ----------
    aut : Automaton
    letter : int
        A letter over ``aut.propositions``.
    """
    nq = int(aut.num_states)
    full = (1 << int(aut.num_acceptance_sets)) - 1
    edges = [(q, q2, acc) for q in range(nq) for q2, acc in aut.step(q, int(letter))]
    if not edges:
        return np.zeros(nq, dtype=bool)
    src = np.array([e[0] for e in edges])
    dst = np.array([e[1] for e in edges])
    g = sp.csr_array((np.ones(len(edges), dtype=np.int8), (src, dst)), shape=(nq, nq))
    _, comp = csgraph.connected_components(g, directed=True, connection="strong")
    marks: dict[int, int] = {}
    for q, q2, acc in edges:
        if comp[q] == comp[q2]:
            marks[int(comp[q])] = marks.get(int(comp[q]), 0) | int(acc)
    good = np.array([marks.get(int(c), -1) & full == full and int(c) in marks for c in comp])
    # backwards reachability to a good component
    ok = good.copy()
    changed = True
    while changed:
        changed = False
        hit = ok[dst] & ~ok[src]
        if hit.any():
            ok[src[hit]] = True
            changed = True
    return ok


class LetterMemo:
    """An automaton that remembers the last letter read: what a stutter-free reading and resting need.

    States are ``0`` (initial: nothing read yet) and ``(q, c)``: the automaton ``aut`` is in
    ``q`` after reading letter class ``c`` last. It reads the letters of ``aut``.

    Parameters
    ----------
    aut : Automaton
        The spec's automaton.
    letters : sequence of int
        Every letter (over ``aut.propositions``) the transition system has, at its cells and
        inside its moves.
    stutter : bool
        Read the word with repeats removed: a letter equal to the last one read does not
        advance ``aut`` (and carries no acceptance mark).
    rest : bool
        ``final`` is then the set of states from which reading the last letter for ever is
        accepted (:func:`accepts_constant`): the good prefixes of "then stay", and ``cosafe`` is
        True. Otherwise ``final`` and ``cosafe`` are ``aut``'s.
    """

    def __init__(self, aut: Automaton, letters: Sequence[int], *, stutter: bool, rest: bool):
        self.aut = aut
        self.stutter = bool(stutter)
        self.letters = tuple(sorted({int(a) for a in letters}))
        self._class = {a: c for c, a in enumerate(self.letters)}
        self.propositions = tuple(aut.propositions)
        self.num_states = 1 + int(aut.num_states) * len(self.letters)
        self.initial = 0
        self.num_acceptance_sets = int(aut.num_acceptance_sets)
        self.cosafe = True if rest else bool(aut.cosafe)
        if rest:
            ok = {a: accepts_constant(aut, a) for a in self.letters}
            self.final = frozenset(self._id(q, c) for c, a in enumerate(self.letters)
                                   for q in np.flatnonzero(ok[a]).tolist())
        else:
            base = frozenset(getattr(aut, "final", ()) or ())
            self.final = frozenset(self._id(q, c) for q in base for c in range(len(self.letters)))

    def _id(self, q: int, c: int) -> int:
        return 1 + int(q) * len(self.letters) + int(c)

    def is_empty(self) -> bool:
        return bool(self.aut.is_empty())

    def step(self, s: int, letter: int) -> tuple[tuple[int, int], ...]:
        """``(state', acc_bitmask)`` pairs after reading ``letter`` in state ``s``.

        Parameters
        ----------
        s : int
            A state of this automaton.
        letter : int
            A letter over :attr:`~tlnav_lib.world.scenario.Scenario.propositions`.
        """
        c = self._class.get(int(letter))
        if c is None:
            return ()
        if s == 0:
            return tuple((self._id(q2, c), acc) for q2, acc in self.aut.step(self.aut.initial, letter))
        q, c0 = divmod(s - 1, len(self.letters))
        if self.stutter and c0 == c:
            return ((s, 0),)
        return tuple((self._id(q2, c), acc) for q2, acc in self.aut.step(q, letter))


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


def search_product(ts: TransitionSystem | _CentresOnly, aut: Automaton | LetterMemo, *, cosafe: bool | None = None, engine: str = "compiled") -> SearchResult:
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


def _has_next(f) -> bool:
    stack = [f]
    while stack:
        g = stack.pop()
        if g.op == "X":
            return True
        stack.extend(g.children)
    return False


def _search_flown(ts, aut, stutter: bool, engine: str) -> tuple[SearchResult, bool]:
    """Shortest run of the word the motion flies (module docstring): ``(result, rests)``.

    ``stutter``: read the word with repeats removed (a spec with ``X``). Without a lasso whose
    cycle moves, the shortest prefix after which resting is accepted (``rests`` is then True).
    """
    letters: list[int] = []
    if stutter or not aut.cosafe:
        inside = {a for word in move_letters(ts, aut).values() for a in word}
        letters = sorted(set(np.unique(letter_map(ts, aut)).tolist()) | inside)
    reader = LetterMemo(aut, letters, stutter=True, rest=False) if stutter else aut
    res = search_product(ts, reader, cosafe=bool(aut.cosafe), engine=engine)
    if res.nodes or aut.cosafe:
        return res, False
    rest = LetterMemo(aut, letters, stutter=stutter, rest=True)
    if not rest.final:
        return res, False
    out = search_product(ts, rest, cosafe=True, engine=engine)
    return out, bool(out.nodes)


def _passing_reason(ts, aut, stutter: bool, engine: str) -> str:
    """Why the cell centres' word is not enough, when a plan on it exists but the flown word has none."""
    passing = move_letters(ts, aut)
    if not passing:
        return ""
    centres = _CentresOnly(tuple(ts.propositions), ts.labels, ts.csr, ts.cells, int(ts.start_index), {})
    try:
        plain, _ = _search_flown(centres, aut, stutter, engine)
    except NoPlanError:
        return ""
    props = set(aut.propositions)
    for a, b in zip(plain.nodes[:-1], plain.nodes[1:]):
        if (a, b) in passing:
            def letter(m: int) -> str:
                return format_letter(frozenset(p for k, p in enumerate(aut.propositions) if m >> k & 1))

            def label(k: int) -> str:
                return format_letter(ts.props_of(k) & props)

            ca, cb = (tuple(int(v) for v in ts.cells[k]) for k in (a, b))
            return (f"a path exists on the cell centres' labels, but the motion between them passes labels "
                    f"that the spec forbids, e.g. the move from cell [{ca[0]}, {ca[1]}] to [{cb[0]}, {cb[1]}] "
                    f"passes {' '.join(letter(m) for m in passing[a, b])} between {label(a)} and {label(b)} "
                    "(regions whose edges do not coincide change on one move)")
    return ""


def _constant_propositions(ts, atoms) -> dict:
    """Propositions of ``atoms`` that hold at no TS node (-> False) or at every node (-> True).

    The letters passed inside moves count too: a region thinner than a cell that a move
    crosses is not constant.
    """
    passed = [m for seq in (getattr(ts, "passing_labels", None) or {}).values() for m in seq]
    labels = np.concatenate([np.asarray(ts.labels, dtype=np.int64), np.asarray(passed, dtype=np.int64)])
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
    ConfigError
        ``spec`` is neither text nor an ``ltl.Formula``, ``ts`` is not a transition system, or
        ``engine`` is unknown.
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
    if not isinstance(spec, (str, ltl.Formula)):
        raise ConfigError(f"plan_reference's argument spec must be an LTL formula (str or ltl.Formula), "
                          f"got {type(spec).__name__}")
    if not (hasattr(ts, "propositions") and hasattr(ts, "csr")):
        raise ConfigError(f"plan_reference's argument ts must be a TransitionSystem, got {type(ts).__name__}")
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
    stutter = _has_next(g)
    res, rests = _search_flown(ts, aut, stutter, engine) if not aut.is_empty() else (None, False)
    t3 = time.perf_counter()
    if res is None or not res.nodes:
        if not automata.is_satisfiable(f):
            raise NoPlanError(f"the specification {f} is unsatisfiable: no path can satisfy it")
        passing = _passing_reason(ts, aut, stutter, engine)
        if passing:
            si, sj = ts.start_cell
            raise NoPlanError(f"no path from the start cell [{si}, {sj}] satisfies {f} on the labels the motion "
                              f"passes: {passing}")
        raise NoPlanError(_no_plan_reason(ts, f, g, constants))
    if rests:
        i, j = (int(v) for v in ts.cells[res.nodes[-1]])
        notes.append(f"no cycle of moves satisfies {g}, but staying in cell [{i}, {j}] for ever does: "
                     "the plan ends there at rest")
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
