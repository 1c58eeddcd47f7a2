"""The LTL spec language: printing, parsing, precedence (checked against Spot), errors, rewrites."""

from __future__ import annotations

import random
import re

import pytest
import spot
from hypothesis import given, settings
from hypothesis import strategies as st

from tlnav_lib.errors import SpecSyntaxError, UnknownPropositionError
from tlnav_lib.logic.ltl import (
    FALSE,
    TRUE,
    Formula,
    atom,
    is_syntactically_cosafe,
    parse_ltl,
    to_nnf,
)

UNARY = ["!", "X", "F", "G"]
BINARY = ["&", "|", "->", "<->", "U", "R", "W", "M"]

leaves = st.one_of(st.sampled_from(["a", "b", "c", "g_1"]).map(atom), st.sampled_from([TRUE, FALSE]))
formulas = st.recursive(
    leaves,
    lambda sub: st.one_of(
        st.tuples(st.sampled_from(UNARY), sub).map(lambda t: Formula(t[0], (t[1],))),
        st.tuples(st.sampled_from(BINARY), sub, sub).map(lambda t: Formula(t[0], (t[1], t[2]))),
    ),
    max_leaves=10,
)
constant_free = st.recursive(
    st.sampled_from(["a", "b", "c"]).map(atom),
    lambda sub: st.one_of(
        st.tuples(st.sampled_from(UNARY), sub).map(lambda t: Formula(t[0], (t[1],))),
        st.tuples(st.sampled_from(BINARY), sub, sub).map(lambda t: Formula(t[0], (t[1], t[2]))),
    ),
    max_leaves=10,
)


@settings(max_examples=300, deadline=None)
@given(formulas)
def test_round_trip_minimal_and_full_parentheses(f):
    assert parse_ltl(str(f)) == f
    assert parse_ltl(f.to_str(full_parens=True)) == f
    assert hash(parse_ltl(str(f))) == hash(f)


@settings(max_examples=200, deadline=None)
@given(formulas)
def test_minimal_parentheses_mean_the_same_to_spot(f):
    # Spot parses our minimal text into the same formula as the fully parenthesised one.
    assert spot.formula(str(f)) == spot.formula(f.to_str(full_parens=True))


def _random_flat_text(rng: random.Random) -> str:
    """Operator soup with few parentheses, exercising precedence and associativity."""
    ops = ["&", "|", "U", "R", "W", "M", rng.choice(["->", "<->"])]  # never both: rejected

    def operand(depth: int) -> str:
        pre = "".join(rng.choice(["!", "X ", "F ", "G "]) for _ in range(rng.choice([0, 0, 1, 2])))
        if depth < 2 and rng.random() < 0.2:
            return pre + "(" + expr(depth + 1) + ")"
        return pre + rng.choice(["a", "b", "c", "d", "true", "false"])

    def expr(depth: int) -> str:
        parts = [operand(depth)]
        for _ in range(rng.randint(0, 4)):
            parts += [rng.choice(ops), operand(depth)]
        return " ".join(parts)

    return expr(0)


def test_precedence_agrees_with_spot_on_unparenthesised_text():
    rng = random.Random(7)
    for _ in range(400):
        text = _random_flat_text(rng)
        ours = parse_ltl(text)
        assert spot.formula(ours.to_str(full_parens=True)) == spot.formula(text), text


@pytest.mark.parametrize(
    "text, expected",
    [
        ("a U b U c", "a U (b U c)"),
        ("a & b U c", "a & (b U c)"),
        ("F a U b", "(F a) U b"),
        ("!a U b", "(!a) U b"),
        ("a | b & c", "a | (b & c)"),
        ("a -> b -> c", "a -> (b -> c)"),
        ("a <-> b <-> c", "a <-> (b <-> c)"),
        ("a & b -> c | d", "(a & b) -> (c | d)"),
        ("a U b R c", "a U (b R c)"),
        ("X a & b", "(X a) & b"),
    ],
)
def test_precedence_examples(text, expected):
    assert parse_ltl(text) == parse_ltl(expected)
    assert spot.formula(text) == spot.formula(expected)  # the same reading as Spot


