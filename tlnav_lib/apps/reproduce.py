"""``tlnav reproduce``: regenerate the paper's Figures 1-5 and Table 1 from scratch.

:func:`run_all` runs the four planners (RRT*, A*, LTL + MILP, LTL) on both paper scenarios, writes
the figures (PNG and PDF) and Table 1 (CSV, Markdown, LaTeX, plus notes explaining every
difference from the paper) into ``out_dir``, and measures re-planning several specs on one cached
transition system. Notebook 06 calls the same function.

The files are split so that the committed snapshot in ``figures/`` stays the same when the
reproduction is run again: :data:`TABLE_FILES` and the figures hold no wall-clock times (the
numbers are rounded to 6 decimals, the PDFs carry no date), and every time measured goes to
:data:`TIMING_FILES` (``timings.csv``, ``timings.md``), which are regenerated each run and not
committed (``.gitignore``).
"""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping

from ..io.paths import figures_path
from ..io.scenario_toml import paper_scenario
from ..planning.transition_system import build_transition_system
from . import evaluate, plotting
from .bench_tasks import require_extra

if TYPE_CHECKING:
    import pandas as pd

    from ..planning.baselines import RRTStarSettings
    from ..planning.transition_system import TransitionSystem
    from ..tracking.milp import MilpSettings
    from ..world.scenario import Scenario
    from .evaluate import PlannerRun

__all__ = [
    "MAPS", "NUM_STEPS", "FIGURE_STEMS", "TABLE_FILES", "ReproduceResult", "expected_files",
    "replanning_benchmark", "table1_display", "to_markdown", "to_latex", "explain_differences", "run_all",
    "snapshot_files", "machine_description", "explain_timings", "TIMING_FILES",
]

#: Scenario keys of the paper's two examples and their figure titles.
MAPS = {"simple": "Simple Map", "complex": "Complex Map"}
#: Number of times :func:`run_all` calls ``progress`` (4 planners x 2 maps, figures, table, re-planning).
NUM_STEPS = 11
#: Stems of the figures written (a PNG and a PDF each, relative to ``out_dir``), in order.
FIGURE_STEMS = ("fig1_nusmv_phi2", "fig2_simple_planners", "fig3_complex_planners",
                "fig4_simple_robustness", "fig5_complex_robustness")
#: Table files written (relative to ``out_dir``); with the figures, the committed snapshot: no times in them.
TABLE_FILES = ("table1.csv", "table1.md", "table1.tex", "table1_notes.md", "replanning.csv")
#: Files with the wall-clock times of the run (regenerated every run; git-ignored in ``figures/``).
TIMING_FILES = ("timings.csv", "timings.md")
#: Table 1's columns of our measured seconds: only in :data:`TIMING_FILES`, never in :data:`TABLE_FILES`.
TIME_COLUMNS = ("T_plan_s", "T_track_s", "T_s")
#: Columns of ``replanning.csv`` that are seconds (kept out of it, written to ``timings.md``).
REPLANNING_TIME_COLUMNS = ("ltl_s_cached", "ltl_s_with_build")
#: Decimals of the numbers in the committed CSV files (stable against last-bit differences).
CSV_DECIMALS = 6


@dataclass(frozen=True)
class ReproduceResult:
    """What :func:`run_all` produced.

    Attributes
    ----------
    table : pandas.DataFrame
        Table 1 (:func:`tlnav_lib.apps.evaluate.table1`).
    runs : dict
        ``{map: {planner: PlannerRun}}``.
    replanning : pandas.DataFrame
        Several specs planned on one cached transition system of the Complex map.
    files : tuple of Path
        Every file written.
    notes : str
        The explanation of the differences from the paper (also in ``table1_notes.md``).
    timings : dict
        Seconds per map and in total.
    timing_notes : str
        The times measured, beside the paper's, and the machine (also in ``timings.md``).
    """

    table: pd.DataFrame
    runs: dict[str, dict[str, PlannerRun]]
    replanning: pd.DataFrame
    files: tuple
    notes: str
    timings: dict = field(default_factory=dict)
    timing_notes: str = ""


def expected_files(out_dir: str | Path = "figures") -> tuple[Path, ...]:
    """Every path :func:`run_all` writes into ``out_dir``: :func:`snapshot_files`, then :data:`TIMING_FILES`.

    Parameters
    ----------
    out_dir : path-like
        The folder :func:`run_all` writes into.
    """
    return snapshot_files(out_dir) + tuple(Path(out_dir) / f for f in TIMING_FILES)


