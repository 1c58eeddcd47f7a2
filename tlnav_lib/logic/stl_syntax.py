"""Signal temporal logic (STL) syntax: formula nodes and the text parser ``parse_stl``.

Time is the sample index ``t = 0, 1, ..., N-1`` (sample ``t`` is taken at ``t * dt`` seconds).
Temporal bounds are **in samples**; ``parse_stl`` converts bounds written in seconds when it is
given ``dt`` (they must be whole multiples of ``dt``).  With the authors' ``dt = 1 s`` the two agree.

Text syntax (see ``parse_stl``)::

    G[0,10](d > 1)          F[2,5] (x - 3 >= 0)        a U[0,3] b
    alw (d > 1)             ev[0,20] (g1 > 0)         always (d > 1) -> eventually g1
    !(x < 2) & (y >= 1 | z <= 0)

A bare signal name used as a formula means ``name > 0``.  The robustness semantics are in
:mod:`tlnav_lib.logic.stl`, which also re-exports every name of this module.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable, Literal, Union, overload

import numpy as np

from ..errors import ConfigError, SpecError, SpecSyntaxError
from ..world.names import STL_KEYWORDS

__all__ = [
    "Var", "Num", "Arith", "Negate", "Expr", "Const", "Predicate", "Not", "And", "Or", "Implies", "Always",
    "Eventually", "Until", "Formula", "parse_stl", "MAX_NESTING", "formula_depth", "check_depth", "name_set",
]

# --------------------------------------------------------------------------------------------
# Arithmetic expressions over signals
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Var:
    """A named signal, e.g. ``d`` (one real value per sample)."""

    name: str

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class Num:
    """A constant."""

    value: float

    def __str__(self) -> str:
        return repr(float(self.value)) if not float(self.value).is_integer() else str(int(self.value))


@dataclass(frozen=True)
class Arith:
    """``left op right`` with ``op`` one of ``+ - * /``."""

    op: str
    left: "Expr"
    right: "Expr"

    def __str__(self) -> str:
        return f"({self.left} {self.op} {self.right})"


@dataclass(frozen=True)
class Negate:
    """``-arg``."""

    arg: "Expr"

    def __str__(self) -> str:
        return f"-({self.arg})"


Expr = Union[Var, Num, Arith, Negate]

# --------------------------------------------------------------------------------------------
# Formulas
# --------------------------------------------------------------------------------------------


class _Formula:
    """Shared behaviour of STL formula nodes (immutable values, printable in the text syntax)."""

    def signals(self) -> frozenset[str]:
        """Names of the signals the formula reads."""
        out: set[str] = set()
        _collect_signals(self, out)
        return frozenset(out)


@dataclass(frozen=True)
class Const(_Formula):
    """``true`` (robustness +inf) or ``false`` (-inf)."""

    value: bool

    def __str__(self) -> str:
        return "true" if self.value else "false"


@dataclass(frozen=True)
class Predicate(_Formula):
    """``lhs op rhs`` with ``op`` in ``> >= < <=``; robustness ``lhs - rhs`` (or ``rhs - lhs``)."""

    lhs: Expr
    op: str
    rhs: Expr

    def __post_init__(self) -> None:
        if self.op not in (">", ">=", "<", "<="):
            raise SpecError(f"predicate comparison must be one of > >= < <=, got {self.op!r}")

    def __str__(self) -> str:
        return f"({self.lhs} {self.op} {self.rhs})"


@dataclass(frozen=True)
class Not(_Formula):
    arg: _Formula

    def __str__(self) -> str:
        return f"!{self.arg}"


@dataclass(frozen=True)
class And(_Formula):
    left: _Formula
    right: _Formula

    def __str__(self) -> str:
        return f"({self.left} & {self.right})"


@dataclass(frozen=True)
class Or(_Formula):
    left: _Formula
    right: _Formula

    def __str__(self) -> str:
        return f"({self.left} | {self.right})"


@dataclass(frozen=True)
class Implies(_Formula):
    left: _Formula
    right: _Formula

    def __str__(self) -> str:
        return f"({self.left} -> {self.right})"


def _interval_text(lo: int, hi: int | None) -> str:
    if lo == 0 and hi is None:
        return ""
    return f"[{lo},{'inf' if hi is None else hi}]"


def _check_bounds(lo: int, hi: int | None) -> None:
    if not (isinstance(lo, (int, np.integer)) and lo >= 0):
        raise SpecError(f"temporal lower bound must be a non-negative whole number of samples, got {lo!r}")
    if hi is not None and not (isinstance(hi, (int, np.integer)) and hi >= lo):
        raise SpecError(f"temporal interval [{lo},{hi}] must have a whole upper bound >= the lower bound")


@dataclass(frozen=True)
class Always(_Formula):
    """``G[lo,hi] arg``; bounds in samples, ``hi=None`` for unbounded."""

    arg: _Formula
    lo: int = 0
    hi: int | None = None

    def __post_init__(self) -> None:
        _check_bounds(self.lo, self.hi)

    def __str__(self) -> str:
        return f"G{_interval_text(self.lo, self.hi)} {self.arg}"


@dataclass(frozen=True)
class Eventually(_Formula):
    """``F[lo,hi] arg``; bounds in samples, ``hi=None`` for unbounded."""

    arg: _Formula
    lo: int = 0
    hi: int | None = None

    def __post_init__(self) -> None:
        _check_bounds(self.lo, self.hi)

    def __str__(self) -> str:
        return f"F{_interval_text(self.lo, self.hi)} {self.arg}"


@dataclass(frozen=True)
class Until(_Formula):
    """``left U[lo,hi] right``; bounds in samples, ``hi=None`` for unbounded."""

    left: _Formula
    right: _Formula
    lo: int = 0
    hi: int | None = None

    def __post_init__(self) -> None:
        _check_bounds(self.lo, self.hi)

    def __str__(self) -> str:
        return f"({self.left} U{_interval_text(self.lo, self.hi)} {self.right})"


Formula = Union[Const, Predicate, Not, And, Or, Implies, Always, Eventually, Until]


def _collect_signals(node, out: set[str]) -> None:
    if isinstance(node, Var):
        out.add(node.name)
    elif isinstance(node, (Num, Const)):
        return
    elif isinstance(node, Predicate):
        _collect_signals(node.lhs, out)
        _collect_signals(node.rhs, out)
    elif isinstance(node, Arith):
        _collect_signals(node.left, out)
        _collect_signals(node.right, out)
    elif isinstance(node, (Negate, Not, Always, Eventually)):
        _collect_signals(node.arg, out)
    elif isinstance(node, (And, Or, Implies, Until)):
        _collect_signals(node.left, out)
        _collect_signals(node.right, out)


def formula_depth(node) -> int:
    """Depth of a formula's (or an arithmetic expression's) tree; no recursion.

    A leaf (signal, number, ``true``/``false``) is 0 deep, any other node one more than its deepest
    child: ``d > 1`` is 1 deep, ``F[0,2] (d > 1)`` 2, ``a & b & c`` 3.

    Parameters
    ----------
    node : Formula or expression
        The root of the tree.

    Examples
    --------
    >>> formula_depth(parse_stl("F[0,2] (d > 1)"))
    2
    """
    best = 0
    stack = [(node, 0)]
    while stack:
        g, d = stack.pop()
        kids = [getattr(g, k) for k in ("arg", "left", "right", "lhs", "rhs") if hasattr(g, k)]
        best = max(best, d + 1 if kids else d)
        stack.extend((k, d + 1) for k in kids)
    return best


def check_depth(node) -> None:
    """Refuse (SpecError) a formula built in Python deeper than :data:`~tlnav_lib.logic.stl_syntax.MAX_NESTING` levels.

    :func:`parse_stl` refuses such text itself; a formula built from the node classes is checked
    by the robustness functions before they walk it (they recurse one frame per level).

    Parameters
    ----------
    node : Formula
        The formula to check.
    """
    depth = formula_depth(node)
    if depth > MAX_NESTING:
        raise SpecError(f"STL formula {depth} levels deep: at most {MAX_NESTING} are supported (the robustness "
                        "and the MILP encoders walk the tree recursively)")


# --------------------------------------------------------------------------------------------
# Parser
# --------------------------------------------------------------------------------------------

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)
  | (?P<ident>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><->|->|=>|>=|<=|&&|\|\||[<>!~&|()\[\],+\-*/])
    """,
    re.VERBOSE,
)

