"""Timings of the LTL stage: map -> transition system, LTL -> automaton, product search, end to end.

Run: ``python benchmarks/bench_ltl.py [--quick]`` (``--quick`` skips the 1000 x 1000 map).
Targets: Complex map, 3 goals, end to end <= 50 ms; 1000 x 1000 map, 5 goals any order (32
automaton states) <= 10 s and <= 4 GB peak memory. Lassos: reach-avoid
``F a & G !b`` on the MovingAI street map Berlin_1_256 <= 0.3 s, patrol
``G F a & G F b & G !c`` there <= 0.5 s and on a 1000 x 1000 map <= 10 s and <= 4 GB. Many
goals: ``F g1 & ... & F g10`` on the Complex map <= 10 s.

The plan column is ``plan_reference`` on a cached transition system (parsing, vacuity check,
translation and search), "plan CPU" the process time of the same call (steadier than wall time
on a shared machine); "gap" is the lasso's proven distance to the shortest (0 = exact).
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time

import numpy as np

from tlnav_lib import Box, GridMap, Region, Scenario, build_transition_system, paper_scenario
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import scenario_from_dict
from tlnav_lib.logic.automata import translate
from tlnav_lib.logic.ltl import parse_ltl
from tlnav_lib.planning.product import plan_reference


def random_scenario(n: int, goals: int, seed: int = 0) -> Scenario:
    """n x n map of 1 m cells with random rectangular walls and ``goals`` 3 x 3 m goal boxes."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((n, n), dtype=bool)
    for _ in range(n * n // 400):
        i, j = rng.integers(0, n, 2)
        w, h = rng.integers(1, 12, 2)
        occ[i : i + w, j : j + h] = True
    free = np.argwhere(~occ)
    pick = free[rng.choice(len(free), goals + 1, replace=False)]
    regions = {f"g{k + 1}": Region(f"g{k + 1}", Box(i - 1.0, i + 2.0, j - 1.0, j + 2.0))
               for k, (i, j) in enumerate(pick[1:])}
    gm = GridMap(occ, 1.0)
    spec = " & ".join(f"F {name}" for name in regions)
    return Scenario(name=f"random{n}", grid_map=gm, inflate_radius=0.0, inflated_map=gm,
                    start=(pick[0][0] + 0.5, pick[0][1] + 0.5), regions=regions, spec=spec)


def berlin_scenario() -> Scenario:
    """Berlin_1_256 (shipped in data/maps/movingai), inflated 1 m; the start and the three goal
    boxes of the Berlin three-goal scenario: ``a`` and ``c`` in the north, ``b`` in the west."""
    doc = {
        "name": "Berlin_1_256, reach-avoid and patrol",
        "map": {"movingai": "Berlin_1_256.map", "cell_size": 1.0, "inflate": 1.0},
        "start": {"position": [144.5, 38.5]},
        "regions": {"a": [99.0, 103.0, 239.0, 243.0], "b": [64.0, 68.0, 54.0, 58.0],
                    "c": [143.0, 147.0, 219.0, 223.0]},
        "spec": {"ltl": "F a & G !b & G !obstacle"},
    }
    return scenario_from_dict(doc, base_dir=data_path("maps", "movingai"))


def with_goals(scenario: Scenario, count: int, seed: int = 0) -> Scenario:
    """``scenario`` with goal boxes g1..g``count`` (its own first, then random 3 x 3 m boxes
    centred on free cells of the inflated map)."""
    rng = np.random.default_rng(seed)
    regions = dict(scenario.regions)
    free = np.argwhere(~scenario.inflated_map.occupied)
    while len(regions) < count:
        i, j = free[rng.integers(len(free))]
        name = f"g{len(regions) + 1}"
        regions[name] = Region(name, Box(i - 1.0, i + 2.0, j - 1.0, j + 2.0))
    spec = " & ".join(f"F {name}" for name in regions) + " & G !obstacle"
    return dataclasses.replace(scenario, regions=regions, spec=spec)


def abc(scenario: Scenario) -> Scenario:
    """The first three goals of ``scenario`` renamed a, b, c."""
    boxes = list(scenario.regions.values())[:3]
    return dataclasses.replace(scenario, regions={n: Region(n, r.box) for n, r in zip("abc", boxes)})


def bench(label: str, scenario: Scenario, spec: str, repeat: int = 3) -> None:
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        ts = build_transition_system(scenario)
        t1 = time.perf_counter()
        aut = translate(parse_ltl(spec, ts.propositions))
        t2 = time.perf_counter()
        c2 = time.process_time()
        plan = plan_reference(ts, spec)
        cpu = time.process_time() - c2
        t3 = time.perf_counter()
        row = (t1 - t0, t2 - t1, plan.timings["search_s"], plan.timings["ltl_s"], cpu,
               (t1 - t0) + (t3 - t2))
        best = row if best is None or row[-1] < best[-1] else best
    ts_s, tr_s, se_s, ltl_s, cpu, e2e = best
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB (Linux)
    gap = "-" if plan.loop_start is None else "0"
    for w in plan.warnings:
        if "at most" in w and "longer than the shortest" in w:
            gap = w.split("at most ")[1].split(" ")[0]
    print(f"{label:34s} cells {ts.num_states:8d}  aut {aut.num_states:4d}  moves {plan.num_moves:6d}  "
          f"gap {gap:>3s}  explored {plan.product_states_explored:9d}  map->TS {ts_s * 1e3:8.1f} ms  "
          f"translate {tr_s * 1e3:6.1f} ms  search {se_s * 1e3:8.1f} ms  plan {ltl_s * 1e3:8.1f} ms  "
          f"plan CPU {cpu * 1e3:8.1f} ms  "
          f"end-to-end {e2e * 1e3:8.1f} ms  peak RSS {rss:7.0f} MiB")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 1000 x 1000 map")
    args = ap.parse_args()
    simple, complex_ = paper_scenario("simple"), paper_scenario("complex")
    bench("Simple  F g1 & G !obstacle", simple, simple.spec)
    bench("Complex 3 goals any order", complex_, complex_.spec)
    bench("Complex 3 goals ordered", complex_, complex_.alt_specs["ordered"])
    bench("Complex patrol G F g1 & G F g3", complex_, "G F g1 & G F g3 & G !obstacle")
    for goals in (8, 10):
        sc = with_goals(complex_, goals)
        bench(f"Complex {goals} goals any order", sc, sc.spec, repeat=1)
    berlin = berlin_scenario()
    bench("Berlin reach-avoid F a & G !b", berlin, "F a & G !b & G !obstacle")
    bench("Berlin patrol G F a & G F b & G !c", berlin, "G F a & G F b & G !c & G !obstacle")
    sizes = (500,) if args.quick else (500, 1000)
    for n in sizes:
        sc = random_scenario(n, 5)
        bench(f"random {n}x{n} 5 goals any order", sc, sc.spec, repeat=1)
        sc = abc(sc)
        bench(f"random {n}x{n} reach-avoid", sc, "F a & G !b & G !obstacle", repeat=1)
        bench(f"random {n}x{n} patrol", sc, "G F a & G F b & G !c & G !obstacle", repeat=1)


if __name__ == "__main__":
    main()
