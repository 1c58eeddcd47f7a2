"""Issue 9, "Checks": the tracked trajectory satisfies the spec, checked by oracles outside tlnav.

The pipeline checks its own results with :mod:`tlnav_lib.check.spec_check`. These tests do not trust
that check: they decide the reported cases again with plain numpy box tests on densely resampled
zero-order-hold arcs (``p_k + v_k τ + a_k τ²/2``), brute-force wall distances over every wall
cell, and Spot (``spot.parse_word`` + ``intersects``) for the LTL semantics of the label word.

* one regression test per reported case (revisits, avoided regions, until, ordering, lassos,
  zero-move tasks, the command line's exit codes and JSON);
* a seeded hypothesis property test over random small maps, regions and X-free specs.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tlnav_lib.pipeline as pipeline
from tlnav_lib.apps.cli import EXIT_NO_PLAN, EXIT_OK, EXIT_SPEC_VIOLATED, main
from tlnav_lib.errors import InfeasibleError, NoPlanError, TimeLimitError
from tlnav_lib.pipeline import run
from tlnav_lib.world.maps import Box

from oracles import brute_force_wall_distance, dense_zoh, edge_distance, make_scenario, spot_holds

spot = pytest.importorskip("spot")


# ------------------------------------------------------------------------------ helpers
def in_box(points, box) -> np.ndarray:
    """Closed-box membership of each point (``box`` a Box or ``(x0, x1, y0, y1)``)."""
    x0, x1, y0, y1 = (box.x_min, box.x_max, box.y_min, box.y_max) if isinstance(box, Box) else box
    p = np.asarray(points, float).reshape(-1, 2)
    return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)


def first_index(mask) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if len(hits) else None


def word_atoms(spec: str, result) -> list:
    """Every proposition of the spec, of the scenario's regions and of the word (sorted)."""
    f = spot.formula(spec)
    names = set()
    names = {str(a) for a in spot.atomic_prop_collect(f)}
    for a in result.verdict.word.letters:
        names |= set(a)
    return sorted(names)


def dense_word(points, regions: dict, loop_point: int | None):
    """An oracle label word from dense points alone: stutter-free letters, cycle from ``loop_point``."""
    from tlnav_lib.check.spec_check import LabelWord

    names = list(regions)
    rows = [frozenset(n for n in names if in_box(p, regions[n])[0]) for p in points]

    def collapse(seq):
        out = []
        for a in seq:
            if not out or out[-1] != a:
                out.append(a)
        return out

    if loop_point is None:
        seq = collapse(rows)
        return LabelWord(prefix=tuple(seq[:-1]), loop=(seq[-1],))
    pre, cyc = collapse(rows[:loop_point]), collapse(rows[loop_point:-1]) or [rows[-1]]
    if pre and pre[-1] == cyc[0]:
        pre = pre[:-1]
    return LabelWord(prefix=tuple(pre), loop=tuple(cyc))


def dense_points_of(result, scenario):
    return dense_zoh(result.tracking, float(scenario.controller.dt))


# ------------------------------------------------------------------------------ reported cases
def corridor_scenario(spec):
    """Issue 9's 10 x 3 free corridor: g1 at the far end, g2 in the middle, start at the left."""
    return make_scenario(np.zeros((10, 3), bool), (1.5, 2.5), {"g1": (9, 11, 1, 4), "g2": (5, 6, 1, 4)}, spec)


def test_issue9_revisits_are_tracked():
    """F(g1 & F g2): the shortcut (stop in g2 on the way) would not do; g2 must be visited after g1."""
    sc = corridor_scenario("F(g1 & F g2)")
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    in1, in2 = in_box(pts, sc.regions["g1"].box), in_box(pts, sc.regions["g2"].box)
    k1 = first_index(in1)
    assert k1 is not None, "the tracked motion never enters g1"
    assert in2[k1:].any(), "the tracked motion does not enter g2 after g1"
    assert res.spec_satisfied is True and res.verdict.satisfied
    assert brute_force_wall_distance(sc.grid_map, pts).min() >= sc.controller.rho_min - 1e-6
    assert edge_distance(sc.grid_map, pts).min() >= sc.controller.rho_min - 1e-6


