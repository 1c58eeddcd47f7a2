"""``tlnav bench`` / ``tlnav sweep`` (issue 12): tasks, rows, resume and killed workers on a real
Dask LocalCluster, and the MovingAI ``.scen`` oracle for A*.

The cluster tests use one module-wide ``LocalCluster`` (2 single-threaded worker processes) and a
small generated map, so each stays within a few seconds of MILP work.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tlnav_lib.apps import bench
from tlnav_lib.apps.cli import main
from tlnav_lib.io.paths import data_path
from tlnav_lib.io.scenario_toml import load_scenario

pytest.importorskip("distributed")

MOVINGAI = data_path("maps", "movingai")
#: Columns that must be equal between two runs of the same row (times and worker differ).
STABLE = ("success", "error", "spec_satisfied", "path_length", "horizon", "binaries", "J", "rho_exact")


def _small_map(path: Path) -> Path:
    """A 24 x 24 MovingAI map: open floor, a 4 x 8 block and a short wall (MILP rows take ~0.3 s)."""
    rows = [["."] * 24 for _ in range(24)]
    for y in range(8, 16):
        for x in range(10, 14):
            rows[y][x] = "@"
    for x in range(3, 8):
        rows[4][x] = "@"
    path.write_text("type octile\nheight 24\nwidth 24\nmap\n" + "\n".join("".join(r) for r in rows) + "\n")
    return path


def _tasks(map_path, n=4, **kw):
    return bench.generate_tasks(map_path, n, goals=2, region_size=2, min_spacing=8, inflate_radius=0.5, rho_min=0.25, **kw)


@pytest.fixture(scope="module")
def small_map(tmp_path_factory) -> Path:
    return _small_map(tmp_path_factory.mktemp("maps") / "small.map")


@pytest.fixture(scope="module")
def client():
    """A real LocalCluster through :func:`bench.open_client` (2 worker processes, 1 thread each)."""
    with bench.open_client(workers=2) as c:
        c.wait_for_workers(2, timeout=60)
        yield c


def _stable(row):
    out = {}
    for k in STABLE:
        v = row.get(k)
        if k in ("path_length", "J", "rho_exact"):
            out[k] = None if v in (None, "") else round(float(v), 6)
        elif k in ("horizon", "binaries"):
            out[k] = None if v in (None, "") else int(float(v))
        else:
            out[k] = str(v)
    return out


def _by_key(rows):
    return {(r["task_id"], r["planner"], r["setting"]): r for r in rows}


# ---------------------------------------------------------------------------------- tasks
def test_generated_tasks_are_seeded_plannable_and_rerunnable(small_map, tmp_path):
    tasks = _tasks(small_map, 5, seed=3)
    assert [t.task_id for t in _tasks(small_map, 2, seed=3)] == [t.task_id for t in tasks[:2]]
    assert _tasks(small_map, 2, seed=3) == tasks[:2]  # task i depends on (seed, i) only
    assert _tasks(small_map, 2, seed=4) != tasks[:2]
    files = bench.write_task_files(tasks, tmp_path)
    assert [f.name for f in files] == [f"{t.task_id}.toml" for t in tasks]
    for t, f in zip(tasks, files):
        s = load_scenario(f)  # the map is referenced by a relative path
        assert s.spec == "F g1 & F g2 & G !obstacle"
        inf = s.inflated_map
        boxes = [s.regions[n].box for n, _ in t.regions]
        # every goal box: all its cells free on the inflated map, spacing respected
        for b in boxes:
            cells = inf.cells_in_box(b)
            assert len(cells) == 4 and not inf.occupied[cells[:, 0], cells[:, 1]].any()
        centres = [np.array(b.center) for b in boxes] + [np.array(s.start)]
        assert min(np.hypot(*(a - c)) for i, a in enumerate(centres) for c in centres[i + 1:]) >= 4.0 - 1e-9
    # any row can be re-run alone with tlnav plan
    assert main(["plan", str(files[0]), "--stage", "ltl", "--out", str(tmp_path / "r.json")]) == 0


def test_spec_kinds_and_patrol_is_ltl_only(small_map):
    ordered = _tasks(small_map, 1, kind="ordered")[0]
    assert ordered.spec == "F(g1 & F g2) & G !obstacle"
    three = bench.generate_tasks(small_map, 1, goals=3, region_size=2, min_spacing=6, inflate_radius=0.5, kind="ordered")[0]
    assert three.spec == "F(g1 & F(g2 & F g3)) & G !obstacle"
    patrol = _tasks(small_map, 1, kind="patrol")[0]
    assert patrol.spec == "G F g1 & G F g2 & G !obstacle"
    jobs = bench.make_jobs([patrol, ordered], ["ltl-milp", "ltl"])
    assert [(j.task.kind, j.planner) for j in jobs] == [("patrol", "ltl"), ("ordered", "ltl-milp"), ("ordered", "ltl")]
    row = bench.run_job(jobs[0])
    assert row["success"] and row["spec_satisfied"] is True, row


def test_read_scen_matches_the_file_format():
    rows = bench.read_scen(MOVINGAI / "ost003d-random-1.scen")
    assert len(rows) == 1000
    assert rows[0] == {"bucket": 75, "map": "ost003d.map", "width": 194, "height": 194, "start_x": 131,
                       "start_y": 50, "goal_x": 129, "goal_y": 95, "optimal_length": 301.63455963}
    t = bench.scen_tasks(MOVINGAI / "ost003d-random-1.scen", limit=1)[0]
    # x is the column; y counts rows from the top, our j from the bottom
    assert t.start == (131.5, 194 - 1 - 50 + 0.5) and t.regions[0][1] == (129.0, 130.0, 98.0, 99.0)


def test_bad_arguments_exit_2(small_map, tmp_path, capsys):
    out = str(tmp_path / "o")
    assert main(["bench", "--map", str(small_map), "--planners", "dijkstra", "--out", out]) == 2
    assert "unknown planner 'dijkstra'" in capsys.readouterr().err
    assert main(["bench", "--map", str(tmp_path / "nope.map"), "--out", out]) == 2
    assert main(["bench", "--out", out]) == 2
    bad = tmp_path / "bad.scen"
    bad.write_text("version 1\n1\tx.map\t3\n")
    assert main(["bench", "--scen", str(bad), "--out", out]) == 2
    assert "line 2: expected 9 tab-separated fields" in capsys.readouterr().err
    scen = tmp_path / "s.toml"
    scen.write_text(bench.task_to_toml(_tasks(small_map, 1)[0]))
    with pytest.raises(SystemExit) as e:  # refused by the parser: argparse's exit 2
        main(["sweep", str(scen), "--rho-min", "1:0.5:0.1", "--out", out])
    assert e.value.code == 2 and "START:STOP:STEP" in capsys.readouterr().err
    assert main(["sweep", str(scen), "--out", out]) == 2
    with pytest.raises(SystemExit) as e:
        main(["bench", "--tasks", "x"])
    assert e.value.code == 2


def test_parse_grid():
    assert bench.parse_grid("0.5:2.0:0.25", "rho_min") == [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    assert bench.parse_grid("1,7,20", "q1") == [1.0, 7.0, 20.0]
    assert bench.parse_grid("3", "q1") == [3.0]


def test_exact_clearance_against_brute_force(small_map):
    """Oracle: the distance to every wall square and to the map's edge, by plain loops."""
    from tlnav_lib.world.maps import load_movingai_map

    gm = load_movingai_map(small_map)
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 24, size=(60, 2))
    pts = pts[~gm.occupied[gm.cells_of(pts)[:, 0], gm.cells_of(pts)[:, 1]]]
    walls = [(i, j) for i in range(gm.nx) for j in range(gm.ny) if gm.occupied[i, j]]
    for p in pts:
        brute = min([p[0], 24 - p[0], p[1], 24 - p[1]]
                    + [math.hypot(max(i - p[0], 0, p[0] - i - 1), max(j - p[1], 0, p[1] - j - 1)) for i, j in walls])
        assert bench.exact_clearance(gm, p[None]) == pytest.approx(brute, abs=1e-12)
    assert bench.exact_clearance(gm, pts) == pytest.approx(float(gm.signed_distance(pts).min()), abs=1e-9)


