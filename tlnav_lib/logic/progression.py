"""Construction 1: co-safe formulas by formula progression (a deterministic automaton).

A state is a residual obligation kept as a minimal positive DNF over subformulas; reading a
letter progresses it. The residual ``true`` is the ``final`` state, states from which every
(allowed) letter leads only to it are merged into it. Restricted to the letters meeting a
propositional invariant, the same construction handles ``co-safe & G psi``.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable

from .cleanup import _Interner, _RawGraph
from .guards import _var_masks
from .ltl import TRUE, Formula, _bottom_up

# A residual obligation is a positive Boolean combination of "elements" (NNF subformulas
# whose top operator is not & or |), kept as its minimal DNF: a frozenset of cubes, each a
# frozenset of elements. {} is false, {frozenset()} is true. Monotone functions have a
# unique minimal DNF, so equal residuals (propositionally) are equal states.

_DNF_TRUE: frozenset[frozenset] = frozenset({frozenset()})
_DNF_FALSE: frozenset = frozenset()


def _minimize(cubes: Iterable[frozenset]) -> frozenset:
    """The inclusion-minimal cubes.

    Only a shorter cube can be a proper subset, and one-element cubes are tested as a set of
    elements: residuals of long ``U`` chains or disjunctions hold hundreds of one-element cubes.
    """
    cs = set(cubes)
    if frozenset() in cs:
        return _DNF_TRUE
    out: list[frozenset] = []
    units: set = set()  # elements of the kept one-element cubes
    shorter: list[frozenset] = []  # kept cubes of 2 or more elements, shorter than c
    same: list[frozenset] = []  # kept cubes of 2 or more elements, as long as c
    length = 0
    for c in sorted(cs, key=len):
        if len(c) != length:
            shorter += same
            same, length = [], len(c)
        if not units.isdisjoint(c) or any(o <= c for o in shorter):
            continue
        if length == 1:
            units |= c
        else:
            same.append(c)
        out.append(c)
    return frozenset(out)


def _dnf_or(a: frozenset, b: frozenset) -> frozenset:
    if a == _DNF_TRUE or b == _DNF_TRUE:
        return _DNF_TRUE
    return _minimize(a | b)


def _dnf_and(a: frozenset, b: frozenset) -> frozenset:
    if not a or not b:
        return _DNF_FALSE
    if a == _DNF_TRUE:
        return b
    if b == _DNF_TRUE:
        return a
    cubes = []
    for x in a:
        for y in b:
            c = x | y
            if not _contradictory(c):
                cubes.append(c)
    return _minimize(cubes)


def _contradictory(cube: frozenset) -> bool:
    for e in cube:
        if e.op == "!" and e.children[0] in cube:
            return True
    return False


def _dnf(f: Formula) -> frozenset:
    """The minimal DNF of ``f`` over its elements (bottom-up over its ``&``/``|`` nodes)."""
    memo: dict[Formula, frozenset] = {}

    def needs(g: Formula):
        return g.children if g.op in ("&", "|") else ()

    def value(g: Formula) -> frozenset:
        if g.op == "true":
            return _DNF_TRUE
        if g.op == "false":
            return _DNF_FALSE
        if g.op == "&":
            return _dnf_and(memo[g.children[0]], memo[g.children[1]])
        if g.op == "|":
            return _dnf_or(memo[g.children[0]], memo[g.children[1]])
        return frozenset({frozenset({g})})

    return _bottom_up(f, needs, value, memo)


def _progression(nnf: Formula, local: tuple[str, ...], invariant: Formula = TRUE) -> _RawGraph:
    """Deterministic automaton of a co-safe NNF formula, on letters meeting ``invariant``.

    Returns the raw graph for _finish. With an invariant psi the language is that of
    ``nnf & G psi``: no state is then universal, so ``final`` is empty.
    """
    # Progression is computed symbolically: prog(e) is a partition {residual: letter set}
    # of all letters, so the cost grows with the number of distinct residuals, not 2^|AP|.
    masks = dict(zip(local, _var_masks(len(local))))
    letters = 1 << len(local)
    full = (1 << letters) - 1
    memo: dict[Formula, dict[frozenset, int]] = {}

    def p_and(p1: dict, p2: dict) -> dict:
        out: dict[frozenset, int] = {}
        for d1, l1 in p1.items():
            if not d1:
                out[d1] = out.get(d1, 0) | l1
                continue
            for d2, l2 in p2.items():
                ls = l1 & l2
                if ls:
                    d = _dnf_and(d1, d2)
                    out[d] = out.get(d, 0) | ls
        return out

    def p_or(p1: dict, p2: dict) -> dict:
        out: dict[frozenset, int] = {}
        for d1, l1 in p1.items():
            if d1 == _DNF_TRUE:
                out[d1] = out.get(d1, 0) | l1
                continue
            for d2, l2 in p2.items():
                ls = l1 & l2
                if ls:
                    d = _dnf_or(d1, d2)
                    out[d] = out.get(d, 0) | ls
        return out

    def const(d: frozenset) -> dict:
        return {d: full}

    def needs(e: Formula) -> tuple:  # the subformulas whose progressions prog(e) combines
        return e.children if e.op in ("&", "|", "F", "U", "M") else ()

    def prog(e: Formula) -> dict[frozenset, int]:
        r = memo.get(e)
        if r is not None:
            return r
        return _bottom_up(e, needs, prog1, memo)  # children first, without recursion

    def prog1(e: Formula) -> dict[frozenset, int]:  # prog(e), the children's being in memo
        op, ch = e.op, e.children
        if op == "true":
            r = const(_DNF_TRUE)
        elif op == "false":
            r = const(_DNF_FALSE)
        elif op in ("ap", "!"):
            m = masks[e.name or ch[0].name or ""]  # the atom's name, or the negated atom's
            yes, no = (m, full & ~m) if op == "ap" else (full & ~m, m)
            r = {d: ls for d, ls in ((_DNF_TRUE, yes), (_DNF_FALSE, no)) if ls}
        elif op == "&":
            r = p_and(prog(ch[0]), prog(ch[1]))
        elif op == "|":
            r = p_or(prog(ch[0]), prog(ch[1]))
        elif op == "X":
            r = const(_dnf(ch[0]))
        elif op == "F":
            r = p_or(prog(ch[0]), const(frozenset({frozenset({e})})))
        elif op == "U":
            r = p_or(prog(ch[1]), p_and(prog(ch[0]), const(frozenset({frozenset({e})}))))
        elif op == "M":
            r = p_and(prog(ch[1]), p_or(prog(ch[0]), const(frozenset({frozenset({e})}))))
        else:
            raise AssertionError(f"operator {op!r} in a co-safe formula")  # the caller checked co-safety
        return r

    allowed = prog(invariant).get(_DNF_TRUE, 0)  # letters meeting the invariant

    state_id = _Interner()
    index, states = state_id.index, state_id.items
    groups: list[dict[tuple[int, int], int]] = []

    initial = state_id(_dnf(nnf))
    todo = deque([initial])
    seen = {initial}
    while todo:
        q = todo.popleft()
        d = states[q]
        g: dict[tuple[int, int], int] = {}
        if d == _DNF_TRUE:
            if allowed:
                g[(q, 1)] = allowed  # the final self-loop carries acceptance set 0
        elif d:
            succ: dict[frozenset, int] = const(_DNF_FALSE)
            for cube in d:
                c = const(_DNF_TRUE)
                for e in cube:
                    c = p_and(c, prog(e))
                succ = p_or(succ, c)
            for r_dnf, ls in succ.items():
                ls &= allowed
                if r_dnf and ls:
                    r = state_id(r_dnf)
                    g[(r, 0)] = g.get((r, 0), 0) | ls
                    if r not in seen:
                        seen.add(r)
                        todo.append(r)
        groups.append(g)

    # Universal states: every (allowed) letter leads only to universal states; merge them
    # into true.
    full = allowed
    if _DNF_TRUE in index and allowed:
        t = index[_DNF_TRUE]
        universal = {t}
        changed = True
        while changed:
            changed = False
            for q, g in enumerate(groups):
                if q in universal:
                    continue
                covered = 0
                ok = True
                for (dst, _), ls in g.items():
                    if dst not in universal:
                        ok = False
                        break
                    covered |= ls
                if ok and covered == full:
                    universal.add(q)
                    changed = True
        for q in range(len(groups)):
            if q in universal:
                groups[q] = {(t, 1): full}
            else:
                new: dict[tuple[int, int], int] = {}
                for (dst, acc), ls in groups[q].items():
                    key = (t, 0) if dst in universal else (dst, acc)
                    new[key] = new.get(key, 0) | ls
                groups[q] = new
        final = {t} if invariant == TRUE else set()
    else:
        final = set()
    return _RawGraph(groups, initial, 1, final, letters, "progression")
