"""The resumable Dask runner shared by ``tlnav bench`` and ``tlnav sweep``.

:func:`run_jobs` submits the jobs to a Dask ``distributed`` cluster (:func:`open_client`: a
``LocalCluster`` with one single-threaded worker process per core, or an existing scheduler) and
appends each row to ``DIR/results.csv`` as soon as it arrives, so an interrupted run resumes where
it stopped (:func:`done_keys`). Re-exported by :mod:`tlnav_lib.apps.bench`.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .bench_jobs import LEGACY_COLUMNS, RESULT_COLUMNS, Job, _empty_row, run_job
from .bench_tasks import BenchError, require_extra

__all__ = ["open_client", "read_results", "done_keys", "RunReport", "run_jobs"]

# ---------------------------------------------------------------------------------- runner
@contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A Dask ``distributed.Client``: to ``scheduler`` (an address such as ``tcp://host:8786``) or to
    a new ``LocalCluster`` with ``workers`` worker processes (default one per core) of one thread
    each, closed on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running Dask scheduler.
    workers : int, optional
        Worker processes of the new LocalCluster (default one per core).
    """
    require_extra("bench", "the benchmark runner (tlnav bench, tlnav sweep)")
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except (ValueError, TypeError, OSError) as e:  # a malformed address, nothing listening there, a timeout
            raise BenchError(f"cannot connect to the Dask scheduler {scheduler!r}: {' '.join(str(e).split())}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = int(workers) if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise BenchError(f"--workers must be at least 1, got {workers}")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR, scheduler_port=0)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def read_results(path: str | Path) -> list[dict]:
    """Rows of a ``results.csv`` (strings as written; an incomplete last line is ignored).

    Parameters
    ----------
    path : str or Path
        The ``results.csv`` file.
    """
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(text.splitlines()))
    return [{LEGACY_COLUMNS.get(k, k): v for k, v in r.items()} for r in rows if r.get("worker") is not None]


def done_keys(path: str | Path) -> set:
    """``(task_id, planner, setting)`` of the rows already in ``results.csv``.

    Parameters
    ----------
    path : str or Path
        The ``results.csv`` file (missing: no rows).
    """
    return {(r["task_id"], r["planner"], r["setting"]) for r in read_results(path)}


def _open_results(path: Path):
    """``results.csv`` opened for appending (header written if new, a torn last line cut off)."""
    if path.is_file():
        text = path.read_bytes()
        if text and not text.endswith(b"\n"):
            with open(path, "r+b") as f:
                f.truncate(text.rfind(b"\n") + 1)
    if path.is_file() and path.stat().st_size:
        with open(path, encoding="utf-8") as f:
            header = f.readline().rstrip("\r\n").split(",")
        if header != list(RESULT_COLUMNS):  # written by an older version (LEGACY_COLUMNS): new header
            _rewrite(path, read_results(path))
    new = not path.is_file() or path.stat().st_size == 0
    out = open(path, "a", newline="", encoding="utf-8")
    w = csv.DictWriter(out, fieldnames=RESULT_COLUMNS, extrasaction="ignore")
    if new:
        w.writeheader()
        out.flush()
    return out, w


def _drop_failed(results: Path, keys: set) -> None:
    """Rewrite ``results.csv`` without the failed rows whose key is in ``keys`` (atomically)."""
    rows = [r for r in read_results(results)
            if r["success"] == "True" or (r["task_id"], r["planner"], r["setting"]) not in keys]
    _rewrite(results, rows)


def _rewrite(results: Path, rows: list) -> None:
    """Write ``rows`` (dicts as read) as ``results.csv`` with today's header (atomically)."""
    tmp = results.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=RESULT_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, results)


def _csv_value(v):
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return "" if v is None else v


@dataclass
class RunReport:
    """What :func:`run_jobs` did.

    Attributes
    ----------
    results : Path
        The ``results.csv`` file.
    submitted, skipped : int
        Jobs run now, and jobs skipped because their rows were already there.
    failed : int
        Rows written now whose ``success`` is False.
    wall_s : float
        Seconds from the first submission to the last row.
    workers : int
        Workers of the cluster when the run started.
    """

    results: Path
    submitted: int = 0
    skipped: int = 0
    failed: int = 0
    wall_s: float = 0.0
    workers: int = 0
    rows: list = field(default_factory=list)


def run_jobs(jobs: Sequence[Job], out_dir: str | Path, *, client: Any=None, scheduler: str | None = None,
             workers: int | None = None, progress: Callable | None = None, retry_failed: bool = False) -> RunReport:
    """Run ``jobs`` on Dask, appending each row to ``out_dir/results.csv`` as soon as it finishes.

    Jobs whose rows are already in the file are skipped (resume). A job that fails with an
    exception on the worker side (``KilledWorker`` after Dask's retries, a lost connection) is
    written as a failed row with that error, so the run always ends with one row per job.

    Parameters
    ----------
    jobs : sequence of Job
    out_dir : path
        Folder of ``results.csv`` (created).
    client : distributed.Client, optional
        Use this client; else :func:`open_client` with ``scheduler`` and ``workers``.
    scheduler : str, optional
    workers : int, optional
    progress : callable, optional
        ``progress(done, total, row)`` after each row (``row`` None once at the start).
    retry_failed : bool
        Drop the failed rows of these jobs from ``results.csv`` first, so they run again.

    Returns
    -------
    RunReport
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.csv"
    keys = set()
    unique = []
    for j in jobs:
        if j.key not in keys:
            keys.add(j.key)
            unique.append(j)
    if retry_failed and results.is_file():
        _drop_failed(results, keys)
    done = done_keys(results)
    todo = [j for j in unique if j.key not in done]
    report = RunReport(results=results, skipped=len(unique) - len(todo), submitted=len(todo))
    note = progress or (lambda *_: None)
    note(0, len(todo), None)
    if not todo:
        return report
    if client is None:
        with open_client(scheduler, workers) as c:
            return _run_on(c, todo, results, report, note)
    return _run_on(client, todo, results, report, note)


def _run_on(client, todo, results: Path, report: RunReport, note) -> RunReport:
    from distributed import as_completed

    from ..world.maps import load_movingai_map

    report.workers = len(client.scheduler_info().get("workers", {}))
    maps: dict = {}
    for j in todo:
        k = (j.task.map_path, j.task.cell_size)
        if k not in maps:
            maps[k] = load_movingai_map(*k) if j.task.scenario_file is None else None
    t0 = time.perf_counter()
    futures = {}
    for j in todo:
        fut = client.submit(run_job, j, maps[(j.task.map_path, j.task.cell_size)], pure=False,
                            key=f"tlnav-{j.task.task_id}-{j.planner}-{j.setting_id}-{time.time_ns()}")
        futures[fut] = j
    f, w = _open_results(results)
    try:
        for n, fut in enumerate(as_completed(futures), start=1):
            j = futures[fut]
            try:
                row = fut.result()
            except Exception as e:  # noqa: BLE001 - the worker died, or the task could not run
                row = _empty_row(j)
                row["error"], row["message"] = type(e).__name__, " ".join(str(e).split())[:500]
                row["worker"] = ""
            w.writerow({k: _csv_value(row.get(k)) for k in RESULT_COLUMNS})
            f.flush()
            os.fsync(f.fileno())
            report.rows.append(row)
            report.failed += not row["success"]
            fut.release()
            note(n, len(todo), row)
    finally:
        f.close()
    report.wall_s = time.perf_counter() - t0
    return report
