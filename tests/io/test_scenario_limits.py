"""Scenario files at the boundary (issue 28): every number in range, no unknown table, specs checked on copies."""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib.errors import ConfigError, ScenarioError
from tlnav_lib.io.scenario_toml import TABLES, load_scenario, scenario_from_dict, scenario_with_changes
from tlnav_lib.world.maps import GridMap
from tlnav_lib.world.scenario import ControllerSettings

GOOD = """name = "s"
[map]
grid = "m.txt"
inflate = 0.0
[start]
position = [0.5, 0.5]
[regions]
a = [2.0, 3.0, 1.0, 2.0]
[spec]
ltl = "F a"
[controller]
dt = 1.0
"""
HUGE = "9" * 400


@pytest.fixture
def write(tmp_path):
    (tmp_path / "m.txt").write_text("....\n....\n....\n")

    def _write(text):
        p = tmp_path / "s.toml"
        p.write_text(text)
        return p
    return _write


@pytest.mark.parametrize("old, new, key", [
    ("position = [0.5, 0.5]", f"position = [{HUGE}, 2]", "start.position"),
    ("dt = 1.0", f"dt = {HUGE}", "controller.dt"),
    ("dt = 1.0", f"dt = -{HUGE}", "controller.dt"),
    ("dt = 1.0", "dt = nan", "controller.dt"),
    ("a = [2.0, 3.0, 1.0, 2.0]", f"a = [2.0, {HUGE}, 1.0, 2.0]", "regions.a"),
    ("inflate = 0.0", f"inflate = 0.0\nfix_walls = [[0, {HUGE}]]", "map.fix_walls"),
    ("inflate = 0.0", f"inflate = 0.0\ncell_size = {HUGE}", "map.cell_size"),
    ("dt = 1.0", f"dt = 1.0\n[stl_milp]\nhorizon = {HUGE}", "stl_milp.horizon"),
])
def test_every_number_is_checked_at_the_boundary(write, old, new, key):
    # 400-digit integers ended in OverflowError tracebacks (math.isfinite, float(), '{:g}'): a clear error
    # naming the key, without the 400 digits.
    assert old in GOOD
    with pytest.raises(ScenarioError, match=rf"key '{key}'") as info:
        load_scenario(write(GOOD.replace(old, new)))
    assert HUGE not in str(info.value) and "\n" not in str(info.value)
    for name in ("dt", "u_max", "q1"):  # the settings type, built in code, too
        with pytest.raises(ScenarioError, match=name):
            ControllerSettings(**{name: int(HUGE)})


def test_unknown_tables_are_refused_by_name(write):
    for table in ("controler", "Spec", "extra"):
        with pytest.raises(ScenarioError, match=rf"unknown table \[{table}\]") as info:
            load_scenario(write(GOOD + f"[{table}]\ndt = 0.5\n"))
        assert all(f"[{t}]" in str(info.value) for t in TABLES)
    with pytest.raises(ScenarioError, match="key 'nmae': unknown key"):
        load_scenario(write("nmae = 'x'\n" + GOOD))
    assert load_scenario(write(GOOD)).controller.dt == 1.0  # the known ones still load


def test_a_copy_with_a_new_spec_is_checked_like_a_loaded_one():
    doc = {"map": {"inflate": 0.0}, "start": {"position": [0.5, 0.5]}, "regions": {"a": [2.0, 3.0, 1.0, 2.0]},
           "spec": {"ltl": "F a"}}
    s = scenario_from_dict(doc, grid_map=GridMap(np.zeros((4, 3), bool), 1.0))
    with pytest.raises(ConfigError, match="scenario_with_changes"):  # the world stage has no spec parser
        s.with_changes(spec="F (")
    for spec, words in [("F (", "spec.ltl"), ("F b", "spec.ltl"), (42, "expected a string")]:
        with pytest.raises(ScenarioError, match=words):
            scenario_with_changes(s, spec=spec)
    with pytest.raises(ScenarioError, match="spec.ltl"):  # the spec names a region the copy no longer has
        scenario_with_changes(s, regions={})
    assert scenario_with_changes(s, spec="G !a").spec == "G !a"
    assert s.with_changes(start=(1.5, 0.5)).start == (1.5, 0.5)
