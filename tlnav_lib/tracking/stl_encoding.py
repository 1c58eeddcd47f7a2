"""The big-M encoding of bounded STL as sparse MILP rows, shared by both MILPs.

One encoder serves the monolithic STL MILP (:mod:`tlnav_lib.tracking.stl_milp`, the whole task)
and the tracking MILP's timed rows (:mod:`tlnav_lib.tracking.timed_rows`, the timed conjuncts of
a spec). It writes each row as ``Σ coef · var + const >= 0`` into a :class:`RowSet` over four
blocks of columns:

- ``"x"``: the states, flattened in C order from shape ``(H+1, 4)``: column ``4 k + j`` is
  ``p_x, p_y, v_x, v_y`` (m, m, m/s, m/s) for ``j = 0..3`` of sample ``k``;
- ``"z"``: the binaries, one per predicate instance (a predicate at a sample) that the bounds
  cannot decide;
- ``"w"``: continuous ``[0, 1]`` variables, one per conjunction or disjunction that is not a hard
  constraint;
- ``"rho"``: the one robustness variable ρ (m).

Predicates are affine in the position signals ``x``, ``y`` and at most one region signal (its box
margin :func:`tlnav_lib.logic.stl.box_margin`). A predicate at sample ``t`` becomes rows
``a·p_t + b >= ρ`` (a region: its four sides, a conjunction, or their negation, a disjunction);
a non-required one gets a binary ``z`` and a tight ``M`` from per-sample position bounds
(``a·p_t + b >= ρ − M (1 − z)``). Conjunctions are ``w <= lit_i``, disjunctions ``w <= Σ lit_i``;
the parts of the formula that must hold (the top conjunction, ``G`` below it) are hard rows with no
variable at all, and predicates that the bounds decide are folded to true or false.

The caller owns the variables: it builds ``x``, ``z`` (:attr:`StlEncoder.nz` of them), ``w``
(:attr:`StlEncoder.nw`) and ρ (or a constant) and adds ``Σ_block RowSet.matrix(block) @ var +
RowSet.const >= 0``.

Examples
--------
Reach the box ``g`` within two samples, with the robustness fixed to 0.5 m:

>>> import numpy as np
>>> from tlnav_lib.logic.stl import parse_stl
>>> from tlnav_lib.world.maps import Box
>>> f = parse_stl("F[0,2] g", {"g"})
>>> lo, hi = np.zeros((3, 2)), np.full((3, 2), 10.0)
>>> rows = RowSet()
>>> enc = StlEncoder({"g": Box(4, 6, 4, 6)}, lo, hi, 0.5, 0.5, rows, 2)
>>> enc.encode(f, 0, True, True)
True
>>> enc.nz, enc.nw, rows.num_rows   # 3 samples × 4 sides, plus "one of the three binaries"
(3, 0, 13)
"""

from __future__ import annotations

from functools import partial
from typing import Callable, Mapping, Sequence, Union

import numpy as np
import scipy.sparse as sp

from ..errors import SpecError
from ..logic.stl import Always, And, Arith, Const, Eventually, Implies, Negate, Not, Num, Or, Predicate, Until, Var
from ..world.maps import Box

__all__ = ["POSITION_SIGNALS", "BLOCKS", "Row", "Literal", "linear_form", "predicate_rows", "row_range", "RowSet",
           "StlEncoder"]

#: Signals of the position (metres): columns 0 and 1 of a sample's state.
POSITION_SIGNALS = ("x", "y")
#: The column blocks of a :class:`RowSet`.
BLOCKS = ("x", "z", "w", "rho")

#: A half-plane row ``(a_x, a_y, b)``: the value ``a_x p_x + a_y p_y + b`` (m) at a position.
Row = tuple[float, float, float]
#: What :meth:`StlEncoder.encode` returns: decided (True / False) or a variable ``("z", i)`` / ``("w", i)``
#: whose value 1 means "holds with robustness >= ρ".
Literal = Union[bool, tuple[str, int]]
_Maker = Callable[[bool], Literal]


