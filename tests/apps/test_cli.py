"""The tlnav command line: exit codes 0/1/2, JSON keys, one-line errors on stderr."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tlnav_lib import data_path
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
    assert r.stderr.strip() == "tlnav plan: error: controller setting dt must be positive, got -1"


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