def snapshot_files(out_dir: str | Path = "figures") -> tuple[Path, ...]:
    """The paths :func:`run_all` writes whose content does not depend on the run's times (committed in ``figures/``).

    Parameters
    ----------
    out_dir : path-like
        The folder :func:`run_all` writes into.
    """
    out = Path(out_dir)
    figs = tuple(out / f"{s}.{e}" for s in FIGURE_STEMS for e in ("png", "pdf"))
    return figs + (out / "fig1_nusmv_phi2.smv",) + tuple(out / f for f in TABLE_FILES)


def replanning_benchmark(scenario: Scenario, specs: Mapping[str, str],
                         ts: TransitionSystem | None = None) -> pd.DataFrame:
    """Plan several specs on one transition system built once (the paper's re-planning remark).

    Returns a DataFrame with, per spec, the LTL time on the cached system and the path length,
    plus the one-off build time.

    Parameters
    ----------
    scenario : Scenario
        The map and regions the specs are planned on.
    specs : dict of str to str
        ``{name: LTL spec}``, planned in this order.
    ts : TransitionSystem, optional
        A transition system of ``scenario`` built already; default: built here (and timed).

    Returns
    -------
    pandas.DataFrame
        One row per spec: ``spec_name``, ``spec``, ``ltl_s_cached`` and ``ltl_s_with_build`` (s),
        ``moves``, ``automaton_states``, ``product_states_explored``; ``attrs["build_s"]`` (s) and
        ``attrs["states"]`` hold the build time and the system's number of states.
    """
    import pandas as pd

    from ..planning.product import plan_reference

    if ts is None:
        ts = build_transition_system(scenario)
    build_s = ts.build_s
    rows = []
    for name, spec in specs.items():
        t1 = time.perf_counter()
        plan = plan_reference(ts, spec)
        rows.append({"spec_name": name, "spec": plan.spec, "ltl_s_cached": time.perf_counter() - t1,
                     "ltl_s_with_build": time.perf_counter() - t1 + build_s, "moves": plan.num_moves,
                     "automaton_states": plan.automaton_states,
                     "product_states_explored": plan.product_states_explored})
    df = pd.DataFrame(rows)
    df.attrs["build_s"] = build_s
    df.attrs["states"] = ts.num_states
    return df


def table1_display(table: pd.DataFrame, times: bool = True) -> pd.DataFrame:
    """Table 1 in the paper's layout, ours beside the paper's (rounded, strings).

    With ``times=False`` our measured seconds are left out (the paper's stay): the layout of the
    committed ``table1.md`` and ``table1.tex``.

    Parameters
    ----------
    table : pandas.DataFrame
        Table 1 as :func:`tlnav_lib.apps.evaluate.table1` returns it (index (map, planner)).
    times : bool
        Include our measured seconds (``T s (ours)``, ``T plan s``, ``T track s``).

    Returns
    -------
    pandas.DataFrame
        One row per (map, planner), every value a string.
    """
    import pandas as pd

    rows = []
    for (m, planner), r in table.iterrows():
        row = {"map": m, "planner": planner, "ρ (ours)": f"{r.rho:.2f}", "ρ (paper)": _fmt(r.rho_paper, 2)}
        if times:
            row["T s (ours)"] = f"{r.T_s:.2f}"
        row["T s (paper)"] = _fmt(r.T_paper_s, 2)
        if times:
            row.update({"T plan s": f"{r.T_plan_s:.3f}", "T track s": f"{r.T_track_s:.2f}"})
        row.update({"J (ours)": _fmt(r.J, 1), "J (paper)": _fmt(r.J_paper, 1),
                    "length m": f"{r.length_m:.1f}", "heading changes": str(int(r.heading_changes))})
        rows.append(row)
    return pd.DataFrame(rows)


def machine_description() -> str:
    """The machine, Python and solver the times were measured with, as one line."""
    cpu = (platform.processor() or "").strip()
    cores = os.cpu_count()
    load = ""
    if hasattr(os, "getloadavg"):
        load = ", load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    parts = [platform.machine() + (f" ({cpu})" if cpu and cpu != platform.machine() else ""),
             f"{cores} logical cores{load}", f"Python {platform.python_version()}",
             "HiGHS through cvxpy"]
    return "Machine: " + ", ".join(parts) + "."


