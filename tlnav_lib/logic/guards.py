"""Letter sets (truth tables over few propositions, BDDs over many) and the guards of edges.

A letter is a bitmask over the ``n`` local propositions (bit ``x`` set iff proposition ``x``
holds). A set of letters is one of two kinds, chosen once per translation by
``_letter_algebra``:

* up to ``_TRUTH_TABLE_MAX`` propositions, an int: bit ``m`` is set iff letter ``m`` is in
  the set (bit-parallel ``& | ~`` on ``2^n``-bit ints, the fastest for few propositions);
* over more, a ``_Letters``: a node of a reduced ordered BDD (``_Bdd``, proposition
  ``n - 1`` at the root), with the same operators, so a set costs what its formula costs, not
  ``2^n`` bits (``G !r1 & ... & G !r39`` is a chain of 39 nodes).

Both kinds support ``&``, ``|``, ``~`` (within the full set), truth, equality and hashing (BDD
nodes are unique), and mix with the int ``0`` (the empty set). ``_guard`` turns a letter set
into a compact sum-of-products :class:`~tlnav_lib.logic.ltl.Formula` (the guard printed on an
edge and in HOA) by the same Minato-Morreale recursion for both kinds, so the guards do not
depend on the kind; ``_lowest_letter``, ``_contains`` and ``_iter_letters`` read a
set of either kind.
"""

from __future__ import annotations

from typing import Any, Iterator, Union

from .ltl import FALSE, TRUE, Formula

__all__: list[str] = []  # private to the logic stage: no public names

#: Letter sets over at most this many propositions are truth tables (ints), BDDs above.
_TRUTH_TABLE_MAX = 12


class _Bdd:
    """A reduced ordered BDD manager: node 0 is false, 1 is true; variable ``n - 1`` is on top.

    Node ``u > 1`` tests variable ``var[u]`` (children ``lo[u]`` if false, ``hi[u]`` if true,
    both over lower variables). Nodes are unique (hash-consed), so equal sets are equal ints.
    """

    def __init__(self, n: int):
        self.n = n
        self.var = [-1, -1]
        self.lo = [0, 1]
        self.hi = [0, 1]
        self.unique: dict[tuple[int, int, int], int] = {}
        self.memo: dict[tuple, int] = {}

    def mk(self, v: int, lo: int, hi: int) -> int:
        if lo == hi:
            return lo
        key = (v, lo, hi)
        u = self.unique.get(key)
        if u is None:
            u = self.unique[key] = len(self.var)
            self.var.append(v)
            self.lo.append(lo)
            self.hi.append(hi)
        return u

    def cofactors(self, u: int, v: int) -> tuple[int, int]:
        """``(u with v false, u with v true)``; ``v`` is at or above ``u``'s top variable."""
        return (self.lo[u], self.hi[u]) if self.var[u] == v else (u, u)

    def and_(self, a: int, b: int) -> int:
        if a == 0 or b == 0:
            return 0
        if a == 1 or a == b:
            return b
        if b == 1:
            return a
        if a > b:
            a, b = b, a
        key = ("&", a, b)
        r = self.memo.get(key)
        if r is None:
            v = max(self.var[a], self.var[b])
            a0, a1 = self.cofactors(a, v)
            b0, b1 = self.cofactors(b, v)
            r = self.memo[key] = self.mk(v, self.and_(a0, b0), self.and_(a1, b1))
        return r

    def or_(self, a: int, b: int) -> int:
        if a == 1 or b == 1:
            return 1
        if a == 0 or a == b:
            return b
        if b == 0:
            return a
        if a > b:
            a, b = b, a
        key = ("|", a, b)
        r = self.memo.get(key)
        if r is None:
            v = max(self.var[a], self.var[b])
            a0, a1 = self.cofactors(a, v)
            b0, b1 = self.cofactors(b, v)
            r = self.memo[key] = self.mk(v, self.or_(a0, b0), self.or_(a1, b1))
        return r

    def not_(self, a: int) -> int:
        if a < 2:
            return 1 - a
        key = ("!", a)
        r = self.memo.get(key)
        if r is None:
            r = self.memo[key] = self.mk(self.var[a], self.not_(self.lo[a]), self.not_(self.hi[a]))
        return r


