"""Label words: ultimately periodic words of region labels and LTL evaluated on them.

A run of the vehicle (or a reference path) is read as the word of the sets of regions it is in,
``prefix · loop^ω`` (:class:`LabelWord`). :func:`holds` and :func:`evaluate` decide an LTL formula
of :mod:`tlnav_lib.logic.ltl` on such a word, one least or greatest fixpoint per subformula,
bottom-up, without recursion on the formula's depth. The word of a tracked trajectory is built by
:func:`tlnav_lib.check.spec_check.label_word`; the planning stage builds its reference's word
(:func:`tlnav_lib.planning.reference.reference_word`).

Examples
--------
>>> w = LabelWord(prefix=[{"a"}], loop=[set(), {"b"}])
>>> str(w), holds("G F b", w)
('{a} ({} {b})^ω', True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .ltl import Formula, parse_ltl

__all__ = ["LabelWord", "TrajectoryError", "evaluate", "format_letter", "holds"]


class TrajectoryError(ConfigError):
    """Trajectory arrays have wrong shapes, non-finite values or do not follow the ZOH dynamics.

    Also raised for a :class:`LabelWord` without a loop, or with times and steps that do not
    match its letters (the word of a trajectory, :func:`tlnav_lib.check.spec_check.label_word`).
    """


# ----------------------------------------------------------------------------------------
# The word of labels
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LabelWord:
    """An ultimately periodic word of labels ``prefix · loop^ω``.

    Attributes
    ----------
    prefix : tuple of frozenset of str
        Letters read once (possibly empty).
    loop : tuple of frozenset of str
        Letters repeated forever (non-empty).
    times : tuple of float or None
        For each letter of ``prefix + loop``, the time (s) where it first occurs: the letter holds
        at that instant, or (when it holds on an open interval after a boundary crossing) on an
        interval starting right after it. None for words built by hand without times.
    steps : tuple of int or None
        For each letter, the sample index ``k`` of the step ``[t_k, t_k + dt)`` it first occurs in
        (``H`` for the final sample).
    """

    prefix: tuple
    loop: tuple
    times: tuple = ()
    steps: tuple = ()

    def __post_init__(self):
        prefix = tuple(frozenset(a) for a in self.prefix)
        loop = tuple(frozenset(a) for a in self.loop)
        if not loop:
            raise TrajectoryError("a lasso word needs a non-empty loop")
        n = len(prefix) + len(loop)
        times = tuple(self.times) if len(self.times) else (None,) * n
        steps = tuple(self.steps) if len(self.steps) else (None,) * n
        if len(times) != n or len(steps) != n:
            raise TrajectoryError(f"times and steps need one entry per letter ({n}), got "
                                  f"{len(times)} and {len(steps)}")
        object.__setattr__(self, "prefix", prefix)
        object.__setattr__(self, "loop", loop)
        object.__setattr__(self, "times", tuple(None if t is None else float(t) for t in times))
        object.__setattr__(self, "steps", tuple(None if s is None else int(s) for s in steps))

    @property
    def letters(self) -> tuple:
        """``prefix + loop``: the word's positions ``0 .. len - 1`` in order."""
        return self.prefix + self.loop

    def __len__(self) -> int:
        return len(self.prefix) + len(self.loop)

    def stutter_free(self) -> LabelWord:
        """The same word with repeats removed: the word on which ``X`` means "the next change of label".

        Consecutive equal letters are merged (in the loop also across its wrap-around, and the
        prefix's last run into the loop's first); a merged letter keeps the time and step of its
        first occurrence. A loop of one repeated letter stays, once: ``u · a^ω``.

        Examples
        --------
        >>> w = LabelWord(prefix=[set(), {"a"}, {"a"}], loop=[{"a"}, {"b"}, {"a"}])
        >>> str(w.stutter_free())
        '{} ({a} {b})^ω'
        """
        pre = list(range(len(self.prefix)))
        loop = list(range(len(self.prefix), len(self)))
        letters = self.letters

        def runs(idx):
            return [i for n, i in enumerate(idx) if n == 0 or letters[i] != letters[idx[n - 1]]]

        loop = runs(loop)
        if len(loop) > 1 and letters[loop[-1]] == letters[loop[0]]:
            loop = loop[:-1]
        pre = runs(pre)
        first = list(loop)
        if pre and letters[pre[-1]] == letters[loop[0]]:
            first[0] = pre[-1]
            pre = pre[:-1]
        times = [self.times[i] for i in pre + first]
        steps = [self.steps[i] for i in pre + first]
        return LabelWord(prefix=tuple(letters[i] for i in pre), loop=tuple(letters[i] for i in loop),
                         times=() if all(t is None for t in times) else tuple(times),
                         steps=() if all(k is None for k in steps) else tuple(steps))

    def to_json(self) -> dict:
        """Plain JSON types: letters as sorted lists of names, times in seconds."""
        return {
            "prefix": [sorted(a) for a in self.prefix],
            "loop": [sorted(a) for a in self.loop],
            "times": list(self.times),
            "steps": list(self.steps),
        }

    def __str__(self) -> str:
        return _format_word(self)


def format_letter(a: frozenset) -> str:
    """A letter as text: its region names sorted, in braces.

    Parameters
    ----------
    a : frozenset of str
        The propositions that hold.

    Examples
    --------
    >>> format_letter(frozenset({"g2", "g1"})), format_letter(frozenset())
    ('{g1,g2}', '{}')
    """
    return "{" + ",".join(sorted(a)) + "}"


