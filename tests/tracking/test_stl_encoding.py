"""The shared big-M STL encoder (tlnav_lib.tracking.stl_encoding) against an independent oracle.

For random small formulas over box and half-plane predicates and a fixed random signal, the rows
the encoder builds are solved with the positions fixed to the signal (a small MILP over the
encoder's binaries, HiGHS through cvxpy):

* the largest ρ the rows allow is the signal's robustness by :func:`tlnav_lib.logic.stl.robustness`
  (its own recursive min/max semantics, no code shared with the encoder), clipped to ρ's bounds;
* with ρ fixed and position bounds tight around the signal (so that most predicates are folded
  before any row is written), the rows are feasible exactly when the robustness reaches ρ.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tlnav_lib.errors import SpecError
from tlnav_lib.logic.stl import (
    Always,
    And,
    Arith,
    Const,
    Eventually,
    Implies,
    Not,
    Num,
    Or,
    Predicate,
    Until,
    Var,
    robustness,
)
from tlnav_lib.tracking.highs import highs_session
from tlnav_lib.tracking.stl_encoding import RowSet, StlEncoder, linear_form, predicate_rows, row_range
from tlnav_lib.tracking.stl_milp import stl_horizon, stl_signals
from tlnav_lib.world.maps import Box

BOXES = {"g1": Box(2.0, 5.0, 2.0, 5.0), "g2": Box(4.0, 8.0, 1.0, 4.0)}
WORLD = 10.0  # positions in [0, WORLD]^2 (m)
R = 25.0  # |any predicate's value| < R over the world: ρ in [-R, R] folds nothing

_region = st.sampled_from(sorted(BOXES)).map(lambda g: Predicate(Var(g), ">", Num(0.0)))
_halfplane = st.builds(
    lambda sig, op, c: Predicate(Var(sig), op, Num(c)),
    st.sampled_from(["x", "y"]), st.sampled_from([">", "<"]), st.floats(1.0, 9.0).map(lambda v: round(v, 2)))
_diagonal = st.floats(2.0, 18.0).map(lambda c: Predicate(Arith("+", Var("x"), Var("y")), "<", Num(round(c, 2))))
_atoms = st.one_of(_region, _region, _halfplane, _diagonal, st.sampled_from([Const(True), Const(False)]))
_bounds = st.tuples(st.integers(0, 2), st.integers(0, 2)).map(lambda ab: (min(ab), max(ab)))


def _extend(children):
    return st.one_of(
        children.map(Not),
        st.builds(And, children, children),
        st.builds(Or, children, children),
        st.builds(Implies, children, children),
        st.builds(lambda f, b: Always(f, *b), children, _bounds),
        st.builds(lambda f, b: Eventually(f, *b), children, _bounds),
        st.builds(lambda f, g, b: Until(f, g, *b), children, children, _bounds),
    )


formulas = st.recursive(_atoms, _extend, max_leaves=5)


def _signal(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, WORLD, size=(n, 2))


def _solve(rows: RowSet, enc: StlEncoder, p: np.ndarray, rho_fixed: float | None) -> tuple[str, float | None]:
    """Solve the encoder's rows with the positions fixed to ``p``: (status, largest ρ or None)."""
    xflat = np.zeros(4 * len(p))
    xflat[0::4], xflat[1::4] = p[:, 0], p[:, 1]
    expr = rows.matrix("x", xflat.size) @ xflat + np.array(rows.const)
    if enc.nz:
        z = cp.Variable(enc.nz, boolean=True)
        expr = expr + rows.matrix("z", enc.nz) @ z
    if enc.nw:
        w = cp.Variable(enc.nw, bounds=[np.zeros(enc.nw), np.ones(enc.nw)])
        expr = expr + rows.matrix("w", enc.nw) @ w
    rc = np.asarray(rows.matrix("rho", 1).todense()).ravel()
    if rho_fixed is None:
        rho = cp.Variable(bounds=[enc.rho_lo, enc.rho_hi])
        problem = cp.Problem(cp.Maximize(rho), [expr + rc * rho >= 0])
    elif not (enc.nz or enc.nw):  # no variable left: the rows are numbers
        return (cp.OPTIMAL if (expr + rc * rho_fixed >= -1e-9).all() else cp.INFEASIBLE), None
    else:
        problem = cp.Problem(cp.Minimize(0), [expr + rc * rho_fixed >= 0])
    with highs_session():
        problem.solve(solver=cp.HIGHS)
    value = float(problem.value) if problem.status == cp.OPTIMAL and rho_fixed is None else None
    return problem.status, value


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas, st.integers(0, 2**31 - 1))
def test_largest_encoded_robustness_is_the_robustness(f, seed):
    H = max(1, stl_horizon(f))
    p = _signal(seed, H + 1)
    expected = robustness(f, stl_signals(p, BOXES))
    rows = RowSet()
    enc = StlEncoder(BOXES, np.zeros((H + 1, 2)), np.full((H + 1, 2), WORLD), -R, R, rows, H)
    top = enc.encode(f, 0, True, True)
    if top is False:
        assert expected < -R
        return
    status, rho = _solve(rows, enc, p, None)
    assert status == cp.OPTIMAL, (str(f), status)
    assert rho == pytest.approx(min(max(expected, -R), R), abs=1e-5), str(f)  # HiGHS: 1e-6 MIP feasibility


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas, st.integers(0, 2**31 - 1), st.floats(-2.0, 2.0), st.floats(0.0, 1.5))
def test_fixed_robustness_with_tight_bounds_is_feasible_iff_reached(f, seed, m, delta):
    H = max(1, stl_horizon(f))
    p = _signal(seed, H + 1)
    expected = robustness(f, stl_signals(p, BOXES))
    if math.isfinite(expected) and abs(expected - m) < 1e-4:
        return  # a tie: the solver's tolerance decides
    rows = RowSet()
    enc = StlEncoder(BOXES, np.clip(p - delta, 0, WORLD), np.clip(p + delta, 0, WORLD), m, m, rows, H)
    top = enc.encode(f, 0, True, True)
    if top is False:
        assert expected < m, str(f)
        return
    if not rows.const:
        assert expected >= m, str(f)
        return
    status, _ = _solve(rows, enc, p, m)
    assert (status == cp.OPTIMAL) == (expected >= m), (str(f), status, expected, m)