def test_summary_numbers():
    rows = [dict.fromkeys(bench.RESULT_COLUMNS, "") | {"map": "m", "planner": "ltl-milp", "task_id": f"t{k}",
                                                       "success": str(k < 4), "total_s": str(k + 1.0),
                                                       "rho_exact": str(0.5 + k), "J": str(10.0 * k),
                                                       "error": "" if k < 4 else "InfeasibleError"}
            for k in range(5)]
    s = bench.summarize(rows).iloc[0]
    assert (s.tasks, s.successes, s.success_rate) == (5, 4, 0.8)
    assert s.time_median_s == np.median([1, 2, 3, 4]) and s.time_iqr_s == pytest.approx(3.25 - 1.75)
    assert s.rho_achieved_min_m == 0.5 and s.rho_achieved_median_m == 2.0 and s.J_median == 15.0
    assert s.errors == "InfeasibleError: 1"


# ---------------------------------------------------------------------------------- on Dask
@pytest.mark.slow
def test_rows_on_the_cluster_equal_rows_run_alone(small_map, tmp_path, client):
    """Each row checked: exact clearance >= rho_min on every success, the spec verdict, and the same
    numbers as running the job in this process."""
    jobs = bench.make_jobs(_tasks(small_map, 2), ["ltl-milp", "astar-milp", "ltl"])
    rep = bench.run_jobs(jobs, tmp_path, client=client)
    assert (rep.submitted, rep.skipped, rep.workers) == (6, 0, 2)
    rows = bench.read_results(tmp_path / "results.csv")
    assert sorted(_by_key(rows)) == sorted(j.key for j in jobs)
    for j in jobs[:2]:
        alone = bench.run_job(j)
        assert _stable(alone) == _stable(_by_key(rows)[j.key]), j.key
    for r in rows:
        assert r["success"] == "True", r
        need = 0.25 if r["planner"] != "ltl" else 0.5
        assert float(r["rho_exact"]) >= need - 1e-6 and r["spec_satisfied"] == "True"
    again = bench.run_jobs(jobs, tmp_path, client=client)
    assert (again.submitted, again.skipped) == (0, 6)  # resume: nothing left to do
    summary = bench.write_summary(tmp_path / "results.csv")
    assert bench.summarize(rows).shape[0] == 3 and summary.is_file()
    files = bench.plot_bench(rows, tmp_path / "plots")
    assert all(f.stat().st_size > 0 for f in files) and len(files) == 3


