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
holds). The constructions never list the letters: a set of letters is a truth table over the
formula's own propositions when they are few, a BDD when they are many (``tlnav_lib.logic.guards``),
so ``F r0 & G !r1 & ... & G !r39`` costs what ``F r0 & G !r1`` does. Over few propositions
per-state successor tables over all letters are computed once (:meth:`Automaton.step` is a tuple
lookup); over many, :meth:`Automaton.step` tests the edges' letter sets and remembers the answer
per (state, letter): a product search asks about the few letters that label the map's cells.
Formulas whose automaton needs exponentially many states or transitions whatever the encoding
of letters (``F g1 & ... & F g25``) are refused with a :class:`~tlnav_lib.errors.SpecError`.

The semantic checks built on these automata live here too (:mod:`tlnav_lib.logic.ltl` is syntax
only): :func:`is_satisfiable`, :func:`equivalent` and :func:`vacuous_propositions`.

The parts live in their own modules, all private to the logic stage: the constructions in
``tlnav_lib.logic.progression`` and ``tlnav_lib.logic.tableau``, their shared clean-up in
``tlnav_lib.logic.cleanup``, letter sets and edge guards in ``tlnav_lib.logic.guards``, and
the vacuity check's lasso-word probes in ``tlnav_lib.logic.lasso``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterable

from . import guards
from .cleanup import _finish
from .guards import _contains, _guard, _iter_letters, _var_masks
from .lasso import _lasso_holds, _probe_words
from .ltl import TRUE, Formula, _bottom_up, is_syntactically_cosafe, parse_ltl, to_nnf
from .progression import _progression
from .tableau import _conjuncts, _tableau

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
    # over many propositions (BDD letter sets): _lazy[q] = ((q', acc_bitmask, letter set), ...)
    # and step() memoises its answers per (q, local letter) in _memo
    _lazy: tuple | None = field(repr=False, compare=False, default=None)
    _memo: dict = field(repr=False, compare=False, default_factory=dict)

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
            local = proj[letter]
        elif self._local_bits is None:  # the formula uses every proposition, in order
            local = letter
        else:
            local = 0
            for k, bit in enumerate(self._local_bits):
                if letter & bit:
                    local |= 1 << k
        if self._lazy is None:
            return self._tables[q][local]
        key = (q, local)
        out = self._memo.get(key)
        if out is None:
            out = self._memo[key] = tuple(sorted((dst, acc) for dst, acc, ls in self._lazy[q]
                                                 if _contains(ls, local)))
        return out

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


# ----------------------------------------------------------------------------------------
# Public entry point
# ----------------------------------------------------------------------------------------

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
    SpecError
        The automaton would need more states or transitions than the constructions allow
        (``tlnav_lib.logic.cleanup``: 100,000 states, 200,000 transitions, 4,096 successors
        of one state; ``tlnav_lib.logic.tableau``: 1,024 options of one state), e.g. ``F g1 & ... & F g25`` (2^25 states) or ``G F g1 & ... & G F g20``
        (2^20 transitions, each letter with its own acceptance marks).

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
    symbolic = len(local) > guards._TRUTH_TABLE_MAX  # BDD letter sets over many propositions
    if cosafe:
        raw = _progression(nnf, local, symbolic=symbolic)
    else:
        # "co-safe & G invariant" (e.g. F g1 & F g2 & G !obstacle): progression restricted to
        # letters meeting the invariant gives a small deterministic Büchi automaton.
        parts = _conjuncts(nnf)
        inv = [g for g in parts if g.op == "G" and _is_propositional(g.children[0])]
        rest = _conjunction(g for g in parts if g not in inv)
        if inv and is_syntactically_cosafe(rest):
            raw = _progression(rest, local, invariant=_conjunction(g.children[0] for g in inv),
                               symbolic=symbolic)
        else:
            raw = _tableau(nnf, local, symbolic)
    groups, initial, num_acc, final = _finish(raw)
    edges, tables, lazy, deterministic = _edges_and_tables(groups, local, num_acc, symbolic)
    n = len(groups)
    n_local = len(local)
    bit_of = {p: 1 << i for i, p in enumerate(props)}
    local_bits = tuple(bit_of[p] for p in local)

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
        _tables=tables, _local_bits=None if identity else local_bits, _proj=proj, _lazy=lazy,
    )


def _edges_and_tables(groups, local: tuple[str, ...], num_acc: int, symbolic: bool):
    """The edges of the finished automaton, its step tables and whether it is deterministic.

    Returns ``(edges, tables, lazy, deterministic)``: with truth-table letter sets ``tables[q]``
    lists the successors of every local letter and ``lazy`` is None; with BDD letter sets
    (``symbolic``) there are ``2^n`` letters too many to list, ``tables`` is empty and
    ``lazy[q]`` holds ``(dst, acc, letter set)`` per edge of ``q`` for :meth:`Automaton.step`.
    """
    n_local = len(local)
    masks = [] if symbolic else _var_masks(n_local)
    letters = 0 if symbolic else 1 << n_local
    tables: list[tuple] = []
    lazy: list[tuple] = []
    edges = []
    deterministic = True
    guards_of: dict = {}
    lit_cache: dict = {}  # shared literals and cube prefixes of the guards
    acc_sets: dict[int, frozenset] = {}
    for q, group in enumerate(groups):
        row: list[tuple] = [()] * letters
        seen = 0  # the letters of q's edges so far
        for (dst, acc), letterset in group.items():
            if letterset not in guards_of:
                guards_of[letterset] = _guard(letterset, local, masks, lit_cache)
            if acc not in acc_sets:
                acc_sets[acc] = frozenset(i for i in range(num_acc) if acc >> i & 1)
            edges.append(Edge(q, dst, guards_of[letterset], acc_sets[acc]))
            if seen & letterset:
                deterministic = False
            seen = seen | letterset
            if symbolic:
                continue
            single = ((dst, acc),)
            for i in _iter_letters(letterset):
                row[i] = tuple(sorted(row[i] + single)) if row[i] else single
        if symbolic:
            lazy.append(tuple((dst, acc, ls) for (dst, acc), ls in group.items()))
        else:
            tables.append(tuple(row))
    return tuple(edges), tuple(tables), tuple(lazy) if symbolic else None, deterministic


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