# ---------------------------------------------------------------------------------------------
# Predicates as linear forms
# ---------------------------------------------------------------------------------------------
def linear_form(expr, regions: Mapping) -> dict[str, float]:
    """An arithmetic expression of :mod:`tlnav_lib.logic.stl` as an affine form of its signals.

    Parameters
    ----------
    expr : Var, Num, Arith or Negate
    regions : mapping
        The region names (unused: any signal name is a variable here; kept for the callers).

    Returns
    -------
    dict of str to float
        Signal name -> coefficient, and ``""`` -> the constant.

    Raises
    ------
    SpecError
        The expression is not affine (a product of two signals, division by a signal or by 0).
    """
    if isinstance(expr, Num):
        return {"": float(expr.value)}
    if isinstance(expr, Var):
        return {expr.name: 1.0}
    if isinstance(expr, Negate):
        return {k: -v for k, v in linear_form(expr.arg, regions).items()}
    if isinstance(expr, Arith):
        a, b = linear_form(expr.left, regions), linear_form(expr.right, regions)
        if expr.op in "+-":
            s = 1.0 if expr.op == "+" else -1.0
            out = dict(a)
            for k, v in b.items():
                out[k] = out.get(k, 0.0) + s * v
            return out
        const_a, const_b = set(a) <= {""}, set(b) <= {""}
        if expr.op == "*" and (const_a or const_b):
            c, other = (a.get("", 0.0), b) if const_a else (b.get("", 0.0), a)
            return {k: c * v for k, v in other.items()}
        if expr.op == "/" and const_b and b.get("", 0.0) != 0:
            return {k: v / b[""] for k, v in a.items()}
    raise SpecError(f"predicate term {expr} is not affine in the signals: the STL MILP needs linear predicates")


def predicate_rows(pred: Predicate, positive: bool, boxes: Mapping[str, Box]) -> tuple[str, list[Row]]:
    """The half-plane rows whose min (or max) is a predicate's robustness at a position.

    Parameters
    ----------
    pred : Predicate
        Affine in ``x``, ``y`` and at most one region signal (a region's value is its box margin).
    positive : bool
        False: the rows of the negated predicate.
    boxes : mapping of str to Box
        The regions (m).

    Returns
    -------
    (str, list of Row)
        ``("and", rows)``: the robustness is ``min_i a_i·p + b_i``; ``("or", rows)``: ``max_i``.
        One row without a region, four (the box's sides, m) with one.

    Raises
    ------
    SpecError
        Unknown signals, two regions in one predicate, or a non-affine term.
    """
    lhs, rhs = linear_form(pred.lhs, boxes), linear_form(pred.rhs, boxes)
    s = 1.0 if pred.op in (">", ">=") else -1.0
    if not positive:
        s = -s
    lin = {k: s * lhs.get(k, 0.0) - s * rhs.get(k, 0.0) for k in set(lhs) | set(rhs)}
    unknown = sorted(k for k in lin if k and k not in POSITION_SIGNALS and k not in boxes)
    if unknown:
        raise SpecError(f"predicate {pred} reads {', '.join(unknown)}: the STL MILP knows x, y and the regions "
                        f"{', '.join(sorted(boxes)) or '(none)'}")
    reg = [k for k in lin if k in boxes and lin[k] != 0]
    if len(reg) > 1:
        raise SpecError(f"predicate {pred} combines regions {', '.join(reg)}: use one region per predicate")
    ax_, ay_, c = lin.get("x", 0.0), lin.get("y", 0.0), lin.get("", 0.0)
    if not reg:
        return "and", [(ax_, ay_, c)]
    k = lin[reg[0]]
    b = boxes[reg[0]]
    sides = [(1.0, 0.0, -b.x_min), (-1.0, 0.0, b.x_max), (0.0, 1.0, -b.y_min), (0.0, -1.0, b.y_max)]
    rows = [(ax_ + k * sx, ay_ + k * sy, c + k * sc) for sx, sy, sc in sides]
    return ("and" if k > 0 else "or"), rows


def row_range(row: Sequence[float], lo, hi) -> tuple[float, float]:
    """Min and max of ``a·p + b`` (m) over the box ``lo <= p <= hi``.

    Parameters
    ----------
    row : (a_x, a_y, b)
    lo, hi : array_like, shape (2,)
        Corners of the position box (m).

    Returns
    -------
    (float, float)
    """
    a = np.array(row[:2])
    mn = row[2] + float(np.sum(np.minimum(a * lo, a * hi)))
    mx = row[2] + float(np.sum(np.maximum(a * lo, a * hi)))
    return mn, mx


