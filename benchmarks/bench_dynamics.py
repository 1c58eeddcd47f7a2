"""Benchmark of the unicycle simulation on the Complex map's tracked trajectory.

Run: python benchmarks/bench_dynamics.py [--repeat 5]
Plans the Complex paper scenario with ``pipeline.run``, then simulates the unicycle under the
tracking MILP's accelerations (cleaned of solver round-off as ``vehicle.dynamics.simulate_inputs`` does) with the
closed form (the default), the per-interval adaptive solve at its default tolerances (the old
default path) and at rtol = atol = 1e-11 (the oracle).  Prints best and median seconds of
--repeat runs, heading resets, and the largest distance of each from the oracle on the fine grid.
The machine's cores are shared: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from tlnav_lib import paper_scenario, pipeline
from tlnav_lib.vehicle.dynamics import simulate_unicycle


def timed(repeat, fn):
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        runs.append(time.perf_counter() - t0)
    return out, min(runs), statistics.median(runs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print("load average:", " ".join(f"{x:.2f}" for x in os.getloadavg()))

    scenario = paper_scenario("complex")
    tracking = pipeline.run(scenario).tracking
    u = np.column_stack([tracking.ax, tracking.ay])
    u = np.where(np.abs(u) < 1e-7, 0.0, u)  # as simulate_inputs: solver round-off at rest is no command
    x0, y0 = (float(c) for c in tracking.positions[0])
    dt = float(scenario.controller.dt)
    sim = (u[:, 0], u[:, 1], dt, x0, y0)
    print(f"Complex map: {len(u)} steps of dt = {dt:g} s")

    cases = [
        ("closed form (default)", dict(method="closed_form"), args.repeat),
        ("adaptive, rtol=atol=1e-9", dict(method="adaptive"), max(1, args.repeat // 2)),
        ("adaptive, rtol=atol=1e-11", dict(method="adaptive", rtol=1e-11, atol=1e-11), max(1, args.repeat // 2)),
    ]
    results = [(name, *timed(n, lambda kw=kw: simulate_unicycle(*sim, **kw))) for name, kw, n in cases]
    oracle = results[-1][1]
    head = f"{'method':<28}{'best s':>10}{'median s':>10}{'resets':>8}{'max |p - oracle| m':>21}{'max dev. from LTI m':>21}"
    print(head)
    print("-" * len(head))
    for name, traj, best, median in results:
        gap = np.hypot(traj.x - oracle.x, traj.y - oracle.y).max()
        print(f"{name:<28}{best:>10.4f}{median:>10.4f}{traj.heading_resets:>8}{gap:>21.2e}{traj.max_deviation:>21.2e}")
    fast, slow = results[0][2], results[1][2]
    print(f"speed-up of the closed form over the old default: {slow / fast:.0f}x (best of runs); target <= 0.020 s")


if __name__ == "__main__":
    main()