@pytest.mark.parametrize("q2", [0.05, 0.02, 0.0])
def test_issue9_avoid_region_is_enforced(q2):
    """F g1 & G !bad with a cheap tracking error: the MILP must not cut through bad (q2 -> 0 invites it)."""
    sc = make_scenario(np.zeros((30, 30), bool), (1.5, 1.5), {"bad": (6, 24, 6, 24), "g1": (24, 28, 24, 28)},
                       "F g1 & G !bad", q2=q2)
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    assert not in_box(pts, sc.regions["bad"].box).any(), "a ZOH point is inside the avoided region"
    assert in_box(pts, sc.regions["g1"].box).any(), "g1 is never reached"
    assert in_box(pts[-1:], sc.regions["g1"].box)[0]
    assert res.spec_satisfied is True


def test_issue9_until_is_enforced():
    """!g2 U g1 on a 7 x 5 room cut by a full-height band g2 between g1 (left) and g3 (right).

    (g1 is kept one free column away from the start: see test_region_next_to_start_is_reachable.)

    From the right of the band g1 cannot be reached without g2 first: no plan. From between g1
    and the band, ``(!g2 U g1) & F g3`` must go left to g1 before crossing g2 to g3; the shortcut
    straight to g3 would enter g2 first.
    """
    regions = {"g1": (0, 1, 0, 5), "g2": (3, 4, 0, 5), "g3": (5, 7, 0, 5)}
    # start at x = 4.5 (right of g2); g1 lies across g2, so !g2 U g1 has no plan: NoPlanError
    sc_blocked = make_scenario(np.zeros((7, 5), bool), (4.5, 2.5), regions, "!g2 U g1")
    with pytest.raises(NoPlanError):
        run(sc_blocked)
    # start at x = 2.5 (between g1 and g2): g1 first, g2 afterwards, g3 last; F g3 tempts a
    # shortcut straight through g2 before g1
    sc = make_scenario(np.zeros((7, 5), bool), (2.5, 2.5), regions, "(!g2 U g1) & F g3")
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    k1 = first_index(in_box(pts, sc.regions["g1"].box))
    k2 = first_index(in_box(pts, sc.regions["g2"].box))
    assert k1 is not None and k2 is not None and k1 < k2, "g2 touched before g1"
    assert in_box(pts, sc.regions["g3"].box).any()
    assert res.spec_satisfied is True


def test_issue9_ordering_of_three_goals():
    """F(g1 & F(g2 & F g3)) with the start next to g3: the vehicle must go g1, then g2, then g3."""
    regions = {"g1": (0, 1, 0, 5), "g2": (3, 4, 0, 5), "g3": (6, 7, 0, 5)}
    sc = make_scenario(np.zeros((7, 5), bool), (5.5, 2.5), regions, "F(g1 & F(g2 & F g3))")
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    k1 = first_index(in_box(pts, sc.regions["g1"].box))
    assert k1 is not None
    k2 = first_index(in_box(pts[k1:], sc.regions["g2"].box))
    assert k2 is not None
    assert in_box(pts[k1 + k2:], sc.regions["g3"].box).any()
    assert res.spec_satisfied is True


def test_issue9_patrol_lasso_is_flown():
    """G F g1 & G F g2: the tracked motion is a cycle through both regions that closes at rest."""
    sc = make_scenario(np.zeros((10, 5), bool), (4.5, 1.5), {"g1": (1, 2, 1, 2), "g2": (7, 8, 1, 2)},
                       "G F g1 & G F g2")
    res = run(sc)
    tr, m = res.tracking, res.loop_start
    assert m is not None, "a patrol must be flown as a cycle"
    H = len(tr.x) - 1
    assert 0 <= m < H
    for key in ("x", "y", "vx", "vy"):
        a = np.asarray(getattr(tr, key), float)
        assert a[m] == pytest.approx(a[H], abs=1e-6), f"{key} at the loop start differs from the last sample"
    assert abs(tr.vx[m]) < 1e-6 and abs(tr.vy[m]) < 1e-6, "the loop point is not at rest"
    pts, step = dense_points_of(res, sc)
    cyc = pts[step >= m]
    assert in_box(cyc, sc.regions["g1"].box).any() and in_box(cyc, sc.regions["g2"].box).any(), \
        "the repeated cycle does not visit both regions"
    assert res.spec_satisfied is True
    assert spot_holds("G F g1 & G F g2", res.verdict.word, ["g1", "g2"])


