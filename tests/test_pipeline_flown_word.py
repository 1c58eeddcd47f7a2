"""The whole chain on the word the motion flies: the planner and the check agree, so never exit 3.

* the reproducers of X read two ways (R4, R5), of a move that changes two labels whose edges do
  not coincide (R9) and of ``F G a`` on one cell (R3): the answer each should give;
* random small tasks with X specs and off-grid, nested, overlapping regions: every result that
  returns passes its own check, and Spot agrees with the check on the flown word.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tlnav_lib.errors import NoSolutionError
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.pipeline import run

from oracles import make_scenario

spot = pytest.importorskip("spot")

DATA = Path(__file__).resolve().parent / "data" / "defects"


def spot_holds(spec: str, word, regions) -> bool:
    """Spot's verdict on the lasso word (names quoted: Spot would read ``Goal`` as ``G oal``)."""
    names = sorted(set(regions) | {n for a in word.letters for n in a}, key=len, reverse=True)
    quoted = re.sub(r"[A-Za-z_][A-Za-z_0-9]*", lambda m: f'"{m[0]}"' if m[0] in names else m[0], spec)

    def letter(a):
        return " & ".join(f'"{p}"' if p in a else f'!"{p}"' for p in names) or "1"

    cycle = "cycle{" + "; ".join(letter(a) for a in word.loop) + "}"
    text = "; ".join([letter(a) for a in word.prefix] + [cycle])
    return spot.translate(spot.formula(quoted)).intersects(spot.parse_word(text).as_automaton())


@pytest.mark.slow
@pytest.mark.parametrize("case, satisfiable", [
    ("R3_FG_one_cell/scen.toml", True),
    ("R4_X_exit3/scen_next_gap.toml", False),
    ("R4_X_exit3/scen_X_not_first.toml", True),
    ("R5_X_false_refusal/scen.toml", True),
    ("R9_nested_regions_exit3/scen.toml", False),
    ("R9_nested_regions_exit3/scen_conditional_avoid.toml", True),
])
def test_reproducers_answer(case, satisfiable):
    sc = load_scenario(DATA / case)
    if not satisfiable:
        with pytest.raises(NoSolutionError, match="passes"):
            run(sc)
        return
    res = run(sc)  # a violation would raise SpecViolationError
    assert res.spec_satisfied is True
    assert spot_holds(sc.spec, res.verdict.word, sc.regions)


SPECS = ["F(a & X b)", "X !a & F b & F a", "X a & F b", "!a U (b & X !b)", "F G a", "F(a & X !a) & F b"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_random_x_tasks_pass_their_check(seed):
    rng = np.random.default_rng(1000 + seed)
    occ = np.zeros((12, 6), bool)
    occ[rng.integers(3, 9), rng.integers(0, 4)] = True
    regions = {}
    for name in ("a", "b"):
        x0, y0 = rng.uniform(1, 9), rng.uniform(0.5, 3.5)
        regions[name] = (x0, x0 + rng.uniform(0.6, 3.0), y0, y0 + rng.uniform(0.6, 2.5))
    if seed % 2:  # b nested in a
        x0, x1, y0, y1 = regions["a"]
        regions["b"] = (x0 + 0.1, x1 - 0.1, y0 + 0.1, y1 - 0.05)
    spec = SPECS[seed % len(SPECS)]
    sc = make_scenario(occ, (0.5, 0.5), regions, spec, rho_min=0.2)
    try:
        res = run(sc)
    except NoSolutionError:
        return  # a refusal; exit 3 (SpecViolationError) is what this test is about
    assert res.spec_satisfied is True
    assert spot_holds(spec, res.verdict.word, sc.regions)


def test_x_reads_the_word_over_the_specs_own_regions():
    # The motion crosses region c, which `F b & X X a` does not name. The planner reads the word over
    # the spec's propositions; the check read it over every region, so crossing c was "a change of
    # label" there and the plan was reported as violating its spec (exit 3).
    from tlnav_lib.check.spec_check import verify_trajectory

    sc = load_scenario(Path(__file__).parent / "data" / "defects" / "X_unnamed_region" / "scen.toml")
    res = run(sc)
    assert res.spec_satisfied
    # on the word over every region (c included) the same flight reads differently: this is the case
    # the check must not use
    everything = {n: r.box for n, r in sc.regions.items()}
    verdict_all = verify_trajectory(sc.spec, res.trajectory, everything, grid_map=sc.grid_map,
                                    rho_min=float(sc.controller.rho_min), dt=float(sc.controller.dt),
                                    loop_start=res.loop_start)
    assert "c" in {p for letter in verdict_all.word.letters for p in letter}
