"""Benchmark of the safe tracking MILP: both paper scenarios, and growth with the horizon.

Run: /work/venv/bin/python benchmarks/bench_milp.py [--max-horizon 1600] [--repeat 3]
Prints sizes (variables, binaries, constraints), compile and solve seconds, J, the LP-relaxation
bound and HiGHS's MIP bound, rho, the end-to-end time (reference + MILP, the unicycle simulation of
Algorithm 1 included), and the fitted growth exponent (log-log slope of time against horizon) on a
synthetic snake corridor (horizons above MilpSettings.max_horizon_steps are solved in windows).
The machine's 2 cores are shared: the load average is printed, and the paper cases are repeated
(best and median of --repeat runs).
"""

from __future__ import annotations

import argparse
import os
import time

import networkx as nx
import numpy as np

from tlnav_lib import build_transition_system, paper_scenario
from tlnav_lib.tracking.milp import MilpSettings, track
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings


def reference_for(sc, order):
    """The product planner's reference if available, else a BFS path through the goal cells."""
    ts = build_transition_system(sc)
    t0 = time.perf_counter()
    try:
        from tlnav_lib.planning.product import plan_reference

        plan = plan_reference(ts, sc.alt_specs.get("ordered", sc.spec) if len(order) > 1 else sc.spec)
        goals = [(n, sc.regions[n].box, i) for n, i in plan.region_visits]
        return plan.path, goals, "product", time.perf_counter() - t0
    except Exception:  # planner not available: BFS fallback keeps the benchmark running
        cells = [ts.start_cell]
        goals = []
        for n in order:
            cells += list(nx.shortest_path(ts.graph, cells[-1], sc.goal_cell(n))[1:])
            goals.append((n, sc.regions[n].box, len(cells) - 1))
        return sc.grid_map.cell_centers(cells), goals, "bfs", time.perf_counter() - t0


def snake(horizon: int, lane: int = 40, width: int = 4):
    """A snake corridor map and a centre-line reference with about ``horizon`` steps."""
    pitch = width + 1
    lanes = max(1, int(np.ceil(horizon / (lane + pitch))))
    nx_, ny_ = lane + 2 * width + 2, lanes * pitch + 1
    occ = np.ones((nx_, ny_), bool)
    pts = []
    for r in range(lanes):
        y0 = 1 + r * pitch
        occ[1 : nx_ - 1, y0 : y0 + width] = False
        yc = y0 + width // 2
        xs = range(1 + width // 2, nx_ - 1 - width // 2) if r % 2 == 0 else range(nx_ - 2 - width // 2, width // 2, -1)
        if r:
            # the turn between lanes
            xt = pts[-1][0]
            for y in range(pts[-1][1] + 1, yc):
                pts.append((xt, y))
            x_lo, x_hi = (1, 1 + width) if r % 2 == 0 else (nx_ - 1 - width, nx_ - 1)
            occ[x_lo:x_hi, y0 - 1] = False
        pts += [(x, yc) for x in xs]
    pts = pts[: horizon + 1]
    g = GridMap(occ)
    ref = g.cell_centers(pts)
    c = ref[-1]
    goal = Box(c[0] - 1.0, c[0] + 1.0, c[1] - 1.0, c[1] + 1.0)
    return g, ref, [("goal", goal, len(ref) - 1)]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--max-horizon", type=int, default=1600)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print("load average:", " ".join(f"{x:.2f}" for x in os.getloadavg()))
    head = f"{'case':<22}{'H':>6}{'vars':>8}{'bins':>6}{'cons':>8}{'compile':>9}{'solve':>8}{'milp':>8}{'J':>9}{'rho':>7}{'rho_uni':>8}{'it':>4}"
    print(head)
    print("-" * len(head))
    for name, order in (("simple", ["g1"]), ("complex", ["g1", "g2", "g3"])):
        sc = paper_scenario(name)
        ref, goals, how, ltl_s = reference_for(sc, order)
        runs = []
        for _ in range(max(1, args.repeat)):
            ref, goals, how, ltl_s = reference_for(sc, order)
            r = track(sc.grid_map, ref, goals=goals, start=sc.start, controller=sc.controller)
            runs.append((ltl_s + r.timings.milp_s, r))
        e2e = sorted(t for t, _ in runs)
        r = min(runs, key=lambda tr: tr[0])[1]
        s, t = r.sizes, r.timings
        print(f"{name + ' (' + how + ')':<22}{s.horizon:>6}{s.variables:>8}{s.binaries:>6}{s.constraints:>8}"
              f"{t.compile_s:>9.3f}{t.solve_s:>8.3f}{t.milp_s:>8.3f}{r.J:>9.2f}"
              f"{r.rho.safety:>7.2f}{r.rho.unicycle_safety:>8.2f}{r.iterations:>4}")
        gap = (r.J - r.lp_bound) / r.J if r.lp_bound else float("nan")
        mb = f"{r.mip_bound:.2f}" if r.mip_bound is not None else "-"
        print(f"{'':<22}reference {ltl_s:.3f} s; LP relaxation {t.lp_relaxation_s:.3f} s, LP bound {r.lp_bound:.2f} "
              f"(J within {100 * gap:.2f} %), MIP bound {mb}; end to end best {e2e[0]:.3f} s, "
              f"median {e2e[len(e2e) // 2]:.3f} s over {len(e2e)} runs")
    hs, times = [], []
    ctrl = ControllerSettings()
    h = 100
    while h <= args.max_horizon:
        g, ref, goals = snake(h)
        try:
            r = track(g, ref, goals=goals, start=tuple(ref[0]), controller=ctrl,
                      settings=MilpSettings(simulate=False, lp_bound=True))
        except Exception as exc:  # report and go on: a benchmark prints, it does not stop
            print(f"{'snake':<22}{h:>6}  failed: {exc}")
            h *= 2
            continue
        s, t = r.sizes, r.timings
        print(f"{'snake':<22}{s.horizon:>6}{s.variables:>8}{s.binaries:>6}{s.constraints:>8}"
              f"{t.compile_s:>9.3f}{t.solve_s:>8.3f}{t.milp_s - t.lp_bound_s:>8.3f}{r.J:>9.2f}{r.rho.safety:>7.2f}{'':>8}{r.iterations:>4}"
              f"  windows {s.windows}, LP bound {r.lp_bound:.2f} ({100 * (r.J - r.lp_bound) / r.J:.2f} % below J)")
        hs.append(s.horizon)
        times.append(t.milp_s - t.lp_bound_s)
        h *= 2
    if len(hs) >= 2:
        slope = np.polyfit(np.log(hs), np.log(times), 1)[0]
        print(f"growth exponent of MILP time vs horizon (log-log slope): {slope:.2f}")


if __name__ == "__main__":
    main()
