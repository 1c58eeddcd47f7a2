"""Linear temporal logic: formulas, the spec language, and checks built on our automata.

The spec language is LTL over named propositions (the scenario's region names and ``obstacle``)::

    F g1 & G !obstacle            F(g1 & F(g2 & F g3))            G F a & G F b

Operators, from tightest to loosest binding (Spot's grammar):

==========================  =====================================================
``!`` ``X`` ``F`` ``G``      prefix; also ``~``, the paper's ``¬ ◯ ◇ □``
``U`` ``R`` ``W`` ``M``      binary, right-associative; also ``V`` (= R), ``𝒰``
``&``                       left-associative; also ``&&``, ``/\\``, ``∧``
``|``                       left-associative; also ``||``, ``\\/``, ``∨``
``->`` ``<->``              right-associative; also ``=>`` ``<=>`` ``→`` ``↔``
==========================  =====================================================

``true``/``false`` (also ``TRUE``/``FALSE``/``1``/``0``) are constants, ``#`` starts a comment
that runs to the end of the line. Mixing ``->`` and ``<->`` without parentheses is rejected:
Spot reads ``a <-> b -> c`` as ``a <-> (b -> c)`` but NuSMV as ``(a <-> b) -> c``, so a spec
pasted from either tool could silently change meaning.

:class:`Formula` values are immutable and hashable; ``str(f)`` prints ASCII with minimal
parentheses and ``parse_ltl(str(f)) == f``.
"""

from __future__ import annotations

import re
from typing import Iterable, Mapping

from .errors import SpecSyntaxError, UnknownPropositionError

__all__ = [
    "Formula",
    "TRUE",
    "FALSE",
    "atom",
    "parse_ltl",
    "to_nnf",
    "is_syntactically_cosafe",
    "is_satisfiable",
    "equivalent",
    "vacuous_propositions",
    "translate",
]

# Operator codes (Formula.op). Constants and atoms are leaves.
_LEAVES = ("true", "false", "ap")
_UNARY = ("!", "X", "F", "G")
_BINARY = ("&", "|", "->", "<->", "U", "R", "W", "M")
# Binding strength for printing; must match the parser below.
_PREC = {"->": 1, "<->": 1, "|": 2, "&": 3, "U": 4, "R": 4, "W": 4, "M": 4,
         "!": 5, "X": 5, "F": 5, "G": 5, "true": 6, "false": 6, "ap": 6}
_RIGHT_ASSOC = {"->", "<->", "U", "R", "W", "M"}


