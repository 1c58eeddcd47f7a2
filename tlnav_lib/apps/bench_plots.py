"""Summary tables and figures of benchmark result rows (``summary.csv``, ``bench_*.png``).

Re-exported by :mod:`tlnav_lib.apps.bench`; the sweep's figures are :func:`tlnav_lib.apps.sweep.plot_sweep`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .bench_jobs import LEGACY_COLUMNS, MILP_PLANNERS, PLANNERS, RESULT_COLUMNS
from .runner import read_results

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["SUMMARY_COLUMNS", "setting_key", "results_frame", "summarize", "write_summary", "plot_bench"]

#: Columns of ``summary.csv``. ``rho_achieved_min_m`` and ``rho_achieved_median_m`` are the least
#: and the median clearance the successful rows achieved (their ``rho_exact``), not the setting
#: ``rho_min`` of ``results.csv``.
SUMMARY_COLUMNS = ("map", "planner", "setting", "tasks", "successes", "success_rate", "time_median_s",
                   "time_q25_s", "time_q75_s", "time_iqr_s", "rho_achieved_min_m", "rho_achieved_median_m",
                   "J_median", "errors")


# ---------------------------------------------------------------------------------- summary
def results_frame(rows: Any) -> pd.DataFrame:
    """Result rows (dicts as read from ``results.csv``, or a DataFrame) as a typed pandas DataFrame:
    numbers as floats (NaN where empty), ``success`` as bool, text columns as strings.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows.
    """
    import pandas as pd

    if hasattr(rows, "columns"):
        df = rows.rename(columns={k: v for k, v in LEGACY_COLUMNS.items() if v not in rows.columns})
    else:
        df = pd.DataFrame([{LEGACY_COLUMNS.get(k, k): v for k, v in r.items()} for r in rows],
                          columns=list(RESULT_COLUMNS))
    for c in ("rho_safety", "rho_margin", "rho_exact", "rho_min", "plan_s", "track_s", "total_s", "J",
              "path_length", "heading_changes", "horizon", "binaries", "mip_gap", "optimal_length", "inflate_radius", "dt", "q1", "q2",
              "goals"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    df["success"] = df["success"].map(lambda v: v is True or str(v).lower() == "true")
    for c in ("error", "message", "setting"):
        df[c] = df[c].astype(object).fillna("").astype(str)
    return df


def setting_key(setting: str) -> tuple:
    """Sort key of a ``setting`` string (``"rho_min=0.5,q1=7"``) by its names and numeric values.

    Parameters
    ----------
    setting : str
        Comma-separated ``name=value`` pairs (empty for no overrides).

    Examples
    --------
    >>> sorted(["q1=20", "q1=7", "q1=1"], key=setting_key)
    ['q1=1', 'q1=7', 'q1=20']
    """
    try:
        return (0, tuple((k, float(v)) for k, v in (part.split("=", 1) for part in str(setting).split(",") if part)), "")
    except ValueError:  # not NAME=NUMBER pairs: after those, as text
        return (1, (), str(setting))


def summarize(rows: Any, by: Sequence[str] = ("map", "planner", "setting")) -> pd.DataFrame:
    """Summary table (pandas DataFrame with :data:`~tlnav_lib.apps.bench_plots.SUMMARY_COLUMNS`) of result rows.

    Per group: tasks, successes, success rate, median and quartiles of ``total_s`` (successes),
    min and median of ``rho_exact`` (successes: ``rho_achieved_min_m``, ``rho_achieved_median_m``),
    median J, and the error types with their counts. Groups are in order of their keys, a
    setting's values as numbers (``q1=7`` before ``q1=20``, :func:`setting_key`).

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows (as read from ``results.csv``).
    by : sequence of str
        The columns to group by.
    """
    import pandas as pd

    df = results_frame(rows)
    out = []
    groups = sorted(df.groupby(list(by), sort=False, dropna=False),
                    key=lambda kg: tuple(setting_key(v) if c == "setting" else (0, (), str(v))
                                         for c, v in zip(by, kg[0] if isinstance(kg[0], tuple) else (kg[0],))))
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        ok = g[g["success"]]
        t = ok["total_s"].dropna()
        q25, q50, q75 = (t.quantile([0.25, 0.5, 0.75]).tolist() if len(t) else [math.nan] * 3)
        errs = g.loc[g["error"] != "", "error"].value_counts()
        rec = dict(zip(by, key))
        rec.update(tasks=len(g), successes=len(ok), success_rate=len(ok) / len(g) if len(g) else math.nan,
                   time_median_s=q50, time_q25_s=q25, time_q75_s=q75, time_iqr_s=q75 - q25,
                   rho_achieved_min_m=ok["rho_exact"].min() if len(ok) else math.nan,
                   rho_achieved_median_m=ok["rho_exact"].median() if len(ok) else math.nan,
                   J_median=ok["J"].median() if len(ok) else math.nan,
                   errors="; ".join(f"{k}: {v}" for k, v in errs.items()))
        out.append(rec)
    cols = list(by) + [c for c in SUMMARY_COLUMNS if c not in by]
    return pd.DataFrame(out, columns=cols)


def write_summary(results_csv: str | Path, out_csv: str | Path | None=None, by: Sequence[str] = ("map", "planner", "setting")) -> Path:
    """Write ``summary.csv`` beside ``results.csv`` (or to ``out_csv``); returns its path.

    Parameters
    ----------
    results_csv : str or Path
        The ``results.csv`` file.
    out_csv : str or Path, optional
        Where to write (default ``summary.csv`` beside ``results_csv``).
    by : sequence of str
        The columns to group by.
    """
    results_csv = Path(results_csv)
    out = Path(out_csv) if out_csv else results_csv.with_name("summary.csv")
    summarize(read_results(results_csv), by).to_csv(out, index=False, float_format="%.6g")
    return out


def _plot_setup(rows, out_dir):
    """Matplotlib (headless backend), the results frame, its successful rows and the output folder."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    df = results_frame(rows)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return plt, df, df[df["success"]], out


