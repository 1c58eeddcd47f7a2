"""LTL on lasso words ``(letters, loop)``: the cheap probes of the vacuity check.

A lasso word is a finite tuple of letters (frozensets of proposition names) whose suffix from
index ``loop`` repeats forever. ``_lasso_holds`` evaluates a formula on one by fixpoints over
its positions, without an automaton.
"""

from __future__ import annotations

from .ltl import Formula

__all__: list[str] = []  # private to the logic stage: no public names


def _probe_words(atoms: list[str], name: str, value: bool) -> list[tuple[tuple[frozenset, ...], int]]:
    """Short lasso words ``(letters, loop)`` over ``atoms`` in which ``name`` is ``value`` at the
    first position (forever, or only there): only such words can tell ``f`` from ``f`` with
    ``name`` replaced by the other constant."""
    every = frozenset(atoms)
    none: frozenset = frozenset()
    base = [none, every]
    for other in atoms:
        if other != name:
            base += [frozenset({other}), every - {other}]

    def force(letter):
        return letter | {name} if value else letter - {name}

    words: list[tuple[tuple[frozenset, ...], int]] = []
    for a in base:
        fa = force(a)
        words.append(((fa,), 0))  # forever
        words += [((fa, b), 1) for b in (none, every)]  # only at the first position
        words.append(((force(none), a), 1))  # then a forever
    return list(dict.fromkeys(words))


def _lasso_holds(f: Formula, word, memo: dict) -> bool:
    """Whether ``f`` holds at position 0 of the lasso word ``word = (letters, loop)``."""
    key = (f, word)
    if key not in memo:
        memo[key] = bool(_lasso_positions(f, word, memo) & 1)
    return memo[key]


def _lasso_positions(f: Formula, word, memo: dict) -> int:
    """Bitmask of the positions of the lasso word where ``f`` holds (fixpoints on positions).

    Subformulas are evaluated children first with an explicit stack (formulas may be thousands
    of levels deep or long ``&``/``|`` chains), each distinct one once (``memo``).
    """
    key = ("pos", f, word)
    if key in memo:
        return memo[key]
    letters, loop = word
    m = len(letters)
    allpos = (1 << m) - 1
    nxt = [k + 1 if k + 1 < m else loop for k in range(m)]

    def pre(s: int) -> int:  # positions whose successor is in s
        return sum(1 << k for k in range(m) if s >> nxt[k] & 1)

    def fix(step, start: int) -> int:
        s = start
        while True:
            t = step(s)
            if t == s:
                return s
            s = t

    def node(g: Formula, sub: list[int]) -> int:
        op = g.op
        if op == "true":
            return allpos
        if op == "false":
            return 0
        if op == "ap":
            return sum(1 << k for k in range(m) if g.name in letters[k])
        if op == "!":
            return allpos & ~sub[0]
        if op == "&":
            return sub[0] & sub[1]
        if op == "|":
            return sub[0] | sub[1]
        if op == "->":
            return (allpos & ~sub[0]) | sub[1]
        if op == "<->":
            return allpos & ~(sub[0] ^ sub[1])
        if op == "X":
            return pre(sub[0])
        if op == "F":
            return fix(lambda s: sub[0] | pre(s), 0)
        if op == "G":
            return fix(lambda s: sub[0] & pre(s), allpos)
        if op == "U":
            return fix(lambda s: sub[1] | (sub[0] & pre(s)), 0)
        if op == "W":
            return fix(lambda s: sub[1] | (sub[0] & pre(s)), allpos)
        if op == "R":
            return fix(lambda s: sub[1] & (sub[0] | pre(s)), allpos)
        if op == "M":
            return fix(lambda s: sub[1] & (sub[0] | pre(s)), 0)
        raise AssertionError(f"unknown operator {op!r}")  # Formula admits no other operator

    # Children first with an explicit stack; `val` holds this word's values by node identity
    # (a lookup in `memo` compares equal formulas node by node).
    val: dict[int, int] = {}
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        g, ready = stack.pop()
        if id(g) in val:
            continue
        if ready:
            r = val[id(g)] = node(g, [val[id(c)] for c in g.children])
            memo[("pos", g, word)] = r
            continue
        known = memo.get(("pos", g, word))
        if known is not None:
            val[id(g)] = known
            continue
        stack.append((g, True))
        stack.extend((c, False) for c in g.children if id(c) not in val)
    return val[id(f)]
