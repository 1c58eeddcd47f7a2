"""The planner searches the word the motion flies: the check's word.

Three causes of exit 3 and false refusals, one test each (plus the reproducers' planning answers):

* ``X`` planned as the next grid step but checked as the next change of label: the planner now
  reads the stutter-free word for a spec with ``X``. Oracle: Spot's deterministic automaton in an
  explicit product built here, over (cell, automaton state), that reads the letters of the
  straight moves between cell centres (computed here from the boxes), repeats removed.
* one move that changes two labels whose edges do not coincide: the letters passed inside the move
  are read (same oracle, and the nested-region case by hand).
* ``F G a`` on a one-cell region: no cycle of moves stays in ``a``, resting there does.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest

from tlnav_lib import Box, GridMap, NoPlanError, Region, Scenario, build_transition_system
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.logic.words import LabelWord
from tlnav_lib.planning.product import plan_reference

from oracles import spot_holds

spot = pytest.importorskip("spot")
import buddy  # noqa: E402  (ships with spot)

DATA = Path(__file__).resolve().parents[1] / "data" / "defects"
PROPS = ("a", "b", "c")

#: Co-safe specs with X, among them the reproducers' shapes (R4, R5).
X_SPECS = [
    "F(a & X b)",
    "X !a & F b & F a",
    "X a & F b",
    "F(b & X !b & X X b)",
    "!a U (b & X c)",
    "F(a & X(!a & X a))",
    "X X b",
]


# ------------------------------------------------------------------------------ oracle
def segment_letters(p, q, boxes: dict) -> list[frozenset]:
    """Letters along the straight segment p -> q on closed boxes, repeats removed (p's first, q's last)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    axis = 0 if p[0] != q[0] else 1
    lo, hi = sorted((p[axis], q[axis]))
    cuts = {lo, hi}
    for b in boxes.values():
        for v in ((b.x_min, b.x_max) if axis == 0 else (b.y_min, b.y_max)):
            if lo < v < hi:
                cuts.add(float(v))
    cuts = sorted(cuts, reverse=bool(p[axis] > q[axis]))
    pts = []
    for u, w in zip(cuts[:-1], cuts[1:]):
        pts += [u, (u + w) / 2]
    pts.append(cuts[-1])
    out: list[frozenset] = []
    for v in pts:
        x = p.copy()
        x[axis] = v
        a = frozenset(n for n, b in boxes.items() if b.x_min <= x[0] <= b.x_max and b.y_min <= x[1] <= b.y_max)
        if not out or out[-1] != a:
            out.append(a)
    return out


class SpotDFA:
    """Spot's deterministic complete automaton of a guarantee formula, with its universal states."""

    def __init__(self, text: str):
        f = spot.formula(text)
        assert f.is_syntactic_guarantee(), text
        self.a = spot.translate(f, "deterministic", "complete")
        self._var = {p: buddy.bdd_ithvar(self.a.register_ap(p)) for p in PROPS}
        self.final = set()
        for q in range(self.a.num_states()):
            b = spot.automaton(self.a.to_str("hoa"))
            b.set_init_state(q)
            if spot.complement(b).is_empty():
                self.final.add(q)

    def step(self, q: int, letter: frozenset) -> int:
        m = buddy.bddtrue
        for p in PROPS:
            m = m & (self._var[p] if p in letter else buddy.bdd_not(self._var[p]))
        (dst,) = [e.dst for e in self.a.out(q) if (e.cond & m) != buddy.bddfalse]
        return dst


def spec_boxes(sc: Scenario, text: str) -> dict:
    """The boxes of the regions ``text`` names: the word is over the spec's propositions (the check's)."""
    atoms = {str(a) for a in spot.atomic_prop_collect(spot.formula(text))}
    return {n: r.box for n, r in sc.regions.items() if n in atoms}


