"""Clean-up shared by the two automaton constructions (progression and tableau).

A construction returns a :class:`_RawGraph`; ``_finish`` prunes the states that cannot reach
an accepting cycle, merges bisimilar states, strips acceptance marks that cannot matter and
renumbers the states in breadth-first order from the initial one (the final state numbering).
:class:`_Interner` numbers the states while a construction explores them.
"""

from __future__ import annotations

from collections import deque
from typing import Literal, NamedTuple

from ..errors import SpecError
from .guards import _lowest_letter

__all__: list[str] = []  # private to the logic stage: no public names

#: A construction refuses a formula whose automaton needs more transitions than this in all, ...
_MAX_TRANSITIONS = 200_000
#: ... more states, or more ways out of one state (successor residuals or tableau options). Some
#: formulas need exponentially many whatever the letters: ``F g1 & ... & F gn`` 2^n states and
#: 3^n transitions, ``G F g1 & ... & G F gn`` 2^n transitions (each letter its own marks).
_MAX_STATES = 100_000
_MAX_BRANCHING = 4096


def _too_large(what: str, limit: int) -> SpecError:
    """The error for a formula whose automaton would need more than ``limit`` ``what``."""
    return SpecError(
        f"the specification is too large for an explicit automaton: it needs more than {limit} "
        f"{what} (n any-order goals F g1 & ... & F gn need 2^n states and 3^n transitions, n "
        f"recurring goals G F g1 & ... & G F gn need 2^n transitions); split it into smaller tasks"
    )


class _Interner:
    """Numbers distinct hashable keys 0, 1, 2, ... in order of first appearance (automaton states)."""

    def __init__(self):
        self.index: dict = {}
        self.items: list = []

    def __call__(self, key) -> int:
        if key not in self.index:
            self.index[key] = len(self.items)
            self.items.append(key)
        return self.index[key]


class _RawGraph(NamedTuple):
    """An automaton as a construction built it, before ``_finish`` cleans it up.

    ``groups[q]`` maps ``(dst, acceptance bitmask)`` to the set of letters on which state ``q``
    moves there (a letter set of ``tlnav_lib.logic.guards``: a truth table over the ``letters``
    local letters, or a BDD over many propositions).
    """

    groups: list[dict[tuple[int, int], int]]
    initial: int
    num_acceptance_sets: int
    final: set[int]
    letters: int
    construction: Literal["progression", "tableau"]


def _sccs(n: int, succ: list[list[int]]) -> list[int]:
    """Tarjan's SCCs (iterative); returns comp[q]."""
    index = [-1] * n
    low = [0] * n
    comp = [-1] * n
    on_stack = [False] * n
    stack: list[int] = []
    counter = 0
    ncomp = 0
    for root in range(n):
        if index[root] != -1:
            continue
        work = [(root, 0)]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        while work:
            v, i = work[-1]
            if i < len(succ[v]):
                work[-1] = (v, i + 1)
                w = succ[v][i]
                if index[w] == -1:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, 0))
                elif on_stack[w]:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    u = work[-1][0]
                    low[u] = min(low[u], low[v])
                if low[v] == index[v]:
                    while True:
                        w = stack.pop()
                        on_stack[w] = False
                        comp[w] = ncomp
                        if w == v:
                            break
                    ncomp += 1
    return comp


def _dedupe(g: dict[tuple[int, int], int]) -> dict[tuple[int, int], int]:
    """Per letter, drop (dst, acc) when (dst, acc') with acc' a strict superset is there."""
    by_dst: dict[int, list] = {}
    for key in g:
        by_dst.setdefault(key[0], []).append(key)
    if all(len(keys) == 1 for keys in by_dst.values()):  # the common case: nothing to compare
        return {k: v for k, v in g.items() if v}
    out = dict(g)
    for keys in by_dst.values():
        for k1 in keys:
            for k2 in keys:
                if k1 != k2 and (k1[1] & k2[1]) == k1[1]:
                    out[k1] &= ~out[k2]
    return {k: v for k, v in out.items() if v}


def _live(groups, num_acc):
    """States that can reach an accepting SCC (one whose inner edges carry every set)."""
    all_acc = (1 << num_acc) - 1
    succ = [sorted({d for (d, _) in g}) for g in groups]
    comp = _sccs(len(groups), succ)
    acc_in: dict[int, int] = {}
    for q, g in enumerate(groups):
        for (d, a) in g:
            if comp[d] == comp[q]:
                acc_in[comp[q]] = acc_in.get(comp[q], 0) | a
    good = {c for c, a in acc_in.items() if a == all_acc}
    pred: list[list[int]] = [[] for _ in groups]
    for q, s in enumerate(succ):
        for d in s:
            pred[d].append(q)
    live = [comp[q] in good for q in range(len(groups))]
    work = [q for q in range(len(groups)) if live[q]]
    while work:
        v = work.pop()
        for u in pred[v]:
            if not live[u]:
                live[u] = True
                work.append(u)
    return live, comp