class _Letters:
    """A set of letters as a node of a :class:`_Bdd` (operators as on truth-table ints)."""

    __slots__ = ("bdd", "node")

    def __init__(self, bdd: _Bdd, node: int):
        self.bdd = bdd
        self.node = node

    def _other(self, other) -> int:
        if isinstance(other, _Letters):
            return other.node
        if other == 0:  # the int 0 is the empty set (``d.get(key, 0) | letters``)
            return 0
        return NotImplemented

    def __and__(self, other):
        o = self._other(other)
        return NotImplemented if o is NotImplemented else _Letters(self.bdd, self.bdd.and_(self.node, o))

    __rand__ = __and__

    def __or__(self, other):
        o = self._other(other)
        return NotImplemented if o is NotImplemented else _Letters(self.bdd, self.bdd.or_(self.node, o))

    __ror__ = __or__

    def __invert__(self):
        return _Letters(self.bdd, self.bdd.not_(self.node))

    def __bool__(self) -> bool:
        return self.node != 0

    def __eq__(self, other) -> bool:
        if isinstance(other, _Letters):
            return self.node == other.node and self.bdd is other.bdd
        return other == 0 and self.node == 0

    def __hash__(self) -> int:
        return hash(self.node)

    def __repr__(self) -> str:
        return f"_Letters(node={self.node})"


LetterSet = Union[int, _Letters]


def _var_masks(n: int) -> list[int]:
    """masks[x] = set of letters (over n variables) in which variable x is true (truth tables)."""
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


def _letter_algebra(n: int, symbolic: bool | None = None) -> tuple[list[Any], Any]:
    """``(masks, full)`` over ``n`` propositions: ``masks[x]`` is the set of letters in which
    proposition ``x`` holds, ``full`` the set of every letter. Truth tables (ints) up to
    :data:`_TRUTH_TABLE_MAX` propositions, BDD sets above (``symbolic`` forces the kind)."""
    if symbolic is None:
        symbolic = n > _TRUTH_TABLE_MAX
    if not symbolic:
        return _var_masks(n), (1 << (1 << n)) - 1
    bdd = _Bdd(n)
    return [_Letters(bdd, bdd.mk(x, 0, 1)) for x in range(n)], _Letters(bdd, 1)


def _lowest_letter(letterset: LetterSet) -> int:
    """The least letter (as an int) of a non-empty set."""
    if isinstance(letterset, int):
        return (letterset & -letterset).bit_length() - 1
    bdd, u, letter = letterset.bdd, letterset.node, 0
    while u > 1:  # variable n-1 on top: take the false branch whenever it is not empty
        if bdd.lo[u]:
            u = bdd.lo[u]
        else:
            letter |= 1 << bdd.var[u]
            u = bdd.hi[u]
    return letter


def _contains(letterset: LetterSet, letter: int) -> bool:
    """Whether ``letter`` (a bitmask over the local propositions) is in the set."""
    if isinstance(letterset, int):
        return bool(letterset >> letter & 1)
    bdd, u = letterset.bdd, letterset.node
    while u > 1:
        u = bdd.hi[u] if letter >> bdd.var[u] & 1 else bdd.lo[u]
    return u == 1


def _iter_letters(letterset: int) -> Iterator[int]:
    """The letters of a truth-table set, in increasing order."""
    s = letterset
    while s:
        low = s & -s
        yield low.bit_length() - 1
        s ^= low


def _cube_term(cube, local: tuple[str, ...], cache: dict) -> Formula:
    """The product of the literals ``cube`` (sorted ``(variable, value)`` pairs), prefixes shared."""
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


