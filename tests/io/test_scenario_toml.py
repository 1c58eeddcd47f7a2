"""Scenario files: the paper's two scenarios load, and every bad input names its problem."""

import textwrap

import pytest

from tlnav_lib import ScenarioError, load_scenario, paper_scenario, scenario_to_toml

GRID = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 8 + ["#" * 12]) + "\n"

GOOD = """
name = "tiny"
[map]
grid = "m.txt"
cell_size = 1.0
inflate = 0.6
[start]
position = [2.5, 2.5]
[regions]
g1 = [7.0, 9.0, 6.0, 8.0]
[spec]
ltl = "F g1 & G !obstacle"
[controller]
rho_min = 0.5
"""


@pytest.fixture
def write(tmp_path):
    (tmp_path / "m.txt").write_text(GRID)

    def _write(text, name="s.toml"):
        p = tmp_path / name
        p.write_text(textwrap.dedent(text))
        return p

    return _write


def test_good_scenario_loads(write):
    s = load_scenario(write(GOOD))
    assert s.grid_map.shape == (12, 10)
    assert s.start_cell == (2, 2)
    assert list(s.regions) == ["g1"] and s.propositions == ("g1", "obstacle")
    assert s.controller.rho_min == 0.5 and s.controller.q1 == 7.0  # default kept
    # inflation by 0.6 m blocks the cells whose centre is 0.5 m from the outer wall (d < r)
    assert s.inflated_map.occupied[1, 5] and not s.inflated_map.occupied[2, 5]


@pytest.mark.parametrize(
    "change, message",
    [
        (("[start]\nposition = [2.5, 2.5]", "[start]\nposition = [2.5]"), r"key 'start.position': expected \[x, y\]"),
        (("[start]\nposition = [2.5, 2.5]", "[start]\npos = [2.5, 2.5]"), r"missing key 'start.position'"),
        (('ltl = "F g1 & G !obstacle"', "ltl = 3"), r"key 'spec.ltl': expected a string, got 3"),
        (("cell_size = 1.0", "cell_size = -1.0"), r"key 'map.cell_size': must be positive, got -1.0"),
        (("inflate = 0.6", "inflate = -0.5"), r"key 'map.inflate': must not be negative"),
        (("inflate = 0.6", 'inflate = "big"'), r"key 'map.inflate': expected a number, got 'big'"),
        (("g1 = [7.0, 9.0, 6.0, 8.0]", "g1 = [70.0, 90.0, 6.0, 8.0]"), r"region 'g1' .* lies outside the map"),
        (("g1 = [7.0, 9.0, 6.0, 8.0]", "g1 = [9.0, 7.0, 6.0, 8.0]"), r"key 'regions.g1': box .* is empty"),
        (("g1 = [7.0, 9.0, 6.0, 8.0]", "g1 = [0.0, 1.0, 0.0, 9.0]"), r"region 'g1' .* lies entirely inside walls"),
        (("g1 = [7.0, 9.0, 6.0, 8.0]", "obstacle = [7.0, 9.0, 6.0, 8.0]"), r"'obstacle' is reserved"),
        (("rho_min = 0.5", "rho_min = 0.5\nspeed = 3"), r"key 'controller.speed': unknown key"),
        (('grid = "m.txt"', 'grid = "missing.txt"'), r"missing.txt: map file not found"),
        (('grid = "m.txt"', ''), r"needs exactly one of 'image', 'grid' or 'movingai'"),
        (("[spec]", "[specs]"), r"missing table \[spec\]"),
    ],
)
def test_bad_scenarios_name_the_problem(write, change, message):
    old, new = change
    assert old in GOOD
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(write(GOOD.replace(old, new)))
    assert "s.toml" in str(info.value)