class Formula:
    """An immutable LTL formula (an AST node).

    Attributes
    ----------
    op : str
        ``"true"``, ``"false"``, ``"ap"`` (atomic proposition), ``"!"``, ``"X"``, ``"F"``,
        ``"G"``, ``"&"``, ``"|"``, ``"->"``, ``"<->"``, ``"U"``, ``"R"``, ``"W"`` or ``"M"``.
    children : tuple of Formula
        Operands (empty for leaves, one for prefix operators, two for binary ones).
    name : str or None
        The proposition's name when ``op == "ap"``.

    Examples
    --------
    >>> f = parse_ltl("F g1 & G !obstacle")
    >>> str(f), sorted(f.atoms())
    ('F g1 & G !obstacle', ['g1', 'obstacle'])
    >>> str(atom("a") & ~atom("b"))
    'a & !b'
    """

    __slots__ = ("op", "children", "name", "_hash")

    def __init__(self, op: str, children: tuple = (), name: str | None = None):
        arity = 0 if op in _LEAVES else 1 if op in _UNARY else 2 if op in _BINARY else None
        if arity is None or len(children) != arity:
            raise ValueError(f"bad LTL node {op!r} with {len(children)} operands")
        object.__setattr__(self, "op", op)
        object.__setattr__(self, "children", tuple(children))
        object.__setattr__(self, "name", name)
        # Formulas live in sets and dict keys during translation: hash once.
        object.__setattr__(self, "_hash", hash((op, self.children, name)))

    def __setattr__(self, key, value):
        raise AttributeError("Formula is immutable")

    def __reduce__(self):
        return (Formula, (self.op, self.children, self.name))

    def __eq__(self, other):
        if self is other:
            return True
        if not isinstance(other, Formula):
            return NotImplemented
        return (self._hash == other._hash and self.op == other.op and self.name == other.name
                and self.children == other.children)

    def __hash__(self):
        return self._hash

    def __repr__(self):
        return f"parse_ltl({str(self)!r})"

    def __str__(self):
        return _format(self, full_parens=False)

    def to_str(self, full_parens: bool = False) -> str:
        """ASCII text; ``full_parens=True`` parenthesises every non-atomic operand."""
        return _format(self, full_parens=full_parens)

    # Convenience builders: ~f, f & g, f | g, f >> g (implies).
    def __invert__(self):
        return Formula("!", (self,))

    def __and__(self, other):
        return Formula("&", (self, other))

    def __or__(self, other):
        return Formula("|", (self, other))

    def __rshift__(self, other):
        return Formula("->", (self, other))

    @property
    def is_literal(self) -> bool:
        """True for an atom or a negated atom."""
        return self.op == "ap" or (self.op == "!" and self.children[0].op == "ap")

    def atoms(self) -> frozenset[str]:
        """Names of the atomic propositions occurring in the formula."""
        out: set[str] = set()
        stack = [self]
        while stack:
            f = stack.pop()
            if f.op == "ap":
                out.add(f.name)
            stack.extend(f.children)
        return frozenset(out)

    def size(self) -> int:
        """Number of operators (nodes that are not leaves)."""
        return (self.op not in _LEAVES) + sum(c.size() for c in self.children)

    def substitute(self, mapping: Mapping[str, "Formula | bool"]) -> "Formula":
        """Replace propositions by formulas or constants, then fold constants.

        Parameters
        ----------
        mapping : dict
            Proposition name -> :class:`Formula` or ``bool``.

        Examples
        --------
        >>> str(parse_ltl("F(g1 U (g2 U g3))").substitute({"g1": False}))
        'F(g2 U g3)'
        """
        repl = {k: (v if isinstance(v, Formula) else (TRUE if v else FALSE))
                for k, v in mapping.items()}

        def sub(f: Formula) -> Formula:
            if f.op == "ap":
                return repl.get(f.name, f)
            if not f.children:
                return f
            return _mk(f.op, *(sub(c) for c in f.children))

        return sub(self)


TRUE = Formula("true")
FALSE = Formula("false")


def atom(name: str) -> Formula:
    """The atomic proposition ``name``."""
    if not _IDENT_RE.fullmatch(name) or name in _KEYWORDS:
        raise ValueError(f"{name!r} is not a valid proposition name")
    return Formula("ap", (), name)


def _mk(op: str, *ch: Formula) -> Formula:
    """Build a node, folding constant operands (``a & true`` -> ``a``, ``false U b`` -> ``b``)."""
    t, f = TRUE, FALSE
    if op == "!":
        (a,) = ch
        return f if a == t else t if a == f else Formula("!", ch)
    if op in ("X", "F", "G"):
        (a,) = ch
        return a if a.op in ("true", "false") else Formula(op, ch)
    a, b = ch
    if op == "&":
        if a == f or b == f:
            return f
        return b if a == t else a if b == t else Formula(op, ch)
    if op == "|":
        if a == t or b == t:
            return t
        return b if a == f else a if b == f else Formula(op, ch)
    if op == "->":
        if a == f or b == t:
            return t
        return b if a == t else _mk("!", a) if b == f else Formula(op, ch)
    if op == "<->":
        if a.op in ("true", "false"):
            a, b = b, a
        if b == t:
            return a
        if b == f:
            return _mk("!", a)
        return Formula(op, ch)
    if op == "U":  # b U ... : b true -> true; b false -> false; a false -> b; a true -> F b
        if b.op in ("true", "false"):
            return b
        return b if a == f else _mk("F", b) if a == t else Formula(op, ch)
    if op == "R":
        if b.op in ("true", "false"):
            return b
        return b if a == t else _mk("G", b) if a == f else Formula(op, ch)
    if op == "W":  # a W b = (a U b) | G a
        if b == t or a == t:
            return t
        return _mk("G", a) if b == f else b if a == f else Formula(op, ch)
    if op == "M":  # a M b = b U (a & b)
        if b == f or a == f:
            return f
        return _mk("F", a) if b == t else b if a == t else Formula(op, ch)
    raise ValueError(op)


