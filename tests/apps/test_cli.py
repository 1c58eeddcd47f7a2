"""The tlnav command line: exit codes 0/1/2, JSON keys, one-line errors on stderr."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tlnav_lib import data_path
from tlnav_lib.apps import bench
from tlnav_lib.apps.cli import build_parser, main

from oracles import brute_force_wall_distance

SIMPLE = str(data_path("scenarios", "simple.toml"))
COMPLEX = str(data_path("scenarios", "complex.toml"))


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "tlnav_lib", *args], capture_output=True, text=True,
                          timeout=120)


def test_plan_ltl_json(tmp_path):
    out = tmp_path / "result.json"
    r = run_cli("plan", COMPLEX, "--stage", "ltl", "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    for key in ("reference_path", "reference_cells", "loop_start", "spec", "automaton_states",
                "product_states_explored", "region_visits", "warnings", "timings"):
        assert key in res
    t = res["timings"]
    assert "ltl_s" in t and abs(t["total_s"] - sum(v for k, v in t.items() if k != "total_s")) < 1e-9
    assert set(res["ltl_timings"]) == {"translate_s", "search_s"}
    assert r.stdout.startswith("tlnav plan: spec satisfied, reference ") and str(out) in r.stdout
    assert res["loop_start"] is None
    path, cells = res["reference_path"], res["reference_cells"]
    assert len(path) == len(cells)
    assert path[0] == [cells[0][0] + 0.5, cells[0][1] + 0.5]  # cell centres, start first
    assert [c for c in cells[0]] == [9, 11]
    assert {n for n, _ in res["region_visits"]} == {"g1", "g2", "g3"}


def test_plan_lasso_spec(tmp_path):
    out = tmp_path / "r.json"
    assert main(["plan", SIMPLE, "--stage", "ltl", "--spec", "G F g1", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["reference_cells"][res["loop_start"]] == res["reference_cells"][-1]


@pytest.mark.slow
@pytest.mark.parametrize("args, code, words", [
    (["plan", SIMPLE, "--stage", "ltl", "--spec", "F g1 & G !g1"], 1, "unsatisfiable"),
    (["plan", "/nonexistent/x.toml", "--stage", "ltl"], 2, "does not exist"),
    (["plan", SIMPLE, "--stage", "ltl", "--horizon", "5"], 2, "--horizon is an option of --planner stl-milp"),
])
def test_exit_codes_and_one_line_errors(args, code, words):
    r = run_cli(*args)
    assert r.returncode == code
    assert r.stderr.count("\n") == 1 and words in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("args, spec, where", [
    (["plan", SIMPLE, "--stage", "ltl", "--spec"], "F g1 &  F gg2", "gg2"),  # issue 13: the caret was at the end
    (["plan", SIMPLE, "--stage", "ltl", "--spec"], "F (g1 &", None),  # end of formula
    (["hoa"], "F ( & g1", "&"),
])
def test_spec_errors_show_the_spec_line_with_a_caret_under_the_place(args, spec, where):
    r = run_cli(*args, spec)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    head, src, caret = r.stderr.rstrip("\n").split("\n")
    assert head.startswith("tlnav ") and "column" in head
    assert src.strip() == spec.strip() and caret.strip() == "^"
    col = spec.index(where) if where else len(spec)
    assert caret.index("^") - src.index(spec[0]) == col


@pytest.mark.slow
def test_smv_and_hoa():
    r = run_cli("smv", SIMPLE, "--chunk")
    assert r.returncode == 0 and r.stdout.startswith("MODULE main")
    spot = pytest.importorskip("spot")
    r = run_cli("hoa", "F g1 & F g2")
    assert r.returncode == 0
    aut = spot.automaton(r.stdout)
    assert spot.are_equivalent(aut, spot.formula("F g1 & F g2"))


def test_parser_extensible():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"plan", "smv", "hoa"} <= set(sub.choices)
    args = parser.parse_args(["plan", SIMPLE])
    assert args.stage == "full"


@pytest.mark.slow
def test_plan_full_with_overrides_keeps_the_new_rho_min(tmp_path):
    """`tlnav plan --rho-min 1.5 --q2 1`: the full pipeline's JSON, its trajectory checked here by
    brute force against every wall cell of the raw map."""
    import time

    import numpy as np

    from tlnav_lib import paper_scenario

    out = tmp_path / "full.json"
    wall = time.perf_counter()
    r = run_cli("plan", SIMPLE, "--rho-min", "1.5", "--q2", "1", "--out", str(out))
    wall = time.perf_counter() - wall
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    for key in ("trajectory", "unicycle", "rho", "J", "timings", "milp"):
        assert key in res
    assert set(res["timings"]) >= {"ltl_s", "milp_s", "total_s"}
    # issue 13: the timings add up, and --out prints one summary line naming the file
    t = res["timings"]
    assert set(t) == {"load_s", "import_s", "transition_system_s", "ltl_s", "milp_s", "check_s", "other_s", "total_s"}
    assert min(t.values()) >= 0 and abs(t["total_s"] - sum(v for k, v in t.items() if k != "total_s")) < 1e-9
    assert t["total_s"] < wall
    assert abs(sum(res["ltl_timings"].values()) - t["ltl_s"]) < t["ltl_s"]  # its parts, not more
    [line] = r.stdout.splitlines()
    assert line.startswith("tlnav plan: spec satisfied, rho = ") and line.endswith(f"wrote {out}")
    assert f"J = {res['J']:.4g}" in line and f"rho = {res['rho']['safety']:.3f} m" in line
    assert set(res["milp"]) >= {"variables", "binaries", "constraints", "status", "iterations"}
    assert res["rho_min"] == 1.5
    p = np.column_stack([res["trajectory"]["x"], res["trajectory"]["y"]])
    d = brute_force_wall_distance(paper_scenario("simple").grid_map, p)
    assert d.min() >= 1.5 - 1e-6
    assert abs(res["rho"]["safety"] - d.min()) < 1e-9


def test_no_solution_errors_share_a_parent_and_bad_arguments_are_value_errors():
    # issue 13: callers catch every "no plan" answer at once; a bad argument is also a ValueError
    from tlnav_lib import errors

    for cls in (errors.NoPlanError, errors.InfeasibleError, errors.TimeLimitError):
        assert issubclass(cls, errors.NoSolutionError) and issubclass(cls, errors.TlnavError)
    assert issubclass(errors.TimeLimitError, errors.SolverError)
    assert issubclass(errors.ConfigError, ValueError) and issubclass(errors.ConfigError, errors.TlnavError)
    from tlnav_lib import build_transition_system, paper_scenario
    from tlnav_lib.planning.product import plan_reference

    ts = build_transition_system(paper_scenario("simple"))
    with pytest.raises(errors.ConfigError, match="unknown engine 'fast'"):
        plan_reference(ts, "F g1", engine="fast")


@pytest.mark.slow
def test_bad_override_is_one_line_exit_2():
    r = run_cli("plan", SIMPLE, "--dt", "-1")
    assert r.returncode == 2
    assert r.stderr.strip() == "tlnav plan: error: argument --dt: must lie in (0, 60] s, got '-1' (see tlnav plan --help)"


# ---- tlnav plan --planner stl-milp (issue 11)
TINY_WORLD = """
name = "tiny world"
[world]
bounds = [0.0, 6.0, 0.0, 6.0]
[start]
position = [1.0, 1.0]
[regions]
goal = [4.0, 5.0, 4.0, 5.0]
wall = [2.0, 3.0, 0.0, 3.0]
[spec]
stl = "F[0,6] goal & G[0,6] !wall"
[controller]
dt = 1.0
u_max = 1.0
v_max = 2.0
[stl_milp]
horizon = 6
objective = "input"
min_robustness = 0.1
"""


def test_plan_stl_milp_on_a_world_scenario_writes_the_json(tmp_path):
    import numpy as np

    scen = tmp_path / "w.toml"
    scen.write_text(TINY_WORLD)
    out = tmp_path / "r.json"
    assert main(["plan", str(scen), "--planner", "stl-milp", "--horizon", "7", "--time-limit", "20", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["status"] == "optimal" and res["planner"] == "stl-milp" and res["horizon"] == 7
    assert set(res["milp"]) >= {"variables", "binaries", "constraints"} and res["milp"]["binaries"] > 0
    for key in ("scenario", "spec", "trajectory", "unicycle", "rho", "J", "timings", "warnings", "spec_satisfied"):
        assert key in res
    assert res["spec_satisfied"] is True and res["robustness"] >= 0.1 - 1e-6
    # independent check: the samples end at rest inside the goal (0.1 m deep) and never enter the wall
    p = np.column_stack([res["trajectory"]["x"], res["trajectory"]["y"]])
    assert len(p) == 8 and np.allclose(p[0], [1.0, 1.0])
    inside_goal = (p[:, 0] >= 4.1 - 1e-6) & (p[:, 0] <= 4.9 + 1e-6) & (p[:, 1] >= 4.1 - 1e-6) & (p[:, 1] <= 4.9 + 1e-6)
    assert inside_goal.any()
    outside_wall = np.maximum.reduce([2.0 - p[:, 0], p[:, 0] - 3.0, -p[:, 1], p[:, 1] - 3.0])
    assert outside_wall.min() >= 0.1 - 1e-6
    assert abs(res["trajectory"]["vx"][-1]) < 1e-7 and abs(res["trajectory"]["vy"][-1]) < 1e-7


def test_plan_stl_milp_infeasible_exits_1_with_the_status_in_the_json(tmp_path, capsys):
    scen = tmp_path / "w.toml"
    scen.write_text(TINY_WORLD)
    for horizon in ("2", "3"):  # decided before solving (2); by the solver: the wall blocks the only ways in time (3)
        out = tmp_path / f"r{horizon}.json"
        assert main(["plan", str(scen), "--planner", "stl-milp", "--horizon", horizon, "--out", str(out)]) == 1
        assert json.loads(out.read_text())["status"] == "infeasible"
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "no plan" in err and "infeasible" in err


def test_two_stage_planner_refuses_a_world_scenario_exit_2(tmp_path, capsys):
    scen = tmp_path / "w.toml"
    scen.write_text(TINY_WORLD)
    assert main(["plan", str(scen), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[world]" in err and "--planner stl-milp" in err
    assert not (tmp_path / "r.json").exists()
    assert main(["plan", SIMPLE, "--stage", "ltl", "--horizon", "10"]) == 2
    assert "--horizon is an option of --planner stl-milp" in capsys.readouterr().err


def test_inflate_radius_option_is_the_scenarios_inflate_radius(tmp_path):
    # issue 13, one vocabulary: --inflate-radius (alias --inflate) sets Scenario.inflate_radius
    import numpy as np

    from tlnav_lib import paper_scenario

    parser = build_parser()
    assert parser.parse_args(["plan", SIMPLE, "--inflate", "1.7"]).inflate_radius == 1.7
    out = tmp_path / "r.json"
    assert main(["plan", SIMPLE, "--stage", "ltl", "--inflate-radius", "1.7", "--out", str(out)]) == 0
    path = np.array(json.loads(out.read_text())["reference_path"])
    d = brute_force_wall_distance(paper_scenario("simple").grid_map, path)
    assert d.min() >= 1.7  # every cell centre of the plan is at least the radius from the raw walls


def test_reproduce_progress_is_plain_lines_off_a_terminal(monkeypatch, capsys, tmp_path):
    # issue 13: tqdm only on a terminal; a CI log gets one plain line per step, no carriage returns.
    # The reproduction itself is replaced (tests/apps/test_reproduce.py runs it): only the progress is checked.
    from types import SimpleNamespace

    from tlnav_lib.apps import reproduce

    def fake_run_all(out, progress=None):
        for k in range(reproduce.NUM_STEPS):
            progress(f"step {k}")
        return SimpleNamespace(table=None, files=[tmp_path / "table1.csv"], timings={"total_s": 0.0})

    monkeypatch.setattr(reproduce, "run_all", fake_run_all)
    monkeypatch.setattr(reproduce, "table1_display", lambda table: table)
    monkeypatch.setattr(reproduce, "to_markdown", lambda table: "| table |\n")
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert len(lines) == reproduce.NUM_STEPS
    assert lines[0].startswith(f"reproduce: 1/{reproduce.NUM_STEPS} step 0 (")
    assert lines[-1].startswith(f"reproduce: {reproduce.NUM_STEPS}/{reproduce.NUM_STEPS} step ")


@pytest.mark.slow
def test_plan_takes_a_shipped_scenario_by_name(tmp_path):
    # `tlnav plan simple` (e.g. after a wheel install, with no repository around) plans the packaged
    # data/scenarios/simple.toml: the same reference as when that file is given by its path
    by_name, by_path = tmp_path / "name.json", tmp_path / "path.json"
    r1 = run_cli("plan", "simple", "--stage", "ltl", "--out", str(by_name))
    r2 = run_cli("plan", str(data_path("scenarios", "simple.toml")), "--stage", "ltl", "--out", str(by_path))
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    assert json.loads(by_name.read_text())["reference_path"] == json.loads(by_path.read_text())["reference_path"]
    bad = run_cli("plan", "no_such_scenario", "--stage", "ltl")
    assert bad.returncode == 2 and "no_such_scenario does not exist" in bad.stderr
    assert "simple" in bad.stderr.split("by name:")[1] and "complex_deadline" in bad.stderr


@pytest.mark.parametrize("command", ["plan", "smv"])
def test_out_naming_the_scenario_file_is_refused_before_running(tmp_path, monkeypatch, capsys, command):
    # `tlnav plan s.toml --out s.toml` overwrote the scenario with JSON and exited 0.
    (tmp_path / "m.txt").write_text("....\n....\n....\n")
    scen = tmp_path / "s.toml"
    text = ('[map]\ngrid = "m.txt"\n[start]\nposition = [0.5, 0.5]\n[regions]\na = [2.0, 3.0, 1.0, 2.0]\n'
            '[spec]\nltl = "F a"\n[controller]\nrho_min = 0.0\n')
    scen.write_text(text)
    monkeypatch.chdir(tmp_path)
    for out in (str(scen), "s.toml", "./s.toml"):
        assert main([command, str(scen), "--out", out]) == 2
        assert scen.read_text() == text
        err = capsys.readouterr().err
        assert "is the scenario file itself" in err and len(err.strip().splitlines()) == 1


# ---- hostile option values (issue 28: R17), optional dependencies (the wheel without ompl), conventions
MAP_TEXT = "type octile\nheight 12\nwidth 16\nmap\n" + "................\n" * 12


def _exit_code(argv) -> int:
    """``main(argv)``'s exit status, also when argparse refuses the arguments (SystemExit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