def test_start_inside_wall_after_inflation_gives_nearest_free_cell(write):
    text = GOOD.replace("position = [2.5, 2.5]", "position = [1.5, 1.5]")
    with pytest.raises(ScenarioError, match=r"inside a wall after inflating the walls by 0.6 m; "
                                            r"the nearest free cell is \[2, 2\]"):
        load_scenario(write(text))
    text = GOOD.replace("position = [2.5, 2.5]", "position = [0.5, 0.5]")
    with pytest.raises(ScenarioError, match=r"is inside a wall \(cell \[0, 0\]\); the nearest free cell is \[1, 1\]"):
        load_scenario(write(text))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(tmp_path / "none.toml")
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    with pytest.raises(ScenarioError, match=r"bad.toml: not valid TOML"):
        load_scenario(p)


def test_toml_round_trip(write, tmp_path):
    s = load_scenario(write(GOOD))
    out = tmp_path / "out"
    out.mkdir()
    (out / "tiny.txt").write_text(s.grid_map.to_text())
    (out / "tiny.toml").write_text(scenario_to_toml(s, "tiny.txt"))
    s2 = load_scenario(out / "tiny.toml")
    assert s2.grid_map == s.grid_map and s2.inflated_map == s.inflated_map
    assert s2.regions == s.regions and s2.spec == s.spec and s2.start == s.start
    assert s2.controller == s.controller


def test_paper_scenarios():
    simple = paper_scenario("simple")
    assert simple.start == (7.0, 5.0) and simple.goal_cell("g1") == (46, 8)
    assert simple.inflate_radius == 1.5 and simple.spec == "F g1 & G !obstacle"
    complex_ = paper_scenario("complex")
    assert [complex_.goal_cell(g) for g in ("g1", "g2", "g3")] == [(10, 29), (50, 52), (91, 44)]
    assert complex_.inflate_radius == 2.0
    assert "paper" in complex_.alt_specs and "ordered" in complex_.alt_specs
    with pytest.raises(ScenarioError, match="no scenario named 'nope'; the project has: berlin_3goals, complex, complex_deadline, paris_3goals_regression, simple, "
                                           "stlpy_narrow_passage, stlpy_reach_avoid"):
        paper_scenario("nope")


def test_with_changes_reinflates(write):
    s = load_scenario(write(GOOD))
    s2 = s.with_changes(inflate_radius=1.6, start=(3.5, 3.5))
    assert s2.inflated_map.occupied.sum() > s.inflated_map.occupied.sum()
    assert s2.grid_map == s.grid_map
    s3 = s.with_changes(controller={"rho_min": 2.0})
    assert s3.controller.rho_min == 2.0 and s3.controller.q1 == s.controller.q1
    with pytest.raises(ScenarioError, match="inside a wall after inflating"):
        s.with_changes(inflate_radius=3.0)


# ---- the STL MILP's keys (issue 11): [world], [spec] stl, [controller] discretization, [stl_milp]
WORLD = """
name = "box world"
[world]
bounds = [0.0, 10.0, 0.0, 8.0]
[start]
position = [1.0, 1.0]
[regions]
goal = [7.0, 9.0, 5.0, 7.0]
obs = [3.0, 5.0, 0.0, 5.0]
[spec]
stl = "F[0,12] goal & G[0,12] !obs"
[controller]
dt = 1.0
discretization = "euler"
[stl_milp]
horizon = 12
objective = "input"
end_at_rest = false
time_limit_s = 5.0
min_robustness = 0.2
"""


def test_world_scenario_with_stl_loads(write):
    from tlnav_lib.world.maps import Box
    from tlnav_lib.world.scenario import NoGridMap

    s = load_scenario(write(WORLD))
    assert s.world == Box(0.0, 10.0, 0.0, 8.0) and not s.has_grid
    assert isinstance(s.grid_map, NoGridMap) and not s.grid_map
    assert s.stl == "F[0,12] goal & G[0,12] !obs" and s.spec == "" and "stl" not in s.alt_specs
    assert s.controller.discretization == "euler"
    assert s.stl_milp == {"horizon": 12, "objective": "input", "end_at_rest": False, "time_limit_s": 5.0,
                          "min_robustness": 0.2}
    # a grid scenario keeps its defaults, and stl sits next to ltl
    g = load_scenario(write(GOOD.replace('ltl = "F g1 & G !obstacle"', 'ltl = "F g1"\nstl = "F[0,9] g1"'), "g.toml"))
    assert g.has_grid and g.world is None and g.spec == "F g1" and g.stl == "F[0,9] g1"
    assert g.controller.discretization == "zoh" and g.stl_milp == {} and g.alt_specs == {}