@pytest.mark.parametrize("spec", ["F g1", "true"])
def test_issue9_zero_move_task(spec, tmp_path):
    """The spec already holds at the start: exit 0, a trajectory of one sample, at rest."""
    toml = _write_scenario(tmp_path, ["....", "....", "...."], (1.5, 1.5), {"g1": (0, 3, 0, 3)}, spec)
    out = tmp_path / "out.json"
    assert main(["plan", str(toml), "--out", str(out)]) == EXIT_OK
    res = json.loads(out.read_text())
    traj = res["trajectory"]
    assert len(traj["x"]) == 1 and traj["x"] == [1.5] and traj["y"] == [1.5]
    assert traj["vx"] == [0.0] and traj["vy"] == [0.0]
    assert res["spec_satisfied"] is True


def test_region_next_to_start_is_reachable():
    """F g1 where g1 is the cell next to the start: an obviously feasible task must get a plan.

    KNOWN BUG (reported, not fixed here: pipeline.py / milp.py are not this file's to edit): the
    label-preserving bounds are aligned in time with the reference, which moves 1 m per step from
    rest; the vehicle (|a| <= 1 m/s², from rest) covers 0.5 m in the first step, so it cannot be in
    g1 at step 1. pipeline.run retries once with 2 steps per move, but the retimed waypoint at
    step 1 is x = 2.0, exactly on g1's closed boundary, so it is labelled {g1} and the vehicle
    must again be in g1 after one step: InfeasibleError. Three or four steps per move solve it.
    """
    sc = make_scenario(np.zeros((5, 3), bool), (1.5, 1.5), {"g1": (2, 3, 0, 3)}, "F g1")
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    assert in_box(pts[-1:], sc.regions["g1"].box)[0]
    assert res.spec_satisfied is True


def test_retimed_waypoint_on_shared_region_edge():
    """F(ga & F gb) with ga, gb sharing an edge, dt = 0.5 s: an obviously feasible task must get a plan.

    KNOWN BUG (reported, not fixed here): with dt = 0.5 s the reference is re-timed to 2 MILP steps
    per grid move, and the inserted waypoint (4.0, 1.5) lies on the shared edge x = 4, so it is
    labelled {ga, gb}; a sample with exactly that label must lie on the line x = 4 (shrunk by the
    tolerance: nowhere), and pipeline.run raises InfeasibleError "a region's edge runs closer than
    rho_min to a wall", on a map without walls. With dt = 1 s it plans.
    """
    sc = make_scenario(np.zeros((8, 4), bool), (0.5, 1.5), {"ga": (2, 4, 0, 4), "gb": (4, 6, 0, 4)},
                       "F(ga & F gb)", dt=0.5)
    res = run(sc)
    pts, _ = dense_points_of(res, sc)
    k = first_index(in_box(pts, sc.regions["ga"].box))
    assert k is not None and in_box(pts[k:], sc.regions["gb"].box).any()
    assert res.spec_satisfied is True


# ------------------------------------------------------------------------------ command line
def _write_scenario(tmp_path, rows, start, regions, spec, rho_min=0.2):
    (tmp_path / "map.txt").write_text("\n".join(rows) + "\n")
    reg = "\n".join(f"{n} = [{', '.join(str(float(v)) for v in b)}]" for n, b in regions.items())
    text = (f'name = "test"\n[map]\ngrid = "map.txt"\ncell_size = 1.0\ninflate = 0.0\n'
            f"[start]\nposition = [{start[0]}, {start[1]}]\n[regions]\n{reg}\n"
            f'[spec]\nltl = "{spec}"\n[controller]\nrho_min = {rho_min}\n')
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


