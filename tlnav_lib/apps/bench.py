"""Benchmarks on real maps and parameter sweeps, run on Dask (``tlnav bench``, ``tlnav sweep``).

The pieces, in the order a run uses them:

* **Tasks** (:class:`Task`, :mod:`~tlnav_lib.apps.bench_tasks`): plain data, a start, ``k`` goal
  boxes and a spec on one map file. :func:`generate_tasks` draws them seeded from any map (all in
  the start's connected component of the inflated map); :func:`scen_tasks` reads the single-goal
  problems of a MovingAI ``.scen`` file. :func:`write_task_files` saves each as
  ``DIR/tasks/TASK_ID.toml`` (the map referenced by a relative path), so any row can be re-run alone
  with ``tlnav plan``.
* **Jobs** (:class:`Job`, :mod:`~tlnav_lib.apps.bench_jobs`): one (task, planner, settings) triple;
  :func:`run_job` runs it and returns one result row (a dict of ``RESULT_COLUMNS``). Every error
  becomes a row: the error type and its message.
* **The runner** (:func:`run_jobs`, :mod:`~tlnav_lib.apps.runner`): submits the jobs to a Dask
  ``distributed`` cluster (:func:`open_client`: a ``LocalCluster`` with one single-threaded worker
  process per core, or an existing scheduler) and appends each row to ``DIR/results.csv`` as soon as
  it arrives, so an interrupted run resumes where it stopped (:func:`done_keys`). A worker that dies
  mid-task is replaced and its task retried by Dask; a task that keeps killing workers is recorded
  as a ``KilledWorker`` row.
* **Summary and plots** (:mod:`~tlnav_lib.apps.bench_plots`): :func:`summarize` (per map x planner,
  or per setting for sweeps), :func:`plot_bench`; the sweep's jobs and figures (:func:`sweep_jobs`,
  :func:`plot_sweep`) are in :mod:`~tlnav_lib.apps.sweep`.

ρ is re-measured for every row by :func:`exact_clearance`, a brute-force distance from densely
sampled points of the flown ZOH arcs to the wall squares and the map's edge, which uses neither
the MILP's numbers nor :meth:`~tlnav_lib.world.maps.GridMap.signed_distance`.

The library never prints; ``progress`` callbacks let the command line show a bar. Every name is
importable from this module.
"""

from __future__ import annotations

import tomllib  # noqa: F401 - kept importable here (tests read task files with bench.tomllib)

from .bench_jobs import (
    ARC_SAMPLES,
    LEGACY_COLUMNS,
    MILP_PLANNERS,
    PLANNERS,
    RESULT_COLUMNS,
    Job,
    exact_clearance,
    make_jobs,
    rrt_settings,
    run_job,
)
from .bench_plots import SUMMARY_COLUMNS, plot_bench, results_frame, summarize, write_summary
from .bench_tasks import (
    BENCH_RHO_MIN,
    SPEC_KINDS,
    BenchError,
    Task,
    generate_tasks,
    read_scen,
    scen_tasks,
    task_from_scenario_file,
    task_scenario_doc,
    task_to_toml,
    write_task_files,
)
from .runner import RunReport, _csv_value, done_keys, open_client, read_results, run_jobs  # noqa: F401 - _csv_value: tests
from .sweep import parse_grid, plot_sweep, sweep_jobs

__all__ = [
    "PLANNERS", "SPEC_KINDS", "BENCH_RHO_MIN", "RESULT_COLUMNS", "SUMMARY_COLUMNS", "Task", "Job", "BenchError",
    "generate_tasks", "scen_tasks", "read_scen", "task_scenario_doc", "task_to_toml", "write_task_files",
    "make_jobs", "sweep_jobs", "parse_grid", "run_job", "exact_clearance", "open_client", "run_jobs",
    "done_keys", "read_results", "results_frame", "task_from_scenario_file", "summarize", "write_summary",
    "plot_bench", "plot_sweep", "RunReport", "MILP_PLANNERS", "rrt_settings", "LEGACY_COLUMNS", "ARC_SAMPLES",
]