_ALWAYS = {"G", "alw", "always"}
_EVENTUALLY = {"F", "ev", "eventually"}
_UNTIL = {"U", "until"}
_NOT = {"!", "~", "not"}
_AND = {"&", "&&", "and"}
_OR = {"|", "||", "or"}
_IMPLIES = {"->", "=>", "implies"}
_KEYWORDS = STL_KEYWORDS  # the one naming rule's (tlnav_lib.world.names): no region can take these
assert _KEYWORDS == _ALWAYS | _EVENTUALLY | _UNTIL | {"not", "and", "or", "implies", "true", "false", "inf"}
_CMP = {">", ">=", "<", "<="}
_PREC_IMPLIES, _PREC_OR, _PREC_AND, _PREC_UNTIL = 0, 1, 2, 3

#: Deepest formula :func:`parse_stl` accepts: parentheses, prefix operators, the right operands of
#: ``U`` and ``->`` and every binary operator of a chain (``a & b & c`` is two levels) each count one
#: level, arithmetic inside a comparison included (redundant parentheses ``((φ))`` count once). Every walk over an STL formula (the parser,
#: robustness, the timed pipeline's stages, the MILP encoders) recurses at most a few Python frames
#: per level, so a formula at the limit stays well inside Python's default recursion limit.
MAX_NESTING = 100


