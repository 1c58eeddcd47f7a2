"""LTL -> Büchi translation and the checks built on it, against Spot as the oracle."""

from __future__ import annotations

import random
import re

import pytest
import spot

from tlnav_lib.errors import UnknownPropositionError
from tlnav_lib.logic.automata import Automaton, equivalent, is_satisfiable, translate, vacuous_propositions
from tlnav_lib.logic.ltl import FALSE, TRUE, Formula, is_syntactically_cosafe, parse_ltl

UNARY = ["!", "X", "F", "G"]
BINARY = ["&", "|", "->", "<->", "U", "R", "W", "M"]


def random_formula(rng: random.Random, size: int, props: list[str]) -> Formula:
    """A random formula with ``size`` operators over ``props`` (rare constants)."""
    if size <= 0:
        if rng.random() < 0.05:
            return rng.choice([TRUE, FALSE])
        return Formula("ap", (), rng.choice(props))
    if rng.random() < 0.4:
        return Formula(rng.choice(UNARY), (random_formula(rng, size - 1, props),))
    k = rng.randint(0, size - 1)
    return Formula(rng.choice(BINARY), (random_formula(rng, k, props),
                                        random_formula(rng, size - 1 - k, props)))


def random_formulas(seed: int, count: int, max_size: int = 9) -> list[Formula]:
    rng = random.Random(seed)
    return [random_formula(rng, rng.randint(1, max_size), ["a", "b", "c", "d"][:rng.randint(2, 4)])
            for _ in range(count)]


RANDOM = random_formulas(11, 400)
COSAFE = [f for f in random_formulas(12, 500) if is_syntactically_cosafe(f)][:120]
PAPER_SPECS = [
    "F g1 & G !obstacle",
    "F g1 & F g2 & F g3",
    "F(g1 & F(g2 & F g3))",
    "F(g1 U (g2 U g3))",
    "G F a & G F b",
    "F g1 & F g2 & F g3 & F g4 & F g5",
    "G F g1 & G F g2 & G !obstacle",
]


def spot_of(f: Formula | str) -> spot.formula:
    return spot.formula(str(f))


def hoa_with_start(aut: Automaton, q: int) -> str:
    return re.sub(r"^Start: \d+$", f"Start: {q}", aut.to_hoa(), count=1, flags=re.M)


def holds(guard: Formula, true_props: set[str]) -> bool:
    """Evaluate a propositional guard (written independently of the library)."""
    if guard.op in ("true", "false"):
        return guard.op == "true"
    if guard.op == "ap":
        return guard.name in true_props
    if guard.op == "!":
        return not holds(guard.children[0], true_props)
    a, b = (holds(c, true_props) for c in guard.children)
    return a and b if guard.op == "&" else a or b


def check_against_spot(aut: Automaton, f: Formula | str) -> None:
    theirs = spot.automaton(aut.to_hoa())
    # Spot read exactly what we wrote ...
    assert theirs.num_states() == aut.num_states
    assert theirs.num_edges() == aut.num_edges
    assert theirs.num_sets() == aut.num_acceptance_sets
    # ... and it has the language of Spot's own translation.
    assert spot.are_equivalent(theirs, spot.translate(spot_of(f))), str(f)


@pytest.mark.parametrize("f", RANDOM, ids=str)
def test_random_formulas_are_language_equivalent_to_spot(f):
    check_against_spot(translate(f), f)


@pytest.mark.parametrize("spec", PAPER_SPECS)
def test_paper_specs_are_equivalent_to_spot_and_as_small(spec):
    aut = translate(spec)
    check_against_spot(aut, spec)
    assert aut.num_states <= spot.translate(spec).num_states()
    assert aut.cosafe == is_syntactically_cosafe(parse_ltl(spec))


def test_five_goal_spec_has_exactly_32_states():
    aut = translate("F g1 & F g2 & F g3 & F g4 & F g5")
    assert aut.num_states == 2 ** 5
    assert aut.cosafe and aut.deterministic
    assert len(aut.final) == 1
    # The final state is reached once every goal has been seen, in any order.
    letters = [1 << k for k in (3, 0, 4, 1, 2)]
    q = aut.initial
    for letter in letters:
        ((q, _),) = aut.step(q, letter)
    assert q in aut.final


@pytest.mark.parametrize("f", COSAFE, ids=str)
def test_cosafe_final_states_are_exactly_the_universal_ones(f):
    aut = translate(f)
    assert aut.cosafe and aut.deterministic and aut.num_acceptance_sets == 1
    # Minimal: as many states as Spot's minimal weak deterministic automaton.
    assert aut.num_states == spot.minimize_wdba(spot.translate(spot_of(f))).num_states()
    everything = spot.translate("1")
    if aut.is_empty():
        return
    for q in range(aut.num_states):
        universal = spot.are_equivalent(spot.automaton(hoa_with_start(aut, q)), everything)
        assert universal == (q in aut.final), (str(f), q)