def test_world_scenario_toml_round_trip(write, tmp_path):
    s = load_scenario(write(WORLD))
    out = tmp_path / "rt.toml"
    out.write_text(scenario_to_toml(s))
    s2 = load_scenario(out)
    assert (s2.world, s2.stl, s2.spec, s2.stl_milp, s2.controller, s2.regions, s2.start) == \
        (s.world, s.stl, s.spec, s.stl_milp, s.controller, s.regions, s.start)


@pytest.mark.parametrize("change, message", [
    (("[world]\nbounds = [0.0, 10.0, 0.0, 8.0]", "[world]\nbounds = [0.0, 10.0, 8.0, 0.0]"), r"'world.bounds': box .* is empty"),
    (("[world]\nbounds = [0.0, 10.0, 0.0, 8.0]", "[world]\nbounds = [0.0, 10.0]"), r"'world.bounds': expected"),
    (("[world]\nbounds = [0.0, 10.0, 0.0, 8.0]", "[world]\nbounds = [0.0, 10.0, 0.0, 8.0]\ngrid = 1"), r"'world.grid': unknown key"),
    (("[world]\nbounds = [0.0, 10.0, 0.0, 8.0]", "[wrld]\nbounds = [0.0, 10.0, 0.0, 8.0]"), r"missing table \[map\] \(or \[world\]"),
    (("[world]", '[map]\ngrid = "m.txt"\n[world]'), r"either \[map\] .* or \[world\]"),
    (("position = [1.0, 1.0]", "position = [11.0, 1.0]"), r"start \(11, 1\) m is outside the \[world\] bounds"),
    (("goal = [7.0, 9.0, 5.0, 7.0]", "goal = [17.0, 19.0, 5.0, 7.0]"), r"region 'goal' .* lies outside the \[world\]"),
    (('stl = "F[0,12] goal & G[0,12] !obs"', 'stl = "F[0,12] (goal &"'), r"key 'spec.stl': .*column"),
    (('stl = "F[0,12] goal & G[0,12] !obs"', 'stl = "F[0,12] gaol"'), r"key 'spec.stl': .*gaol"),
    (('stl = "F[0,12] goal & G[0,12] !obs"', 'stl = "F[0,1.5] goal"'), r"key 'spec.stl': .*multiple"),
    (('stl = "F[0,12] goal & G[0,12] !obs"', "stl = 3"), r"key 'spec.stl': expected a string"),
    (('stl = "F[0,12] goal & G[0,12] !obs"', 'other = "x"'), r"missing key 'spec.ltl' \(a string\) or 'spec.stl'"),
    (("goal = [7.0", "x = [7.0"), r"'regions.x': region name 'x' clashes with the position signal"),
    (('discretization = "euler"', 'discretization = "rk4"'), r"'controller.discretization': expected one of 'zoh', 'euler'"),
    (("horizon = 12", "horizon = 0"), r"'stl_milp.horizon': expected a positive whole number"),
    (("horizon = 12", "horizon = 2.5"), r"'stl_milp.horizon': expected a positive whole number"),
    (('objective = "input"', 'objective = "fast"'), r"'stl_milp.objective': expected one of 'robustness', 'input'"),
    (("end_at_rest = false", 'end_at_rest = "no"'), r"'stl_milp.end_at_rest': expected true or false"),
    (("time_limit_s = 5.0", "time_limit_s = -1"), r"'stl_milp.time_limit_s': must be positive"),
    (("time_limit_s = 5.0", "gap = 0.1"), r"'stl_milp.gap': unknown key; known keys: horizon, objective"),
])
def test_bad_stl_milp_keys_name_the_problem(write, change, message):
    old, new = change
    assert old in WORLD
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(write(WORLD.replace(old, new)))
    assert "s.toml" in str(info.value)