def oracle_shortest(sc: Scenario, text: str) -> int | None:
    """Fewest moves to a good prefix of ``text`` on the stutter-free flown word (straight moves)."""
    occ = sc.inflated_map.occupied
    free = {(i, j) for i in range(occ.shape[0]) for j in range(occ.shape[1]) if not occ[i, j]}
    boxes = spec_boxes(sc, text)
    dfa = SpotDFA(text)
    s0 = sc.inflated_map.cell_of(*sc.start)
    a0 = segment_letters((s0[0] + 0.5, s0[1] + 0.5), (s0[0] + 0.6, s0[1] + 0.5), boxes)[0]
    init = (s0, dfa.step(dfa.a.get_init_state_number(), a0), a0)
    dist = {init: 0}
    todo = deque([init])
    while todo:
        u = todo.popleft()
        c, q, last = u
        if q in dfa.final:
            return dist[u]
        for c2 in ((c[0] + 1, c[1]), (c[0] - 1, c[1]), (c[0], c[1] + 1), (c[0], c[1] - 1)):
            if c2 not in free:
                continue
            q2, cur = q, last
            for a in segment_letters((c[0] + 0.5, c[1] + 0.5), (c2[0] + 0.5, c2[1] + 0.5), boxes)[1:]:
                if a != cur:
                    q2, cur = dfa.step(q2, a), a
            v = (c2, q2, cur)
            if v not in dist:
                dist[v] = dist[u] + 1
                todo.append(v)
    return None


def flown_word(sc: Scenario, cells, text: str) -> LabelWord:
    """The stutter-free word (over ``text``'s regions) of the straight reference through ``cells``, resting at its end."""
    boxes = spec_boxes(sc, text)
    seq: list[frozenset] = []
    for c, c2 in zip(cells[:-1], cells[1:]):
        for a in segment_letters((c[0] + 0.5, c[1] + 0.5), (c2[0] + 0.5, c2[1] + 0.5), boxes):
            if not seq or seq[-1] != a:
                seq.append(a)
    if not seq:
        c = cells[0]
        seq = segment_letters((c[0] + 0.5, c[1] + 0.5), (c[0] + 0.6, c[1] + 0.5), boxes)[:1]
    return LabelWord(prefix=tuple(seq[:-1]), loop=(seq[-1],))


def random_overlapping_scenario(seed: int) -> Scenario:
    """A small open-ish map with boxes off the cell grid: nested, overlapping, with gaps."""
    rng = np.random.default_rng(seed)
    nx, ny = (int(v) for v in rng.integers(5, 9, size=2))
    occ = rng.random((nx, ny)) < 0.15
    free = np.argwhere(~occ)
    start = tuple(free[rng.integers(len(free))] + 0.5)
    regions = {}
    for name in PROPS:
        x0, y0 = rng.uniform(0, nx - 1), rng.uniform(0, ny - 1)
        w, h = rng.uniform(0.3, 3.0, size=2)
        regions[name] = Region(name, Box(x0, min(x0 + w, nx), y0, min(y0 + h, ny)))
    if rng.random() < 0.5:  # nest b inside a
        a = regions["a"].box
        regions["b"] = Region("b", Box(a.x_min + 0.1, a.x_max - 0.05, a.y_min + 0.15, a.y_max - 0.1))
    gm = GridMap(occ, 1.0)
    return Scenario(name=f"ov{seed}", grid_map=gm, inflate_radius=0.0, inflated_map=gm,
                    start=start, regions=regions, spec="F a")


# ------------------------------------------------------------------------------ tests
@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("engine", ["compiled", "networkx"])
def test_x_and_passing_letters_agree_with_the_flown_word_oracle(seed, engine):
    """Plan exists iff the oracle finds one, with its length; the plan's flown word satisfies the spec."""
    sc = random_overlapping_scenario(seed)
    ts = build_transition_system(sc)
    for text in X_SPECS:
        want = oracle_shortest(sc, text)
        if want is None:
            with pytest.raises(NoPlanError):
                plan_reference(ts, text, engine=engine)
            continue
        plan = plan_reference(ts, text, engine=engine)
        assert plan.loop_start is None and plan.num_moves == want, (seed, text)
        word = flown_word(sc, [tuple(c) for c in plan.cells], text)
        assert spot_holds(text, word, list(PROPS)), (seed, text, str(word))