# ----------------------------------------------------------------------------------------
# Printing
# ----------------------------------------------------------------------------------------

def _format(f: Formula, full_parens: bool) -> str:
    op = f.op
    if op == "ap":
        return f.name
    if op in ("true", "false"):
        return op
    if op in _UNARY:
        (a,) = f.children
        s = _format(a, full_parens)
        if a.op not in _LEAVES and (full_parens or _PREC[a.op] < 5):
            return f"{op}({s})"
        return f"{op}{s}" if op == "!" else f"{op} {s}"
    a, b = f.children
    p = _PREC[op]
    sa, sb = _format(a, full_parens), _format(b, full_parens)
    if full_parens:
        pa = a.op not in _LEAVES
        pb = b.op not in _LEAVES
    else:
        qa, qb = _PREC[a.op], _PREC[b.op]
        right = op in _RIGHT_ASSOC
        # Same level: the associativity side needs no parentheses; '->'/'<->' mixes always do.
        pa = qa < p or (qa == p and (right or a.op != op))
        pb = qb < p or (qb == p and (not right or (p == 1 and b.op != op)))
        if p == _PREC["U"]:
            # nested U/R/W/M are right-associative, but "a U (b U c)" reads better (and as the paper)
            pa, pb = qa <= p, qb <= p
    if pa:
        sa = f"({sa})"
    if pb:
        sb = f"({sb})"
    return f"{sa} {op} {sb}"


# ----------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------

_IDENT_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_KEYWORDS = {
    "X": "X", "F": "F", "G": "G", "U": "U", "R": "R", "V": "R", "W": "W", "M": "M",
    "true": "true", "TRUE": "true", "false": "false", "FALSE": "false",
}
# Longest symbols first so '<->' wins over '<' and '||' over '|'.
_SYMBOLS = [
    ("<->", "<->"), ("<=>", "<->"), ("->", "->"), ("=>", "->"), ("&&", "&"), ("||", "|"),
    ("/\\", "&"), ("\\/", "|"), ("!", "!"), ("~", "!"), ("&", "&"), ("|", "|"),
    ("(", "("), (")", ")"), ("1", "true"), ("0", "false"),
    ("¬", "!"), ("∧", "&"), ("∨", "|"), ("→", "->"), ("⇒", "->"), ("↔", "<->"),
    ("⇔", "<->"), ("◇", "F"), ("◊", "F"), ("♢", "F"), ("□", "G"), ("◻", "G"), ("☐", "G"),
    ("◯", "X"), ("○", "X"), ("𝒰", "U"),
]
_BINARY_TOKENS = {"&", "|", "->", "<->", "U", "R", "W", "M"}