def test_two_stage_planner_refuses_a_world_scenario_by_name(write):
    from tlnav_lib.pipeline import run

    s = load_scenario(write(WORLD.replace('stl = "F', 'ltl = "F goal"\nstl = "F')))
    with pytest.raises(ScenarioError, match=r"\[world\] box and no \[map\] grid.*--planner stl-milp"):
        run(s, stage="ltl")
    with pytest.raises(ScenarioError, match=r"--planner stl-milp"):
        s.with_changes(inflate_radius=1.0)


def test_stlpy_example_scenarios_load():
    ra, npass = paper_scenario("stlpy_reach_avoid"), paper_scenario("stlpy_narrow_passage")
    assert ra.start == (1.0, 2.0) and ra.regions["goal"].box.as_list() == [7.0, 8.0, 8.0, 9.0]
    assert ra.regions["obs"].box.as_list() == [3.0, 5.0, 4.0, 6.0] and ra.stl_milp["horizon"] == 10
    assert npass.start == (3.0, 3.6) and len(npass.regions) == 6 and npass.stl_milp["horizon"] == 25
    for s in (ra, npass):
        assert s.world.as_list() == [0.0, 10.0, 0.0, 10.0] and s.controller.discretization == "euler"
        assert (s.controller.u_max, s.controller.v_max, s.controller.dt) == (0.5, 1.0, 1.0)


# ---- issue 13: RESERVED_NAMES copied the LTL keywords by hand and missed V, TRUE and FALSE ------
def test_issue13_reserved_names_are_the_parsers_keywords_and_obstacle():
    from tlnav_lib.logic import ltl
    from tlnav_lib.world.names import STL_KEYWORDS
    from tlnav_lib.world.scenario import RESERVED_NAMES

    # the LTL keywords, obstacle and (R12) the STL/timed-spec keywords: one rule for names
    assert RESERVED_NAMES == ltl.KEYWORDS | {ltl.OBSTACLE} | STL_KEYWORDS
    assert {"V", "TRUE", "FALSE"} <= RESERVED_NAMES
    # the parser's own reading: V is the release operator, TRUE/FALSE the constants
    assert ltl.parse_ltl("a V b") == ltl.parse_ltl("a R b")
    assert ltl.parse_ltl("F TRUE") == ltl.parse_ltl("F true") and ltl.parse_ltl("FALSE") == ltl.FALSE


@pytest.mark.parametrize("name", ["V", "TRUE", "FALSE"])
def test_issue13_region_named_V_TRUE_or_FALSE_is_refused(write, name):
    # a region 'V' was accepted and then every spec naming it failed to parse; a region 'TRUE'
    # made 'F TRUE' silently mean 'F true'
    doc = GOOD.replace("[regions]\n", f"[regions]\n{name} = [3.0, 4.0, 3.0, 4.0]\n")
    with pytest.raises(ScenarioError, match=rf"'{name}'.*LTL keyword"):
        load_scenario(write(doc))


def test_issue13_controller_settings_are_validated_in_one_place():
    from types import SimpleNamespace

    import numpy as np

    from tlnav_lib.errors import ConfigError
    from tlnav_lib.tracking.milp import track
    from tlnav_lib.world.scenario import ControllerSettings, controller_settings

    ok = ControllerSettings()
    assert controller_settings(ok) is ok
    like = SimpleNamespace(dt=0.5, u_max=1.0, v_max=2.0, rho_min=0.5, q1=7.0, q2=0.4)
    assert controller_settings(like) == ControllerSettings(dt=0.5, rho_min=0.5)
    with pytest.raises(ConfigError, match="have no 'q2'"):
        controller_settings(SimpleNamespace(dt=1.0, u_max=1.0, v_max=2.0, rho_min=0.5, q1=7.0))
    # the tracking MILP refuses a bad setting with the very message ControllerSettings gives
    bad = SimpleNamespace(**{**vars(like), "dt": -1.0})
    with pytest.raises(ScenarioError) as direct:
        ControllerSettings(**vars(bad))
    sc = paper_scenario("simple")
    with pytest.raises(ScenarioError) as via_track:
        track(sc.grid_map, np.array([sc.start, sc.start]), controller=bad)
    assert str(via_track.value) == str(direct.value) == "controller setting dt must be positive, got -1"