def explain_timings(table: pd.DataFrame, replanning: pd.DataFrame | None, timings: dict | None = None) -> str:
    """Markdown text with every time measured (``timings.md``): Table 1's T beside the paper's, re-planning.

    Parameters
    ----------
    table : pandas.DataFrame
        Table 1 (:func:`tlnav_lib.apps.evaluate.table1`).
    replanning : pandas.DataFrame or None
        :func:`replanning_benchmark`'s result; None leaves the re-planning times out.
    timings : dict of str to float, optional
        Seconds per step of the run (e.g. :attr:`ReproduceResult.timings`), listed at the end.
    """
    lines = ["# Times of this run (regenerated by every run; not committed)", "",
             machine_description(), "The paper: MATLAB 2023b, Gurobi 11, 2.9 GHz, 8 threads, 16 GB; NuSMV.", ""]
    lines.append("T = planning (A* / RRT* search, or the LTL stage: transition system build + Büchi translation + "
                 "product search) + tracking (the MILP, Algorithm 1 rounds and unicycle simulation included), "
                 "wall-clock seconds of one run.")
    lines.append("")
    lines.append(to_markdown(_timing_display(table)))
    if replanning is not None:
        lines.append(f"Re-planning on one cached transition system (Complex map, {replanning.attrs.get('states')} "
                     f"states, built once in {replanning.attrs.get('build_s', 0):.3f} s):")
        lines.append("")
        for r in replanning.itertuples(index=False):
            lines.append(f"- `{r.spec}`: {r.ltl_s_cached * 1e3:.1f} ms cached ({r.ltl_s_with_build * 1e3:.1f} ms "
                         "with the build)")
        lines.append("")
    if timings:
        lines.append("Steps of the run: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()) + ".")
    return "\n".join(lines) + "\n"


def _timing_display(table):
    import pandas as pd

    rows = [{"map": m, "planner": p, "T s (ours)": f"{r.T_s:.2f}", "T s (paper)": _fmt(r.T_paper_s, 2),
             "T plan s": f"{r.T_plan_s:.3f}", "T track s": f"{r.T_track_s:.2f}"}
            for (m, p), r in table.iterrows()]
    return pd.DataFrame(rows)


def _fmt(v, nd):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def to_markdown(df: pd.DataFrame) -> str:
    """A pipe table of a DataFrame of strings (pandas' to_markdown needs tabulate).

    Parameters
    ----------
    df : pandas.DataFrame
        The table (e.g. :func:`table1_display`'s); its columns are the header, its index is left out.
    """
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def to_latex(df: pd.DataFrame, caption: str = "Planner comparison (ours beside the paper's)") -> str:
    """A ``tabular`` of a DataFrame of strings.

    Parameters
    ----------
    df : pandas.DataFrame
        The table (e.g. :func:`table1_display`'s); its columns are the header, its index is left out,
        the first two columns are left-aligned and the others right-aligned.
    caption : str
        The table's caption (LaTeX special characters are escaped).
    """
    def esc(s):
        return (str(s).replace("\\", r"\textbackslash{}").replace("&", r"\&").replace("%", r"\%")
                .replace("_", r"\_").replace("#", r"\#").replace("ρ", r"$\rho$").replace("*", r"$^*$")
                .replace("–", "--"))

    cols = list(df.columns)
    out = [r"\begin{table}[htbp]", r"\centering", rf"\caption{{{esc(caption)}}}",
           r"\begin{tabular}{" + "l" * 2 + "r" * (len(cols) - 2) + "}", r"\hline",
           " & ".join(esc(c) for c in cols) + r" \\", r"\hline"]
    for _, r in df.iterrows():
        out.append(" & ".join(esc(r[c]) for c in cols) + r" \\")
    out += [r"\hline", r"\end{tabular}", r"\end{table}"]
    return "\n".join(out) + "\n"


def explain_differences(table: pd.DataFrame, runs: Mapping[str, Mapping[str, PlannerRun]],
                        replanning: pd.DataFrame | None, scenarios: Mapping[str, Scenario]) -> str:
    """Markdown text that explains every difference between our Table 1 and the paper's.

    Parameters
    ----------
    table : pandas.DataFrame
        Table 1 (:func:`tlnav_lib.apps.evaluate.table1`).
    runs : dict
        ``{map: {planner: PlannerRun}}`` (:attr:`ReproduceResult.runs`); the numbers quoted are
        read from ``table``.
    replanning : pandas.DataFrame or None
        :func:`replanning_benchmark`'s result; None leaves the re-planning section out.
    scenarios : dict of str to Scenario
        The paper scenarios by map key; ``scenarios["complex"].spec`` is quoted.
    """
    t = table
    lines = ["# Table 1: ours beside the paper's, and why they differ", ""]
    lines.append("Ours: solver HiGHS (open source) through cvxpy. The paper: MATLAB 2023b, Gurobi 11, "
                 "2.9 GHz, 8 threads, 16 GB; NuSMV for the symbolic planner.")
    lines.append("")
    lines.append("**Times (T).** Our times change from run to run, so they are not in these committed files: each "
                 "run writes them to `timings.md` and `timings.csv` beside them (with the machine and its load). "
                 "Ours are wall-clock seconds of one run: T = planning (A* / RRT* search, or the "
                 "LTL stage: transition system build + Büchi translation + product search) + tracking (the MILP, "
                 "Algorithm 1 rounds and unicycle simulation included). Our LTL stage is an in-process product "
                 "search in numpy, not a NuSMV process on a cropped grid, hence milliseconds instead of seconds. "
                 "Our MILP has the safety constraints ON (binaries choose safe boxes), solved by HiGHS on 1 thread; "
                 "the authors' published code had them commented out (an LP solved by Gurobi), so their tracking "
                 "is faster per step but carries no guarantee. Our A* is a Python heap A*; RRT* is OMPL's C++ RRT* "
                 "with a Python validity checker and a fixed iteration budget after the first solution.")
    lines.append("")
    lines.append("**ρ.** ρ = min over the samples of the distance (m) to the walls of the non-inflated map. "
                 "The LTL row measures the reference path itself (cell centres); the other rows the MILP-tracked "
                 "trajectories (for A* and RRT* the MILP + A* / MILP + RRT* runs, as the authors reported). Because "
                 "our MILP enforces ρ ≥ ρ_min on every tracked path, A* and RRT* rows are ≥ ρ_min here, while the "
                 "paper's A* rows (1.00, 0.96) sit at or below ρ_min: their tracking LP had no safety constraint and "
                 "A* hugs the inflated walls. The LTL rows differ from the paper's (1.83/1.47) because our maps are "
                 "re-sampled from the published pictures (each cell walls where more than half its area is dark, on the "
                 "picture's own lattice of wall edges; no hand fixes on the Simple map) and the inflation is a "
                 "Euclidean disc measured from cell centres; the paper's value depends on their exact grid and "
                 "distance transform (sampled at cell centres vs. our exact distance to wall squares).")
    lines.append("")
    lines.append("**J.** J = q1 Σ‖u‖₁ + q2 Σ‖y − τ‖₁ with q1 = 7, q2 = 0.4, dt = 1 s (the authors' code; the paper "
                 "text says 0.1 s), one waypoint per time step, so the horizon is each path's number of waypoints. "
                 "Our J also pays for keeping ρ_min (corner cutting is limited to the safe boxes), and our paths "
                 "differ in length from the paper's (re-sampled maps; a shortest LTL path with other tie-breaking "
                 "than NuSMV's counterexample; OMPL's RRT* stream instead of MATLAB's).")
    for m in t.index.get_level_values(0).unique():
        sub = t.loc[m]
        ours = " < ".join(sub["J"].dropna().sort_values().index)
        theirs = " < ".join(sub["J_paper"].dropna().sort_values().index)
        lines.append(f"  {m}: J order ours {ours}; paper {theirs}.")
    lines.append("")
    lines.append("**Specs.** Simple: F g1 & G !obstacle (φ1). Complex: the authors' code ran "
                 f"`{scenarios['complex'].spec}` (all goals, any order); the paper prints F(g1 U (g2 U g3)) & G !obstacle, "
                 "which under standard semantics is equivalent to F g3 & G !obstacle (see the re-planning table); "
                 "the baselines visit the goals in the order of the LTL plan.")
    lines.append("")
    lines.append("Row by row (ours vs paper):")
    lines.append("")
    for (m, planner), r in t.iterrows():
        lines.append(f"- {m} / {planner}: ρ {r.rho:.2f} vs {_fmt(r.rho_paper, 2)}; T (paper) "
                     f"{_fmt(r.T_paper_s, 2)} s; J {_fmt(r.J, 1)} vs {_fmt(r.J_paper, 1)}; length {r.length_m:.1f} m, "
                     f"{int(r.heading_changes)} heading changes.")
    lines.append("")
    if replanning is not None:
        lines.append(f"**Re-planning on one cached transition system** (Complex map, {replanning.attrs.get('states')} "
                     "states, built once; the times are in `timings.md`):")
        lines.append("")
        for r in replanning.itertuples(index=False):
            lines.append(f"- `{r.spec}`: {r.moves} moves, {r.automaton_states} automaton states, "
                         f"{r.product_states_explored} product states explored")
    return "\n".join(lines) + "\n"


def run_all(out_dir: str | Path | None = None, progress: Callable[[str], None] | None = None, *,
            milp_settings: MilpSettings | None = None, rrt_settings: RRTStarSettings | None = None) -> ReproduceResult:
    """Regenerate Figures 1-5 and Table 1 into ``out_dir``.

    Parameters
    ----------
    out_dir : path, optional
        Folder for the figures (PNG, PDF), the NuSMV file and the tables (created if missing);
        default the project's ``figures/`` (:func:`tlnav_lib.io.paths.figures_path`).
    progress : callable, optional
        Called :data:`NUM_STEPS` times with a short text, after each step.
    milp_settings : MilpSettings, optional
    rrt_settings : RRTStarSettings, optional

    Returns
    -------
    ReproduceResult

    Raises
    ------
    MissingDependencyError
        ``ompl`` (the extra ``baselines``, for the RRT* baseline) is not installed; nothing is written.
    """
    from ..planning.nusmv import to_smv

    require_extra("baselines", "tlnav reproduce (RRT*, a baseline of Table 1 and Figures 2-3)")  # before any work
    t_all = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else figures_path()
    out.mkdir(parents=True, exist_ok=True)
    step = progress or (lambda _text: None)
    scenarios = {k: paper_scenario(k) for k in MAPS}
    runs, systems, timings = {}, {}, {}
    for key in MAPS:
        t0 = time.perf_counter()
        sc = scenarios[key]
        systems[key] = build_transition_system(sc)
        names = iter(("LTL", "LTL + MILP", "A*", "RRT*"))
        done: list[str] = []

        def note(_text, key=key, names=names, done=done):
            # evaluate_planners calls this before each planner: report the previous one as done
            if done:
                step(f"{key}: {done[-1]} done")
            done.append(next(names))

        runs[key] = evaluate.evaluate_planners(sc, key, ts=systems[key], milp_settings=milp_settings,
                                              rrt_settings=rrt_settings, progress=note)
        step(f"{key}: {done[-1]} done")
        timings[f"{key}_s"] = time.perf_counter() - t0

    files = []
    t0 = time.perf_counter()
    cx = scenarios["complex"]
    smv = to_smv(systems["complex"], cx.spec, chunk="auto")  # the authors' cropped model
    smv_path = out / "fig1_nusmv_phi2.smv"
    smv_path.write_text(smv)
    files.append(smv_path)
    figs = {
        "fig1_nusmv_phi2": plotting.figure_smv(smv),
        "fig2_simple_planners": plotting.figure_planners(scenarios["simple"], runs["simple"],
                                                         "Path Planners comparison (Simple Map)"),
        "fig3_complex_planners": plotting.figure_planners(cx, runs["complex"], "Path Planners comparison (Complex Map)"),
        "fig4_simple_robustness": plotting.figure_robustness(runs["simple"], scenarios["simple"].controller.rho_min,
                                                             "Safety Robustness (Simple)",
                                                             scenarios["simple"].controller.dt),
        "fig5_complex_robustness": plotting.figure_robustness(runs["complex"], cx.controller.rho_min,
                                                              "Safety Robustness (Complex Map)", cx.controller.dt),
    }
    for stem, fig in figs.items():
        files.extend(plotting.save_figure(fig, out, stem))
    timings["figures_s"] = time.perf_counter() - t0
    step("figures written")

    table = evaluate.table1(runs)
    csv = {"float_format": f"%.{CSV_DECIMALS}f", "lineterminator": "\n"}
    table.drop(columns=list(TIME_COLUMNS)).to_csv(out / "table1.csv", **csv)
    disp = table1_display(table, times=False)
    (out / "table1.md").write_text(to_markdown(disp), encoding="utf-8")
    (out / "table1.tex").write_text(to_latex(disp), encoding="utf-8")
    table[[*TIME_COLUMNS, "T_paper_s"]].to_csv(out / "timings.csv", **csv)
    step("Table 1 written")

    specs = {"authors (any order)": cx.spec, **dict(cx.alt_specs), "g1 only": "F g1 & G !obstacle",
             "g3 then g1": "F(g3 & F g1) & G !obstacle"}
    replanning = replanning_benchmark(cx, specs, ts=systems["complex"])
    replanning.drop(columns=list(REPLANNING_TIME_COLUMNS)).to_csv(out / "replanning.csv", index=False, **csv)
    notes = explain_differences(table, runs, replanning, scenarios)
    (out / "table1_notes.md").write_text(notes, encoding="utf-8")
    files += [out / f for f in TABLE_FILES]
    step("re-planning measured")
    timings["total_s"] = time.perf_counter() - t_all
    timing_notes = explain_timings(table, replanning, timings)
    (out / "timings.md").write_text(timing_notes, encoding="utf-8")
    files += [out / f for f in TIMING_FILES]
    return ReproduceResult(table=table, runs=runs, replanning=replanning, files=tuple(files), notes=notes,
                           timings=timings, timing_notes=timing_notes)