# ---------------------------------------------------------------------------------------------
# Rows and the encoder
# ---------------------------------------------------------------------------------------------
class RowSet:
    """Sparse rows ``Σ coef · var + const >= 0`` over the column blocks ``x``, ``z``, ``w`` and ``rho``.

    Attributes
    ----------
    const : list of float
        The constant of each row (its length is the number of rows).
    """

    def __init__(self) -> None:
        self._r: dict[str, list[int]] = {b: [] for b in BLOCKS}
        self._c: dict[str, list[int]] = {b: [] for b in BLOCKS}
        self._v: dict[str, list[float]] = {b: [] for b in BLOCKS}
        self.const: list[float] = []

    @property
    def num_rows(self) -> int:
        """The number of rows."""
        return len(self.const)

    def add(self, terms, const: float) -> None:
        """Append the row ``Σ coef · block[idx] + const >= 0``.

        Parameters
        ----------
        terms : iterable of (str, int, float)
            ``(block, column, coefficient)``; zero coefficients are dropped.
        const : float
        """
        i = len(self.const)
        for block, idx, coef in terms:
            if coef != 0.0:
                self._r[block].append(i)
                self._c[block].append(idx)
                self._v[block].append(coef)
        self.const.append(float(const))

    def matrix(self, block: str, ncols: int) -> sp.csr_matrix:
        """The coefficients of one block, shape ``(num_rows, max(ncols, 1))``.

        Parameters
        ----------
        block : str
            Which variables the columns are: a key of the row set's blocks (e.g. ``"x"``, ``"z"``).
        ncols : int
            Number of columns (variables of that block).
        """
        return sp.csr_matrix((self._v[block], (self._r[block], self._c[block])),
                             shape=(len(self.const), max(ncols, 1)))


