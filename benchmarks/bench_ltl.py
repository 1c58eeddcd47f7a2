"""Timings of the LTL stage: map -> transition system, LTL -> automaton, product search, end to end.

Run: ``python benchmarks/bench_ltl.py [--quick]`` (``--quick`` skips the 1000 x 1000 map).
Targets: Complex map, 3 goals, end to end <= 50 ms; 1000 x 1000 map, 5 goals any order (32
automaton states) <= 10 s and <= 4 GB peak memory.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from tlnav_lib import Box, GridMap, Region, Scenario, build_transition_system, paper_scenario
from tlnav_lib.ltl import parse_ltl, translate
from tlnav_lib.product import plan_reference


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


def bench(label: str, scenario: Scenario, spec: str, repeat: int = 3) -> None:
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        ts = build_transition_system(scenario)
        t1 = time.perf_counter()
        aut = translate(parse_ltl(spec, ts.propositions))
        t2 = time.perf_counter()
        plan = plan_reference(ts, spec)
        t3 = time.perf_counter()
        row = (t1 - t0, t2 - t1, plan.timings["search_s"], plan.timings["ltl_s"], (t1 - t0) + (t3 - t2))
        best = row if best is None or row[-1] < best[-1] else best
    ts_s, tr_s, se_s, ltl_s, e2e = best
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB (Linux)
    print(f"{label:34s} cells {ts.num_states:8d}  aut {aut.num_states:3d}  moves {plan.num_moves:6d}  "
          f"explored {plan.product_states_explored:9d}  map->TS {ts_s * 1e3:8.1f} ms  "
          f"translate {tr_s * 1e3:6.1f} ms  search {se_s * 1e3:8.1f} ms  plan {ltl_s * 1e3:8.1f} ms  "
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
    sizes = (500,) if args.quick else (500, 1000)
    for n in sizes:
        sc = random_scenario(n, 5)
        bench(f"random {n}x{n} 5 goals any order", sc, sc.spec, repeat=1)


if __name__ == "__main__":
    main()