@pytest.mark.parametrize(
    "pasted, ascii_text",
    [
        ("◇ g1 ∧ □ ¬obstacle", "F g1 & G !obstacle"),
        ("◇(g1 ∧ ◇(g2 ∧ ◇ g3))", "F(g1 & F(g2 & F g3))"),
        ("◇(g1 𝒰 (g2 𝒰 g3))", "F(g1 U (g2 U g3))"),
        ("◯ a → (b ↔ ¬c) ∨ d", "X a -> ((b <-> !c) | d)"),
        ("□◇ a ∧ □◇ b", "G F a & G F b"),
        ("a && b || ~c", "a & b | !c"),
        ("a => b", "a -> b"),
        ("(a <=> b) /\\ (c \\/ d)", "(a <-> b) & (c | d)"),
        ("a V b", "a R b"),
        ("TRUE & FALSE | 1 & 0", "true & false | true & false"),
        ("F g1  # reach the first goal\n& G !obstacle  # and stay safe", "F g1 & G !obstacle"),
    ],
)
def test_paper_symbols_and_alternative_spellings(pasted, ascii_text):
    assert parse_ltl(pasted) == parse_ltl(ascii_text)


def test_printing_is_ascii_and_minimal():
    assert str(parse_ltl("◇ g1 ∧ □ ¬obstacle")) == "F g1 & G !obstacle"
    assert str(parse_ltl("((F (g1)) & ((g2)))")) == "F g1 & g2"
    assert str(parse_ltl("(a U b) U c")) == "(a U b) U c"
    assert str(parse_ltl("a U b U c")) == "a U (b U c)"  # nested U always bracketed, as the paper writes it
    assert str(parse_ltl("(a -> b) <-> c")) == "(a -> b) <-> c"
    assert str(parse_ltl("!(a & b)")) == "!(a & b)"
    assert str(parse_ltl("X !a")) == "X !a"


def _syntax_error(text: str) -> SpecSyntaxError:
    with pytest.raises(SpecSyntaxError) as info:
        parse_ltl(text)
    return info.value


@pytest.mark.parametrize(
    "text, reason, line, column",
    [
        ("a &", "expected a formula after '&'", 1, 4),
        ("a & )", "expected a formula after '&'", 1, 5),
        ("F & a", "expected a formula after 'F'", 1, 3),
        ("(a & b", "unbalanced '('", 1, 1),
        ("a)", "unexpected token ')'", 1, 2),
        ("a b", "unexpected token 'b'", 1, 3),
        ("(a b)", "expected ')'", 1, 4),
        ("()", "expected a formula inside '()'", 1, 2),
        ("a $ b", "unexpected character '$'", 1, 3),
        ("a -> b <-> c", "ambiguous mix of '->' and '<->'", 1, 8),
        ("F g1 &\n  (g2 |\n   )", "expected a formula after '|'", 3, 4),
        ("F g1\n& (g2\n& g3", "unbalanced '('", 2, 3),
        ("G !obstacle\n  & F g1)", "unexpected token ')'", 2, 9),
    ],
)
def test_syntax_errors_name_what_and_where(text, reason, line, column):
    err = _syntax_error(text)
    assert err.reason.startswith(reason)
    assert (err.line, err.column) == (line, column)
    message_lines = str(err).split("\n")
    assert message_lines[0] == f"{err.reason} (line {line}, column {column})"
    assert message_lines[1] == "  " + text.splitlines()[line - 1]
    assert message_lines[2] == "  " + " " * (column - 1) + "^"


def test_empty_spec_is_an_error():
    assert "empty specification" in str(_syntax_error("  # only a comment\n"))