class StlEncoder:
    """An STL formula at each sample as rows on binaries (see the module docstring).

    Parameters
    ----------
    boxes : mapping of str to Box
        The regions (m).
    lo, hi : ndarray, shape (H+1, 2)
        Bounds on each sample's position (m): they fold predicates and give the big-M constants.
    rho_lo, rho_hi : float
        Bounds on the robustness ρ (m); equal for a fixed robustness.
    rows : RowSet
        Where the rows go (shared with the caller's other rows).
    H : int
        The last sample: windows are clipped to ``0..H``.

    Attributes
    ----------
    nz : int
        Binaries used so far (columns of block ``z``).
    nw : int
        Continuous [0, 1] variables used so far (columns of block ``w``).
    """

    def __init__(self, boxes: Mapping[str, Box], lo, hi, rho_lo: float, rho_hi: float, rows: RowSet, H: int):
        self.boxes, self.lo, self.hi = boxes, lo, hi
        self.rho_lo, self.rho_hi = rho_lo, rho_hi
        self.rows, self.H = rows, H
        self.nz = self.nw = 0
        self._memo: dict = {}

    def _atom_terms(self, row, t):
        return [("x", 4 * t, row[0]), ("x", 4 * t + 1, row[1]), ("rho", 0, -1.0)]

    def atom(self, kind: str, rows: list[Row], t: int, required: bool) -> Literal:
        """A predicate's rows (:func:`predicate_rows`) at sample ``t``: at least ρ (required) or a binary.

        Parameters
        ----------
        kind : {"and", "or"}
            Whether the rows hold together or one of them suffices.
        rows : list of Row
            The predicate's half-plane rows.
        t : int
            Sample index.
        required : bool
            True: the rows must hold (no binary); False: return a literal for them.
        """
        lo, hi = self.lo[t], self.hi[t]
        ranges = [row_range(r, lo, hi) for r in rows]
        if kind == "or":
            return self.junction("or", [partial(self.atom, "and", [r], t) for r in rows], required)
        if any(mx < self.rho_lo for _, mx in ranges):
            return False
        live = [(r, mn) for r, (mn, _) in zip(rows, ranges) if mn < self.rho_hi]
        if not live:
            return True
        if required:
            for r, _ in live:
                self.rows.add(self._atom_terms(r, t), r[2])
            return True
        z = self.nz
        self.nz += 1
        for r, mn in live:
            M = self.rho_hi - mn
            self.rows.add(self._atom_terms(r, t) + [("z", z, -M)], r[2] + M)
        return ("z", z)

    def junction(self, kind: str, makers: Sequence[_Maker], required: bool) -> Literal:
        """A conjunction (``kind="and"``) or disjunction of the literals ``makers`` build.

        Each maker is called with ``required`` (a required conjunction requires its parts) and
        returns a literal; decided parts fold the junction.

        Parameters
        ----------
        kind : {"and", "or"}
            Conjunction or disjunction.
        makers : sequence of callables
            Each builds one part's literal, called with ``required``.
        required : bool
            True: the junction must hold; False: return a literal for it.
        """
        if kind == "and" and required:
            for mk in makers:
                if mk(True) is False:
                    return False
            return True
        lits: list[tuple[str, int]] = []
        for mk in makers:
            lit = mk(False)
            if lit is (kind == "or"):  # True in a disjunction, False in a conjunction decides it
                return lit
            if lit is not (kind == "and"):
                assert not isinstance(lit, bool)
                lits.append(lit)
        if not lits:
            return kind == "and"
        if len(lits) == 1 and not required:
            return lits[0]
        if kind == "or" and required:
            if len(lits) == 1:
                return self._require(lits[0])
            self.rows.add([(b, i, 1.0) for b, i in lits], -1.0)
            return True
        w = self.nw
        self.nw += 1
        if kind == "and":
            for b, i in lits:
                self.rows.add([(b, i, 1.0), ("w", w, -1.0)], 0.0)
        else:
            self.rows.add([(b, i, 1.0) for b, i in lits] + [("w", w, -1.0)], 0.0)
        return ("w", w)

    def _require(self, lit: tuple[str, int]) -> Literal:
        """A required disjunction with one live literal: that literal must be 1."""
        b, i = lit
        self.rows.add([(b, i, 1.0)], -1.0)
        return True

    def window(self, t: int, lo: int, hi: int | None) -> range:
        """Samples ``t + lo .. t + hi`` clipped to ``H`` (``hi=None``: to ``H``).

        Parameters
        ----------
        t : int
            Sample index the window starts from.
        lo, hi : int
            Bounds of the window in samples (``hi=None``: unbounded).
        """
        last = self.H if hi is None else min(t + hi, self.H)
        return range(t + lo, last + 1)

    def encode(self, f, t: int, pos: bool = True, required: bool = False) -> Literal:
        """The literal of ``f`` (``pos=False``: of ``¬f``) at sample ``t``, with robustness >= ρ.

        Parameters
        ----------
        f : Formula
            Bounds in samples.
        t : int
            Sample index.
        pos : bool
            False encodes the negation (pushed down to the predicates).
        required : bool
            True: ``f`` must hold, written as hard rows where possible; the literal is then True
            (or False: the bounds decide that it cannot hold).

        Returns
        -------
        Literal
        """
        key = (id(f), t, pos, required)
        if key in self._memo:
            return self._memo[key]
        out = self._encode(f, t, pos, required)
        self._memo[key] = out
        return out

    def _encode(self, f, t, pos, required) -> Literal:
        E = self.encode
        if isinstance(f, Const):
            return f.value == pos
        if isinstance(f, Predicate):
            kind, rows = predicate_rows(f, pos, self.boxes)
            return self.atom(kind, rows, t, required)
        if isinstance(f, Not):
            return E(f.arg, t, not pos, required)
        if isinstance(f, (And, Or, Implies)):
            left_pos = pos if not isinstance(f, Implies) else not pos  # a -> b is !a | b
            conjunctive = isinstance(f, And) == pos if not isinstance(f, Implies) else not pos
            makers: list[_Maker] = [lambda req: E(f.left, t, left_pos, req), lambda req: E(f.right, t, pos, req)]
            return self.junction("and" if conjunctive else "or", makers, required)
        if isinstance(f, (Always, Eventually)):
            kind = "and" if isinstance(f, Always) == pos else "or"
            makers = [partial(E, f.arg, s, pos) for s in self.window(t, f.lo, f.hi)]
            return self.junction(kind, makers, required)
        if isinstance(f, Until):
            return self._until(f, t, pos, required)
        raise SpecError(f"not an STL formula: {f!r}")

    def _until(self, f: Until, t: int, pos: bool, required: bool) -> Literal:
        """ρ = max_{t'} min(ψ(t'), min_{t <= t'' < t'} φ(t'')) (and its dual for ``pos=False``)."""
        E = self.encode
        outer, inner = ("or", "and") if pos else ("and", "or")

        def branch(s: int) -> _Maker:
            def make(req: bool) -> Literal:
                parts: list[_Maker] = [partial(E, f.right, s, pos)]
                parts += [partial(E, f.left, q, pos) for q in range(t, s)]
                return self.junction(inner, parts, req)
            return make

        return self.junction(outer, [branch(s) for s in self.window(t, f.lo, f.hi)], required)
