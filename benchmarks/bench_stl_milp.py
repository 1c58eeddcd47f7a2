"""Side by side: the two-stage pipeline (LTL plan, then the safe tracking MILP) against one monolithic
STL MILP for the whole task (tlnav_lib.tracking.stl_milp), same dynamics, same solver, same machine.

Run: python benchmarks/bench_stl_milp.py [--time-limit 120] [--horizons 30,45,60,79] [--no-plot]
Redraw the figure from the committed CSV only (seconds, nothing solved):
python benchmarks/bench_stl_milp.py --plot-only [CSV]

Cases:
* the Simple map with phi_1 = F g1 & G !obstacle (rho_min = 1 m), the monolithic horizon H equal to
  the two-stage tracking horizon;
* the same task with H from short to beyond the LTL path length, and the same for a small room
  (there the monolithic MILP solves to optimality, so its growth exponent in H can be fitted);
* a small room, then crops of the Complex map with a growing number of wall rectangles and 1, 1, 2, 3 goals
  (``F g1 & ... & G !obstacle``, any order, as the authors ran it).
The monolithic MILP minimises q1 Σ‖u‖₁ subject to robustness >= 0.5 m (the goals entered 0.5 m
deep, the tracking MILP's goal margin) and the walls kept rho_min away on samples and ZOH arcs.
Printed per case: wall rectangles, variables / binaries / constraints, status (time_limit: HiGHS
stopped at --time-limit with an incumbent, the gap it reached is shown), wall-clock seconds,
J_u = q1 Σ‖u‖₁ (comparable for both; the two-stage J adds q2 Σ‖y − τ‖₁), the STL robustness of the
task and the clearance to the walls. Then the headline ratio on the Simple map and the log-log
growth exponent of the monolithic solve time in H (solved cases only). The CSV and the figure go to
``tlnav_lib.io.paths.figures_path()`` as ``two_stage_vs_monolithic.{csv,png}`` (``TLNAV_FIGURES`` overrides it).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

import numpy as np

from tlnav_lib import paper_scenario, pipeline
from tlnav_lib.io.paths import figures_path
from tlnav_lib.io.scenario_toml import scenario_with_changes
from tlnav_lib.logic.stl import robustness
from tlnav_lib.tracking.stl_milp import StlMilpSettings, ltl_to_stl, stl_signals, synthesize_scenario, wall_rectangles
from tlnav_lib.world.maps import GridMap

GOAL_MARGIN = 0.5


def crop(sc, width: int, height: int, goals):
    """The Complex scenario cut to its lower-left ``width x height`` cells, with these goals."""
    gm = GridMap(np.asarray(sc.grid_map.occupied)[:width, :height].copy(), sc.grid_map.cell_size)
    regions = {n: sc.regions[n] for n in goals}
    spec = " & ".join(f"F {n}" for n in goals) + " & G !obstacle"
    return scenario_with_changes(sc, grid_map=gm, regions=regions, spec=spec, name=f"complex crop {width}x{height}")


def room(sc):
    """A 20 x 16 m room with one wall from the floor to y = 10 m, start left of it, g1 right of it."""
    from tlnav_lib.world.maps import Box
    from tlnav_lib.world.scenario import Region

    occ = np.zeros((20, 16), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[9:11, 0:10] = True
    return scenario_with_changes(sc, grid_map=GridMap(occ, 1.0), inflate_radius=1.0, start=(3.5, 3.5),
                           regions={"g1": Region("g1", Box(14.0, 17.0, 2.0, 5.0))}, spec="F g1 & G !obstacle",
                           name="room 20x16")


def two_stage(sc):
    t0 = time.perf_counter()
    res = pipeline.run(sc)
    wall = time.perf_counter() - t0
    tr = res.tracking
    task = ltl_to_stl(sc.spec, sc.regions)
    rho_task = robustness(task, stl_signals(tr.positions, sc.regions))
    return dict(approach="two-stage", H=int(tr.sizes.horizon), variables=tr.sizes.variables,
                binaries=tr.sizes.binaries, constraints=tr.sizes.constraints, status=tr.status, gap=None,
                time_s=wall, J_u=float(sc.controller.q1) * tr.sum_u1, J=tr.J, rho_task=rho_task,
                clearance=tr.rho.safety)


def monolithic(sc, H: int, time_limit: float):
    s = StlMilpSettings(horizon=H, objective="input", min_robustness=GOAL_MARGIN, time_limit_s=time_limit)
    t0 = time.perf_counter()
    r = synthesize_scenario(sc, s)
    wall = time.perf_counter() - t0
    return dict(approach="monolithic", H=H, variables=r.sizes["variables"], binaries=r.sizes["binaries"],
                constraints=r.sizes["constraints"], status=r.status, gap=r.gap, time_s=wall, J_u=r.J, J=r.J,
                rho_task=r.robustness_check, clearance=r.rho["safety"])


def fmt(v, spec=".2f"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec) if isinstance(v, float) else str(v)


def read_rows(path) -> list[dict]:
    """The rows of a CSV that :func:`main` wrote (numbers as numbers, an empty gap as None)."""
    ints, floats = ("rects", "H", "variables", "binaries", "constraints"), ("gap", "time_s", "J_u", "J", "rho_task",
                                                                             "clearance")
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row: dict = dict(r)
            for k in ints:
                row[k] = int(r[k])
            for k in floats:
                row[k] = float(r[k]) if r[k] != "" else None
            rows.append(row)
    return rows


# how a status is drawn: (marker filled?, marker override, legend text)
STATUS_STYLE = {
    "optimal": (True, None, "solved (optimal within the MIP gap)"),
    "time_limit": (False, None, "stopped at the time limit (incumbent kept)"),
    "no_solution": (False, "X", "no solution by the time limit"),
    "infeasible": (False, "x", "infeasible at this horizon"),
}


def plot(rows: list[dict], time_limit: float, out):
    """The figure of the README: wall-clock time (log) of both approaches against the horizon H
    (left: the Simple map and the room, each its own series) and against the number of wall
    rectangles (right: one point per map, the task as the paper ran it). Filled markers: solved;
    hollow: stopped at the time limit; crosses: infeasible or no solution. Returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    approach_marker = {"two-stage": "o", "monolithic": "s"}

    def draw(ax, pts, color, approach, linestyle):
        """One series: (x, time, status) points joined by a line, each marker styled by its status."""
        pts = sorted(pts)
        if not pts:
            return
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=color, linestyle=linestyle, linewidth=1.2, zorder=2)
        for x, t, st in pts:
            filled, marker, _ = STATUS_STYLE.get(st, (False, "d", st))
            m = marker or approach_marker[approach]
            face = color if filled or marker else "white"
            ax.plot([x], [t], marker=m, markersize=8 if marker else 7, markerfacecolor=face, markeredgecolor=color,
                    markeredgewidth=1.8, linestyle="none", zorder=3)

    fig, (ax_h, ax_r) = plt.subplots(1, 2, figsize=(12.5, 5.2))
    # left: the horizon sweeps, and each family's headline case at its own H (two-stage at the LTL path's H)
    families = (("Simple map", "simple", "tab:blue"), ("room 20x16", "room", "tab:orange"))
    for _label, prefix, color in families:
        fam = [r for r in rows if r["case"].startswith(prefix)]
        for approach, ls in (("monolithic", "-"), ("two-stage", "--")):
            draw(ax_h, [(r["H"], r["time_s"], r["status"]) for r in fam if r["approach"] == approach], color,
                 approach, ls)
    for r in rows:  # the two-stage points stand alone at their H: say what they are
        if r["approach"] == "two-stage" and r["case"] in ("simple", "room 20x16, 1 goal"):
            ax_h.annotate(f"two-stage {r['time_s']:.2f} s", (r["H"], r["time_s"]), xytext=(0, -14),
                          textcoords="offset points", ha="center", fontsize=7.5)
    ax_h.set_xlabel("horizon H (time steps of the MILP)")
    ax_h.set_title("(a) against the horizon H")
    series = [Line2D([], [], color=c, linestyle=ls, marker=approach_marker[a], markerfacecolor=c,
                     label=f"{lab}: {a}") for lab, _, c in families for a, ls in (("monolithic", "-"), ("two-stage", "--"))]
    ax_h.legend(handles=series, fontsize=8, loc="center right", title="case: approach", title_fontsize=8)

    # right: one point per map (the headline cases), x = its wall rectangles, categorical (12 and 13 are close)
    heads = [r for r in rows if "sweep" not in r["case"]]
    cases = sorted({(r["rects"], r["case"]) for r in heads})
    xpos = {case: i for i, (_, case) in enumerate(cases)}
    for approach, color, ls in (("monolithic", "tab:red", "-"), ("two-stage", "tab:green", "--")):
        draw(ax_r, [(xpos[r["case"]], r["time_s"], r["status"]) for r in heads if r["approach"] == approach], color,
             approach, ls)
    short = {"simple": "Simple", "room 20x16, 1 goal": "room 20x16"}
    ax_r.set_xticks(range(len(cases)))
    ax_r.set_xticklabels([f"{short.get(c, c.replace('complex ', 'Complex ').replace(', ', chr(10)))}\n{n} rects"
                          for n, c in cases], fontsize=7.5)
    ax_r.set_xlabel("map (the paper's task; wall rectangles of the monolithic encoding)")
    ax_r.set_title("(b) against the map's walls")
    ax_r.legend(handles=[Line2D([], [], color=c, linestyle=ls, marker=approach_marker[a], markerfacecolor=c, label=a)
                         for a, c, ls in (("monolithic", "tab:red", "-"), ("two-stage", "tab:green", "--"))],
                fontsize=8, loc="center right", title="approach", title_fontsize=8)

    status_handles = [Line2D([], [], color="0.3", marker=m or "s", markersize=7, markerfacecolor="0.3" if f or m else "white",
                             markeredgewidth=1.6, linestyle="none", label=text)
                      for f, m, text in STATUS_STYLE.values()]
    for ax in (ax_h, ax_r):
        ax.set_yscale("log")
        ax.set_ylim(0.05, time_limit * 4)
        ax.axhline(time_limit, color="k", linestyle=":", linewidth=1.0, zorder=1)
        ax.text(0.01, time_limit * 1.12, f"time limit {time_limit:g} s", transform=ax.get_yaxis_transform(),
                fontsize=8, va="bottom", ha="left")
        ax.set_ylabel("wall-clock time, s (log)")
        ax.grid(True, which="major", axis="y", alpha=0.3)
    fig.legend(handles=status_handles, loc="lower center", ncol=len(status_handles), fontsize=8, frameon=False)
    fig.suptitle("Two stages (LTL plan + tracking MILP) vs one monolithic STL MILP: wall-clock time")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=120.0, help="HiGHS time limit per monolithic solve, s")
    ap.add_argument("--horizons", default="30,45,60,79", help="H of the Simple-map horizon sweep")
    ap.add_argument("--room-horizons", default="16,20,25,30,40", help="H of the room horizon sweep (solves to optimality)")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--plot-only", nargs="?", const=str(figures_path("two_stage_vs_monolithic.csv")), default=None,
                    metavar="CSV", help="only redraw the figure from a CSV of an earlier run (default: the "
                    "committed figures/two_stage_vs_monolithic.csv), without solving anything")
    args = ap.parse_args(argv)
    if args.plot_only is not None:
        print("wrote", plot(read_rows(args.plot_only), args.time_limit, figures_path("two_stage_vs_monolithic.png")))
        return
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; HiGHS on 1 thread; "
          f"monolithic time limit {args.time_limit:g} s")

    simple = paper_scenario("simple")
    complex_ = paper_scenario("complex")
    cases = [("simple", simple), ("room 20x16, 1 goal", room(complex_))]
    for w, h, goals in ((40, 40, ["g1"]), (40, 50, ["g1"]), (70, 70, ["g1", "g2"]), (104, 82, ["g1", "g2", "g3"])):
        cases.append((f"complex {w}x{h}, {len(goals)} goal{'s' * (len(goals) > 1)}",
                      crop(complex_, w, h, goals) if (w, h) != (104, 82) else complex_))
    rows = []
    header = (f"{'case':<26} {'approach':<10} {'rects':>5} {'H':>4} {'vars':>6} {'bins':>6} {'cons':>6} "
              f"{'status':<11} {'gap':>5} {'T s':>7} {'J_u':>7} {'J':>7} {'rho_task':>8} {'clear':>6}")
    print(header)
    print("-" * len(header))

    def emit(case, sc, row):
        row = dict(case=case, rects=len(wall_rectangles(sc.grid_map)), **row)
        rows.append(row)
        print(f"{case:<26} {row['approach']:<10} {row['rects']:>5} {row['H']:>4} {row['variables']:>6} {row['binaries']:>6} "
              f"{row['constraints']:>6} {row['status'][:11]:<11} {fmt(row['gap'], '.0%'):>5} {row['time_s']:>7.2f} "
              f"{fmt(row['J_u'], '.1f'):>7} {fmt(row['J'], '.1f'):>7} {fmt(row['rho_task']):>8} {fmt(row['clearance']):>6}",
              flush=True)
        return row

    for case, sc in cases:
        ts_row = emit(case, sc, two_stage(sc))
        emit(case, sc, monolithic(sc, ts_row["H"], args.time_limit))
    sweep = [int(h) for h in args.horizons.split(",") if h.strip()]
    for H in sweep:
        emit("simple, H sweep", simple, monolithic(simple, H, args.time_limit))
    small = room(complex_)
    for H in [int(h) for h in args.room_horizons.split(",") if h.strip()]:
        emit("room, H sweep", small, monolithic(small, H, args.time_limit))

    # headline and growth
    ts, mono = rows[0], rows[1]
    gap = "" if mono["gap"] is None else f", gap {mono['gap']:.0%}"
    note = " (a lower bound: the monolithic MILP hit its time limit)" if mono["status"] != "optimal" else ""
    print()
    print(f"Simple map, rho_min = {simple.controller.rho_min:g} m: two-stage {ts['time_s']:.2f} s, monolithic "
          f"{mono['time_s']:.2f} s ({mono['status']}{gap}): ratio {mono['time_s'] / ts['time_s']:.0f}x{note}")
    for family in ("simple", "room"):
        solved = [r for r in rows if r["approach"] == "monolithic" and r["case"].startswith(family)
                  and r["status"] == "optimal"]
        hs = sorted({r["H"] for r in solved})
        if len(hs) >= 2:
            pts = np.array([[r["H"], r["time_s"]] for r in solved])
            slope = np.polyfit(np.log(pts[:, 0]), np.log(pts[:, 1]), 1)[0]
            print(f"{family}: monolithic wall time ~ H^{slope:.2f} over the horizons solved to optimality {hs}")
        else:
            print(f"{family}: growth exponent in H not fitted: fewer than two horizons solved to optimality ({hs})")
    late = [f"{r['case']} H = {r['H']}: {r['status']}" for r in rows
            if r["approach"] == "monolithic" and r["status"] != "optimal"]
    print("monolithic not optimal within the limit: " + ("; ".join(late) or "none"))

    out = figures_path("two_stage_vs_monolithic.csv")
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("wrote", out)
    if not args.no_plot:
        print("wrote", plot(rows, args.time_limit, figures_path("two_stage_vs_monolithic.png")))


if __name__ == "__main__":
    main()
