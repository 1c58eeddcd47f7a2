"""LTL -> transition-based generalized Büchi automata (TGBA), our own translator.

Two constructions, both followed by the same clean-up (useless-state pruning, removal of
acceptance marks that cannot matter, bisimulation merging):

* **Co-safe formulas** (syntactically: NNF with only ``X F U M & |``): a deterministic
  automaton by formula progression. A state is a residual obligation kept as a minimal
  positive DNF over subformulas; reading a letter progresses it. The residual ``true`` is the
  ``final`` state (every continuation accepted), states from which every path reaches it are
  merged into it, and the result is Moore-minimal. ``F g1 & ... & F gn`` gives 2^n states.
  The same construction, restricted to letters meeting a propositional invariant, handles
  ``co-safe & G psi`` (the paper's ``... & G !obstacle``): a minimal deterministic Büchi
  automaton whose accepting self-loop requires psi (``final`` is then empty: no state accepts
  every continuation).
* **Full LTL**: a tableau in the style of Gerth-Peled-Vardi-Wolper / Couvreur on NNF. A state
  is a set of obligations; expanding it yields transitions (literals now, obligations next).
  There is one acceptance set per ``U``/``F``/``M`` subformula; a transition belongs to it
  unless it postponed that eventuality.

Letters are bitmasks over :attr:`Automaton.propositions` (bit k set iff ``propositions[k]``
holds). Per-state successor tables over all letters of the formula's own propositions are
computed once, so :meth:`Automaton.step` is a tuple lookup.

The semantic checks built on these automata live here too (:mod:`tlnav_lib.logic.ltl` is syntax
only): :func:`is_satisfiable`, :func:`equivalent` and :func:`vacuous_propositions`.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Iterable, Literal, NamedTuple

from .ltl import FALSE, TRUE, Formula, is_syntactically_cosafe, parse_ltl, to_nnf

__all__ = ["Edge", "Automaton", "translate", "is_satisfiable", "equivalent", "vacuous_propositions"]


@dataclass(frozen=True)
class Edge:
    """One transition ``src --guard / {acc}--> dst``.

    ``guard`` is a propositional :class:`Formula` (a sum of products) over the automaton's
    propositions; ``acc`` holds the acceptance-set indices the transition belongs to.
    """

    src: int
    dst: int
    guard: Formula
    acc: frozenset[int]


@dataclass(frozen=True)
class Automaton:
    """A transition-based generalized Büchi automaton with a single initial state.

    A run is accepting iff it uses transitions of every acceptance set infinitely often
    (``num_acceptance_sets == 0``: every infinite run is accepting). An automaton without
    edges has the empty language.

    Attributes
    ----------
    propositions : tuple of str
        Letter bit k <-> ``propositions[k]``.
    num_states, initial, num_acceptance_sets : int
    edges : tuple of Edge
    cosafe : bool
        The formula is (syntactically) co-safe and the automaton deterministic, built by
        progression; reaching a state of ``final`` after a finite prefix proves acceptance.
    final : frozenset of int
        States from which every continuation is accepted.
    formula : Formula
        The translated formula.
    deterministic : bool
        At most one successor per state and letter.
    translate_s : float
        Wall-clock translation time, seconds.
    """

    propositions: tuple[str, ...]
    num_states: int
    initial: int
    num_acceptance_sets: int
    edges: tuple[Edge, ...]
    cosafe: bool
    final: frozenset[int]
    formula: Formula
    deterministic: bool
    translate_s: float
    # step tables: _tables[q][local letter] -> ((q', acc_bitmask), ...); _proj maps a letter
    # over `propositions` to one over the formula's own propositions (None: identity).
    _tables: tuple = field(repr=False, compare=False, default=())
    _local_bits: tuple | None = field(repr=False, compare=False, default=None)
    _proj: tuple | None = field(repr=False, compare=False, default=None)

    @property
    def num_edges(self) -> int:
        return len(self.edges)

    def is_empty(self) -> bool:
        """Whether the language is empty (useless states are pruned, so: no edges)."""
        return not self.edges

    def step(self, q: int, letter: int) -> tuple[tuple[int, int], ...]:
        """All ``(q', acc_bitmask)`` reachable from state ``q`` reading ``letter``.

        ``letter`` is a bitmask over :attr:`propositions`; bit i of ``acc_bitmask`` is set
        iff the transition belongs to acceptance set i.

        Parameters
        ----------
        q : int
            A state, ``0 <= q < num_states``.
        letter : int
            Bitmask over :attr:`propositions` (bit k set iff ``propositions[k]`` holds).
        """
        proj = self._proj
        if proj is not None:
            return self._tables[q][proj[letter]]
        if self._local_bits is None:  # the formula uses every proposition, in order
            return self._tables[q][letter]
        local = 0
        for k, bit in enumerate(self._local_bits):
            if letter & bit:
                local |= 1 << k
        return self._tables[q][local]

    def to_hoa(self) -> str:
        """The automaton in HOA v1 (readable by ``spot.automaton``)."""
        k = self.num_acceptance_sets
        if k == 0:
            acc_name, acc = "all", "0 t"
        elif k == 1:
            acc_name, acc = "Buchi", "1 Inf(0)"
        else:
            acc_name = f"generalized-Buchi {k}"
            acc = f"{k} " + "&".join(f"Inf({i})" for i in range(k))
        name = str(self.formula).replace("\\", "\\\\").replace('"', '\\"')
        index = {p: i for i, p in enumerate(self.propositions)}
        props = "trans-labels explicit-labels trans-acc"
        if self.deterministic:
            props += " deterministic"
        lines = [
            "HOA: v1",
            f'name: "{name}"',
            f"States: {self.num_states}",
            f"Start: {self.initial}",
            f"AP: {len(self.propositions)}" + "".join(f' "{p}"' for p in self.propositions),
            f"acc-name: {acc_name}",
            f"Acceptance: {acc}",
            f"properties: {props}",
            "--BODY--",
        ]
        by_src: dict[int, list[Edge]] = {q: [] for q in range(self.num_states)}
        for e in self.edges:
            by_src[e.src].append(e)
        for q in range(self.num_states):
            lines.append(f"State: {q}")
            for e in by_src[q]:
                mark = " {" + " ".join(map(str, sorted(e.acc))) + "}" if e.acc else ""
                lines.append(f"[{_hoa_label(e.guard, index)}] {e.dst}{mark}")
        lines.append("--END--")
        return "\n".join(lines) + "\n"

    def to_dot(self) -> str:
        """Graphviz text (final states double-circled, acceptance marks in braces)."""
        out = ["digraph automaton {", "  rankdir=LR;", '  init [shape=point, label=""];']
        for q in range(self.num_states):
            shape = "doublecircle" if q in self.final else "circle"
            out.append(f'  {q} [shape={shape}, label="{q}"];')
        out.append(f"  init -> {self.initial};")
        for e in self.edges:
            mark = " {" + ",".join(map(str, sorted(e.acc))) + "}" if e.acc else ""
            label = (str(e.guard) + mark).replace('"', '\\"')
            out.append(f'  {e.src} -> {e.dst} [label="{label}"];')
        out.append("}")
        return "\n".join(out) + "\n"


def _hoa_label(g: Formula, index: dict[str, int]) -> str:
    def node(h: Formula) -> str:
        op = h.op
        if op == "true":
            return "t"
        if op == "false":
            return "f"
        if h.name is not None:  # an atom
            return str(index[h.name])
        if op == "!":
            return "!" + done[h.children[0]]
        a, b = (done[c] for c in h.children)
        if op == "&":
            return f"({a})&({b})" if "|" in a + b else f"{a}&{b}"
        if op == "|":
            return f"{a} | {b}"
        raise AssertionError(f"guard with temporal operator {op!r}")  # guards are propositional

    done: dict[Formula, str] = {}
    return _bottom_up(g, lambda h: h.children, node, done)  # a guard may have many cubes


def _bottom_up(root: Formula, needs, value, memo: dict):
    """``memo[root]`` computed children first, with an explicit stack instead of recursion.

    ``needs(e)`` lists the subformulas whose values ``value(e)`` reads from ``memo``; each
    distinct subformula is evaluated once. Formulas can be thousands of levels deep (long
    ``&``/``|`` chains do not count towards the parser's nesting limit), so no Python recursion.
    """
    if root in memo:
        return memo[root]
    stack: list[tuple[Formula, bool]] = [(root, False)]
    while stack:
        e, ready = stack.pop()
        if e in memo:
            continue
        if ready:
            memo[e] = value(e)
        else:
            stack.append((e, True))
            stack.extend((c, False) for c in needs(e) if c not in memo)
    return memo[root]


# ----------------------------------------------------------------------------------------
# Public entry point
# ----------------------------------------------------------------------------------------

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


def translate(spec: str | Formula, propositions: Iterable[str] | None = None) -> Automaton:
    """Translate an LTL formula into a transition-based generalized Büchi automaton.

    Parameters
    ----------
    spec : str or Formula
        The LTL specification.
    propositions : iterable of str, optional
        The letter alphabet (e.g. the transition system's propositions, in its bit order).
        Every proposition of ``spec`` must be among them. Default: the formula's own, sorted.

    Returns
    -------
    Automaton

    Raises
    ------
    SpecSyntaxError, UnknownPropositionError

    Examples
    --------
    >>> aut = translate("F g1 & F g2")
    >>> aut.num_states, aut.cosafe, sorted(aut.final)
    (4, True, [3])
    """
    t0 = time.perf_counter()
    allowed = None if propositions is None else tuple(dict.fromkeys(propositions))
    f = parse_ltl(spec, allowed)  # a Formula passes through (its propositions checked)
    props = allowed if allowed is not None else tuple(sorted(f.atoms()))
    local = tuple(p for p in props if p in f.atoms())  # letters we actually distinguish
    nnf = to_nnf(f)
    cosafe = is_syntactically_cosafe(nnf)
    if cosafe:
        raw = _progression(nnf, local)
    else:
        # "co-safe & G invariant" (e.g. F g1 & F g2 & G !obstacle): progression restricted to
        # letters meeting the invariant gives a small deterministic Büchi automaton.
        parts = _conjuncts(nnf)
        inv = [g for g in parts if g.op == "G" and _is_propositional(g.children[0])]
        rest = _conjunction(g for g in parts if g not in inv)
        if inv and is_syntactically_cosafe(rest):
            raw = _progression(rest, local, invariant=_conjunction(g.children[0] for g in inv))
        else:
            raw = _tableau(nnf, local)
    groups, initial, num_acc, final = _finish(raw)

    n_local = len(local)
    letters = 1 << n_local
    bit_of = {p: 1 << i for i, p in enumerate(props)}
    local_bits = tuple(bit_of[p] for p in local)
    n = len(groups)
    tables = []
    edges = []
    deterministic = True
    guards: dict[int, Formula] = {}
    masks = _var_masks(n_local)
    lit_cache: dict = {}  # shared literals and cube prefixes of the guards
    acc_sets: dict[int, frozenset] = {}
    for q in range(n):
        row: list[tuple] = [()] * letters
        for (dst, acc), letterset in groups[q].items():
            if letterset not in guards:
                guards[letterset] = _guard(letterset, local, masks, lit_cache)
            if acc not in acc_sets:
                acc_sets[acc] = frozenset(i for i in range(num_acc) if acc >> i & 1)
            edges.append(Edge(q, dst, guards[letterset], acc_sets[acc]))
            single = ((dst, acc),)
            s = letterset
            while s:
                low = s & -s
                i = low.bit_length() - 1
                if row[i]:
                    row[i] = tuple(sorted(row[i] + single))
                    deterministic = False
                else:
                    row[i] = single
                s ^= low
        tables.append(tuple(row))

    proj = None
    identity = n_local == len(props)  # local == props (same order)
    if not identity and len(props) <= 16:
        table = []
        for letter in range(1 << len(props)):
            v = 0
            for k, bit in enumerate(local_bits):
                if letter & bit:
                    v |= 1 << k
            table.append(v)
        proj = tuple(table)
    return Automaton(
        propositions=props, num_states=n, initial=initial, num_acceptance_sets=num_acc,
        edges=tuple(edges), cosafe=cosafe, final=frozenset(final), formula=f,
        deterministic=deterministic, translate_s=time.perf_counter() - t0,
        _tables=tuple(tables), _local_bits=None if identity else local_bits, _proj=proj,
    )


# ----------------------------------------------------------------------------------------
# Letter sets as truth tables: bit m of an int <-> local letter m.
# ----------------------------------------------------------------------------------------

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


# ----------------------------------------------------------------------------------------
# Construction 1: co-safe formulas by progression (deterministic)
# ----------------------------------------------------------------------------------------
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


def _is_propositional(f: Formula) -> bool:
    stack = [f]
    while stack:
        g = stack.pop()
        if g.op in ("true", "false", "ap"):
            continue
        if g.op not in ("!", "&", "|"):
            return False
        stack.extend(g.children)
    return True


def _conjunction(fs: Iterable[Formula]) -> Formula:
    out = TRUE
    for g in fs:
        out = g if out == TRUE else Formula("&", (out, g))
    return out


class _RawGraph(NamedTuple):
    """An automaton as a construction built it, before :func:`_finish` cleans it up.

    ``groups[q]`` maps ``(dst, acceptance bitmask)`` to the set of letters (a bitmask over the
    ``letters`` local letters) on which state ``q`` moves there.
    """

    groups: list[dict[tuple[int, int], int]]
    initial: int
    num_acceptance_sets: int
    final: set[int]
    letters: int
    construction: Literal["progression", "tableau"]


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


# ----------------------------------------------------------------------------------------
# Construction 2: full LTL by tableau (GPVW / Couvreur style, transition-based acceptance)
# ----------------------------------------------------------------------------------------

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


def _tableau(nnf: Formula, local: tuple[str, ...]) -> _RawGraph:
    """Generalized Büchi automaton of any NNF formula by tableau expansion (one acceptance set
    per ``U``/``F``/``M`` subformula)."""
    bit = {p: 1 << i for i, p in enumerate(local)}
    letters = 1 << len(local)
    masks = _var_masks(len(local))
    full_letters = (1 << letters) - 1

    eventualities: dict[Formula, int] = {}
    stack = [nnf]
    while stack:
        g = stack.pop()
        if g.op in ("U", "F", "M") and g not in eventualities:
            eventualities[g] = len(eventualities)
        stack.extend(g.children)
    num_acc = len(eventualities)
    all_acc = (1 << num_acc) - 1

    # Obligations that expanding another one of the same set meets in every branch anyway (the
    # right side of R and M, the body of G, both sides of &) add nothing: expand() gives the same
    # transitions without them. Dropping them keeps, e.g., a R (b R (c R ...)) at one state per
    # depth instead of one per subset of the chain (2^n states, 7.5 s for 12 terms).
    always: dict[Formula, frozenset] = {}

    def met_by(g: Formula) -> frozenset:
        """The subformulas that every expansion of ``g`` expands too (not ``g`` itself)."""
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

    def absorb(obligations: frozenset) -> frozenset:
        if len(obligations) < 2:
            return obligations
        covered = frozenset().union(*(met_by(g) for g in obligations))
        return obligations - covered if covered & obligations else obligations

    def minimal(opts) -> list:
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

    def both(xs, ys) -> list:
        """Every consistent pair of an option of ``xs`` and one of ``ys``, minimal."""
        return minimal((p1 | p2, n1 | n2, absorb(x1 | x2), d1 | d2) for p1, n1, x1, d1 in xs
                       for p2, n2, x2, d2 in ys if not (p1 | p2) & (n1 | n2))

    def options(g: Formula) -> list:
        """The ways to meet ``g`` now: (positive literals, negative literals, next obligations,
        postponed eventualities), each subformula's from its children's (bottom up, memoised)."""
        op, ch = g.op, g.children
        if op == "true":
            return [(0, 0, frozenset(), 0)]
        if op == "false":
            return []
        if op == "ap":
            return [(bit[str(g.name)], 0, frozenset(), 0)]
        if op == "!":
            return [(0, bit[str(ch[0].name)], frozenset(), 0)]
        if op == "X":
            return [(0, 0, _conjuncts(ch[0]), 0)]
        later = [(0, 0, frozenset({g}), 1 << eventualities[g] if op in ("U", "F", "M") else 0)]
        if op == "&":
            return both(memo[ch[0]], memo[ch[1]])
        if op == "|":
            return minimal(memo[ch[0]] + memo[ch[1]])
        if op == "G":  # a now and G a next
            return both(memo[ch[0]], later)
        if op == "F":  # a now, or postpone
            return minimal(memo[ch[0]] + later)
        if op in ("U", "W"):  # b now, or a now and postpone
            return minimal(memo[ch[1]] + both(memo[ch[0]], later))
        if op in ("M", "R"):  # a & b now, or b now and postpone
            return minimal(both(memo[ch[1]], memo[ch[0]]) + both(memo[ch[1]], later))
        raise AssertionError(f"operator {op!r} not in NNF")  # to_nnf ran first

    memo: dict[Formula, list] = {}

    def expand(obligations: frozenset) -> list[tuple[int, int, frozenset, int]]:
        """All ways to meet `obligations`: (positive lits, negative lits, next, acc mask)."""
        out: list = [(0, 0, frozenset(), 0)]
        for g in obligations:
            out = both(out, _bottom_up(g, lambda h: h.children if h.op != "X" else (), options, memo))
        return [(p, n_, x, all_acc & ~d) for p, n_, x, d in out]

    state_id = _Interner()
    index, states = state_id.index, state_id.items
    groups: list[dict[tuple[int, int], int]] = []

    init = absorb(_conjuncts(nnf))
    initial = state_id(init)
    todo = deque([initial])
    seen = {initial}
    while todo:
        q = todo.popleft()
        grp: dict[tuple[int, int], int] = {}
        for pos, neg, nxt, acc in expand(states[q]):
            ls = full_letters
            for k in range(len(local)):
                if pos >> k & 1:
                    ls &= masks[k]
                elif neg >> k & 1:
                    ls &= ~masks[k]
            ls &= full_letters
            if not ls:
                continue
            r = state_id(nxt)
            grp[(r, acc)] = grp.get((r, acc), 0) | ls
            if r not in seen:
                seen.add(r)
                todo.append(r)
        groups.append(grp)
    final = {index[frozenset()]} if frozenset() in index else set()
    return _RawGraph(groups, initial, num_acc, final, letters, "tableau")


# ----------------------------------------------------------------------------------------
# Clean-up shared by both constructions
# ----------------------------------------------------------------------------------------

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
        for (db, _acc), _ in sorted(g.items(), key=lambda kv: ((kv[1] & -kv[1]).bit_length(), kv[0][1])):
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


# ----------------------------------------------------------------------------------------
# Semantic checks on our own automata (satisfiability, equivalence, vacuity)
# ----------------------------------------------------------------------------------------

def _as_formula(f) -> Formula:
    return f if isinstance(f, Formula) else parse_ltl(f)


def is_satisfiable(f: Formula | str) -> bool:
    """Whether some infinite word satisfies ``f`` (emptiness check of our automaton).

    Parameters
    ----------
    f : Formula or str
        The LTL formula (text is parsed with :func:`~tlnav_lib.logic.ltl.parse_ltl`).
    """
    return not translate(_as_formula(f)).is_empty()


def equivalent(f: Formula | str, g: Formula | str) -> bool:
    """Whether ``f`` and ``g`` have the same language (``!(f <-> g)`` is unsatisfiable).

    Parameters
    ----------
    f, g : Formula or str
        The two LTL formulas.
    """
    f, g = _as_formula(f), _as_formula(g)
    if f == g:
        return True
    return not is_satisfiable(Formula("!", (Formula("<->", (f, g)),)))


def vacuous_propositions(f: Formula | str) -> tuple[tuple[str, str], ...]:
    """Propositions whose replacement by a constant leaves the language of ``f`` unchanged.

    Parameters
    ----------
    f : Formula or str
        The LTL formula.

    Returns
    -------
    tuple of (name, "true" | "false")
        One entry per replacement that does not change the language, propositions sorted by
        name, ``"false"`` before ``"true"``. A proposition listed with both values does not
        influence the formula at all (e.g. ``g1`` and ``g2`` in ``F(g1 U (g2 U g3))``, which
        is equivalent to ``F g3``).

    Notes
    -----
    Each replacement ``g := c`` is first tried on a few short lasso words where ``g`` is not
    ``c`` (the others all on or off, all but one, only one, forever or after one step): a word
    on which ``f`` and the replaced formula differ proves that the replacement matters, with
    no automaton at all.
    Only the replacements no probe word tells apart go through the exact automaton check
    (:func:`equivalent`). So a spec without vacuous propositions, such as
    ``F g1 & ... & F g10``, costs a few thousand formula evaluations instead of 20 tableau
    translations of ``!(f <-> f[g := c])``.
    """
    f = _as_formula(f)
    atoms = sorted(f.atoms())
    memo: dict = {}
    out = []
    for name in atoms:
        for value in (False, True):
            g = f.substitute({name: value})
            words = _probe_words(atoms, name, not value)
            if any(_lasso_holds(f, w, memo) != _lasso_holds(g, w, memo) for w in words):
                continue  # a probe word tells them apart
            if equivalent(f, g):
                out.append((name, "true" if value else "false"))
    return tuple(out)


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