def _nesting_message() -> str:
    return (f"formula nested deeper than {MAX_NESTING} levels (parentheses, prefix operators and each binary "
            "operator of a chain count one level each)")


def _binary_prec(tok: "_Tok") -> int | None:
    if tok.kind not in ("op", "ident"):
        return None
    for prec, words in ((_PREC_IMPLIES, _IMPLIES), (_PREC_OR, _OR), (_PREC_AND, _AND), (_PREC_UNTIL, _UNTIL)):
        if tok.text in words:
            return prec
    return None


@dataclass(frozen=True)
class _Tok:
    kind: str  # "num", "ident", "op", "end"
    text: str
    pos: int


class _Fail(Exception):
    def __init__(self, pos: int, message: str):
        super().__init__(message)
        self.pos = pos
        self.message = message


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN_RE.match(text, pos)
        if m is None:
            raise _Fail(pos, f"unexpected character {text[pos]!r}")
        kind = m.lastgroup
        assert kind is not None  # every alternative of _TOKEN_RE is a named group
        if kind != "ws":
            toks.append(_Tok(kind, m.group(), pos))
        pos = m.end()
    toks.append(_Tok("end", "", len(text)))
    return _drop_doubled_parentheses(toks)


def _drop_doubled_parentheses(toks: list[_Tok]) -> list[_Tok]:
    """Drop the outer pair of every ``(( … ))`` whose two pairs enclose the same text.

    ``((φ))`` reads as ``(φ)`` both as a formula and as an arithmetic expression, so redundant
    parentheses cost no nesting level. Unbalanced text is left as it is (the parser reports it).
    """
    match: dict[int, int] = {}
    stack: list[int] = []
    for i, tok in enumerate(toks):
        if tok.kind == "op" and tok.text == "(":
            stack.append(i)
        elif tok.kind == "op" and tok.text == ")":
            if not stack:
                return toks
            match[stack.pop()] = i
    if stack:
        return toks
    drop = {i for i, j in match.items() if match.get(i + 1) == j - 1}
    drop |= {match[i] for i in drop}
    return [tok for i, tok in enumerate(toks) if i not in drop] if drop else toks