@pytest.mark.slow  # starts the module's LocalCluster (the cluster tests are all slow)
def test_a_failed_task_is_a_row(small_map, tmp_path, client):
    tasks = _tasks(small_map, 1)
    rows = bench.run_jobs(bench.sweep_jobs(tasks[0], {"rho_min": [0.25, 3.0]}), tmp_path, client=client).rows
    bad = _by_key(rows)[(tasks[0].task_id, "ltl-milp", "rho_min=3")]
    assert bad["success"] is False and bad["error"] == "InfeasibleError" and "rho_min" in bad["message"]
    assert _by_key(rows)[(tasks[0].task_id, "ltl-milp", "rho_min=0.25")]["success"] is True
    jobs = bench.sweep_jobs(tasks[0], {"rho_min": [0.25, 3.0]})
    assert bench.run_jobs(jobs, tmp_path, client=client).submitted == 0
    retry = bench.run_jobs(jobs, tmp_path, client=client, retry_failed=True)
    assert (retry.submitted, retry.skipped, retry.failed) == (1, 1, 1)
    assert len(bench.read_results(tmp_path / "results.csv")) == 2


@pytest.mark.slow  # starts the module's LocalCluster (the cluster tests are all slow)
def test_killed_worker_does_not_stop_the_run(small_map, tmp_path, client):
    """SIGKILL a worker process while it runs a task: Dask retries the task elsewhere and the run ends
    with one row per job, equal to the rows of an undisturbed run."""
    jobs = bench.make_jobs(_tasks(small_map, 4, seed=11), ["ltl-milp"])
    reference = {j.key: _stable(bench.run_job(j)) for j in jobs}
    pids = client.run(os.getpid)
    box = {}
    th = threading.Thread(target=lambda: box.update(rep=bench.run_jobs(jobs, tmp_path, client=client)))
    th.start()
    victim = None
    t_end = time.time() + 20
    while victim is None and time.time() < t_end:
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            victim = busy[0]
        else:
            time.sleep(0.05)
    assert victim is not None, "no task started"
    os.kill(pids[victim], signal.SIGKILL)
    th.join(timeout=60)
    assert not th.is_alive()
    rows = bench.read_results(tmp_path / "results.csv")
    assert len(rows) == len(jobs)
    assert {k: _stable(r) for k, r in _by_key(rows).items()} == reference
    client.wait_for_workers(2, timeout=30)  # the nanny restarts the killed worker


