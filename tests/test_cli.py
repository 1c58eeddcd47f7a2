"""The tlnav command line: exit codes 0/1/2, JSON keys, one-line errors on stderr."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tlnav_lib import data_path
from tlnav_lib.cli import build_parser, main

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
    assert "ltl_s" in res["timings"]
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


@pytest.mark.parametrize("args, code, words", [
    (["plan", SIMPLE, "--stage", "ltl", "--spec", "F g1 & G !g1"], 1, "unsatisfiable"),
    (["plan", SIMPLE, "--stage", "ltl", "--spec", "F (g1 &"], 2, "column"),
    (["plan", SIMPLE, "--stage", "ltl", "--spec", "F g9"], 2, "g9"),
    (["plan", "/nonexistent/x.toml", "--stage", "ltl"], 2, "does not exist"),
    (["hoa", "F ("], 2, "column"),
])
def test_exit_codes_and_one_line_errors(args, code, words):
    r = run_cli(*args)
    assert r.returncode == code
    assert r.stderr.count("\n") == 1 and words in r.stderr
    assert "Traceback" not in r.stderr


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


def test_plan_full_with_overrides_keeps_the_new_rho_min(tmp_path):
    """`tlnav plan --rho-min 1.5 --q2 1`: the full pipeline's JSON, its trajectory checked here by
    brute force against every wall cell of the raw map."""
    import numpy as np

    from tlnav_lib import paper_scenario

    out = tmp_path / "full.json"
    r = run_cli("plan", SIMPLE, "--rho-min", "1.5", "--q2", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    for key in ("trajectory", "unicycle", "rho", "J", "timings", "milp"):
        assert key in res
    assert set(res["timings"]) >= {"ltl_s", "milp_s", "total_s"}
    assert set(res["milp"]) >= {"variables", "binaries", "constraints", "status", "iterations"}
    assert res["rho_min"] == 1.5
    walls = np.argwhere(paper_scenario("simple").grid_map.occupied) + 0.5
    p = np.column_stack([res["trajectory"]["x"], res["trajectory"]["y"]])
    d = np.linalg.norm(np.maximum(np.abs(p[:, None, :] - walls[None]) - 0.5, 0.0), axis=2).min(axis=1)
    assert d.min() >= 1.5 - 1e-6
    assert abs(res["rho"]["safety"] - d.min()) < 1e-9


def test_bad_override_is_one_line_exit_2():
    r = run_cli("plan", SIMPLE, "--dt", "-1")
    assert r.returncode == 2
    assert r.stderr.strip() == "tlnav plan: error: controller setting dt must be positive, got -1"
