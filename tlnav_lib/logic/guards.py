"""Letter sets as truth tables, and the guards of automaton edges.

A set of letters over ``n`` local propositions is an int: bit ``m`` is set iff letter ``m`` (a
bitmask over the propositions) is in the set. ``_var_masks`` gives the letters in which each
proposition holds; ``_guard`` turns a letter set into a compact sum-of-products
:class:`~tlnav_lib.logic.ltl.Formula` (the guard printed on an edge and in HOA).
"""

from __future__ import annotations

from .ltl import FALSE, TRUE, Formula

__all__: list[str] = []  # private to the logic stage: no public names


def _var_masks(n: int) -> list[int]:
    """masks[x] = set of letters (over n variables) in which variable x is true."""
    full = (1 << (1 << n)) - 1
    masks = []
    for x in range(n):
        block = ((1 << (1 << x)) - 1) << (1 << x)  # 2^x ones after 2^x zeros
        period = 1 << (x + 1)
        m = 0
        for start in range(0, 1 << n, period):
            m |= block << start
        masks.append(m & full)
    return masks


def _as_cube(letterset: int, n: int, masks: list[int], full: int):
    """The literals ``[(variable, value), ...]`` if ``letterset`` is one cube, else None."""
    lits = []
    for x in range(n):
        if letterset & masks[x] == letterset:
            lits.append((x, True))
        elif letterset & ~masks[x] & full == letterset:
            lits.append((x, False))
    free = n - len(lits)
    return lits if lits and bin(letterset).count("1") == 1 << free else None


def _guard(letterset: int, local: tuple[str, ...], masks: list[int],
           cache: dict | None = None) -> Formula:
    """A compact sum-of-products formula for a set of letters (Minato-Morreale ISOP).

    ``cache`` (optional, shared between calls) keeps the literals and cube prefixes built so
    far: ``F g1 & ... & F gn`` has 3^n guards, all cubes sharing their prefixes.
    """
    n = len(local)
    full = (1 << (1 << n)) - 1
    if letterset == full:
        return TRUE
    if letterset == 0:
        return FALSE
    cube = _as_cube(letterset, n, masks, full)
    if cube is not None:  # one product term
        cache = {} if cache is None else cache
        term: Formula | None = None
        for k in range(len(cube)):
            key = tuple(cube[: k + 1])
            if key not in cache:
                x, val = cube[k]
                lit = Formula("ap", (), local[x])
                lit = lit if val else Formula("!", (lit,))
                cache[key] = lit if term is None else Formula("&", (term, lit))
            term = cache[key]
        assert term is not None  # a cube of a non-full letter set has a literal
        return term

    def cof(fn: int, x: int) -> tuple[int, int]:
        m, s = masks[x], 1 << x
        hi = fn & m
        lo = fn & ~m & full
        return lo | (lo << s), hi | (hi >> s)

    def isop(lower: int, upper: int, x: int):
        if lower == 0:
            return [], 0
        if upper == full:
            return [()], full
        x -= 1
        while x >= 0:
            l0, l1 = cof(lower, x)
            u0, u1 = cof(upper, x)
            if l0 != l1 or u0 != u1:
                break
            x -= 1
        c0, f0 = isop(l0 & ~u1 & full, u0, x)
        c1, f1 = isop(l1 & ~u0 & full, u1, x)
        rest = (l0 & ~f0 & full) | (l1 & ~f1 & full)
        cs, fs = isop(rest, u0 & u1, x)
        cover = [c + ((x, False),) for c in c0] + [c + ((x, True),) for c in c1] + cs
        fn = (f0 & ~masks[x] & full) | (f1 & masks[x]) | fs
        return cover, fn

    cover, _ = isop(letterset, letterset, n)
    terms = []
    for cube in cover:
        lits = [Formula("ap", (), local[x]) if val else Formula("!", (Formula("ap", (), local[x]),))
                for x, val in sorted(cube)]
        term = lits[0] if lits else TRUE
        for lit in lits[1:]:
            term = Formula("&", (term, lit))
        terms.append(term)
    g = terms[0]
    for t in terms[1:]:
        g = Formula("|", (g, t))
    return g
