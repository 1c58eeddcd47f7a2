"""Linear temporal logic syntax: formulas, the spec language's parser, NNF and co-safety.

This module is pure syntax and imports nothing else of tlnav_lib but its errors. The semantic
checks that need an automaton (:func:`~tlnav_lib.logic.automata.translate`,
:func:`~tlnav_lib.logic.automata.is_satisfiable`, :func:`~tlnav_lib.logic.automata.equivalent`,
:func:`~tlnav_lib.logic.automata.vacuous_propositions`) live in :mod:`tlnav_lib.logic.automata`, which
imports this module (never the other way round).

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
import zlib
from typing import Iterable, Mapping

from ..errors import ConfigError, SpecSyntaxError, UnknownPropositionError
from ..world.names import IDENTIFIER_RE, IDENTIFIER_RULE, KEYWORD_MEANINGS, KEYWORDS, OBSTACLE, identifier_problem

__all__ = [
    "Formula",
    "TRUE",
    "FALSE",
    "atom",
    "KEYWORDS",
    "OBSTACLE",
    "IDENTIFIER_RULE",
    "MAX_NESTING",
    "identifier_problem",
    "is_identifier",
    "parse_ltl",
    "to_nnf",
    "is_syntactically_cosafe",
]

# Operator codes (Formula.op). Constants and atoms are leaves.
_LEAVES = ("true", "false", "ap")
_UNARY = ("!", "X", "F", "G")
_BINARY = ("&", "|", "->", "<->", "U", "R", "W", "M")
# Binding strength for printing; must match the parser below.
_PREC = {"->": 1, "<->": 1, "|": 2, "&": 3, "U": 4, "R": 4, "W": 4, "M": 4,
         "!": 5, "X": 5, "F": 5, "G": 5, "true": 6, "false": 6, "ap": 6}
_RIGHT_ASSOC = {"->", "<->", "U", "R", "W", "M"}


def _stable_hash(text: str | None) -> int:
    """A hash of ``text`` that is the same in every process (unlike ``hash`` of a str or None)."""
    return 0 if text is None else zlib.crc32(text.encode())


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
    op: str
    children: tuple[Formula, ...]
    name: str | None
    _hash: int

    def __init__(self, op: str, children: tuple = (), name: str | None = None):
        arity = 0 if op in _LEAVES else 1 if op in _UNARY else 2 if op in _BINARY else None
        if arity is None or len(children) != arity:
            raise ConfigError(f"bad LTL node {op!r} with {len(children)} operands")
        if op == "ap":
            problem = identifier_problem(name)
            if problem:
                raise ConfigError(f"{name!r} is not a valid proposition name: {problem}")
        object.__setattr__(self, "op", op)
        object.__setattr__(self, "children", tuple(children))
        object.__setattr__(self, "name", name)
        # Formulas live in sets and dict keys during translation: hash once, and the same way in every
        # process (str and None hashes vary between processes, and with them the order in which sets
        # of formulas are walked: the automaton's states and edges would be numbered differently).
        object.__setattr__(self, "_hash", hash((_stable_hash(op), tuple(c._hash for c in self.children),
                                                 _stable_hash(name))))

    def __setattr__(self, key, value):
        raise AttributeError("Formula is immutable")

    def __reduce__(self):
        return (Formula, (self.op, self.children, self.name))

    def __eq__(self, other):
        if self is other:
            return True
        if not isinstance(other, Formula):
            return NotImplemented
        # An explicit stack, not tuple comparison: formulas may be thousands of levels deep.
        stack = [(self, other)]
        while stack:
            a, b = stack.pop()
            if a is b:
                continue
            if (a._hash != b._hash or a.op != b.op or a.name != b.name
                    or len(a.children) != len(b.children)):
                return False
            stack.extend(zip(a.children, b.children))
        return True

    def __hash__(self):
        return self._hash

    def __repr__(self):
        return f"parse_ltl({str(self)!r})"

    def __str__(self):
        return _format(self, full_parens=False)

    def to_str(self, full_parens: bool = False) -> str:
        """ASCII text; ``full_parens=True`` parenthesises every non-atomic operand.

        Parameters
        ----------
        full_parens : bool
            Parenthesise every non-atomic operand (default: only where needed).
        """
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
            if f.name is not None:  # an atom
                out.add(f.name)
            stack.extend(f.children)
        return frozenset(out)

    def size(self) -> int:
        """Number of operators (nodes that are not leaves)."""
        n, stack = 0, [self]
        while stack:
            f = stack.pop()
            n += f.op not in _LEAVES
            stack.extend(f.children)
        return n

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

        def sub(f: Formula, new_children: tuple) -> Formula:
            if f.name is not None:  # an atom
                return repl.get(f.name, f)
            if not f.children:
                return f
            return _mk(f.op, *new_children)

        return _rebuild(self, sub)


TRUE = Formula("true")
FALSE = Formula("false")


def atom(name: str) -> Formula:
    """The atomic proposition ``name``.

    Parameters
    ----------
    name : str
        The proposition's name (see ``IDENTIFIER_RULE``).
    """
    return Formula("ap", (), name)  # checks the name (ValueError)


def _rebuild(root: Formula, fn) -> Formula:
    """Bottom-up rewrite without recursion: ``fn(node, rewritten_children)`` for every node.

    Each distinct node object is rewritten once (shared subformulas are not repeated).
    """
    done: dict[int, Formula] = {}
    stack = [root]
    while stack:
        f = stack[-1]
        if id(f) in done:
            stack.pop()
            continue
        missing = [c for c in f.children if id(c) not in done]
        if missing:
            stack.extend(missing)
            continue
        stack.pop()
        done[id(f)] = fn(f, tuple(done[id(c)] for c in f.children))
    return done[id(root)]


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
    raise AssertionError(f"operator {op!r} not handled")  # Formula admits no other operator


# ----------------------------------------------------------------------------------------
# Printing
# ----------------------------------------------------------------------------------------

def _format(f: Formula, full_parens: bool) -> str:
    # An explicit stack of pieces (text or subformulas), so depth is no limit.
    out: list[str] = []
    stack: list = [f]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        op = item.op
        if op == "ap":
            out.append(item.name)
            continue
        if op in ("true", "false"):
            out.append(op)
            continue
        if op in _UNARY:
            (a,) = item.children
            if a.op not in _LEAVES and (full_parens or _PREC[a.op] < 5):
                pieces = [op, "(", a, ")"]
            else:
                pieces = [op, a] if op == "!" else [op, " ", a]
            stack.extend(reversed(pieces))
            continue
        a, b = item.children
        p = _PREC[op]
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
        pieces = (["(", a, ")"] if pa else [a]) + [f" {op} "] + (["(", b, ")"] if pb else [b])
        stack.extend(reversed(pieces))
    return "".join(out)


# ----------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------

#: Deepest nesting the parser accepts: open parentheses, prefix operators and operands waiting
#: in ``U R W M -> <->`` chains together (``&``/``|`` chains of any length do not nest).
MAX_NESTING = 500


def is_identifier(name: object) -> bool:
    """Whether ``name`` can be a proposition name: the spec parser reads it back as that name.

    Parameters
    ----------
    name : object
        The candidate name.
    """
    return identifier_problem(name) is None


# Longest symbols first so '<->' wins over '<' and '||' over '|'.
_SYMBOLS = [
    ("<->", "<->"), ("<=>", "<->"), ("->", "->"), ("=>", "->"), ("&&", "&"), ("||", "|"),
    ("/\\", "&"), ("\\/", "|"), ("!", "!"), ("~", "!"), ("&", "&"), ("|", "|"),
    ("(", "("), (")", ")"), ("1", "true"), ("0", "false"),
    ("¬", "!"), ("∧", "&"), ("∨", "|"), ("→", "->"), ("⇒", "->"), ("↔", "<->"),
    ("⇔", "<->"), ("◇", "F"), ("◊", "F"), ("♢", "F"), ("□", "G"), ("◻", "G"), ("☐", "G"),
    ("◯", "X"), ("○", "X"), ("𝒰", "U"),
]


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
        m = IDENTIFIER_RE.match(text, i)
        if m:
            word = m.group()
            kind = KEYWORD_MEANINGS.get(word, "ap")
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


_INFIX_PREC = {"->": 1, "<->": 1, "|": 2, "&": 3, "U": 4, "R": 4, "W": 4, "M": 4}


class _Parser:
    """Operator-precedence parser with explicit stacks (no recursion, so depth is no limit).

    Grammar, loosest first: implies := or ((-> | <->) or)* (right-assoc, no mixing);
    or := and ('|' and)*; and := until ('&' until)*; until := unary ((U|R|W|M) until)?;
    unary := (! | X | F | G)* primary; primary := name | constant | '(' implies ')'.
    """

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
        operands: list[Formula] = []
        ops: list[_Token] = []  # pending prefix operators, '(' and binary operators
        # Per open parenthesis (and the top level): [kind of the first '->'/'<->', first other kind]
        chains: list[list] = [[None, None]]

        def reduce_one():
            t = ops.pop()
            if t.kind in _UNARY:
                operands.append(Formula(t.kind, (operands.pop(),)))
            else:
                b = operands.pop()
                operands.append(Formula(t.kind, (operands.pop(), b)))

        def push(t: _Token):
            ops.append(t)
            if len(ops) > MAX_NESTING:
                self.error(f"formula nested deeper than {MAX_NESTING} levels (parentheses, prefix "
                           "operators and U/R/W/M/->/<-> chains); simplify or split it", t)

        expect_operand = True
        while True:
            tok = self.tok
            if expect_operand:
                if tok.kind in _UNARY:
                    push(tok)
                    self.pos += 1
                elif tok.kind == "ap":
                    self.pos += 1
                    self.atom_positions.append((tok.text, tok.line, tok.column))
                    operands.append(Formula("ap", (), tok.text))
                    expect_operand = False
                elif tok.kind in ("true", "false"):
                    self.pos += 1
                    operands.append(TRUE if tok.kind == "true" else FALSE)
                    expect_operand = False
                elif tok.kind == "(":
                    push(tok)
                    chains.append([None, None])
                    self.pos += 1
                    if self.tok.kind == ")":
                        self.error("expected a formula inside '()'")
                else:  # a formula was expected here
                    prev = self.tokens[self.pos - 1] if self.pos > 0 else None
                    where = f"after {prev.text!r}" if prev is not None else "at the start"
                    if tok.kind == "eof":
                        self.error(f"expected a formula {where}, found the end of the formula")
                    self.error(f"expected a formula {where}, found {tok.text!r}")
                continue
            if tok.kind in _INFIX_PREC:
                p = _INFIX_PREC[tok.kind]
                right = tok.kind in _RIGHT_ASSOC
                while ops and ops[-1].kind != "(":
                    top = ops[-1].kind
                    q = 5 if top in _UNARY else _INFIX_PREC[top]
                    if q > p or (q == p and not right):
                        reduce_one()
                    else:
                        break
                if p == 1:
                    chain = chains[-1]
                    if chain[0] is None:
                        chain[0] = tok.kind
                    elif chain[0] != tok.kind and chain[1] is None:
                        chain[1] = tok
                push(tok)
                self.pos += 1
                expect_operand = True
                continue
            # The end of a parenthesised group or of the whole formula.
            while ops and ops[-1].kind != "(":
                reduce_one()
            second = chains[-1][1]
            if second is not None:
                self.error("ambiguous mix of '->' and '<->' without parentheses (Spot and NuSMV "
                           "read it differently); add parentheses", second)
            if tok.kind == ")":
                if not ops:
                    self.error("unexpected token ')': no matching '('")
                ops.pop()
                chains.pop()
                self.pos += 1
                continue
            if ops:  # an unclosed '('
                opening = ops[-1]
                if tok.kind == "eof":
                    self.error("unbalanced '(': no matching ')' before the end of the formula", opening)
                self.error(f"expected ')' to close the '(' at line {opening.line}, column "
                           f"{opening.column}, found {tok.text!r}")
            if tok.kind != "eof":
                self.error(f"unexpected token {tok.text!r}: expected an operator "
                           "(&, |, ->, <->, U, R, W, M) or the end of the formula")
            (f,) = operands
            return f


def parse_ltl(text: str | Formula, propositions: Iterable[str] | None = None) -> Formula:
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
    source = ""  # the text, when there is one (for the caret under an unknown name)
    if isinstance(text, Formula):
        f, positions = text, None
    else:
        source = text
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
                src = source.splitlines()[line - 1]
                msg += f"\n  {src}\n  {' ' * (col - 1)}^"
            err = UnknownPropositionError(msg)
            err.name, err.defined = name, tuple(sorted(allowed))
            if positions is not None:
                err.text, err.line, err.column = source, line, col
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

    Parameters
    ----------
    f : Formula
        Any formula.
    """
    # Bottom-up over (subformula, negated?) pairs with an explicit stack: no depth limit.
    cache: dict[tuple[int, bool], Formula] = {}

    def needs(g: Formula, neg: bool) -> list[tuple[Formula, bool]]:
        op, ch = g.op, g.children
        if op in _LEAVES:
            return []
        if op == "!":
            return [(ch[0], not neg)]
        if op == "->":
            return [(ch[0], not neg), (ch[1], neg)]
        if op == "<->":
            return [(ch[0], False), (ch[0], True), (ch[1], False), (ch[1], True)]
        return [(c, neg) for c in ch]

    def build(g: Formula, neg: bool) -> Formula:
        op, ch = g.op, g.children

        def r(c: Formula, n: bool) -> Formula:
            return cache[(id(c), n)]

        if op == "true":
            return FALSE if neg else TRUE
        if op == "false":
            return TRUE if neg else FALSE
        if op == "ap":
            return Formula("!", (g,)) if neg else g
        if op == "!":
            return r(ch[0], not neg)
        if op in ("&", "|"):
            return _mk({"&": "|", "|": "&"}[op] if neg else op, r(ch[0], neg), r(ch[1], neg))
        if op == "->":
            return (_mk("&", r(ch[0], False), r(ch[1], True)) if neg
                    else _mk("|", r(ch[0], True), r(ch[1], False)))
        if op == "<->":
            a, na, b, nb = r(ch[0], False), r(ch[0], True), r(ch[1], False), r(ch[1], True)
            return (_mk("|", _mk("&", a, nb), _mk("&", na, b)) if neg
                    else _mk("|", _mk("&", a, b), _mk("&", na, nb)))
        if op == "X":
            return _mk("X", r(ch[0], neg))
        if op in ("F", "G"):
            return _mk({"F": "G", "G": "F"}[op] if neg else op, r(ch[0], neg))
        dual = {"U": "R", "R": "U", "W": "M", "M": "W"}  # U R W M
        return _mk(dual[op] if neg else op, r(ch[0], neg), r(ch[1], neg))

    stack = [(f, False)]
    while stack:
        g, neg = stack[-1]
        if (id(g), neg) in cache:
            stack.pop()
            continue
        missing = [d for d in needs(g, neg) if (id(d[0]), d[1]) not in cache]
        if missing:
            stack.extend(missing)
            continue
        stack.pop()
        cache[(id(g), neg)] = build(g, neg)
    return cache[(id(f), False)]


_COSAFE_OPS = frozenset({"true", "false", "ap", "!", "&", "|", "X", "F", "U", "M"})


def is_syntactically_cosafe(f: Formula) -> bool:
    """Whether the NNF of ``f`` uses only ``X F U M & |`` and literals (Kupferman & Vardi).

    Such formulas are co-safe: every satisfying word has a finite good prefix, so a plan is a
    finite path reaching an accepting (``final``) automaton state.

    Parameters
    ----------
    f : Formula
        Any formula (its NNF is checked).
    """
    stack = [to_nnf(f)]
    while stack:
        g = stack.pop()
        if g.op not in _COSAFE_OPS:
            return False
        stack.extend(g.children)
    return True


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