@pytest.mark.parametrize("argv, option, value", [
    (["bench", "--map", "m.map", "--region-size", "nan"], "--region-size", "nan"),
    (["bench", "--map", "m.map", "--rho-min", "nan"], "--rho-min", "nan"),
    (["bench", "--map", "m.map", "--rho-min", "1e400"], "--rho-min", "1e400"),  # inf
    (["bench", "--map", "m.map", "--workers", "-2"], "--workers", "-2"),
    (["bench", "--map", "m.map", "--workers", "0"], "--workers", "0"),
    (["bench", "--map", "m.map", "--tasks", "-1"], "--tasks", "-1"),
    (["bench", "--map", "m.map", "--seed", "-1"], "--seed", "-1"),
    (["bench", "--map", "m.map", "--goals", "2.5"], "--goals", "2.5"),
    (["bench", "--map", "m.map", "--time-limit", "inf"], "--time-limit", "inf"),
    (["bench", "--map", "m.map", "--milp-time-limit", "0"], "--milp-time-limit", "0"),
    (["bench", "--map", "m.map", "--scheduler", "not-an-address"], "--scheduler", "not-an-address"),
    (["bench", "--map", "m.map", "--scheduler", "tcp://host:99999"], "--scheduler", "tcp://host:99999"),
    (["sweep", "simple", "--q2", "0:inf:1"], "--q2", "0:inf:1"),
    (["sweep", "simple", "--q1", "1:2:0"], "--q1", "1:2:0"),  # a zero step
    (["sweep", "simple", "--q1", "1:2:-0.5"], "--q1", "1:2:-0.5"),
    (["sweep", "simple", "--q1", "0:1:1e-320"], "--q1", "0:1:1e-320"),  # (STOP - START) / STEP overflows
    (["sweep", "simple", "--q1", "1,nan"], "--q1", "1,nan"),
    (["sweep", "simple", "--dt", "0"], "--dt", "0"),
    (["sweep", "simple", "--rho-min=-0.5:1:0.5"], "--rho-min", "-0.5"),
    (["sweep", "simple", "--q1", "1", "--max-rows", "0"], "--max-rows", "0"),
    (["plan", "simple", "--dt", "nan"], "--dt", "nan"),
    (["plan", "simple", "--u-max=-inf"], "--u-max", "-inf"),
    (["plan", "simple", "--horizon", "0"], "--horizon", "0"),
    (["plan", "simple", "--time-limit", "-1"], "--time-limit", "-1"),
    (["plan", "simple", "--goal-margin", "nan"], "--goal-margin", "nan"),
    (["smv", "simple", "--margin", "-1"], "--margin", "-1"),
])
def test_hostile_option_values_exit_2_naming_the_option_and_the_value(argv, option, value, capsys, tmp_path,
                                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _exit_code(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"argument {option}:" in err and value in err
    assert list(tmp_path.iterdir()) == []  # refused before any work


def test_a_grid_over_the_row_limit_is_refused_with_its_size_before_any_work(capsys, tmp_path):
    out = tmp_path / "o"
    t0 = time.perf_counter()
    assert _exit_code(["sweep", "simple", "--rho-min", "0:999:0.001", "--out", str(out)]) == 2
    assert "999,001 rows" in capsys.readouterr().err
    assert _exit_code(["sweep", "simple", "--dt", "0.5:1:1e-12", "--q1", "1,7", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "1,000,000,000,002 rows" in err and "500,000,000,001 dt" in err and "--max-rows" in err
    assert _exit_code(["sweep", "simple", "--q1", "0:99:1", "--q2", "0:200:1", "--out", str(out)]) == 2
    assert "20,100 rows" in capsys.readouterr().err  # 100 x 201: each option alone is under the limit
    m = tmp_path / "m.map"
    m.write_text(MAP_TEXT)
    assert _exit_code(["bench", "--map", str(m), "--tasks", "9" * 40, "--out", str(out)]) == 2
    assert "rows, more than the limit of 10,000 rows" in capsys.readouterr().err
    assert _exit_code(["bench", "--map", str(m), "--tasks", "3000", "--planners", "ltl,astar-milp,ltl-milp,astar",
                       "--out", str(out)]) == 2
    assert "12,000 rows" in capsys.readouterr().err
    assert not out.exists() and time.perf_counter() - t0 < 20
    # the library refuses the same before making a value
    with pytest.raises(bench.BenchError, match="1,000,001 rows"):
        bench.parse_grid("0:1000:0.001", "rho_min")
    assert len(bench.parse_grid("0:1000:0.001", "rho_min", max_values=None)) == 1_000_001
    with pytest.raises(bench.BenchError, match="finite"):
        bench.parse_grid("0:inf:1", "q2")
    assert bench.grid_extent("0.5:1:1e-12", "dt")[0] == 500_000_000_001


def test_a_bad_scheduler_address_and_a_huge_goal_box_are_one_line_errors(tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(bench.BenchError, match="cannot connect to the Dask scheduler 'nowhere'"):
        with bench.open_client("nowhere"):
            pass
    m = tmp_path / "m.map"
    m.write_text(MAP_TEXT)
    with pytest.raises(bench.BenchError, match="does not fit the 16 x 12 cell map"):
        bench.generate_tasks(m, 1, region_size=1e300)
    with pytest.raises(bench.BenchError, match="finite"):
        bench.generate_tasks(m, 1, min_spacing=math.inf)


@pytest.mark.parametrize("module, argv, extra", [
    ("ompl", ["reproduce"], "baselines"),
    ("ompl", ["bench", "--map", "M", "--planners", "ltl,rrtstar-milp"], "baselines"),
    ("distributed", ["sweep", "simple", "--q1", "1,7"], "bench"),
    ("distributed", ["bench", "--map", "M", "--planners", "ltl"], "bench"),
])
def test_a_missing_optional_dependency_exits_2_naming_the_extra(module, argv, extra, monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed: import fails, find_spec finds nothing
    m = tmp_path / "m.map"
    m.write_text(MAP_TEXT)
    argv = [str(m) if a == "M" else a for a in argv]
    out = tmp_path / "out"
    assert _exit_code(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"needs {module}" in err and f"pip install 'tlnav[{extra}]'" in err
    assert not out.exists()  # before any work
    if "rrtstar-milp" in argv:
        assert "--planners ltl" in err  # what works without it
    with pytest.raises(bench.MissingDependencyError, match=f"tlnav\\[{extra}\\]"):
        bench.require_extra(extra, "this")


def test_cli_conventions(monkeypatch, capsys, tmp_path):
    # tlnav plan without --out: the JSON on stdout, its warnings also on stderr
    assert main(["plan", "simple", "--stage", "ltl"]) == 0
    cap = capsys.readouterr()
    warnings = json.loads(cap.out)["warnings"]
    assert warnings and cap.err.splitlines() == [f"tlnav plan: warning: {' '.join(w.split())}" for w in warnings]
    # tlnav sweep takes a shipped scenario by name, writes to sweep/ by default, and its help says so
    seen = {}

    def fake_run_jobs(jobs, out_dir, **kw):
        seen.update(jobs=jobs, out=Path(out_dir))
        raise bench.BenchError("stopped before Dask")

    monkeypatch.setattr(bench, "run_jobs", fake_run_jobs)
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "simple", "--q1", "20,7,1", "--planners", "ltl"]) == 2
    assert "stopped before Dask" in capsys.readouterr().err
    assert seen["out"] == Path("sweep") and (tmp_path / "sweep" / "tasks").is_dir()
    assert Path(seen["jobs"][0].task.scenario_file).resolve() == data_path("scenarios", "simple.toml").resolve()
    assert [j.setting for j in seen["jobs"]] == [(("q1", 20.0),), (("q1", 7.0),), (("q1", 1.0),)]
    sweep_help = next(a for a in build_parser()._actions if a.dest == "command").choices["sweep"].format_help()
    sweep_help = " ".join(sweep_help.split())
    assert "on a MovingAI map" not in sweep_help and "shipped scenario's name" in sweep_help
    assert "(default sweep)" in sweep_help
    # the summary: settings in numeric order; the achieved clearance named apart from the setting rho_min
    rows = [dict.fromkeys(bench.RESULT_COLUMNS, "") | {"map": "m", "planner": "ltl", "task_id": "t", "success": "True",
                                                       "setting": f"q1={q},q2=0.4", "rho_exact": "1.5", "rho_min": "0.5"}
            for q in ("20", "7", "1", "100")]
    summary = bench.summarize(rows)
    assert list(summary["setting"]) == ["q1=1,q2=0.4", "q1=7,q2=0.4", "q1=20,q2=0.4", "q1=100,q2=0.4"]
    assert "rho_min_m" not in summary.columns and (summary["rho_achieved_min_m"] == 1.5).all()
    for folder in ("movingai", "movingai_50", "sweep_complex"):  # the committed summaries use today's columns
        header = data_path("bench", folder, "summary.csv").read_text().splitlines()[0]
        assert header.split(",") == list(bench.SUMMARY_COLUMNS)