CORRIDOR_ROWS = ["..........", "..........", ".........."]


def test_issue9_cli_json_reports_verdict(tmp_path):
    toml = _write_scenario(tmp_path, CORRIDOR_ROWS, (1.5, 2.5), {"g1": (9, 11, 1, 4), "g2": (5, 6, 1, 4)},
                           "F(g1 & F g2)")
    out = tmp_path / "out.json"
    assert main(["plan", str(toml), "--out", str(out)]) == EXIT_OK
    res = json.loads(out.read_text())
    assert res["spec_satisfied"] is True
    wit = res["verdict"]["witnesses"]
    assert [w["formula"] for w in wit] and all(w["time_s"] is not None for w in wit)
    # the witness is where the JSON's own trajectory is in g1, and g2 comes later
    x = np.asarray(res["trajectory"]["x"])
    k = wit[0]["step"]
    assert (x[k:] >= 9).any() and (x[k:] <= 6).any()


def test_issue9_cli_spec_violation_exits_3_and_writes_json(tmp_path, monkeypatch, capsys):
    """Plumbing only: SpecViolationError -> exit 3, JSON still written with spec_satisfied false.

    tlnav's own results pass their check, so the violation is provoked: ``verify_result`` is
    replaced by the real one evaluated on a *different* spec (``G !g2``) that the tracked
    trajectory of ``F(g1 & F g2)`` really violates. This checks the error path of pipeline.run and
    the CLI, not the spec check itself.
    """
    real = pipeline.verify_result

    def other_spec(scenario, spec, ref, tracking, loop_start):
        return real(scenario, "G !g2", ref, tracking, loop_start)

    monkeypatch.setattr(pipeline, "verify_result", other_spec)
    toml = _write_scenario(tmp_path, CORRIDOR_ROWS, (1.5, 2.5), {"g1": (9, 11, 1, 4), "g2": (5, 6, 1, 4)},
                           "F(g1 & F g2)")
    out = tmp_path / "out.json"
    assert main(["plan", str(toml), "--out", str(out)]) == EXIT_SPEC_VIOLATED
    assert "SPEC VIOLATED" in capsys.readouterr().err
    res = json.loads(out.read_text())
    assert res["spec_satisfied"] is False
    assert res["verdict"]["invariant_failures"]
    # the trajectory in the JSON does enter g2 (so G !g2 is really violated)
    x = np.asarray(res["trajectory"]["x"])
    assert ((x >= 5) & (x <= 6)).any()


def test_cli_no_plan_exits_1(tmp_path):
    toml = _write_scenario(tmp_path, ["..#..", "..#..", "..#.."], (0.5, 1.5), {"g1": (4, 5, 0, 3)}, "F g1")
    assert main(["plan", str(toml), "--out", str(tmp_path / "o.json")]) == EXIT_NO_PLAN


# ------------------------------------------------------------------------------ property test
#: X-free spec templates over two distinct regions a, b.
TEMPLATES = {
    "any_order": "F {a} & F {b}",
    "ordered": "F({a} & F {b})",
    "avoid": "F {a} & G !{b}",
    "until": "!{b} U {a}",
    "revisit": "F({a} & F({b} & F {a}))",
    "patrol": "G F {a} & G F {b}",
}


