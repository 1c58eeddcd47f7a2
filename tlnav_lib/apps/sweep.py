"""Parameter sweeps (``tlnav sweep``): one task, a grid of controller settings, and their figures.

The jobs run on the same resumable runner as a benchmark (:func:`tlnav_lib.apps.runner.run_jobs`).
Re-exported by :mod:`tlnav_lib.apps.bench`.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any, Sequence

from .bench_jobs import Job, _check_planners
from .bench_plots import _plot_setup, _save
from .bench_tasks import BenchError, Task

__all__ = ["parse_grid", "sweep_jobs", "plot_sweep"]

def parse_grid(text: str, name: str) -> list[float]:
    """Values of a sweep option: ``a:b:step`` (``b`` included) or ``v1,v2,...``.

    Parameters
    ----------
    text : str
        The option's value.
    name : str
        The option's name (for the error message).
    """
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            a, b, s = parts
            m = int(math.floor((b - a) / s + 1e-9))
            vals = [round(a + k * s, 12) for k in range(m + 1)]
        else:
            vals = [float(p) for p in text.split(",") if p.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
    except ValueError:
        raise BenchError(f"--{name.replace('_', '-')} {text!r}: expected START:STOP:STEP (STEP > 0, STOP >= START) "
                         "or a comma-separated list of numbers") from None
    return vals


def sweep_jobs(task: Task, grid: dict, planners: Sequence[str] = ("ltl-milp",),
               time_limit_s: float | None = None, milp_time_limit_s: float | None = None) -> list[Job]:
    """One job per point of the grid ``{setting: [values]}`` (e.g. ``rho_min``, ``q1``, ``q2``, ``dt``) and planner.

    Parameters
    ----------
    task : Task
        The one task swept.
    grid : dict str -> list of float
        Values of each swept setting.
    planners : sequence of str
        Planner names from ``PLANNERS``.
    time_limit_s : float, optional
        Per-job time limit, seconds.
    milp_time_limit_s : float, optional
        HiGHS limit per MILP solve, seconds (default ``time_limit_s``; see :class:`Job`).
    """
    planners = _check_planners(planners)
    known = {"rho_min", "q1", "q2", "dt", "u_max", "v_max"}
    for k in grid:
        if k not in known:
            raise BenchError(f"cannot sweep {k!r}; sweepable settings: {', '.join(sorted(known))}")
    names = [k for k in grid if grid[k]]
    jobs = []
    for values in itertools.product(*(grid[k] for k in names)):
        setting = tuple(zip(names, (float(v) for v in values)))
        for p in planners:
            jobs.append(Job(task, p, setting, time_limit_s, milp_time_limit_s))
    return jobs


def plot_sweep(rows: Any, out_dir: str | Path) -> list[Path]:
    """The sweep's figures into ``out_dir``: J and time against ρ_min per (q1, q2), the ρ/J
    trade-off, and where the MILP fails (and with which error). Returns the files written.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows of a sweep.
    out_dir : str or Path
        Folder for the figures.
    """
    plt, df, ok, out = _plot_setup(rows, out_dir)
    files = []
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for (q1, q2, dt), g in ok.groupby(["q1", "q2", "dt"]):
        g = g.sort_values("rho_min")
        lab = f"q1={q1:g}, q2={q2:g}, dt={dt:g}"
        a1.plot(g["rho_min"], g["J"], "o-", ms=3, label=lab)
        a2.plot(g["rho_min"], g["total_s"], "o-", ms=3, label=lab)
    a1.set_xlabel("rho_min (m)")
    a1.set_ylabel("J")
    a2.set_xlabel("rho_min (m)")
    a2.set_ylabel("plan + track time (s)")
    a1.legend(fontsize=7)
    files.append(_save(fig, out / "sweep_J_time_vs_rho_min.png"))
    fig, ax = plt.subplots(figsize=(5, 4))
    sc = ax.scatter(ok["rho_exact"], ok["J"], c=ok["rho_min"], s=14, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="rho_min (m)")
    ax.set_xlabel("rho achieved (m, exact)")
    ax.set_ylabel("J")
    ax.set_title("rho / J trade-off")
    files.append(_save(fig, out / "sweep_rho_J_tradeoff.png"))
    fig, ax = plt.subplots(figsize=(6, 4))
    df = df.assign(weights=[f"q1={a:g},q2={b:g},dt={c:g}" for a, b, c in zip(df["q1"], df["q2"], df["dt"])])
    ws = sorted(set(df["weights"]))
    for err, g in df.groupby(df["error"].replace("", "solved")):
        ax.scatter(g["rho_min"], [ws.index(w) for w in g["weights"]], label=err, s=30,
                   marker="o" if err == "solved" else "x")
    ax.set_yticks(range(len(ws)), ws, fontsize=7)
    ax.set_xlabel("rho_min (m)")
    ax.set_title("where the MILP stops being solvable, and why")
    ax.legend(fontsize=7)
    files.append(_save(fig, out / "sweep_failures.png"))
    return files