class _Token:
    __slots__ = ("kind", "text", "line", "column")

    def __init__(self, kind, text, line, column):
        self.kind, self.text, self.line, self.column = kind, text, line, column


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    i, line, col = 0, 1, 1
    end_line, end_col = 1, 1  # just after the last token: where "end of formula" is shown
    n = len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            i, line, col = i + 1, line + 1, 1
            continue
        if c.isspace():
            i, col = i + 1, col + 1
            continue
        if c == "#":
            while i < n and text[i] != "\n":
                i, col = i + 1, col + 1
            continue
        m = _IDENT_RE.match(text, i)
        if m:
            word = m.group()
            kind = _KEYWORDS.get(word, "ap")
            tokens.append(_Token(kind, word, line, col))
            i, col = m.end(), col + len(word)
        else:
            for sym, kind in _SYMBOLS:
                if text.startswith(sym, i):
                    tokens.append(_Token(kind, sym, line, col))
                    i, col = i + len(sym), col + len(sym)
                    break
            else:
                if c.isdigit():
                    msg = f"unexpected character {c!r}: proposition names start with a letter or '_'"
                else:
                    msg = f"unexpected character {c!r}"
                raise SpecSyntaxError(msg, text, line, col)
        end_line, end_col = line, col
    tokens.append(_Token("eof", "", end_line, end_col))
    return tokens


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.tokens = _tokenize(text)
        self.pos = 0
        self.atom_positions: list[tuple[str, int, int]] = []

    @property
    def tok(self) -> _Token:
        return self.tokens[self.pos]

    def error(self, message: str, tok: _Token | None = None):
        tok = tok or self.tok
        raise SpecSyntaxError(message, self.text, tok.line, tok.column)

    def parse(self) -> Formula:
        if self.tok.kind == "eof":
            self.error("empty specification: expected a formula")
        f = self.implies_level()
        tok = self.tok
        if tok.kind == ")":
            self.error("unexpected token ')': no matching '('")
        if tok.kind != "eof":
            self.error(f"unexpected token {tok.text!r}: expected an operator "
                       "(&, |, ->, <->, U, R, W, M) or the end of the formula")
        return f

    def implies_level(self) -> Formula:
        operands = [self.or_level()]
        ops: list[_Token] = []
        while self.tok.kind in ("->", "<->"):
            ops.append(self.tok)
            self.pos += 1
            operands.append(self.or_level())
        kinds = {t.kind for t in ops}
        if len(kinds) > 1:
            second = next(t for t in ops if t.kind != ops[0].kind)
            self.error("ambiguous mix of '->' and '<->' without parentheses (Spot and NuSMV "
                       "read it differently); add parentheses", second)
        f = operands[-1]
        for t, left in zip(reversed(ops), reversed(operands[:-1])):  # right-associative
            f = Formula(t.kind, (left, f))
        return f

    def or_level(self) -> Formula:
        f = self.and_level()
        while self.tok.kind == "|":
            self.pos += 1
            f = Formula("|", (f, self.and_level()))
        return f

    def and_level(self) -> Formula:
        f = self.until_level()
        while self.tok.kind == "&":
            self.pos += 1
            f = Formula("&", (f, self.until_level()))
        return f

    def until_level(self) -> Formula:
        left = self.unary_level()
        if self.tok.kind in ("U", "R", "W", "M"):
            op = self.tok.kind
            self.pos += 1
            return Formula(op, (left, self.until_level()))
        return left

    def unary_level(self) -> Formula:
        tok = self.tok
        if tok.kind in _UNARY:
            self.pos += 1
            return Formula(tok.kind, (self.unary_level(),))
        return self.primary()

    def primary(self) -> Formula:
        tok = self.tok
        if tok.kind == "ap":
            self.pos += 1
            self.atom_positions.append((tok.text, tok.line, tok.column))
            return Formula("ap", (), tok.text)
        if tok.kind in ("true", "false"):
            self.pos += 1
            return TRUE if tok.kind == "true" else FALSE
        if tok.kind == "(":
            self.pos += 1
            if self.tok.kind == ")":
                self.error("expected a formula inside '()'")
            f = self.implies_level()
            if self.tok.kind == ")":
                self.pos += 1
                return f
            if self.tok.kind == "eof":
                self.error("unbalanced '(': no matching ')' before the end of the formula", tok)
            self.error(f"expected ')' to close the '(' at line {tok.line}, column {tok.column}, "
                       f"found {self.tok.text!r}")
        # A formula was expected here.
        prev = self.tokens[self.pos - 1] if self.pos > 0 else None
        where = f"after {prev.text!r}" if prev is not None else "at the start"
        if tok.kind == "eof":
            self.error(f"expected a formula {where}, found the end of the formula")
        self.error(f"expected a formula {where}, found {tok.text!r}")