def _as_cube(letterset: int, n: int, masks: list[int], full: int):
    """The literals ``[(variable, value), ...]`` if ``letterset`` (a truth table) is one cube, else None."""
    lits = []
    for x in range(n):
        if letterset & masks[x] == letterset:
            lits.append((x, True))
        elif letterset & ~masks[x] & full == letterset:
            lits.append((x, False))
    free = n - len(lits)
    return lits if lits and bin(letterset).count("1") == 1 << free else None


def _bdd_as_cube(bdd: _Bdd, u: int):
    """The literals ``[(variable, value), ...]`` if node ``u`` (not true) is one cube, else None."""
    lits = []
    while u > 1:
        if not bdd.lo[u]:
            lits.append((bdd.var[u], True))
            u = bdd.hi[u]
        elif not bdd.hi[u]:
            lits.append((bdd.var[u], False))
            u = bdd.lo[u]
        else:
            return None
    return sorted(lits)


def _tt_isop(letterset: int, n: int, masks: list[int]) -> list:
    """Minato-Morreale ISOP of a truth table: the cover as tuples of ``(variable, value)``."""
    full = (1 << (1 << n)) - 1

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

    return isop(letterset, letterset, n)[0]


def _bdd_isop(bdd: _Bdd, u: int) -> list:
    """Minato-Morreale ISOP of a BDD node, the same recursion as :func:`_tt_isop` (the top
    variable of a reduced BDD is the highest one it depends on), so the same cover."""
    and_, or_, not_ = bdd.and_, bdd.or_, bdd.not_

    def isop(lower: int, upper: int):
        if lower == 0:
            return [], 0
        if upper == 1:
            return [()], 1
        x = max(bdd.var[lower], bdd.var[upper])
        l0, l1 = bdd.cofactors(lower, x)
        u0, u1 = bdd.cofactors(upper, x)
        c0, f0 = isop(and_(l0, not_(u1)), u0)
        c1, f1 = isop(and_(l1, not_(u0)), u1)
        rest = or_(and_(l0, not_(f0)), and_(l1, not_(f1)))
        cs, fs = isop(rest, and_(u0, u1))
        cover = [c + ((x, False),) for c in c0] + [c + ((x, True),) for c in c1] + cs
        return cover, or_(bdd.mk(x, f0, f1), fs)

    return isop(u, u)[0]


def _guard(letterset: LetterSet, local: tuple[str, ...], masks: list,
           cache: dict | None = None) -> Formula:
    """A compact sum-of-products formula for a set of letters (Minato-Morreale ISOP).

    ``cache`` (optional, shared between calls) keeps the literals and cube prefixes built so
    far: ``F g1 & ... & F gn`` has 3^n guards, all cubes sharing their prefixes.
    """
    cache = {} if cache is None else cache
    n = len(local)
    if isinstance(letterset, _Letters):
        bdd, u = letterset.bdd, letterset.node
        if u < 2:
            return TRUE if u else FALSE
        cube = _bdd_as_cube(bdd, u)
        cover = [cube] if cube is not None else _bdd_isop(bdd, u)
    else:
        full = (1 << (1 << n)) - 1
        if letterset == full:
            return TRUE
        if letterset == 0:
            return FALSE
        cube = _as_cube(letterset, n, masks, full)
        cover = [cube] if cube is not None else _tt_isop(letterset, n, masks)
    if cube is not None:  # one product term
        return _cube_term(cube, local, cache)
    terms = []
    for c in cover:
        lits = [Formula("ap", (), local[x]) if val else Formula("!", (Formula("ap", (), local[x]),))
                for x, val in sorted(c)]
        term = lits[0] if lits else TRUE
        for lit in lits[1:]:
            term = Formula("&", (term, lit))
        terms.append(term)
    g = terms[0]
    for t in terms[1:]:
        g = Formula("|", (g, t))
    return g
