"""Construction 2: any LTL formula by tableau (GPVW / Couvreur style, transition-based acceptance).

A state is a set of obligations (NNF subformulas); expanding it yields transitions (literals
now, obligations next). There is one acceptance set per ``U``/``F``/``M`` subformula; a
transition belongs to it unless it postponed that eventuality.
"""

from __future__ import annotations

from collections import deque

from .cleanup import _MAX_STATES, _MAX_TRANSITIONS, _Interner, _RawGraph, _too_large
from .guards import _letter_algebra
from .ltl import Formula, _bottom_up

__all__: list[str] = []  # private to the logic stage: no public names

#: At most this many pairs of options are combined in one step of an expansion (the options are
#: then compared pairwise): ``G F g1 & ... & G F gn`` has 2^n options in its one state.
_MAX_OPTIONS = 1024


def _conjuncts(f: Formula) -> frozenset:
    """Top-level conjuncts of ``f`` as a set of obligations (``true`` -> empty set)."""
    out = set()
    stack = [f]
    while stack:
        g = stack.pop()
        if g.op == "&":
            stack.extend(g.children)
        elif g.op != "true":
            out.add(g)
    return frozenset(out)


def _eventualities(nnf: Formula) -> dict[Formula, int]:
    """The ``U``/``F``/``M`` subformulas of ``nnf``, numbered in order of discovery: acceptance
    set ``i`` is that of the eventuality numbered ``i``."""
    eventualities: dict[Formula, int] = {}
    stack = [nnf]
    while stack:
        g = stack.pop()
        if g.op in ("U", "F", "M") and g not in eventualities:
            eventualities[g] = len(eventualities)
        stack.extend(g.children)
    return eventualities


def _minimal(opts) -> list:
    """``opts`` without duplicates and without the ones a weaker option implies (fewer literals,
    fewer next obligations, fewer postponed eventualities)."""
    opts = list(dict.fromkeys(opts))
    if len(opts) < 2:
        return opts
    opts.sort(key=lambda o: (o[0].bit_count() + o[1].bit_count() + len(o[2]), o[3].bit_count()))
    kept: list = []
    for o in opts:
        p, n_, x, d = o
        if not any(k[0] & p == k[0] and k[1] & n_ == k[1] and k[2] <= x and k[3] & d == k[3] for k in kept):
            kept.append(o)
    return kept


def _option_needs(h: Formula) -> tuple:
    """The subformulas whose options those of ``h`` are built from (not under an ``X``)."""
    return h.children if h.op != "X" else ()