def test_a_move_into_a_nested_region_passes_the_outer_one():
    occ = np.zeros((16, 10), bool)
    gm = GridMap(occ, 1.0)
    regions = {"g": Region("g", Box(10.2, 14.8, 2.2, 7.8)), "b": Region("b", Box(10.4, 14.6, 2.4, 7.6))}
    sc = Scenario(name="nested", grid_map=gm, inflate_radius=0.0, inflated_map=gm, start=(2.5, 5.5),
                  regions=regions, spec="F b")
    ts = build_transition_system(sc)
    g, b = 1 << ts.propositions.index("g"), 1 << ts.propositions.index("b")
    k9, k10 = ts.index((9, 5)), ts.index((10, 5))
    assert ts.passing_labels[k9, k10] == (g,)  # {} -> {g} -> {g, b}
    assert ts.passing_labels[k10, k9] == (g,)
    assert int(ts.labels[k10]) == g | b
    with pytest.raises(NoPlanError, match=r"passes \{g\} between \{\} and \{b,g\}"):
        plan_reference(ts, "!g U b")
    assert plan_reference(ts, "F b").num_moves == 8
    # with the edges crossed together (b's left edge on g's) the move passes nothing
    regions["b"] = Region("b", Box(10.2, 14.6, 2.4, 7.6))
    sc2 = Scenario(name="nested2", grid_map=gm, inflate_radius=0.0, inflated_map=gm, start=(2.5, 5.5),
                   regions=regions, spec="F b")
    ts2 = build_transition_system(sc2)
    assert (k9, k10) not in ts2.passing_labels
    assert plan_reference(ts2, "!g U b").num_moves == 8


def test_F_G_on_one_cell_rests_there():
    occ = np.zeros((10, 8), bool)
    gm = GridMap(occ, 1.0)
    sc = Scenario(name="one-cell", grid_map=gm, inflate_radius=0.0, inflated_map=gm, start=(2.5, 2.5),
                  regions={"a": Region("a", Box(8.0, 9.0, 6.0, 7.0))}, spec="F G a")
    ts = build_transition_system(sc)
    plan = plan_reference(ts, "F G a")
    assert plan.loop_start is None and not plan.cosafe
    assert plan.cells[-1] == (8, 6) and plan.num_moves == 10
    assert any("staying in cell [8, 6]" in w for w in plan.warnings)
    # a lasso of moves is still preferred where one exists (a two-cell region)
    sc2 = Scenario(name="two-cell", grid_map=gm, inflate_radius=0.0, inflated_map=gm, start=(2.5, 2.5),
                   regions={"a": Region("a", Box(8.0, 9.9, 6.0, 7.0))}, spec="F G a")
    plan2 = plan_reference(build_transition_system(sc2), "F G a")
    assert plan2.loop_start is not None and len(plan2.cycle) == 2


@pytest.mark.parametrize("case, moves", [
    ("R3_FG_one_cell/scen.toml", "rest"),
    ("R4_X_exit3/scen_next_gap.toml", None),
    ("R4_X_exit3/scen_X_not_first.toml", "plan"),
    ("R5_X_false_refusal/scen.toml", "plan"),
    ("R9_nested_regions_exit3/scen.toml", None),
    ("R9_nested_regions_exit3/scen_conditional_avoid.toml", "plan"),
    ("R9_nested_regions_exit3/scen_until_neg.toml", "plan"),
])
def test_reproducers_plan_on_the_flown_word(case, moves):
    sc = load_scenario(DATA / case)
    ts = build_transition_system(sc)
    if moves is None:
        with pytest.raises(NoPlanError, match="passes"):
            plan_reference(ts, sc.spec)
        return
    plan = plan_reference(ts, sc.spec)
    assert (plan.loop_start is None) == (moves == "rest" or plan.cosafe)
