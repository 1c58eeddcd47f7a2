"""Construction 1: co-safe formulas by formula progression (a deterministic automaton).

A state is a residual obligation kept as a minimal positive DNF over subformulas; reading a
letter progresses it. The residual ``true`` is the ``final`` state, states from which every
(allowed) letter leads only to it are merged into it. Restricted to the letters meeting a
propositional invariant, the same construction handles ``co-safe & G psi``.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable

from .cleanup import (
    _MAX_BRANCHING,
    _MAX_STATES,
    _MAX_TRANSITIONS,
    _Interner,
    _RawGraph,
    _too_large,
)
from .guards import _letter_algebra
from .ltl import TRUE, Formula, _bottom_up

__all__: list[str] = []  # private to the logic stage: no public names

# A residual obligation is a positive Boolean combination of "elements" (NNF subformulas
# whose top operator is not & or |), kept as its minimal DNF: a frozenset of cubes, each a
# frozenset of elements. {} is false, {frozenset()} is true. Monotone functions have a
# unique minimal DNF, so equal residuals (propositionally) are equal states.

_DNF_TRUE: frozenset[frozenset] = frozenset({frozenset()})
_DNF_FALSE: frozenset = frozenset()


def _minimize(cubes: Iterable[frozenset]) -> frozenset:
    """The inclusion-minimal cubes, without the one-element cubes that imply another one
    (:func:`_implying_units`).

    Only a shorter cube can be a proper subset, and one-element cubes are tested as a set of
    elements: residuals of long disjunctions hold hundreds of one-element cubes.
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
    if len(units) > 1:
        implied = _implying_units(units)
        if implied:
            out = [c for c in out if len(c) != 1 or c.isdisjoint(implied)]
    return frozenset(out)


def _implying_units(units: set) -> set:
    """Elements of ``units`` that imply another one, which stays: as one-element cubes they add
    nothing to the disjunction. ``b`` implies ``a U b`` and ``F b`` (through the right sides of
    ``U`` and the bodies of ``F``), and ``F(a & F b)`` implies ``F b``. Without this the residuals
    of ``r0 U (r1 U (... U r19))`` are the 2^19 disjunctions of its suffixes (each equivalent to
    its longest one), and those of ``F(r0 & F(r1 & ...))`` hold every remaining tail."""
    implies: list[tuple] = []  # (implier, implied)
    for e in units:
        x = e
        while x.op in ("U", "F"):
            x = x.children[-1]
            if x in units:
                implies.append((x, e))
        if e.op == "F":  # F(a & F(b & F c)) implies F(b & F c) and F c
            stack = [e.children[0]]
            while stack:
                c = stack.pop()
                if c.op == "&":
                    stack.extend(c.children)
                elif c.op == "F":
                    if c in units:
                        implies.append((e, c))
                    stack.append(c.children[0])
    dropped: set = set()
    for x, w in implies:  # drop x only while its witness w stays (no cycle drops them all)
        if w not in dropped:
            dropped.add(x)
    return dropped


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


# A progression is a partition {residual DNF: letter set} of all letters (letter sets as in
# guards.py), so the cost grows with the number of distinct residuals, not 2^|AP|.

def _p_and(p1: dict, p2: dict) -> dict:
    """The progression of a conjunction from its operands' (``p1``'s false part stays false)."""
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
        if len(out) > _MAX_BRANCHING:
            raise _too_large("successors of one state", _MAX_BRANCHING)
    return out


def _p_or(p1: dict, p2: dict) -> dict:
    """The progression of a disjunction from its operands' (``p1``'s true part stays true)."""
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
        if len(out) > _MAX_BRANCHING:
            raise _too_large("successors of one state", _MAX_BRANCHING)
    return out


def _prog_needs(e: Formula) -> tuple:
    """The subformulas whose progressions the progression of ``e`` combines."""
    return e.children if e.op in ("&", "|", "F", "U", "M") else ()