class _Parser:
    def __init__(self, text: str, signals: frozenset[str] | None, dt: float | None):
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.signals = signals
        self.dt = dt
        self.level = 0  # recursive steps of the grammar now open
        self.depths: dict[int, int] = {}  # id(node) -> depth of its subtree
        self.keep: list = []

    # helpers
    def peek(self) -> _Tok:
        return self.toks[self.i]

    def take(self) -> _Tok:
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def at(self, words) -> bool:
        tok = self.peek()
        return tok.kind in ("op", "ident") and tok.text in words

    def expect(self, text: str, what: str) -> _Tok:
        tok = self.peek()
        if tok.text != text or tok.kind not in ("op", "ident"):
            raise _Fail(tok.pos, f"expected {what}, found {_describe(tok)}")
        return self.take()

    # nesting: every recursive step of the grammar goes through `nested`, so the parser's stack
    # (and every later walk over the tree) stays within MAX_NESTING levels
    def nested(self, tok: _Tok, parse):
        if self.level >= MAX_NESTING:
            raise _Fail(tok.pos, _nesting_message())
        self.level += 1
        try:
            return parse()
        finally:
            self.level -= 1

    def node(self, tok: _Tok, value):
        """Record ``value``'s depth (a leaf 0, a node 1 + its deepest child); a tree deeper than MAX_NESTING fails at ``tok``."""
        kids = [getattr(value, k) for k in ("arg", "left", "right", "lhs", "rhs") if hasattr(value, k)]
        depth = 1 + max(self.depths.get(id(k), 0) for k in kids) if kids else 0  # leaves: 0
        if depth > MAX_NESTING:
            raise _Fail(tok.pos, _nesting_message())
        self.depths[id(value)] = depth
        self.keep.append(value)  # ids stay valid while the parse runs
        return value

    # grammar (precedence climbing): -> (right assoc) < | < & < U[a,b] (right assoc) < prefix operators
    def formula(self, min_prec: int = 0):
        left = self.unary()
        while True:
            tok = self.peek()
            prec = _binary_prec(tok)
            if prec is None or prec < min_prec:
                return left
            self.take()
            if prec == _PREC_UNTIL:
                lo, hi = self.interval()
                right = self.nested(tok, lambda: self.formula(_PREC_UNTIL))  # right associative
                left = self.node(tok, Until(left, right, lo, hi))
            elif prec == _PREC_IMPLIES:
                right = self.nested(tok, lambda: self.formula(_PREC_IMPLIES))  # right associative
                left = self.node(tok, Implies(left, right))
            else:
                right = self.formula(prec + 1)
                left = self.node(tok, (Or if prec == _PREC_OR else And)(left, right))

    def unary(self):
        tok = self.peek()
        if self.at(_NOT):
            self.take()
            return self.node(tok, Not(self.nested(tok, self.unary)))
        if self.at(_ALWAYS) or self.at(_EVENTUALLY):
            cls = Always if self.take().text in _ALWAYS else Eventually
            lo, hi = self.interval()
            return self.node(tok, cls(self.nested(tok, self.unary), lo, hi))
        return self.primary()

    def interval(self) -> tuple[int, int | None]:
        if not (self.peek().kind == "op" and self.peek().text == "["):
            return 0, None
        self.take()
        lo = self.bound(allow_inf=False)
        self.expect(",", "',' between the interval bounds")
        hi_tok = self.peek()
        hi = self.bound(allow_inf=True)
        self.expect("]", "']' closing the interval")
        if hi is not None and hi < lo:
            raise _Fail(hi_tok.pos, f"interval upper bound {hi} is below the lower bound {lo}")
        return lo, hi

    @overload
    def bound(self, allow_inf: Literal[False]) -> int: ...
    @overload
    def bound(self, allow_inf: bool) -> int | None: ...
    def bound(self, allow_inf: bool) -> int | None:
        tok = self.peek()
        if allow_inf and tok.kind == "ident" and tok.text == "inf":
            self.take()
            return None
        if tok.kind != "num":
            raise _Fail(tok.pos, f"expected a time bound (a number{' or inf' if allow_inf else ''}), "
                                 f"found {_describe(tok)}")
        self.take()
        value = float(tok.text)
        if self.dt is None:
            if not value.is_integer():
                raise _Fail(tok.pos, f"time bound {tok.text} must be a whole number of samples "
                                     "(pass dt to write bounds in seconds)")
            return int(value)
        steps = value / self.dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, abs(steps)):
            raise _Fail(tok.pos, f"time bound {tok.text} s is not a multiple of the sampling period dt = {self.dt} s")
        return int(round(steps))

    def primary(self):
        tok = self.peek()
        if tok.kind == "ident" and tok.text in ("true", "false"):
            self.take()
            return self.node(tok, Const(tok.text == "true"))
        if tok.kind == "op" and tok.text == "(":
            start = self.i
            try:
                self.take()
                inner = self.nested(tok, self.formula)
                self.expect(")", "')'")
                nxt = self.peek()
                if not (nxt.kind == "op" and nxt.text in _CMP | {"+", "-", "*", "/"}):
                    return inner
                # "(x - 3) >= 0": the parentheses belonged to an arithmetic expression.
                raise _Fail(nxt.pos, f"a formula in parentheses cannot be followed by {nxt.text!r}")
            except _Fail as first:
                self.i = start
                try:
                    return self.predicate()
                except _Fail as second:
                    raise second if second.pos >= first.pos else first
        return self.predicate()

    def predicate(self):
        start_tok = self.peek()
        lhs = self.expr()
        tok = self.peek()
        if tok.kind == "op" and tok.text in _CMP:
            self.take()
            return self.node(tok, Predicate(lhs, tok.text, self.expr()))
        if isinstance(lhs, Var):  # bare signal name: "name > 0"
            return self.node(tok, Predicate(lhs, ">", self.node(tok, Num(0.0))))
        if start_tok.kind == "end":
            raise _Fail(tok.pos, "expected a formula, found the end of the text")
        raise _Fail(tok.pos, f"expected a comparison (>, >=, <, <=) after the expression, found {_describe(tok)}")

    def expr(self):
        left = self.term()
        while self.peek().kind == "op" and self.peek().text in ("+", "-"):
            tok = self.take()
            left = self.node(tok, Arith(tok.text, left, self.term()))
        return left

    def term(self):
        left = self.factor()
        while self.peek().kind == "op" and self.peek().text in ("*", "/"):
            tok = self.take()
            left = self.node(tok, Arith(tok.text, left, self.factor()))
        return left

    def factor(self):
        tok = self.peek()
        if tok.kind == "op" and tok.text == "-":
            self.take()
            if self.peek().kind == "num":  # a negative literal, so that str(Num(-1)) parses back
                return self.node(tok, Num(-float(self.take().text)))
            return self.node(tok, Negate(self.nested(tok, self.factor)))
        if tok.kind == "num":
            self.take()
            return self.node(tok, Num(float(tok.text)))
        if tok.kind == "ident" and tok.text not in _KEYWORDS:
            self.take()
            if self.signals is not None and tok.text not in self.signals:
                known = ", ".join(sorted(self.signals)) or "(none)"
                raise _Fail(tok.pos, f"unknown signal {tok.text!r}; defined signals: {known}")
            return self.node(tok, Var(tok.text))
        if tok.kind == "op" and tok.text == "(":
            self.take()
            inner = self.nested(tok, self.expr)
            self.expect(")", "')'")
            return inner
        if tok.kind == "end":
            raise _Fail(tok.pos, "expected a formula, found the end of the text")
        raise _Fail(tok.pos, f"expected a signal, a number or '(', found {_describe(tok)}")


