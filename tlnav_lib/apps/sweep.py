"""Parameter sweeps (``tlnav sweep``): one task, a grid of controller settings, and their figures.

The jobs run on the same resumable runner as a benchmark (:func:`tlnav_lib.apps.runner.run_jobs`).
Re-exported by :mod:`tlnav_lib.apps.bench`.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any, Sequence

from .bench_jobs import MAX_ROWS, Job, _check_planners, check_row_count
from .bench_plots import _plot_setup, _save
from .bench_tasks import BenchError, Task

__all__ = ["parse_grid", "grid_extent", "sweep_jobs", "plot_sweep"]

def _read_grid(text: str, name: str) -> tuple[float, float, int] | list[float]:
    """A sweep option's text as ``(start, step, count)`` for a range, or the listed values."""
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or not all(math.isfinite(v) for v in parts) or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            a, b, s = parts
            steps = (b - a) / s + 1e-9
            if not math.isfinite(steps):
                raise ValueError
            return a, s, int(math.floor(steps)) + 1
        vals = [float(p) for p in text.split(",") if p.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
        return vals
    except ValueError:
        raise BenchError(f"--{name.replace('_', '-')} {text!r}: expected START:STOP:STEP (finite numbers, STEP > 0, "
                         "STOP >= START) or a comma-separated list of finite numbers") from None


def grid_extent(text: str, name: str) -> tuple[int, float, float]:
    """How many values a sweep option's text gives, and the least and the largest, without making them.

    Parameters
    ----------
    text : str
        The option's value (:func:`parse_grid`).
    name : str
        The option's name (for the error message).

    Examples
    --------
    >>> grid_extent("0:1000:0.001", "rho_min")
    (1000001, 0.0, 1000.0)
    """
    g = _read_grid(text, name)
    if isinstance(g, list):
        return len(g), min(g), max(g)
    a, s, n = g
    return n, a, round(a + (n - 1) * s, 12)


def parse_grid(text: str, name: str, max_values: int | None = MAX_ROWS) -> list[float]:
    """Values of a sweep option: ``a:b:step`` (``b`` included) or ``v1,v2,...``.

    Every value must be a finite number, a range's step positive; a range of more than
    ``max_values`` values is refused with its size before one value is made.

    Parameters
    ----------
    text : str
        The option's value.
    name : str
        The option's name (for the error message).
    max_values : int, optional
        Most values (default :data:`~tlnav_lib.apps.bench_jobs.MAX_ROWS`; None: no limit).

    Examples
    --------
    >>> parse_grid("0.5:1:0.25", "rho_min")
    [0.5, 0.75, 1.0]
    >>> parse_grid("0:inf:1", "q2")
    Traceback (most recent call last):
    ...
    tlnav_lib.apps.bench_tasks.BenchError: --q2 '0:inf:1': expected START:STOP:STEP (finite numbers, ...
    """
    g = _read_grid(text, name)
    if isinstance(g, list):
        return g
    a, s, n = g
    check_row_count(n, max_values, f"--{name.replace('_', '-')} {str(text).strip()!r}")
    return [round(a + k * s, 12) for k in range(n)]


def sweep_jobs(task: Task, grid: dict, planners: Sequence[str] = ("ltl-milp",),
               time_limit_s: float | None = None, milp_time_limit_s: float | None = None,
               max_rows: int | None = MAX_ROWS) -> list[Job]:
    """One job per point of the grid ``{setting: [values]}`` (e.g. ``rho_min``, ``q1``, ``q2``, ``dt``) and planner.

    Parameters
    ----------
    task : Task
        The one task swept.
    grid : dict str -> list of float
        Values of each swept setting.
    planners : sequence of str
        Planner names from :data:`~tlnav_lib.apps.bench_jobs.PLANNERS`.
    time_limit_s : float, optional
        Per-job time limit, seconds.
    milp_time_limit_s : float, optional
        HiGHS limit per MILP solve, seconds (default ``time_limit_s``; see :class:`Job`).
    max_rows : int, optional
        Most jobs (default :data:`~tlnav_lib.apps.bench_jobs.MAX_ROWS`; None: no limit): a larger
        grid is refused with its size (:func:`~tlnav_lib.apps.bench_jobs.check_row_count`).
    """
    planners = _check_planners(planners)
    known = {"rho_min", "q1", "q2", "dt", "u_max", "v_max"}
    for k in grid:
        if k not in known:
            raise BenchError(f"cannot sweep {k!r}; sweepable settings: {', '.join(sorted(known))}")
    names = [k for k in grid if grid[k]]
    sizes = [len(grid[k]) for k in names]
    check_row_count(math.prod(sizes) * len(planners), max_rows,
                    f"the sweep ({' x '.join(f'{n} {k}' for n, k in zip(sizes, names))} values x {len(planners)} "
                    f"planner{'s' if len(planners) > 1 else ''})")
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
    ws = [f"q1={a:g},q2={b:g},dt={c:g}" for a, b, c in sorted(set(zip(df["q1"], df["q2"], df["dt"])))]  # by value
    for err, g in df.groupby(df["error"].replace("", "solved")):
        ax.scatter(g["rho_min"], [ws.index(w) for w in g["weights"]], label=err, s=30,
                   marker="o" if err == "solved" else "x")
    ax.set_yticks(range(len(ws)), ws, fontsize=7)
    ax.set_xlabel("rho_min (m)")
    ax.set_title("where the MILP stops being solvable, and why")
    ax.legend(fontsize=7)
    files.append(_save(fig, out / "sweep_failures.png"))
    return files