def test_unknown_proposition_lists_the_defined_names():
    with pytest.raises(UnknownPropositionError) as info:
        parse_ltl("F g4 & F g1", propositions=["obstacle", "g3", "g1", "g2"])
    first = str(info.value).split("\n")[0]
    assert first == ("unknown proposition 'g4' (line 1, column 3); "
                     "the scenario defines: g1, g2, g3, obstacle")
    with pytest.raises(UnknownPropositionError, match=r"'goal' \(line 2, column 5\)"):
        parse_ltl("F g1 &\n  F goal", propositions=["g1"])
    with pytest.raises(UnknownPropositionError, match="write 'G F g1' with spaces"):
        parse_ltl("GFg1", propositions=["g1"])
    assert parse_ltl("F g1", propositions=["g1", "g2"]) == parse_ltl("F g1")


def test_atoms_and_invalid_names():
    assert parse_ltl("F g1 & G !obstacle | (g1 U true)").atoms() == {"g1", "obstacle"}
    assert TRUE.atoms() == frozenset()
    with pytest.raises(ValueError):
        atom("U")
    with pytest.raises(AttributeError):
        atom("a").name = "b"


def _spot_substitute(text: str, name: str, value: bool) -> spot.formula:
    return spot.formula(re.sub(rf"\b{name}\b", "true" if value else "false", text))


@settings(max_examples=150, deadline=None)
@given(formulas, st.sampled_from(["a", "b"]), st.booleans())
def test_substitute_folds_constants_and_keeps_meaning(f, name, value):
    g = f.substitute({name: value})
    assert name not in g.atoms()
    # No constant survives inside a larger formula.
    stack = [g]
    while stack:
        h = stack.pop()
        assert all(c.op not in ("true", "false") for c in h.children), str(g)
        stack.extend(h.children)
    assert spot.are_equivalent(spot.formula(str(g)), _spot_substitute(str(f), name, value))


def test_substitute_paper_example():
    f = parse_ltl("F(g1 U (g2 U g3))")
    assert f.substitute({"g1": False}) == parse_ltl("F(g2 U g3)")
    assert f.substitute({"g1": parse_ltl("g2 & g3")}) == parse_ltl("F((g2 & g3) U (g2 U g3))")


@settings(max_examples=200, deadline=None)
@given(formulas)
def test_nnf_is_equivalent_and_negation_free(f):
    g = to_nnf(f)
    stack = [g]
    while stack:
        h = stack.pop()
        assert h.op not in ("->", "<->")
        if h.op == "!":
            assert h.children[0].op == "ap"
        stack.extend(h.children)
    assert spot.are_equivalent(spot.formula(str(f)), spot.formula(str(g)))


@settings(max_examples=200, deadline=None)
@given(f=constant_free)
def test_cosafety_matches_spots_syntactic_guarantee_class(from_spot, f):
    # Classify the very formula Spot built (its parser folds e.g. 'a R a' into 'a'). With
    # constants the classes differ on purpose: we fold 'G X false' to 'false' (co-safe).
    sf = spot.formula(str(f))
    assert is_syntactically_cosafe(from_spot(sf)) == sf.is_syntactic_guarantee()


@settings(max_examples=200, deadline=None)
@given(formulas)
def test_cosafe_formulas_are_guarantee_properties(f):
    # Soundness against Spot's semantic classification (B: safety and guarantee).
    if is_syntactically_cosafe(f):
        assert spot.mp_class(spot.formula(str(f))) in ("B", "G")


@pytest.mark.parametrize(
    "text, cosafe",
    [
        ("F g1 & F g2 & F g3", True),
        ("F(g1 & F(g2 & F g3))", True),
        ("F(g1 U (g2 U g3))", True),
        ("F g1 & G !obstacle", False),
        ("G F a & G F b", False),
        ("!G a", True),
        ("!(a R b) & X c", True),
        ("a W b", False),
    ],
)
def test_cosafety_of_paper_specs(text, cosafe):
    assert is_syntactically_cosafe(parse_ltl(text)) is cosafe