def _describe(tok: _Tok) -> str:
    return "the end of the text" if tok.kind == "end" else repr(tok.text)


def _line_col(text: str, pos: int) -> tuple[int, int]:
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1) + 1
    return line, col


def name_set(names: Iterable[str], what: str) -> frozenset[str]:
    """``names`` as a frozenset of strings; ConfigError naming ``what`` for a single string or a non-name.

    Parameters
    ----------
    names : iterable of str
        The signal or region names.
    what : str
        What they are, for the error message (e.g. ``"regions"``).

    Examples
    --------
    >>> sorted(name_set(["g1", "g2"], "regions"))
    ['g1', 'g2']
    """
    if isinstance(names, (str, bytes)):
        raise ConfigError(f"{what} must be a collection of names, not the single string {names!r}")
    try:
        out = frozenset(names)
    except TypeError:
        raise ConfigError(f"{what} must be a collection of names, got {type(names).__name__}") from None
    bad = next((n for n in out if not isinstance(n, str)), None)
    if bad is not None:
        raise ConfigError(f"{what}: every name must be a string, got {bad!r}")
    return out


def parse_stl(text: str, signals: Iterable[str] | None = None, *, dt: float | None = None) -> Formula:
    """Parse an STL formula from text.

    Grammar, loosest binding first: ``->`` (also ``=>``, ``implies``; right associative),
    ``|`` (``||``, ``or``), ``&`` (``&&``, ``and``), ``U[a,b]`` (``until``; right associative),
    then the prefix operators ``!`` (``~``, ``not``), ``G[a,b]`` (``alw``, ``always``) and
    ``F[a,b]`` (``ev``, ``eventually``).  An interval may be left out (unbounded, ``[0, inf]``);
    ``inf`` is allowed as the upper bound.  Atoms are ``true``, ``false``, comparisons
    ``e1 op e2`` with ``op`` in ``> >= < <=`` between arithmetic expressions (``+ - * /``,
    numbers, signal names, parentheses), and a bare signal name ``s`` meaning ``s > 0``.
    Reserved words cannot name signals: ``G F U alw ev always eventually until not and or implies
    true false inf``. A formula may nest at most :data:`~tlnav_lib.logic.stl_syntax.MAX_NESTING` levels (parentheses, prefix
    operators and each binary operator of a chain count one level each).

    Parameters
    ----------
    text : str
        The formula, e.g. ``"G[0,10](d > 1) & F (g1 > 0)"``.
    signals : iterable of str, optional
        The allowed signal names; any other name is an error that lists these.
    dt : float, optional
        Sampling period in seconds.  When given, interval bounds are read as seconds and converted
        to samples (they must be multiples of ``dt``); otherwise bounds are whole sample counts.

    Returns
    -------
    Formula
        Bounds stored in samples; ``str(formula)`` prints them in samples and parses back (without
        ``dt``) to an equal formula.

    Raises
    ------
    SpecSyntaxError
        With line, column and a caret under the offending token (including unknown signals and a
        formula nested deeper than :data:`~tlnav_lib.logic.stl_syntax.MAX_NESTING`).
    ConfigError
        ``text`` is not a ``str``, ``signals`` is a single string or holds a non-string, or ``dt``
        is not a positive finite number.
    """
    if not isinstance(text, str):
        raise ConfigError(f"an STL formula must be text (str), got {type(text).__name__}")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating))
                           or not (math.isfinite(dt) and dt > 0)):
        raise ConfigError(f"sampling period dt must be a positive number of seconds, got {dt!r}")
    names = None if signals is None else name_set(signals, "signals")
    try:
        parser = _Parser(text, names, dt)
        result = parser.formula()
        tok = parser.peek()
        if tok.kind != "end":
            raise _Fail(tok.pos, f"unexpected {_describe(tok)} after a complete formula")
    except _Fail as fail:
        line, col = _line_col(text, fail.pos)
        raise SpecSyntaxError(fail.message, text, line, col) from None
    return result
