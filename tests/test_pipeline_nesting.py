"""Deep timed and STL specs: refused at the nesting limit with the place, planned end to end at it.

The STL/timed parser used to recurse six Python frames per parenthesis and the later stages (the
robustness, the MILP encoder, the timed pipeline's walks over the tree) a few frames per level:
``F[0,60] ((((…(a)…))))`` 200 deep and 300 conjuncts ended in a RecursionError traceback. Now
redundant parentheses cost nothing, anything deeper than ``MAX_NESTING`` is a SpecSyntaxError at
its line and column, and a formula at the limit goes through every stage. Oracle for the plans: the
box margin of the tracked samples, written out here (``F[0,T] a`` holds with the largest margin of
``a`` over the samples ``0..T``; a chain of copies has the same robustness).
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.errors import SpecSyntaxError
from tlnav_lib.logic.stl import MAX_NESTING, formula_depth, parse_stl, robustness
from tlnav_lib.logic.timed import parse_timed_spec
from tlnav_lib.pipeline import run

from oracles import make_scenario

A = (6.0, 9.0, 6.0, 9.0)


def open_room(spec):
    occ = np.zeros((12, 12), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return make_scenario(occ, (2.5, 2.5), {"a": A}, spec, rho_min=0.3, inflate=0.5, dt=1.0, u_max=1.0, v_max=2.0)


def margin_a(xy):
    x0, x1, y0, y1 = A
    return np.minimum.reduce([xy[:, 0] - x0, x1 - xy[:, 0], xy[:, 1] - y0, y1 - xy[:, 1]])


def test_deep_specs_are_refused_past_the_nesting_limit_with_the_place():
    # over the limit: a SpecSyntaxError naming the limit and pointing into the text, never RecursionError
    over = {
        "parentheses": "F[0,40] " + "(a & " * MAX_NESTING + "a" + ")" * MAX_NESTING,
        "conjuncts": " & ".join(["F[0,40] a"] * (MAX_NESTING + 1)),
        "negations": "F[0,40] " + "!" * (MAX_NESTING + 2) + "a",
        "until": " U ".join(["a"] * (MAX_NESTING + 2)) + " & F[0,40] a",
    }
    for what, text in over.items():
        with pytest.raises(SpecSyntaxError, match=f"nested deeper than {MAX_NESTING} levels") as e:
            parse_timed_spec(text, ("a",), 1.0)
        assert 1 <= e.value.column <= len(text) and e.value.line == 1, what
        with pytest.raises(SpecSyntaxError, match=f"deeper than {MAX_NESTING}"):
            parse_stl(text.replace("[0,40]", "[0,4]"), {"a"})
    # redundant parentheses cost no level: the 200-deep reproducer parses, as 2000 deep
    for n in (200, 2000):
        f = parse_stl("F[0,4] " + "(" * n + "a" + ")" * n, {"a"})
        assert f == parse_stl("F[0,4] a", {"a"}) and formula_depth(f) == 2


@pytest.mark.slow
def test_a_timed_spec_at_the_nesting_limit_goes_through_every_stage():
    # parser, untimed LTL, schedule, MILP encoder, robustness, witnesses
    chain = " & ".join(["F[0,40] a"] * (MAX_NESTING - 1))  # 98 '&' + F + the predicate = 100 levels
    nots = "F[0,40] " + "!" * (MAX_NESTING - 2) + "a"  # an even number of '!': F[0,40] a
    for text in (chain, nots):
        assert formula_depth(parse_timed_spec(text, ("a",), 1.0).formula) == MAX_NESTING
        s = open_room(text)
        r = run(s, spec=text)
        assert r.spec_satisfied
        xy = np.stack([r.tracking.x, r.tracking.y], axis=1)
        expected = float(margin_a(xy)[:41].max())
        assert r.timed["robustness"] == pytest.approx(expected, abs=1e-9)
        assert expected >= r.timed["min_robustness"] - 1e-6
        sig = {"a": margin_a(xy)}
        assert robustness(parse_stl(text, {"a"}), sig) == pytest.approx(expected, abs=1e-9)
