"""`tlnav reproduce` / notebook 06: every promised file, Table 1 complete, LTL + MILP safe, a stable snapshot.

The full reproduction runs once per ``pytest``: this module executes notebook 06 (which calls
:func:`tlnav_lib.apps.reproduce.run_all`, exactly what ``tlnav reproduce`` runs) into a temporary
folder, and checks both what the notebook computed (read back from a cell appended here) and
the files it wrote. ``notebooks/conftest.py`` keeps nbmake from running the notebook again.
"""

import json
import math
import os
from pathlib import Path

import nbformat
import numpy as np
import pandas as pd
import pytest
from nbclient import NotebookClient

from tlnav_lib import data_path, paper_scenario
from tlnav_lib.apps import reproduce
from tlnav_lib.apps.evaluate import PLANNERS

from oracles import brute_force_wall_distance

pytestmark = pytest.mark.slow  # the whole reproduction (notebook 06)

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "06_figures_and_table1.ipynb"

DUMP_CELL = """
import json as _json
_dump = {{
    "runs": {{m: {{p: {{"path": r.path.tolist(), "rho": r.rho,
                     "reference_end": None if r.tracking is None else list(map(float, r.tracking.reference[-1]))}}
                 for p, r in by.items()}} for m, by in result.runs.items()}},
    "table": result.table.reset_index().to_json(orient="records"),
    "replanning": result.replanning.to_json(orient="records"),
    "notes": result.notes, "timing_notes": result.timing_notes,
    "files": [str(f) for f in result.files],
}}
with open({path!r}, "w") as _f:
    _json.dump(_dump, _f)
"""


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """Run notebook 06 once with its figures folder in a temporary directory."""
    out = tmp_path_factory.mktemp("figures")
    dump = tmp_path_factory.mktemp("dump") / "result.json"
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(DUMP_CELL.format(path=str(dump))))
    # the kernel inherits both: the notebook writes where a notebook writes (notebook_path)
    names = ("TLNAV_FIGURES", "TLNAV_NOTEBOOK_OUT")
    before = {k: os.environ.get(k) for k in names}
    os.environ.update({k: str(out) for k in names})
    try:
        NotebookClient(nb, timeout=900, kernel_name="python3",
                       resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    res = json.loads(dump.read_text())
    first = next(c for c in nb.cells if c.cell_type == "code")
    printed = "".join(o.get("text", "") for o in first.outputs if o.output_type == "stream")
    return out, res, printed.splitlines()


def test_writes_every_promised_file(result):
    out, res, _ = result
    expected = reproduce.expected_files(out)
    assert len(expected) == 5 * 2 + 1 + len(reproduce.TABLE_FILES) + len(reproduce.TIMING_FILES)
    for p in expected:
        assert p.exists() and p.stat().st_size > 0, p
    assert set(expected) == {Path(f) for f in res["files"]}
    for p in expected:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if p.suffix == ".pdf":
            assert p.read_bytes()[:5] == b"%PDF-"
    smv = (out / "fig1_nusmv_phi2.smv").read_text()
    assert "MODULE main" in smv and "LTLSPEC" in smv


def test_progress_called_fixed_number_of_times(result):
    _, _, printed = result
    # the notebook passes progress=print, then prints the timings dict
    assert len(printed) == reproduce.NUM_STEPS + 1 and printed[-1].startswith("{")
    assert printed[reproduce.NUM_STEPS - 1] == "re-planning measured"


def test_table1_rows_and_columns(result):
    out, res, _ = result
    t = pd.DataFrame(json.loads(res["table"])).set_index(["map", "planner"])
    assert list(t.index) == [(m, p) for m in ("simple", "complex") for p in PLANNERS]
    for col in ("rho", "rho_paper", "T_plan_s", "T_track_s", "T_s", "T_paper_s", "J", "J_paper",
                "length_m", "heading_changes"):
        assert col in t.columns
    # the paper's columns are the paper's numbers
    paper = pd.read_csv(data_path("paper_table1.csv")).set_index(["map", "planner"])
    for (m, p), row in t.iterrows():
        assert math.isclose(row.rho_paper, paper.loc[(m, p), "rho"])
        assert math.isclose(row.T_paper_s, paper.loc[(m, p), "time_s"])
    # J exists exactly for the tracked planners
    assert t.loc[("simple", "LTL"), "J"] is None or math.isnan(t.loc[("simple", "LTL"), "J"])
    assert np.isfinite(t.xs("RRT*", level="planner")["J"].astype(float)).all()
    back = pd.read_csv(out / "table1.csv", index_col=[0, 1])
    assert back.shape == (len(t), len(t.columns) - len(reproduce.TIME_COLUMNS))
    np.testing.assert_allclose(back["rho"], t["rho"], atol=10 ** -reproduce.CSV_DECIMALS)
    md = (out / "table1.md").read_text().splitlines()
    assert len(md) == 2 + len(t) and md[0].startswith("| map | planner")
    tex = (out / "table1.tex").read_text()
    assert r"\begin{tabular}" in tex and tex.count(r"\\") >= len(t) + 1


def test_committed_files_hold_no_times_and_the_timings_file_does(result):
    out, res, _ = result
    table = pd.read_csv(out / "table1.csv")
    assert not set(reproduce.TIME_COLUMNS) & set(table.columns)
    assert "T s (ours)" not in (out / "table1.md").read_text() and "T plan" not in (out / "table1.tex").read_text()
    assert not set(reproduce.REPLANNING_TIME_COLUMNS) & set(pd.read_csv(out / "replanning.csv").columns)
    notes = (out / "table1_notes.md").read_text()
    assert " ms " not in notes and "Machine" not in notes and "timings.md" in notes
    timings = pd.read_csv(out / "timings.csv", index_col=[0, 1])
    assert list(timings.columns) == [*reproduce.TIME_COLUMNS, "T_paper_s"]
    assert (timings["T_s"] > 0).all()
    np.testing.assert_allclose(timings["T_s"], timings["T_plan_s"] + timings["T_track_s"], atol=2e-6)
    machine = next(line for line in (out / "timings.md").read_text().splitlines() if line.startswith("Machine:"))
    assert " ," not in machine and ", Python 3." in machine


def test_a_second_run_leaves_the_committed_snapshot_unchanged(result):
    """What `tlnav reproduce` then `git status` checks: every committed file comes out byte for byte."""
    out, _, _ = result
    changed = [p.name for p in reproduce.snapshot_files(out)
               if p.read_bytes() != (ROOT / "figures" / p.name).read_bytes()]
    assert changed == [], f"regenerate figures/ with `tlnav reproduce`: {changed}"
    ignored = (ROOT / ".gitignore").read_text().splitlines()
    assert all(f"/figures/{f}" in ignored for f in reproduce.TIMING_FILES)


def test_ltl_milp_keeps_rho_min_on_both_maps(result):
    _, res, _ = result
    for key in ("simple", "complex"):
        sc = paper_scenario(key)
        run = res["runs"][key]["LTL + MILP"]
        d = brute_force_wall_distance(sc.grid_map, run["path"])
        assert d.min() >= sc.controller.rho_min - 1e-6, key
        assert math.isclose(run["rho"], d.min(), abs_tol=1e-6)
        # and it reaches the last goal of the plan
        end, last = run["path"][-1], run["reference_end"]
        assert any(r.box.contains(end)[0] and r.box.contains(last)[0] for r in sc.regions.values())


def test_ltl_row_measures_the_reference_itself(result):
    _, res, _ = result
    for key in ("simple", "complex"):
        sc = paper_scenario(key)
        run = res["runs"][key]["LTL"]
        assert math.isclose(run["rho"], brute_force_wall_distance(sc.grid_map, run["path"]).min(), abs_tol=1e-9)
        # reference cells are free on the inflated map, so at least inflate_radius from the walls
        assert run["rho"] >= sc.inflate_radius - 1e-9


def test_notes_and_replanning(result):
    _, res, _ = result
    assert "HiGHS" in res["notes"] and "Gurobi" in res["notes"]
    for planner in PLANNERS:
        assert f"/ {planner}:" in res["notes"]
    replanning = pd.DataFrame(json.loads(res["replanning"]))
    assert len(replanning) >= 4
    assert (replanning["ltl_s_cached"] > 0).all()
    assert "ms cached" in res["timing_notes"]


def test_cli_registers_reproduce():
    from tlnav_lib.apps import cli

    args = cli.build_parser().parse_args(["reproduce", "--out", "somewhere"])
    assert args.func is cli._cmd_reproduce and args.out == "somewhere"