def test_cosafe_samples_cover_both_outcomes():
    # Guard against a vacuous sample above: some have final states, some are empty.
    auts = [translate(f) for f in COSAFE]
    assert len(COSAFE) >= 60
    assert sum(bool(a.final) for a in auts) >= 30
    assert any(a.is_empty() for a in auts)
    assert max(a.num_states for a in auts) >= 4


def _with_invariant(f: Formula, rng: random.Random) -> Formula:
    """f & G psi with psi a small random propositional formula (like 'G !obstacle')."""
    psi = Formula("ap", (), rng.choice(["a", "b", "c"]))
    for _ in range(rng.randint(0, 2)):
        other = Formula("ap", (), rng.choice(["a", "b", "c"]))
        psi = Formula(rng.choice(["&", "|"]), (psi, Formula("!", (other,)) if rng.random() < .5 else other))
    return Formula("&", (f, Formula("G", (Formula("!", (psi,)) if rng.random() < .5 else psi,))))


_rng = random.Random(13)
# (Formulas whose co-safe part folds to false are themselves co-safe: left out.)
INVARIANT = [g for g in (_with_invariant(f, _rng) for f in COSAFE[:90])
             if not is_syntactically_cosafe(g)]


@pytest.mark.parametrize("f", INVARIANT, ids=str)
def test_cosafe_with_invariant_gives_minimal_deterministic_buchi(f):
    aut = translate(f)
    check_against_spot(aut, f)
    assert aut.deterministic and not aut.cosafe and aut.final == frozenset()
    assert aut.num_states == spot.minimize_wdba(spot.translate(spot_of(f))).num_states()


def test_invariant_sample_is_large_enough():
    assert len(INVARIANT) >= 60
    assert sum(not translate(f).is_empty() for f in INVARIANT) >= 20


@pytest.mark.parametrize("f", RANDOM[:60], ids=str)
def test_final_states_of_full_ltl_automata_are_universal(f):
    aut = translate(f)
    everything = spot.translate("1")
    for q in aut.final:
        assert spot.are_equivalent(spot.automaton(hoa_with_start(aut, q)), everything)


@pytest.mark.parametrize("f", RANDOM[:80], ids=str)
def test_step_tables_match_edges_over_a_larger_alphabet(f):
    # Extra propositions interleaved with the formula's own: letters must be projected.
    props = ("z", "a", "obstacle", "b", "c", "d")
    aut = translate(f, propositions=props)
    assert aut.propositions == props
    for q in range(aut.num_states):
        for letter in range(1 << len(props)):
            true_props = {p for k, p in enumerate(props) if letter >> k & 1}
            expected = {(e.dst, sum(1 << i for i in e.acc))
                        for e in aut.edges if e.src == q and holds(e.guard, true_props)}
            got = aut.step(q, letter)
            assert set(got) == expected and len(got) == len(expected)
            if aut.deterministic:
                assert len(got) <= 1
    check_against_spot(aut, f)


def test_hoa_header_for_generalized_buchi():
    aut = translate("G F a & G F b")
    hoa = aut.to_hoa()
    assert hoa.startswith("HOA: v1\n")
    for line in ("States: 1", "Start: 0", 'AP: 2 "a" "b"', "acc-name: generalized-Buchi 2",
                 "Acceptance: 2 Inf(0)&Inf(1)", "--BODY--"):
        assert line in hoa.splitlines()
    assert "{0 1}" in hoa and hoa.rstrip().endswith("--END--")
    theirs = spot.automaton(hoa)
    assert theirs.acc().is_generalized_buchi() and theirs.num_sets() == 2


def test_hoa_for_all_accepting_and_empty_automata():
    safe = translate("G(a | X b)")
    assert safe.num_acceptance_sets == 0 and "Acceptance: 0 t" in safe.to_hoa()
    check_against_spot(safe, "G(a | X b)")
    empty = translate("F g1 & G !g1")
    assert empty.is_empty() and empty.num_states == 1
    assert spot.automaton(empty.to_hoa()).is_empty()


def test_propositions_fix_the_letter_order_and_reject_unknown_names():
    aut = translate("F g1", propositions=["obstacle", "g1"])
    assert aut.propositions == ("obstacle", "g1")
    ((q, acc),) = aut.step(aut.initial, 0b10)
    assert q in aut.final
    assert aut.step(aut.initial, 0b01) == ((aut.initial, 0),)
    with pytest.raises(UnknownPropositionError, match="unknown proposition 'g4'"):
        translate("F g4", propositions=["g1", "obstacle"])
    assert translate(parse_ltl("F g1")).formula == parse_ltl("F g1")
    assert translate("F g1").translate_s > 0