@st.composite
def random_case(draw):
    nx, ny = draw(st.integers(12, 20)), draw(st.integers(12, 20))
    occ = np.zeros((nx, ny), bool)
    for _ in range(draw(st.integers(0, 6))):
        i, j = draw(st.integers(0, nx - 1)), draw(st.integers(0, ny - 1))
        w, h = draw(st.integers(1, 4)), draw(st.integers(1, 4))
        occ[i:i + w, j:j + h] = True
    inflate = draw(st.sampled_from([0.0, 0.5]))
    rho_min = draw(st.sampled_from([0.1, 0.2, 0.3]))
    regions = {}
    for r in range(draw(st.integers(2, 4))):
        i, j = draw(st.integers(0, nx - 2)), draw(st.integers(0, ny - 2))
        w, h = draw(st.integers(1, 3)), draw(st.integers(1, 3))
        regions[f"g{r + 1}"] = (float(i), float(min(i + w, nx)), float(j), float(min(j + h, ny)))
    # the start: a free cell whose centre is in no region (cell-aligned boxes: no boundary ambiguity)
    starts = [(i, j) for i, j in np.argwhere(~occ)
              if not any(b[0] <= i + 0.5 <= b[1] and b[2] <= j + 0.5 <= b[3] for b in regions.values())]
    if not starts:
        occ[:] = False
        starts = [(i, j) for i in range(nx) for j in range(ny)
                  if not any(b[0] <= i + 0.5 <= b[1] and b[2] <= j + 0.5 <= b[3] for b in regions.values())]
    i, j = draw(st.sampled_from(starts))
    occ[i, j] = False
    kind = draw(st.sampled_from(sorted(TEMPLATES)))
    a, b = draw(st.permutations(sorted(regions)))[:2]
    spec = TEMPLATES[kind].format(a=a, b=b)
    if draw(st.booleans()):
        spec = f"({spec}) & G !obstacle"
    return occ, (i + 0.5, j + 0.5), regions, spec, kind, (a, b), inflate, rho_min


OUTCOMES = {"ok": 0, "NoPlanError": 0, "InfeasibleError": 0, "TimeLimitError": 0}


def check_result(sc, res, kind, ab):
    """The three oracles of the property test on one returned result (assertions)."""
    spec = sc.spec
    pts, step = dense_points_of(res, sc)
    # (a) the label word satisfies the spec according to Spot
    atoms = word_atoms(spec, res)
    assert spot_holds(spec, res.verdict.word, atoms), f"Spot: {spec!r} fails on {res.verdict.word}"
    # (a') and so does the word of the dense points alone (no spec_check code involved)
    regions = {n: r.box for n, r in sc.regions.items()}
    loop_point = None if res.loop_start is None else int(np.flatnonzero(step == res.loop_start)[0])
    dw = dense_word(pts, regions, loop_point)
    assert spot_holds(spec.replace("& G !obstacle", ""), dw, sorted(regions)), \
        f"Spot: {spec!r} fails on the dense-sample word {dw}"
    # (b) clearance of every sample and dense ZOH point, brute force over the wall cells and the edge
    d = brute_force_wall_distance(sc.grid_map, pts)
    assert d.min() >= sc.controller.rho_min - 1e-6, f"clearance {d.min():.6f} < rho_min {sc.controller.rho_min}"
    e = edge_distance(sc.grid_map, pts)
    assert e.min() >= sc.controller.rho_min - 1e-6, f"edge clearance {e.min():.6f} < rho_min {sc.controller.rho_min}"
    # (c) an avoided region is never entered
    if kind == "avoid":
        assert not in_box(pts, sc.regions[ab[1]].box).any(), f"a ZOH point is inside the avoided {ab[1]}"
    if kind == "until":
        k_a = first_index(in_box(pts, sc.regions[ab[0]].box))
        assert k_a is not None
        assert not in_box(pts[:k_a], sc.regions[ab[1]].box).any(), f"{ab[1]} entered before {ab[0]}"
    assert res.spec_satisfied is True


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(random_case())
def test_random_cases_satisfy_spec(case):
    occ, start, regions, spec, kind, ab, inflate, rho_min = case
    sc = make_scenario(occ, start, regions, spec, rho_min=rho_min, inflate=inflate)
    try:
        res = run(sc)
    except (NoPlanError, InfeasibleError, TimeLimitError) as e:
        OUTCOMES[type(e).__name__] += 1
        return
    OUTCOMES["ok"] += 1
    check_result(sc, res, kind, ab)


def test_random_cases_mostly_return_a_plan():
    """The property test above must not pass vacuously: most of its cases return a result."""
    total = sum(OUTCOMES.values())
    if total == 0:  # run on its own (e.g. -k): nothing to say
        return
    print("random cases:", OUTCOMES)
    assert OUTCOMES["ok"] >= total // 2, OUTCOMES
