"""Timed specs: the two-stage pipeline (tlnav_lib.logic.timed) against the monolithic STL MILP on small tasks,
and the Complex deadline scenario (untimed plan vs timed plan).

Run: python benchmarks/bench_timed.py [--time-limit 120] [--skip-complex]

Small tasks: a 24 x 12 m room with a wall (the tests' room, ``tests/test_pipeline_timed.py``), timed
specs solved both ways; the monolithic MILP minimises q1 Σ‖u‖₁ subject to robustness >= 0.05 m over
H = the spec's last window + 1 samples. Printed per task: wall-clock seconds of each, the speed-up,
binaries, and each trajectory's robustness of the same spec (stl.py, box-margin signals).
Complex: data/scenarios/complex_deadline.toml and its untimed spec; when g3 is first entered.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from tlnav_lib import pipeline
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.logic.stl import robustness
from tlnav_lib.logic.timed import parse_timed_spec
from tlnav_lib.tracking.stl_milp import StlMilpSettings, stl_signals, synthesize
from tlnav_lib.world.maps import Box, GridMap
from tlnav_lib.world.scenario import ControllerSettings, Region, Scenario

TASKS = ("F[0,30] b & F[5,15] d", "F[10,20] a & G[0,25] !d", "F[0,40] G[0,5] c")


def room() -> Scenario:
    occ = np.zeros((24, 12), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    occ[12, 0:8] = True
    gm = GridMap(occ, 1.0)
    regions = {"a": (3, 6, 7, 10), "b": (18, 21, 2, 5), "c": (16, 20, 7, 10), "d": (8, 10, 2, 4)}
    return Scenario(name="room", grid_map=gm, inflate_radius=0.5, inflated_map=gm.inflate(0.5), start=(3.5, 2.5),
                    regions={n: Region(n, Box(*b)) for n, b in regions.items()}, spec="F a",
                    controller=ControllerSettings(rho_min=0.3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=120.0)
    ap.add_argument("--skip-complex", action="store_true")
    args = ap.parse_args()
    print(f"load average: {os.getloadavg()[0]:.2f}")
    s = room()
    print(f"{'task':32s} {'two-stage s':>11s} {'mono s':>8s} {'ratio':>6s} {'bin 2s':>6s} {'bin mono':>8s} "
          f"{'rho 2s':>7s} {'rho mono':>8s} status")
    for spec in TASKS:
        t0 = time.perf_counter()
        two = pipeline.run(s, spec=spec)
        t_two = time.perf_counter() - t0
        H = parse_timed_spec(spec, tuple(s.regions), 1.0).horizon_steps + 1
        t0 = time.perf_counter()
        mono = synthesize(spec, regions=s.regions, start=s.start, controller=s.controller, grid_map=s.grid_map,
                          settings=StlMilpSettings(horizon=H, objective="input", min_robustness=0.05,
                                                   time_limit_s=args.time_limit))
        t_mono = time.perf_counter() - t0
        r2 = robustness(spec, stl_signals(two.tracking.positions, s.regions))
        rm = robustness(spec, stl_signals(mono.positions, s.regions)) if mono.solved else float("nan")
        print(f"{spec:32s} {t_two:11.2f} {t_mono:8.2f} {t_mono / t_two:6.1f} {two.tracking.sizes.binaries:6d} "
              f"{mono.sizes['binaries']:8d} {r2:7.3f} {rm:8.3f} {mono.status}")
    if args.skip_complex:
        return
    c = load_scenario(data_path("scenarios", "complex_deadline.toml"))
    from tlnav_lib.tracking.labels import labels_of

    for name, spec in (("untimed", c.alt_specs["untimed"]), ("timed", c.spec)):
        t0 = time.perf_counter()
        r = pipeline.run(c, spec=spec)
        dt = time.perf_counter() - t0
        inside = labels_of(r.tracking.positions, {"g3": c.regions["g3"].box})[:, 0]
        print(f"complex {name:8s}: {dt:6.2f} s, {len(r.tracking.x) - 1} steps, g3 first entered at "
              f"{np.flatnonzero(inside)[0] * c.controller.dt:g} s" + (f"; {r.timed['route']}" if r.timed else ""))


if __name__ == "__main__":
    main()