def parse_ltl(text: str, propositions: Iterable[str] | None = None) -> Formula:
    """Parse an LTL specification.

    Parameters
    ----------
    text : str
        The formula, possibly over several lines (``#`` starts a comment).
    propositions : iterable of str, optional
        The names the scenario defines; any other proposition is an error.

    Returns
    -------
    Formula

    Raises
    ------
    SpecSyntaxError
        With line, column and a caret under the offending token.
    UnknownPropositionError
        When ``propositions`` is given and the formula names another proposition.

    Examples
    --------
    >>> str(parse_ltl("◇ g1 ∧ □ ¬obstacle"))
    'F g1 & G !obstacle'
    """
    if isinstance(text, Formula):
        f, positions = text, None
    else:
        if not isinstance(text, str):
            raise TypeError(f"an LTL spec must be a str, got {type(text).__name__}")
        parser = _Parser(text)
        f = parser.parse()
        positions = parser.atom_positions
    if propositions is not None:
        allowed = set(propositions)
        unknown = f.atoms() - allowed
        if unknown:
            if positions is None:
                name = min(unknown)
                where = ""
            else:
                name, line, col = next(p for p in positions if p[0] in unknown)
                where = f" (line {line}, column {col})"
            msg = (f"unknown proposition {name!r}{where}; the scenario defines: "
                   f"{', '.join(sorted(allowed)) or '(nothing)'}")
            hint = _spot_style_hint(name, allowed)
            if hint:
                msg += f"; {hint}"
            if positions is not None:
                src = text.splitlines()[line - 1]
                msg += f"\n  {src}\n  {' ' * (col - 1)}^"
            err = UnknownPropositionError(msg)
            err.name, err.defined = name, tuple(sorted(allowed))
            raise err
    return f


def _spot_style_hint(name: str, allowed: set[str]) -> str:
    """Spot reads 'GFa' as 'G F a'; here it is one name. Say so when that is likely meant."""
    m = re.fullmatch(r"([XFG]+)(.+)", name)
    if m and m.group(2) in allowed:
        spaced = " ".join(m.group(1)) + " " + m.group(2)
        return f"write {spaced!r} with spaces ({name!r} is a single name here)"
    return ""


# ----------------------------------------------------------------------------------------
# Normal forms
# ----------------------------------------------------------------------------------------

def to_nnf(f: Formula) -> Formula:
    """Negation normal form: negations only on atoms; ``->``/``<->`` expanded.

    The result uses only constants, literals, ``& | X F G U R W M``; constants are folded.
    """
    cache: dict[tuple[Formula, bool], Formula] = {}

    def nnf(g: Formula, neg: bool) -> Formula:
        key = (g, neg)
        if key in cache:
            return cache[key]
        op, ch = g.op, g.children
        if op == "true":
            r = FALSE if neg else TRUE
        elif op == "false":
            r = TRUE if neg else FALSE
        elif op == "ap":
            r = Formula("!", (g,)) if neg else g
        elif op == "!":
            r = nnf(ch[0], not neg)
        elif op in ("&", "|"):
            r = _mk({"&": "|", "|": "&"}[op] if neg else op, nnf(ch[0], neg), nnf(ch[1], neg))
        elif op == "->":
            r = (_mk("&", nnf(ch[0], False), nnf(ch[1], True)) if neg
                 else _mk("|", nnf(ch[0], True), nnf(ch[1], False)))
        elif op == "<->":
            a, na, b, nb = nnf(ch[0], False), nnf(ch[0], True), nnf(ch[1], False), nnf(ch[1], True)
            r = (_mk("|", _mk("&", a, nb), _mk("&", na, b)) if neg
                 else _mk("|", _mk("&", a, b), _mk("&", na, nb)))
        elif op == "X":
            r = _mk("X", nnf(ch[0], neg))
        elif op in ("F", "G"):
            r = _mk({"F": "G", "G": "F"}[op] if neg else op, nnf(ch[0], neg))
        else:  # U R W M
            dual = {"U": "R", "R": "U", "W": "M", "M": "W"}
            r = _mk(dual[op] if neg else op, nnf(ch[0], neg), nnf(ch[1], neg))
        cache[key] = r
        return r

    return nnf(f, False)