def test_a_required_conjunction_is_hard_rows_without_binaries():
    f = Always(Predicate(Var("g1"), ">", Num(0.0)), 0, 2)
    rows = RowSet()
    enc = StlEncoder(BOXES, np.zeros((3, 2)), np.full((3, 2), WORLD), 0.5, 0.5, rows, 2)
    assert enc.encode(f, 0, True, True) is True
    assert (enc.nz, enc.nw, rows.num_rows) == (0, 0, 12)  # 3 samples x 4 sides of g1


def test_predicates_decided_by_the_bounds_are_folded():
    inside = Predicate(Var("g1"), ">", Num(0.0))
    rows = RowSet()
    lo, hi = np.array([[3.0, 3.0]]), np.array([[4.0, 4.0]])  # deep inside g1 (margin >= 1 m)
    enc = StlEncoder(BOXES, lo, hi, 0.5, 0.5, rows, 0)
    assert enc.encode(inside, 0, True, False) is True
    assert enc.encode(inside, 0, False, False) is False
    assert (enc.nz, rows.num_rows) == (0, 0)


def test_linear_forms_and_predicate_rows():
    e = Arith("-", Arith("*", Num(2.0), Var("x")), Arith("/", Var("y"), Num(4.0)))
    assert linear_form(e, BOXES) == {"x": 2.0, "y": -0.25}
    kind, rows = predicate_rows(Predicate(Var("g1"), ">", Num(0.0)), False, BOXES)
    assert kind == "or" and len(rows) == 4  # outside g1: beyond one of its sides
    assert row_range((1.0, -1.0, 0.5), np.array([0.0, 0.0]), np.array([2.0, 3.0])) == (-2.5, 2.5)
    with pytest.raises(SpecError, match="not affine"):
        linear_form(Arith("*", Var("x"), Var("y")), BOXES)
    with pytest.raises(SpecError, match="one region per predicate"):
        predicate_rows(Predicate(Var("g1"), ">", Var("g2")), True, BOXES)
