"""The speed table of the README in one run: the price of safety, pipeline.run on Berlin, and re-solve times.

Run: PYTHONPATH=. python benchmarks/bench_speed.py [--repeat 3]

For Simple, Complex and Berlin (3 goals far apart, data/scenarios/berlin_3goals.toml) the
reference that ``pipeline.run`` tracks (re-timed, label-preserving) is captured once and tracked
with the safe MILP and with the authors' unsafe LP (``MilpSettings(safety=False)``) on the same
reference; the ratio is the "price of safety" (median of --repeat runs each). Then
``pipeline.run`` on Berlin (warm: imports and the map load excluded, printed apart), and the
:class:`tlnav_lib.tracking.milp.Tracker` re-solve after a q1, q2 or rho_min change on Simple and Complex
(the playground's path), against a fresh ``track`` call: with the default settings (a re-solve
equals a fresh solve; a rho_min change re-solves the kept compiled problem when the candidate boxes
stay) and with ``MilpSettings(warm_start=True)`` (the playground's: the MILP starts from the
previous solution; the LP relaxation is the branch and bound's root). The machine's 2 cores are shared: the load average is
printed with the numbers; prefer the ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

t_import = time.perf_counter()
from tlnav_lib import paper_scenario, pipeline
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import load_scenario
from tlnav_lib.tracking import milp as milp_module
from tlnav_lib.tracking.milp import MilpSettings, Tracker

t_import = time.perf_counter() - t_import


def load(name):
    t0 = time.perf_counter()
    sc = load_scenario(data_path("scenarios", "berlin_3goals.toml")) if name == "berlin" else paper_scenario(name)
    return sc, time.perf_counter() - t0


def captured_track_call(sc):
    """The (args, kwargs) of the last milp.track call that pipeline.run makes (its tracked reference)."""
    calls = []
    real = milp_module.track

    def spy(*a, **k):
        calls.append((a, k))
        return real(*a, **k)

    milp_module.track = spy
    try:
        pipeline.run(sc)
    finally:
        milp_module.track = real
    return calls[-1]


def median_time(fn, repeat, *args, **kwargs):
    """(median seconds, last result) of ``fn(*args, **kwargs)`` over ``repeat`` calls."""
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rep = max(1, args.repeat)
    print("load average:", " ".join(f"{x:.2f}" for x in os.getloadavg()), f"| import tlnav_lib {t_import:.2f} s")
    print(f"{'case':<10}{'H':>5}{'bins':>6}{'wins':>5}{'safe s':>9}{'unsafe s':>10}{'ratio':>7}{'J safe':>10}{'J unsafe':>10}"
          f"{'rho safe':>9}{'rho unsafe':>11}   safe MILP parts (s)")
    scen = {}
    for name in ("simple", "complex", "berlin"):
        sc, load_s = load(name)
        a, k = captured_track_call(sc)
        scen[name] = (sc, a, k, load_s)
        ts, safe = median_time(milp_module.track, rep, *a, **k)
        unsafe_k = dict(k, settings=MilpSettings(safety=False))
        tu, unsafe = median_time(milp_module.track, rep, *a, **unsafe_k)
        t = safe.timings
        parts = " ".join(f"{n[:-2]} {getattr(t, n):.3f}" for n in ("boxes_s", "compile_s", "lp_relaxation_s", "solve_s", "simulate_s"))
        print(f"{name:<10}{safe.sizes.horizon:>5}{safe.sizes.binaries:>6}{safe.sizes.windows:>5}{ts:>9.3f}{tu:>10.3f}"
              f"{ts / tu:>7.1f}{safe.J:>10.2f}{unsafe.J:>10.2f}{safe.rho.safety:>9.2f}{unsafe.rho.safety:>11.2f}   {parts}")
    sc, _, _, load_s = scen["berlin"]
    tr, res = median_time(pipeline.run, rep, sc)
    print(f"\npipeline.run Berlin 3 goals (warm): median {tr:.3f} s (ltl {res.timings['ltl_s']:.3f}, milp "
          f"{res.timings['milp_s']:.3f}); loading the scenario and map {load_s:.3f} s")
    print("\nTracker re-solve (the playground's path) vs a fresh track(), median of --repeat:")
    print(f"{'case':<10}{'change':<16}{'re-solve s':>11}{'warm s':>8}{'fresh s':>9}{'J re-solve':>12}{'J warm':>9}"
          f"{'J fresh':>10}   re-solve / warm parts (s)")
    for name in ("simple", "complex"):
        sc, a, k, _ = scen[name]
        kk = dict(k)
        ctrl = kk.pop("controller")
        base = kk.get("settings") or MilpSettings()
        trackers = [Tracker(*a, **kk), Tracker(*a, **dict(kk, settings=dataclasses.replace(base, warm_start=True)))]
        for tracker in trackers:
            tracker.track(ctrl)
        for change in ({"q1": 2 * ctrl.q1}, {"q2": 2 * ctrl.q2}, {"rho_min": ctrl.rho_min + 0.2}):
            c2 = dataclasses.replace(ctrl, **change)
            rs, out = [[], []], [None, None]
            for _ in range(rep):  # alternate: every re-solve follows a change
                for n, tracker in enumerate(trackers):
                    tracker.track(ctrl)
                    t0 = time.perf_counter()
                    out[n] = tracker.track(c2)
                    rs[n].append(time.perf_counter() - t0)
            tf, fresh = median_time(milp_module.track, rep, *a, **dict(k, controller=c2))
            label = ", ".join(f"{n}={v:g}" for n, v in change.items())
            parts = " / ".join(" ".join(f"{p[:-2]} {getattr(r.timings, p):.3f}" for p in ("boxes_s", "compile_s", "lp_relaxation_s", "solve_s"))
                               for r in out)
            print(f"{name:<10}{label:<16}{statistics.median(rs[0]):>11.3f}{statistics.median(rs[1]):>8.3f}{tf:>9.3f}"
                  f"{out[0].J:>12.2f}{out[1].J:>9.2f}{fresh.J:>10.2f}   {parts}")
    print("\nload average:", " ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