def _format_word(w: LabelWord, limit: int = 12) -> str:
    def seq(letters):
        s = [format_letter(a) for a in letters]
        if len(s) > limit:
            s = s[: limit // 2] + [f"... ({len(s) - limit} more) ..."] + s[-(limit // 2):]
        return " ".join(s)

    head = seq(w.prefix) + " " if w.prefix else ""
    return f"{head}({seq(w.loop)})^ω"


def _fixpoint(base: np.ndarray, cont: np.ndarray, succ: np.ndarray, greatest: bool) -> np.ndarray:
    """Least or greatest solution of ``Z = base | (cont & Z[succ])`` on a lasso.

    Pointer doubling: after ``j`` rounds, ``Z_i = B_i | (A_i & Z[P_i])`` where ``B`` accounts for
    the first ``2^j`` positions of the path from ``i``, ``A`` says ``cont`` held along all of them
    and ``P`` is the position reached. Once ``2^j`` reaches the number of positions the path has
    visited every position it ever will, so the remaining term is False for the least fixpoint
    and True (``cont`` forever) for the greatest.
    """
    B, A, P = base.copy(), cont.copy(), succ.copy()
    covered = 1
    while covered < len(succ):
        B = B | (A & B[P])
        A = A & A[P]
        P = P[P]
        covered *= 2
    return B | A if greatest else B


def _as_formula(spec) -> Formula:
    if isinstance(spec, Formula):
        return spec
    if isinstance(spec, str):
        return parse_ltl(spec)
    raise TypeError(f"an LTL spec must be a str or a Formula, got {type(spec).__name__}")


def _postorder(f: Formula) -> list[Formula]:
    """Distinct subformula nodes (by identity), children before parents, without recursion."""
    order, seen = [], set()
    stack = [(f, False)]
    while stack:
        g, expanded = stack.pop()
        if expanded:
            order.append(g)
            continue
        if id(g) in seen:
            continue
        seen.add(id(g))
        stack.append((g, True))
        for c in reversed(g.children):
            if id(c) not in seen:
                stack.append((c, False))
    return order


def evaluate(spec: str | Formula, word: LabelWord) -> dict:
    """Truth value of every subformula at every position of ``word``.

    Parameters
    ----------
    spec : str or Formula
        The formula (strings are parsed with :func:`tlnav_lib.logic.ltl.parse_ltl`).
    word : LabelWord
        The lasso ``prefix · loop^ω``; positions ``0 .. len(word) - 1``, the successor of the last
        one is ``len(word.prefix)``.

    Returns
    -------
    dict
        ``id(node) -> bool ndarray (len(word),)`` for every node of the parsed formula, and
        ``"formula"`` -> the parsed :class:`~tlnav_lib.logic.ltl.Formula`.
    """
    f = _as_formula(spec)
    letters = word.letters
    n = len(letters)
    succ = np.arange(1, n + 1)
    succ[-1] = len(word.prefix)
    ones, zeros = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    val: dict = {"formula": f}
    for g in _postorder(f):
        op = g.op
        ch = [val[id(c)] for c in g.children]
        if op == "true":
            r = ones
        elif op == "false":
            r = zeros
        elif op == "ap":
            r = np.fromiter((g.name in a for a in letters), dtype=bool, count=n)
        elif op == "!":
            r = ~ch[0]
        elif op == "&":
            r = ch[0] & ch[1]
        elif op == "|":
            r = ch[0] | ch[1]
        elif op == "->":
            r = ~ch[0] | ch[1]
        elif op == "<->":
            r = ch[0] == ch[1]
        elif op == "X":
            r = ch[0][succ]
        elif op == "F":   # μZ. f | X Z
            r = _fixpoint(ch[0], ones, succ, greatest=False)
        elif op == "G":   # νZ. f & X Z
            r = _fixpoint(zeros, ch[0], succ, greatest=True)
        elif op == "U":   # μZ. b | (a & X Z)
            r = _fixpoint(ch[1], ch[0], succ, greatest=False)
        elif op == "W":   # νZ. b | (a & X Z)
            r = _fixpoint(ch[1], ch[0], succ, greatest=True)
        elif op == "R":   # νZ. b & (a | X Z) = (a & b) | (b & X Z)
            r = _fixpoint(ch[0] & ch[1], ch[1], succ, greatest=True)
        elif op == "M":   # μZ. b & (a | X Z)
            r = _fixpoint(ch[0] & ch[1], ch[1], succ, greatest=False)
        else:  # pragma: no cover - Formula rejects other operators
            raise AssertionError(f"unknown LTL operator {op!r}")
        val[id(g)] = r
    return val


def holds(formula: str | Formula, word: LabelWord) -> bool:
    """Whether the ultimately periodic word ``word`` satisfies ``formula`` (at position 0).

    Parameters
    ----------
    formula : str or Formula
        LTL with the operators of :mod:`tlnav_lib.logic.ltl`; strings are parsed with its parser.
    word : LabelWord
        An atom holds at a position iff its name is in the letter; propositions absent from
        every letter are false.

    Returns
    -------
    bool

    Examples
    --------
    >>> w = LabelWord(prefix=[{"a"}], loop=[set(), {"b"}])
    >>> holds("a & X !a & G F b", w), holds("F G b", w)
    (True, False)
    """
    val = evaluate(formula, word)
    return bool(val[id(val["formula"])][0])