class _Progressor:
    """Symbolic formula progression over the letters of the local propositions ``local``.

    ``progressor(e)`` is the progression of the NNF subformula ``e``: the residual obligation
    left after each letter, as a partition ``{residual DNF: letter set}`` of all letters
    (memoised, computed children first without recursion).
    """

    def __init__(self, local: tuple[str, ...], symbolic: bool | None = None):
        masks, self.full = _letter_algebra(len(local), symbolic)  # self.full: every letter
        self.masks = dict(zip(local, masks))
        self.memo: dict[Formula, dict[frozenset, int]] = {}

    def const(self, d: frozenset) -> dict[frozenset, int]:
        """The residual ``d`` after every letter."""
        return {d: self.full}

    def __call__(self, e: Formula) -> dict[frozenset, int]:
        r = self.memo.get(e)
        if r is not None:
            return r
        return _bottom_up(e, _prog_needs, self._prog1, self.memo)  # children first, without recursion

    def _prog1(self, e: Formula) -> dict[frozenset, int]:
        """The progression of ``e``, its children's being in ``memo``."""
        op, ch = e.op, e.children
        prog, const, full = self, self.const, self.full
        if op == "true":
            r = const(_DNF_TRUE)
        elif op == "false":
            r = const(_DNF_FALSE)
        elif op in ("ap", "!"):
            m = self.masks[e.name or ch[0].name or ""]  # the atom's name, or the negated atom's
            yes, no = (m, full & ~m) if op == "ap" else (full & ~m, m)
            r = {d: ls for d, ls in ((_DNF_TRUE, yes), (_DNF_FALSE, no)) if ls}
        elif op == "&":
            r = _p_and(prog(ch[0]), prog(ch[1]))
        elif op == "|":
            r = _p_or(prog(ch[0]), prog(ch[1]))
        elif op == "X":
            r = const(_dnf(ch[0]))
        elif op == "F":
            r = _p_or(prog(ch[0]), const(frozenset({frozenset({e})})))
        elif op == "U":
            r = _p_or(prog(ch[1]), _p_and(prog(ch[0]), const(frozenset({frozenset({e})}))))
        elif op == "M":
            r = _p_and(prog(ch[1]), _p_or(prog(ch[0]), const(frozenset({frozenset({e})}))))
        else:
            raise AssertionError(f"operator {op!r} in a co-safe formula")  # the caller checked co-safety
        return r

    def successors(self, d: frozenset) -> dict[frozenset, int]:
        """The progression of a residual DNF ``d``: the disjunction over its cubes of the
        conjunction of their elements' progressions."""
        succ: dict[frozenset, int] = self.const(_DNF_FALSE)
        for cube in d:
            c = self.const(_DNF_TRUE)
            for e in cube:
                c = _p_and(c, self(e))
            succ = _p_or(succ, c)
        return succ


def _residual_graph(progress: _Progressor, start: frozenset, allowed: int) -> tuple[list, _Interner]:
    """The residuals reachable from ``start`` on the ``allowed`` letters, breadth first.

    Returns ``(groups, states)``: ``groups[q]`` maps ``(dst, acceptance mask)`` to a letter set,
    ``states`` numbers the residuals (``start`` is state 0). The residual ``true`` loops on the
    allowed letters with acceptance set 0; the residual ``false`` is not a state.
    """
    state_id = _Interner()
    states = state_id.items
    groups: list[dict[tuple[int, int], int]] = []

    initial = state_id(start)
    todo = deque([initial])
    seen = {initial}
    transitions = 0
    while todo:
        q = todo.popleft()
        d = states[q]
        g: dict[tuple[int, int], int] = {}
        if d == _DNF_TRUE:
            if allowed:
                g[(q, 1)] = allowed  # the final self-loop carries acceptance set 0
        elif d:
            for r_dnf, ls in progress.successors(d).items():
                ls &= allowed
                if r_dnf and ls:
                    r = state_id(r_dnf)
                    g[(r, 0)] = g.get((r, 0), 0) | ls
                    if r not in seen:
                        seen.add(r)
                        todo.append(r)
        groups.append(g)
        transitions += len(g)
        if transitions > _MAX_TRANSITIONS:
            raise _too_large("transitions", _MAX_TRANSITIONS)
        if len(states) > _MAX_STATES:
            raise _too_large("states", _MAX_STATES)
    return groups, state_id


def _universal_states(groups: list[dict[tuple[int, int], int]], t: int, full: int) -> set[int]:
    """The states all of whose ``full`` letters lead only to universal states, ``t`` (the residual
    ``true``) first: a greatest fixpoint computed by rounds."""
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
    return universal


def _merge_into_true(groups: list[dict[tuple[int, int], int]], universal: set[int], t: int, full: int) -> None:
    """Redirect every edge into a ``universal`` state to ``t`` and make each universal state
    ``t``'s accepting self-loop on the ``full`` letters (in place)."""
    for q in range(len(groups)):
        if q in universal:
            groups[q] = {(t, 1): full}
        else:
            new: dict[tuple[int, int], int] = {}
            for (dst, acc), ls in groups[q].items():
                key = (t, 0) if dst in universal else (dst, acc)
                new[key] = new.get(key, 0) | ls
            groups[q] = new


def _progression(nnf: Formula, local: tuple[str, ...], invariant: Formula = TRUE,
                 symbolic: bool | None = None) -> _RawGraph:
    """Deterministic automaton of a co-safe NNF formula, on letters meeting ``invariant``.

    Returns the raw graph for _finish. With an invariant psi the language is that of
    ``nnf & G psi``: no state is then universal, so ``final`` is empty.
    """
    progress = _Progressor(local, symbolic)
    allowed = progress(invariant).get(_DNF_TRUE, 0)  # letters meeting the invariant
    groups, state_id = _residual_graph(progress, _dnf(nnf), allowed)
    initial = 0  # the residual of nnf itself, numbered first

    # Universal states: every (allowed) letter leads only to universal states; merge them
    # into true.
    final: set[int] = set()
    if _DNF_TRUE in state_id.index and allowed:
        t = state_id.index[_DNF_TRUE]
        _merge_into_true(groups, _universal_states(groups, t, allowed), t, allowed)
        if invariant == TRUE:
            final = {t}
    return _RawGraph(groups, initial, 1, final, 1 << len(local), "progression")