_COSAFE_OPS = frozenset({"true", "false", "ap", "!", "&", "|", "X", "F", "U", "M"})


def is_syntactically_cosafe(f: Formula) -> bool:
    """Whether the NNF of ``f`` uses only ``X F U M & |`` and literals (Kupferman & Vardi).

    Such formulas are co-safe: every satisfying word has a finite good prefix, so a plan is a
    finite path reaching an accepting (``final``) automaton state.
    """
    stack = [to_nnf(f)]
    while stack:
        g = stack.pop()
        if g.op not in _COSAFE_OPS:
            return False
        stack.extend(g.children)
    return True


# ----------------------------------------------------------------------------------------
# Semantic checks on our own automata
# ----------------------------------------------------------------------------------------

def translate(spec, propositions: Iterable[str] | None = None):
    """LTL -> transition-based generalized Büchi automaton (see :func:`tlnav_lib.automata.translate`)."""
    from .automata import translate as _translate

    return _translate(spec, propositions)


def _as_formula(f) -> Formula:
    return f if isinstance(f, Formula) else parse_ltl(f)


def is_satisfiable(f: Formula | str) -> bool:
    """Whether some infinite word satisfies ``f`` (emptiness check of our automaton)."""
    return not translate(_as_formula(f)).is_empty()


def equivalent(f: Formula | str, g: Formula | str) -> bool:
    """Whether ``f`` and ``g`` have the same language (``!(f <-> g)`` is unsatisfiable)."""
    f, g = _as_formula(f), _as_formula(g)
    if f == g:
        return True
    return not is_satisfiable(Formula("!", (Formula("<->", (f, g)),)))


def vacuous_propositions(f: Formula | str) -> tuple[tuple[str, str], ...]:
    """Propositions whose replacement by a constant leaves the language of ``f`` unchanged.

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

    words = []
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
    """Bitmask of the positions of the lasso word where ``f`` holds (fixpoints on positions)."""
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

    op, ch = f.op, f.children
    sub = [_lasso_positions(c, word, memo) for c in ch]
    if op == "true":
        r = allpos
    elif op == "false":
        r = 0
    elif op == "ap":
        r = sum(1 << k for k in range(m) if f.name in letters[k])
    elif op == "!":
        r = allpos & ~sub[0]
    elif op == "&":
        r = sub[0] & sub[1]
    elif op == "|":
        r = sub[0] | sub[1]
    elif op == "->":
        r = (allpos & ~sub[0]) | sub[1]
    elif op == "<->":
        r = allpos & ~(sub[0] ^ sub[1])
    elif op == "X":
        r = pre(sub[0])
    elif op == "F":
        r = fix(lambda s: sub[0] | pre(s), 0)
    elif op == "G":
        r = fix(lambda s: sub[0] & pre(s), allpos)
    elif op == "U":
        r = fix(lambda s: sub[1] | (sub[0] & pre(s)), 0)
    elif op == "W":
        r = fix(lambda s: sub[1] | (sub[0] & pre(s)), allpos)
    elif op == "R":
        r = fix(lambda s: sub[1] & (sub[0] | pre(s)), allpos)
    elif op == "M":
        r = fix(lambda s: sub[1] & (sub[0] | pre(s)), 0)
    else:
        raise ValueError(f"unknown operator {op!r}")
    memo[key] = r
    return r