def _cli(*args):
    return [sys.executable, "-m", "tlnav_lib", *map(str, args)]


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_same_rows(small_map, tmp_path, client):
    """Kill ``tlnav bench`` (SIGKILL) once a few rows are written; the same command then finishes the
    rest, and the rows equal those of an uninterrupted run (computed alone, job by job)."""
    out = tmp_path / "run"
    args = _cli("bench", "--map", small_map, "--tasks", 3, "--goals", 2, "--region-size", 2, "--min-spacing", 8,
                "--inflate", 0.5, "--rho-min", 0.25, "--planners", "ltl-milp,astar-milp", "--seed", 5,
                "--out", out, "--scheduler", client.scheduler.address, "--no-plots")
    jobs = bench.make_jobs(bench.generate_tasks(small_map, 3, goals=2, region_size=2, min_spacing=8, inflate_radius=0.5,
                                                rho_min=0.25, seed=5), ["ltl-milp", "astar-milp"])
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    results = out / "results.csv"
    t_end = time.time() + 25
    while time.time() < t_end and len(bench.read_results(results)) < 2 and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = len(bench.read_results(results))
    assert 1 <= partial < len(jobs), partial
    reference = {j.key: _stable(bench.run_job(j)) for j in jobs}
    done = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert f"{len(jobs) - partial} rows run" in done.stdout and f"{partial} already done" in done.stdout
    rows = bench.read_results(results)
    assert len(rows) == len(jobs)  # no row twice
    assert {k: _stable(r) for k, r in _by_key(rows).items()} == reference
    assert len(list((out / "tasks").glob("*.toml"))) == 3 and (out / "summary.csv").is_file()