def plot_bench(rows: Any, out_dir: str | Path, rho_min: float | None = None) -> list[Path]:
    """The benchmark's figures into ``out_dir``: time CDFs per planner, ρ histograms with the ρ_min
    line, and J of LTL + MILP against A* + MILP per task. Returns the files written.

    Parameters
    ----------
    rows : list of dict or pandas.DataFrame
        Result rows.
    out_dir : str or Path
        Folder for the figures.
    rho_min : float, optional
        The ρ_min line of the histograms, metres (default: the rows' own).
    """
    plt, df, ok, out = _plot_setup(rows, out_dir)
    files = []
    planners = [p for p in PLANNERS if p in set(df["planner"])]
    fig, ax = plt.subplots(figsize=(6, 4))
    for p in planners:
        t = np.sort(ok.loc[ok["planner"] == p, "total_s"].dropna().to_numpy())
        n = int((df["planner"] == p).sum())
        if len(t):
            ax.step(t, np.arange(1, len(t) + 1) / n, where="post", label=f"{p} ({len(t)}/{n})")
    ax.set_xscale("log")
    ax.set_xlabel("plan + track time (s)")
    ax.set_ylabel("fraction of tasks solved")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("time CDF per planner (failures never reach 1)")
    files.append(_save(fig, out / "bench_time_cdf.png"))
    fig, ax = plt.subplots(figsize=(6, 4))
    milp = [p for p in planners if p in MILP_PLANNERS]
    for p in milp:
        r = ok.loc[ok["planner"] == p, "rho_exact"].dropna()
        if len(r):
            ax.hist(r, bins=30, alpha=0.5, label=p)
    lines = sorted(set(df.loc[df["planner"].isin(milp), "rho_min"].dropna())) if rho_min is None else [rho_min]
    for v in lines:
        ax.axvline(v, color="k", ls="--", lw=1)
    ax.set_xlabel("rho: exact min distance to the walls of the flown arcs (m); dashed: rho_min")
    ax.set_ylabel("tasks")
    ax.legend(fontsize=8)
    files.append(_save(fig, out / "bench_rho_hist.png"))
    a = ok[ok["planner"] == "ltl-milp"].set_index(["task_id", "setting"])["J"]
    b = ok[ok["planner"] == "astar-milp"].set_index(["task_id", "setting"])["J"]
    both = a.to_frame("ltl").join(b.to_frame("astar"), how="inner").dropna()
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    if len(both):
        maps = df.drop_duplicates("task_id").set_index("task_id")["map"]
        for m in sorted(set(maps)):
            sel = both[both.index.get_level_values(0).map(maps) == m]
            if len(sel):
                ax.scatter(sel["astar"], sel["ltl"], s=12, label=m)
        lim = [0, float(max(both.max())) * 1.05]
        ax.plot(lim, lim, "k--", lw=1)
        ax.legend(fontsize=8)
    ax.set_xlabel("J, A* + MILP")
    ax.set_ylabel("J, LTL + MILP")
    ax.set_title("J per task (dashed: equal)")
    files.append(_save(fig, out / "bench_J_ltl_vs_astar.png"))
    return files


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