class _Expander:
    """Expansion of obligation sets into transitions, for the formula whose eventualities are
    ``eventualities``, over the propositions ``local``.

    An option is a way to meet an obligation now: (positive literals, negative literals, next
    obligations, postponed eventualities), the literals as bitmasks over ``local``, the
    eventualities as a bitmask over their numbers.
    """

    def __init__(self, local: tuple[str, ...], eventualities: dict[Formula, int]):
        self.bit = {p: 1 << i for i, p in enumerate(local)}
        self.eventualities = eventualities
        self.all_acc = (1 << len(eventualities)) - 1
        # Obligations that expanding another one of the same set meets in every branch anyway
        # (the right side of R and M, the body of G, both sides of &) add nothing: expand() gives
        # the same transitions without them. Dropping them keeps, e.g., a R (b R (c R ...)) at one
        # state per depth instead of one per subset of the chain (2^n states, 7.5 s for 12 terms).
        self.always: dict[Formula, frozenset] = {}
        self.memo: dict[Formula, list] = {}  # options per subformula

    def met_by(self, g: Formula) -> frozenset:
        """The subformulas that every expansion of ``g`` expands too (not ``g`` itself)."""
        always = self.always
        if g in always:
            return always[g]
        stack = [(g, False)]
        while stack:
            h, ready = stack.pop()
            if h in always:
                continue
            kids = h.children if h.op in ("&", "G") else h.children[1:] if h.op in ("R", "M") else ()
            if ready or not kids:
                always[h] = frozenset(kids).union(*(always[k] for k in kids))
            else:
                stack.append((h, True))
                stack.extend((k, False) for k in kids if k not in always)
        return always[g]

    def absorb(self, obligations: frozenset) -> frozenset:
        """``obligations`` without those another one of them meets anyway (:meth:`met_by`)."""
        if len(obligations) < 2:
            return obligations
        covered = frozenset().union(*(self.met_by(g) for g in obligations))
        return obligations - covered if covered & obligations else obligations

    def both(self, xs, ys) -> list:
        """Every consistent pair of an option of ``xs`` and one of ``ys``, minimal."""
        absorb = self.absorb
        if len(xs) * len(ys) > _MAX_OPTIONS:
            raise _too_large("ways out of one state", _MAX_OPTIONS)
        return _minimal((p1 | p2, n1 | n2, absorb(x1 | x2), d1 | d2) for p1, n1, x1, d1 in xs
                        for p2, n2, x2, d2 in ys if not (p1 | p2) & (n1 | n2))

    def options(self, g: Formula) -> list:
        """The ways to meet ``g`` now, from its children's (in ``memo``: called bottom up)."""
        op, ch = g.op, g.children
        memo, both = self.memo, self.both
        if op == "true":
            return [(0, 0, frozenset(), 0)]
        if op == "false":
            return []
        if op == "ap":
            return [(self.bit[str(g.name)], 0, frozenset(), 0)]
        if op == "!":
            return [(0, self.bit[str(ch[0].name)], frozenset(), 0)]
        if op == "X":
            return [(0, 0, _conjuncts(ch[0]), 0)]
        later = [(0, 0, frozenset({g}), 1 << self.eventualities[g] if op in ("U", "F", "M") else 0)]
        if op == "&":
            return both(memo[ch[0]], memo[ch[1]])
        if op == "|":
            return _minimal(memo[ch[0]] + memo[ch[1]])
        if op == "G":  # a now and G a next
            return both(memo[ch[0]], later)
        if op == "F":  # a now, or postpone
            return _minimal(memo[ch[0]] + later)
        if op in ("U", "W"):  # b now, or a now and postpone
            return _minimal(memo[ch[1]] + both(memo[ch[0]], later))
        if op in ("M", "R"):  # a & b now, or b now and postpone
            return _minimal(both(memo[ch[1]], memo[ch[0]]) + both(memo[ch[1]], later))
        raise AssertionError(f"operator {op!r} not in NNF")  # to_nnf ran first

    def expand(self, obligations: frozenset) -> list[tuple[int, int, frozenset, int]]:
        """All ways to meet ``obligations``: (positive lits, negative lits, next, acc mask)."""
        out: list = [(0, 0, frozenset(), 0)]
        for g in obligations:
            out = self.both(out, _bottom_up(g, _option_needs, self.options, self.memo))
        all_acc = self.all_acc
        return [(p, n_, x, all_acc & ~d) for p, n_, x, d in out]


def _literal_letters(pos: int, neg: int, masks: list, full):
    """The letters (a subset of ``full``) in which the propositions of ``pos`` hold and those of
    ``neg`` do not."""
    ls = full
    for k in range(len(masks)):
        if pos >> k & 1:
            ls &= masks[k]
        elif neg >> k & 1:
            ls &= ~masks[k]
    return ls & full


def _tableau(nnf: Formula, local: tuple[str, ...], symbolic: bool | None = None) -> _RawGraph:
    """Generalized Büchi automaton of any NNF formula by tableau expansion (one acceptance set
    per ``U``/``F``/``M`` subformula)."""
    letters = 1 << len(local)
    masks, full_letters = _letter_algebra(len(local), symbolic)
    eventualities = _eventualities(nnf)
    expander = _Expander(local, eventualities)

    state_id = _Interner()
    index, states = state_id.index, state_id.items
    groups: list[dict[tuple[int, int], int]] = []

    init = expander.absorb(_conjuncts(nnf))
    initial = state_id(init)
    todo = deque([initial])
    seen = {initial}
    transitions = 0
    while todo:
        q = todo.popleft()
        grp: dict[tuple[int, int], int] = {}
        for pos, neg, nxt, acc in expander.expand(states[q]):
            ls = _literal_letters(pos, neg, masks, full_letters)
            if not ls:
                continue
            r = state_id(nxt)
            grp[(r, acc)] = grp.get((r, acc), 0) | ls
            if r not in seen:
                seen.add(r)
                todo.append(r)
        groups.append(grp)
        transitions += len(grp)
        if transitions > _MAX_TRANSITIONS or len(states) > _MAX_STATES:
            limit, what = (_MAX_STATES, "states") if len(states) > _MAX_STATES else (_MAX_TRANSITIONS, "transitions")
            raise _too_large(what, limit)
    final = {index[frozenset()]} if frozenset() in index else set()
    return _RawGraph(groups, initial, len(eventualities), final, letters, "tableau")