@pytest.mark.slow
def test_sweep_cli(small_map, tmp_path, client):
    scen = tmp_path / "task.toml"
    task = _tasks(small_map, 1)[0]
    scen.write_text(bench.task_to_toml(task, str(small_map)))
    out = tmp_path / "sweep"
    r = subprocess.run(_cli("sweep", scen, "--rho-min", "0.25:0.5:0.25", "--q1", "1,7", "--out", out,
                            "--scheduler", client.scheduler.address), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = bench.read_results(out / "results.csv")
    assert sorted(r["setting"] for r in rows) == sorted(f"rho_min={a:g},q1={b:g}" for a in (0.25, 0.5)
                                                        for b in (1, 7))
    for row in rows:
        assert float(row["rho_min"]) == float(row["setting"].split(",")[0].split("=")[1])
        if row["success"] == "True":
            assert float(row["rho_exact"]) >= float(row["rho_min"]) - 1e-6
        else:
            assert row["error"] and row["message"]
    assert {p.name for p in out.glob("sweep_*.png")} == {"sweep_J_time_vs_rho_min.png", "sweep_rho_J_tradeoff.png",
                                                         "sweep_failures.png"}
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 4 and (summary["map"] == small_map.stem).all()  # one row per setting, the map named


@pytest.mark.slow
def test_astar_reproduces_the_optimal_lengths_of_ost003d_random_1(tmp_path, client):
    """Oracle nobody here wrote: the 1000 optimal 8-connected lengths (no corner cutting) of the
    MovingAI scenario file, reproduced by ``plan_astar`` through the benchmark's ``astar`` rows."""
    tasks = bench.scen_tasks(MOVINGAI / "ost003d-random-1.scen")
    assert len(tasks) == 1000
    rows = bench.run_jobs(bench.make_jobs(tasks, ["astar"]), tmp_path, client=client).rows
    assert len(rows) == 1000
    bad = [(r["task_id"], r["path_length"], r["optimal_length"], r["error"]) for r in rows
           if not r["success"] or abs(r["path_length"] - r["optimal_length"]) > 1e-6]
    assert not bad, bad[:5]


# ---------------------------------------------------------------------------------- renames, RRT*
def _legacy_header() -> list:
    return [{v: k for k, v in bench.LEGACY_COLUMNS.items()}.get(c, c) for c in bench.RESULT_COLUMNS]


@pytest.mark.slow  # starts the module's LocalCluster (the cluster tests are all slow)
def test_results_written_with_the_old_inflate_column_are_read_and_resumed(small_map, tmp_path, client):
    """A ``results.csv`` from before the rename (column ``inflate``): its rows are read under the new
    name, a resume skips them, and the rows it appends line up with a header rewritten to the new
    names (checked with the csv module, not with the runner's reader)."""
    import csv

    jobs = bench.make_jobs(_tasks(small_map, 2, seed=3), ["ltl"])
    old = bench.run_job(jobs[0])
    old["worker"] = "old"
    res = tmp_path / "results.csv"
    with open(res, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(_legacy_header())
        w.writerow([bench._csv_value(old["inflate_radius" if c == "inflate" else c]) for c in _legacy_header()])
    assert "inflate" in _legacy_header() and "inflate_radius" not in _legacy_header()
    (row,) = bench.read_results(res)
    assert float(row["inflate_radius"]) == 0.5 and "inflate" not in row
    import pandas as pd

    assert bench.results_frame(pd.read_csv(res))["inflate_radius"].tolist() == [0.5]
    rep = bench.run_jobs(jobs, tmp_path, client=client)
    assert (rep.submitted, rep.skipped) == (1, 1)
    with open(res, newline="") as f:
        raw = list(csv.reader(f))
    assert raw[0] == list(bench.RESULT_COLUMNS) and len(raw) == 3
    col = raw[0].index("inflate_radius")
    assert [r[col] for r in raw[1:]] == ["0.5", "0.5"]
    assert [r[raw[0].index("worker")] for r in raw[1:]][0] == "old"
    assert {r[raw[0].index("task_id")] for r in raw[1:]} == {t.task.task_id for t in jobs}


def test_rrt_settings_share_the_time_limit_among_the_legs():
    from tlnav_lib.planning.baselines import RRTStarSettings

    d = RRTStarSettings()
    assert bench.rrt_settings(None, 3) == d
    assert bench.rrt_settings(120.0, 3).max_time_s == 40.0
    assert bench.rrt_settings(12.0, 3).max_time_s == d.max_time_s  # never below RRT*'s own cap
    assert bench.rrt_settings(120.0, 3).range_m == d.range_m and bench.rrt_settings(120.0, 3).seed == d.seed


@pytest.mark.slow
def test_rrtstar_milp_row(small_map):
    """An ``rrtstar-milp`` row through the runner: tracked, spec-checked, and its exact clearance
    recomputed here by brute force over the flown ZOH arcs (no runner or MILP numbers)."""
    pytest.importorskip("ompl")
    job = bench.make_jobs(_tasks(small_map, 1, seed=2), ["rrtstar-milp"], time_limit_s=60)[0]
    row = bench.run_job(job)
    assert row["success"] is True and row["error"] == "" and row["spec_satisfied"] is True, row
    assert row["J"] > 0 and row["horizon"] > 0 and row["rho_exact"] >= 0.25 - 1e-6
    assert row["plan_s"] > 0 and math.isclose(row["total_s"], row["plan_s"] + row["track_s"])


@pytest.mark.slow
def test_milp_time_limit_below_the_row_limit_returns_the_incumbent_with_its_gap():
    """random-64-64-20 (a choice of box at most steps): HiGHS stops at the 3 s per-solve limit, the
    row succeeds within its 120 s limit, and its mip_gap is HiGHS's bound against the J kept."""
    task = bench.generate_tasks(MOVINGAI / "random-64-64-20.map", 1, goals=3, seed=0, inflate_radius=0.5,
                                rho_min=0.25, region_size=2, min_spacing=20)[0]
    (job,) = bench.make_jobs([task], ["ltl-milp"], time_limit_s=120.0, milp_time_limit_s=3.0)
    assert job.key == (task.task_id, "ltl-milp", "")  # the HiGHS limit is not part of a row's identity
    row = bench.run_job(job)
    assert row["success"] is True and row["spec_satisfied"] is True, row
    assert row["rho_exact"] >= 0.25 - 1e-6 and row["binaries"] > 100
    assert 0.05 < row["mip_gap"] < 1.0 and row["total_s"] < 120.0


@pytest.mark.slow
def test_a_paper_scenario_with_an_image_map_is_a_sweep_task(tmp_path):
    """``tlnav sweep`` on the paper's Simple scenario (an image map): the task file written into
    ``tasks/`` loads (through the scenario loader, with its map path made relative) to the same map,
    start, regions and spec as the shipped file, and a row runs on it."""
    src = data_path("scenarios", "simple.toml")
    task = bench.task_from_scenario_file(src)
    assert task.scenario_file == str(Path(src).resolve()) and task.map_path.endswith(".jpg")
    (f,) = bench.write_task_files([task], tmp_path)
    assert not Path(bench.tomllib.loads(f.read_text())["map"]["image"]).is_absolute()
    a, b = load_scenario(src), load_scenario(f)
    assert np.array_equal(a.grid_map.occupied, b.grid_map.occupied) and a.start == b.start and a.spec == b.spec
    assert {n: r.box.as_list() for n, r in a.regions.items()} == {n: r.box.as_list() for n, r in b.regions.items()}
    (job,) = bench.sweep_jobs(task, {"rho_min": [0.5]}, ["ltl"])
    row = bench.run_job(job)
    assert row["success"] is True and row["map"] == Path(task.map_path).stem and row["rho_exact"] >= a.inflate_radius - 1e-6
