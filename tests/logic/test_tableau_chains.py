"""The tableau of long R / M / G chains stays small (issue: 12 nested R terms took 7.5 s).

Expanding ``a0 R (a1 R (… R a11))`` gave one raw tableau state per subset of the chain (2^11) and
one expansion per choice of each R (2^12); an obligation that another one of the same set always
expands (the right side of R and M, the body of G) is now dropped, and the expansions are built
bottom up with the weaker options kept. Checked against Spot: the same language, and the raw
tableau (before the bisimulation quotient) linear in the chain's length.
"""

from __future__ import annotations

import random

import pytest
import spot

from tlnav_lib.logic.automata import translate
from tlnav_lib.logic.ltl import is_syntactically_cosafe, parse_ltl, to_nnf
from tlnav_lib.logic.tableau import _tableau


def chain(op: str, n: int, atoms=None) -> str:
    atoms = atoms or [f"a{i}" for i in range(n)]
    return f" {op} (".join(atoms[:n]) + ")" * (n - 1)


def raw_states(spec: str) -> int:
    f = to_nnf(parse_ltl(spec))
    return len(_tableau(f, tuple(sorted(f.atoms()))).groups)


def same_language_as_spot(spec: str) -> bool:
    return spot.are_equivalent(spot.automaton(translate(spec).to_hoa()), spot.translate(spot.formula(spec)))


@pytest.mark.parametrize("n", [6, 12])
def test_r_chain_is_linear_and_equivalent_to_spot(n):
    spec = chain("R", n)
    assert not is_syntactically_cosafe(parse_ltl(spec))  # the tableau builds it
    assert raw_states(spec) <= n + 1  # was 2^(n-1) raw states
    assert translate(spec).num_states == spot.translate(spot.formula(spec)).num_states()
    assert same_language_as_spot(spec)


def test_w_chain_is_equivalent_to_spot():
    spec = chain("W", 8)
    assert same_language_as_spot(spec)
    assert raw_states(spec) <= 2 * 8 + 1


@pytest.mark.parametrize("seed", range(4))
def test_random_release_chains_are_equivalent_to_spot(seed):
    """Chains mixing R, M, W, U with G / F wrappers over three atoms (repeats share subformulas)."""
    rng = random.Random(seed)
    for _ in range(8):
        n = rng.randint(4, 9)
        f = rng.choice("abc")
        for _ in range(n):
            f = f"({rng.choice('abc')} {rng.choice(['R', 'R', 'M', 'W', 'U'])} {f})"
            if rng.random() < 0.2:
                f = f"{rng.choice(['G', 'F', 'X'])} {f}"
        assert same_language_as_spot(f), f