def _bisimulation_quotient(groups, initial, final):
    """Merge bisimilar states (same letters to the same classes with the same marks).

    Returns (groups, 0, final) renumbered in BFS order from the initial state; states
    unreachable from it are dropped.
    """
    states = range(len(groups))
    # Partition refinement to the coarsest bisimulation (unique, so the result does not depend
    # on the order of the splits): a block splits by its members' signatures; a split block
    # keeps its number for the first part, and only the predecessors of the states that got a
    # new number are re-signed (a chain of n states takes n rounds; each touches few states).
    block = [0] * len(groups)
    members: dict[int, list[int]] = {0: list(states)}
    pred: list[set[int]] = [set() for _ in states]
    for q in states:
        for (d, _) in groups[q]:
            pred[d].add(q)
    sig_of: list = [None] * len(groups)
    dirty = set(states)
    while dirty:
        for q in dirty:
            sig: dict[tuple[int, int], int] = {}
            for (d, a), ls in groups[q].items():
                key = (block[d], a)
                sig[key] = sig.get(key, 0) | ls
            sig_of[q] = frozenset(_dedupe(sig).items())
        moved = []
        for b in sorted({block[q] for q in dirty}):
            parts: dict = {}
            for q in members[b]:
                parts.setdefault(sig_of[q], []).append(q)
            if len(parts) == 1:
                continue
            first, *rest = parts.values()
            members[b] = first
            for part in rest:
                nb = len(members)
                members[nb] = part
                for q in part:
                    block[q] = nb
                moved += part
        dirty = {u for q in moved for u in pred[q]}
    rep: dict[int, int] = {}
    for q in states:
        rep.setdefault(block[q], q)
    order = {block[initial]: 0}
    queue = deque([block[initial]])
    quotient = []
    while queue:
        b = queue.popleft()
        g: dict[tuple[int, int], int] = {}
        for (d, a), ls in groups[rep[b]].items():
            g[(block[d], a)] = g.get((block[d], a), 0) | ls
        g = _dedupe(g)
        for (db, _acc), _ in sorted(g.items(), key=lambda kv: (_lowest_letter(kv[1]), kv[0][1])):
            if db not in order:
                order[db] = len(order)
                queue.append(db)
        quotient.append((b, g))
    out: list = [None] * len(order)
    for b, g in quotient:
        out[order[b]] = {(order[db], a): ls for (db, a), ls in g.items()}
    new_final = {order[block[q]] for q in final if block[q] in order}
    return out, 0, new_final


def _finish(raw: _RawGraph):
    """Prune useless states, merge bisimilar ones, strip marks that cannot matter, merge again.

    Returns (groups, initial, num_acc, final) with initial == 0; an empty language gives a
    single state without edges. The progression's single acceptance set is kept as is.
    """
    groups, initial, num_acc, final = raw.groups, raw.initial, raw.num_acceptance_sets, raw.final
    keep_acceptance = raw.construction == "progression"
    groups = [_dedupe(g) for g in groups]
    live, _ = _live(groups, num_acc)
    if not live[initial]:
        return [{}], 0, num_acc, set()
    groups = [{k: ls for k, ls in g.items() if live[k[0]]} if live[q] else {}
              for q, g in enumerate(groups)]
    groups, initial, final = _bisimulation_quotient(groups, initial, final)

    # Marks on edges between SCCs are seen finitely often on any run: irrelevant.
    _, comp = _live(groups, num_acc)
    stripped = []
    for q, g in enumerate(groups):
        h: dict[tuple[int, int], int] = {}
        for (d, a), ls in g.items():
            key = (d, a if comp[d] == comp[q] else 0)
            h[key] = h.get(key, 0) | ls
        stripped.append(_dedupe(h))
    groups = stripped
    if not keep_acceptance and num_acc:
        # An acceptance set on every cyclic edge constrains nothing; drop it.
        on_all = (1 << num_acc) - 1
        for q, g in enumerate(groups):
            for (d, a) in g:
                if comp[d] == comp[q]:
                    on_all &= a
        keep_bits = [i for i in range(num_acc) if not on_all >> i & 1]
        if len(keep_bits) < num_acc:
            renamed = []
            for g in groups:
                h = {}
                for (d, a), ls in g.items():
                    a2 = sum(1 << j for j, i in enumerate(keep_bits) if a >> i & 1)
                    h[(d, a2)] = h.get((d, a2), 0) | ls
                renamed.append(_dedupe(h))
            groups = renamed
            num_acc = len(keep_bits)
    groups, initial, final = _bisimulation_quotient(groups, initial, final)
    return groups, initial, num_acc, final