def _mostly_unsatisfiable(f: Formula, k: int) -> Formula:
    neg = Formula("!", (f,))
    return [Formula("&", (f, neg)),                                   # f & !f
            Formula("&", (Formula("G", (f,)), Formula("F", (neg,)))),  # G f & F !f
            Formula("&", (Formula("G", (Formula("F", (f,)),)), Formula("F", (Formula("G", (neg,)),)))),
            Formula("&", (f, Formula("X", (f,))))][k % 4]


SAT_CASES = RANDOM[:150] + [_mostly_unsatisfiable(f, k) for k, f in enumerate(RANDOM[150:230])]


@pytest.mark.parametrize("f", SAT_CASES, ids=str)
def test_satisfiability_agrees_with_spot(f):
    assert is_satisfiable(f) == (not spot.translate(spot_of(f)).is_empty())


def test_satisfiability_sample_has_both_answers():
    answers = [not spot.translate(spot_of(f)).is_empty() for f in SAT_CASES]
    assert 50 <= sum(answers) <= len(SAT_CASES) - 50


def test_equivalence_agrees_with_spot(from_spot):
    rng = random.Random(3)
    same = different = 0
    for f in RANDOM[:120]:
        simplified = from_spot(spot.simplify(spot_of(f)))  # equivalent, usually different text
        g = rng.choice(RANDOM)
        for h in (simplified, g):
            expected = spot.are_equivalent(spot_of(f), spot_of(h))
            assert equivalent(f, h) == expected, (str(f), str(h))
            same += expected
            different += not expected
    assert same >= 100 and different >= 50


@pytest.mark.parametrize("f", random_formulas(21, 60, max_size=6), ids=str)
def test_vacuity_agrees_with_spot(f):
    expected = tuple(
        (p, "true" if v else "false")
        for p in sorted(f.atoms()) for v in (False, True)
        if spot.are_equivalent(spot_of(f), spot_of(f.substitute({p: v})))
    )
    assert vacuous_propositions(f) == expected


def test_paper_until_spec_is_just_reach_g3():
    # F(g1 U (g2 U g3)) == F g3: the order the paper meant is lost, g1 and g2 are vacuous.
    spec = "F(g1 U (g2 U g3))"
    assert equivalent(spec, "F g3")
    assert spot.are_equivalent(spot.formula(spec), spot.formula("F g3"))
    assert vacuous_propositions(spec) == (("g1", "false"), ("g1", "true"),
                                          ("g2", "false"), ("g2", "true"))
    assert vacuous_propositions("F(g1 & F(g2 & F g3))") == ()
    assert vacuous_propositions("F g1 & G !obstacle") == ()
    assert not equivalent("F(g1 & F(g2 & F g3))", "F g1 & F g2 & F g3")


def test_ltl_is_pure_syntax_and_imports_no_automaton():
    # ltl.py <-> automata.py was an import cycle. ltl.py imports nothing of tlnav_lib but its errors
    # and the naming rule (world.names), not even inside a function; the names that moved to
    # automata are read from there only (ltl's lazy re-export of them, an import inside a function,
    # is gone).
    import ast
    import inspect

    import tlnav_lib.logic.automata as A
    import tlnav_lib.logic.ltl as L

    tree = ast.parse(inspect.getsource(L))
    ours = {node.module or alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            and node.level for alias in node.names}
    assert ours == {"errors", "world.names"}
    for name in ("translate", "is_satisfiable", "equivalent", "vacuous_propositions"):
        assert not hasattr(L, name)
        assert name not in L.__all__ and name in A.__all__
    with pytest.raises(AttributeError):
        L.no_such_name  # noqa: B018


_HOA_SCRIPT = (
    "from tlnav_lib.logic.automata import translate\n"
    "for spec in ('G F g1 & G F g2', 'F g1 & F g2 & F g3 & G !obstacle', 'F(g1 & F(g2 & F g3)) & G !obstacle',\n"
    "             'G(a -> F b) & G F c & !d U e'):\n"
    "    print(translate(spec).to_hoa())\n"
)


def test_the_automaton_is_the_same_in_every_process():
    # Formulas hash the same in every process: before, hash(None) (by address) and the salted str
    # hashes made the walk over sets of formulas, and so the states' and edges' order, change from
    # one run of `tlnav hoa` to the next.
    import os
    import subprocess
    import sys

    outs = set()
    for seed in ("0", "1", "12345", "random"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        run = subprocess.run([sys.executable, "-c", _HOA_SCRIPT], capture_output=True, text=True, env=env, timeout=120)
        assert run.returncode == 0, run.stderr
        outs.add(run.stdout)
    assert len(outs) == 1
