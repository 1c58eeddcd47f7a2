"""Issue 9, "Resource limits and crashes": one regression test per reported case (rtamt style).

Every case used to end in a traceback from deep inside Python or a dependency (RecursionError,
OverflowError, DecompressionBombError, a HiGHS option error, a NuSMV syntax error) or in a
silently wrong plan. Each must now be refused up front by the library's own exception, naming
the cause, or simply work.
"""

from __future__ import annotations

import numpy as np
import pytest

from tlnav_lib import GridMap, build_transition_system, scenario_from_dict
from tlnav_lib.errors import ScenarioError, SpecSyntaxError
from tlnav_lib.logic.ltl import KEYWORDS, MAX_NESTING, TRUE, Formula, atom, identifier_problem, parse_ltl, to_nnf
from tlnav_lib.planning.product import plan_reference
from tlnav_lib.world.scenario import MAX_REGIONS, RESERVED_NAMES


def small_doc(regions=None, spec="F g1"):
    return {
        "map": {"inflate": 0.0},
        "start": {"position": [0.5, 0.5]},
        "regions": regions if regions is not None else {"g1": [3.0, 4.0, 2.0, 3.0], "g2": [0.0, 1.0, 3.0, 4.0]},
        "spec": {"ltl": spec},
    }


def small_scenario(**kw):
    return scenario_from_dict(small_doc(**kw), grid_map=GridMap(np.zeros((5, 4), bool), 1.0))


@pytest.fixture(scope="module")
def small_ts():
    return build_transition_system(small_scenario())


# ---- 1. region names that the spec parser reads as keywords ------------------------------------
@pytest.mark.parametrize("name", sorted(KEYWORDS))
def test_issue9_keyword_region_names_are_refused(name):
    # 'F g1 & F TRUE' used to plan 'F g1 & F true': the region TRUE was read as the constant.
    with pytest.raises(ScenarioError, match=rf"regions\.{name}'.*LTL keyword '{name}'"):
        small_scenario(regions={"g1": [3.0, 4.0, 2.0, 3.0], name: [0.0, 1.0, 3.0, 4.0]},
                       spec=f"F g1 & F {name}")


def test_issue9_every_word_the_tokenizer_treats_as_a_keyword_is_reserved():
    # The tokenizer's own view: a word that does not come back as a proposition token is a keyword.
    from tlnav_lib.logic.ltl import _tokenize

    for word in ["X", "F", "G", "U", "R", "V", "W", "M", "true", "false", "TRUE", "FALSE",
                 "x", "f", "u", "v", "True", "False", "Tru", "obstacle", "GF", "XX", "g1"]:
        toks = _tokenize(word)
        reads_as_name = len(toks) == 2 and toks[0].kind == "ap"
        assert reads_as_name == (identifier_problem(word) is None), word
        assert (word in RESERVED_NAMES) == (not reads_as_name or word == "obstacle"), word
    assert KEYWORDS == {"X", "F", "G", "U", "R", "V", "W", "M", "true", "false", "TRUE", "FALSE"}


def test_issue9_non_ascii_region_name_is_refused_by_the_loader():
    # 'zielé' passed the loader (str.isidentifier) and then failed the parser.
    with pytest.raises(SpecSyntaxError):
        parse_ltl("F zielé")
    with pytest.raises(ScenarioError, match=r"region name 'zielé' contains 'é' at position 5.*ASCII"):
        small_scenario(regions={"zielé": [3.0, 4.0, 2.0, 3.0]}, spec="F g1")


@pytest.mark.parametrize("name, why", [("1g", "starts with a digit"), ("a b", "contains ' '"),
                                       ("", "is empty"), ("g-1", "contains '-'")])
def test_issue9_other_unreadable_region_names_are_refused(name, why):
    with pytest.raises(ScenarioError, match=why):
        small_scenario(regions={name: [3.0, 4.0, 2.0, 3.0]}, spec="F g1")


def test_issue9_obstacle_stays_reserved():
    with pytest.raises(ScenarioError, match="'obstacle' is reserved"):
        small_scenario(regions={"obstacle": [3.0, 4.0, 2.0, 3.0]}, spec="F obstacle")


def test_issue9_one_identifier_rule_for_loader_parser_and_formulas():
    for name in ["g1", "_a", "Goal_2", "TRUE", "V", "zielé", "1a", "a.b", "GFa"]:
        ok = identifier_problem(name) is None
        try:
            parsed = parse_ltl(name).atoms() == {name}
        except SpecSyntaxError:
            parsed = False
        assert parsed == ok, name
        if ok:
            assert atom(name).name == name
        else:
            with pytest.raises(ValueError, match="not a valid proposition name"):
                atom(name)
            with pytest.raises(ValueError):
                Formula("ap", (), name)  # not even the raw constructor builds one


def test_issue9_scenario_built_in_code_is_checked_too():
    s = small_scenario()
    from tlnav_lib.world.maps import Box
    from tlnav_lib.world.scenario import Region

    with pytest.raises(ScenarioError, match="LTL keyword 'TRUE'"):
        s.with_changes(regions={"TRUE": Region("TRUE", Box(3.0, 4.0, 2.0, 3.0))})


# ---- 2. deep and long formulas ----------------------------------------------------------------
DEEP = {
    "1000 nested X": "X " * 1000 + "g1",
    "200 nested parentheses": "F " + "(" * 200 + "g1" + ")" * 200,
    "1000 nested parentheses": "F " + "(" * 1000 + "g1" + ")" * 1000,
    "1000-long U chain": " U ".join(["!g2"] * 1000) + " U g1",
}


@pytest.mark.parametrize("case", ["1000 nested X", "1000 nested parentheses", "1000-long U chain"])
def test_issue9_too_deep_formula_is_a_clear_syntax_error(case, small_ts):
    for run in (lambda t: parse_ltl(t), lambda t: plan_reference(small_ts, t)):
        with pytest.raises(SpecSyntaxError, match=f"nested deeper than {MAX_NESTING} levels") as info:
            run(DEEP[case])
        assert info.value.line == 1 and info.value.column > 1


def test_issue9_200_nested_parentheses_parse_and_plan(small_ts):
    assert parse_ltl(DEEP["200 nested parentheses"]) == parse_ltl("F g1")
    assert plan_reference(small_ts, DEEP["200 nested parentheses"]).cells[-1] == (3, 2)


def _g1_word_satisfies(cells, text):
    """The plan's word over g1 (the one cell [3, 2]), repeats removed, resting at its end, satisfies ``text``."""
    from tlnav_lib.check.spec_check import LabelWord, holds

    letters = [frozenset({"g1"}) if tuple(c) == (3, 2) else frozenset() for c in cells]
    word = [a for i, a in enumerate(letters) if i == 0 or a != letters[i - 1]]
    return holds(text, LabelWord(prefix=word[:-1], loop=[word[-1]]))


def test_issue9_nesting_just_under_the_limit_parses_and_plans(small_ts):
    # 491 X: X is the next change of label, so the plan enters and leaves g1 (cell [3, 2]) until its
    # 491st change of label enters it.
    text = "X " * (MAX_NESTING - 9) + "g1"
    f = parse_ltl(text)
    assert parse_ltl(str(f)) == f and f.size() == MAX_NESTING - 9
    plan = plan_reference(small_ts, text)
    assert _g1_word_satisfies(plan.cells, text)


def _long_disjunction(n):
    return " | ".join(["g1"] * n)


@pytest.mark.slow
def test_issue9_5000_term_disjunction_parses_prints_and_rewrites():
    f = parse_ltl("F (" + _long_disjunction(5000) + ")")
    assert f.atoms() == {"g1"} and f.size() == 5000
    assert parse_ltl(str(f)) == f  # printing and equality are not recursive either
    assert f.to_str(full_parens=True).count("(") == 4999  # F( and the 4998 inner left operands
    g = f.substitute({"g1": parse_ltl("g2 & g3")})
    assert g.atoms() == {"g2", "g3"} and g.size() == 5000 + 5000
    assert f.substitute({"g1": True}) == TRUE
    nnf = to_nnf(Formula("!", (f,)))
    assert nnf.op == "G" and nnf.size() == 5000 + 5000


def test_issue9_deep_formulas_built_in_code_print_substitute_and_nnf():
    f = atom("g1")
    for _ in range(5000):
        f = Formula("X", (Formula("U", (atom("a"), f)),))
    assert f.size() == 10000
    assert len(str(f)) > 10000
    assert f.substitute({"a": False}).size() == 5000  # a U x folds to x
    assert to_nnf(~f).size() == 10000 + 5001  # U becomes R, ! lands on the 5000 a and on g1
    assert f == Formula("X", f.children)  # equality is not recursive


@pytest.mark.slow
def test_issue9_5000_term_disjunction_plans(small_ts):
    # automata.py (progression, _dnf, _is_propositional) and the vacuity check
    # (ltl._lasso_positions) used to recurse once per term.
    for text in ("F (" + _long_disjunction(5000) + ")", "F (" + " | ".join(["g1", "g2"] * 2500) + ")"):
        plan = plan_reference(small_ts, text)
        assert plan.cells[-1] in ((3, 2), (0, 3))


@pytest.mark.slow
def test_issue9_5000_term_conjunction_plans(small_ts):
    plan = plan_reference(small_ts, " & ".join(["F g1"] * 5000))
    assert plan.cells[-1] == (3, 2) and len(plan.cells) == 6


@pytest.mark.slow
def test_issue9_nesting_one_under_the_limit_plans_and_one_over_is_refused(small_ts):
    from tlnav_lib.check.spec_check import LabelWord, holds
    from tlnav_lib.planning.nusmv import to_smv

    # MAX_NESTING - 1 = 499 X: the 499th change of label enters g1.
    text = "X " * (MAX_NESTING - 1) + "g1"
    plan = plan_reference(small_ts, text)
    assert _g1_word_satisfies(plan.cells, text)
    assert holds(text, LabelWord(prefix=[set()] * (MAX_NESTING - 1), loop=[{"g1"}]))
    assert "X (" * (MAX_NESTING - 1) + "(x.state = 14)" in to_smv(small_ts, text)
    for deep in ("X " * (MAX_NESTING + 1) + "g1", " U ".join(["!g2"] * (MAX_NESTING + 1)) + " U g1"):
        with pytest.raises(SpecSyntaxError, match=f"nested deeper than {MAX_NESTING} levels"):
            plan_reference(small_ts, deep)


@pytest.mark.slow
def test_issue9_u_chain_one_under_the_limit_plans(small_ts):
    text = " U ".join(["!g2"] * (MAX_NESTING - 1)) + " U g1"
    assert parse_ltl(text).size() == 2 * (MAX_NESTING - 1)  # 499 U and 499 !
    assert plan_reference(small_ts, text).cells[-1] == (3, 2)


def test_issue9_long_chains_built_in_code_translate():
    from tlnav_lib.logic.automata import translate

    # Not limited by the parser: the tableau's expansion and the progression use explicit stacks.
    g = atom("g2")
    for _ in range(3000):
        g = Formula("|", (atom("g1"), g))
    assert translate(Formula("G", (Formula("F", (g,)),))).num_states == 1
    h = atom("g1")
    for _ in range(3000):
        h = Formula("&", (Formula("F", (atom("g1"),)), h))
    aut = translate(Formula("F", (h,)))
    assert aut.cosafe and aut.num_states == 2


# ---- 3. 64 or more regions --------------------------------------------------------------------
def _many_regions(n):
    # n one-cell regions on a 10 x 10 grid
    return {f"r{k}": [k % 10 + 0.25, k % 10 + 0.75, k // 10 + 0.25, k // 10 + 0.75] for k in range(n)}


def test_issue9_64_regions_refused_up_front():
    gm = GridMap(np.zeros((10, 10), bool), 1.0)
    for n in (MAX_REGIONS + 1, 64, 100):
        with pytest.raises(ScenarioError, match=f"{n} regions, but at most {MAX_REGIONS}"):
            scenario_from_dict(small_doc(regions=_many_regions(n), spec="F r0"), grid_map=gm)


def test_issue9_the_maximum_number_of_regions_plans():
    gm = GridMap(np.zeros((10, 10), bool), 1.0)
    s = scenario_from_dict(small_doc(regions=_many_regions(MAX_REGIONS), spec=f"F r{MAX_REGIONS - 1}"),
                           grid_map=gm)
    ts = build_transition_system(s)
    last = f"r{MAX_REGIONS - 1}"
    assert ts.labels.max() == 1 << (MAX_REGIONS - 1)
    assert list(ts.states_with(last)) == [ts.index((1, 6))]
    assert plan_reference(ts, f"F {last} & F r0").cells[-1] in ((1, 6), (0, 0))


# ---- 4. map sizes and values ------------------------------------------------------------------
GRID = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 8 + ["#" * 12]) + "\n"
TOML = """name = "tiny"
[map]
{map}
[start]
position = [2.5, 2.5]
[regions]
g1 = {g1}
[spec]
ltl = "F g1"
"""


def _scenario_file(tmp_path, map_lines='grid = "m.txt"', g1="[7.0, 9.0, 6.0, 8.0]"):
    (tmp_path / "m.txt").write_text(GRID)
    p = tmp_path / "s.toml"
    p.write_text(TOML.format(map=map_lines, g1=g1))
    return p


def _png_header(path, width, height):
    """A PNG file that declares ``width x height`` pixels but holds no image data (a few bytes)."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b""))
                     + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("g1", ["[inf, 9.0, 6.0, 8.0]", "[7.0, 9.0, nan, 8.0]", "[-inf, inf, 6.0, 8.0]"])
def test_issue9_region_with_inf_or_nan_coordinates(tmp_path, g1):
    from tlnav_lib import load_scenario

    with pytest.raises(ScenarioError, match=r"key 'regions\.g1'.*finite"):
        load_scenario(_scenario_file(tmp_path, g1=g1))


def test_issue9_box_with_nan_is_a_map_error():
    from tlnav_lib.errors import MapError
    from tlnav_lib.world.maps import Box

    with pytest.raises(MapError, match="finite"):
        Box(0.0, float("nan"), 0.0, 1.0)


@pytest.mark.parametrize("value, why", [("1e300", "between 0.001 and 1000 m"), ("1e-9", "between"),
                                        ("0.0", "must be positive"), ("-2.0", "must be positive"),
                                        ("inf", "expected a number")])
def test_issue9_cell_size_out_of_range(tmp_path, value, why):
    from tlnav_lib import load_scenario

    with pytest.raises(ScenarioError, match=rf"key 'map\.cell_size'.*{why}"):
        load_scenario(_scenario_file(tmp_path, map_lines=f'grid = "m.txt"\ncell_size = {value}'))


def test_issue9_grid_map_with_huge_cell_size_is_refused():
    from tlnav_lib.errors import MapError

    with pytest.raises(MapError, match="between 0.001 and 1000 m, got 1e\\+300 m"):
        GridMap(np.zeros((3, 3), bool), 1e300)


@pytest.mark.parametrize("extra", ["shape = [100000, 100000]", "upsample = 2000", "shape = [10000, 10000]\nupsample = 3"])
def test_issue9_huge_shape_or_upsample_refused_with_memory_estimate(tmp_path, extra):
    from PIL import Image

    from tlnav_lib import load_scenario
    from tlnav_lib.world.maps import MAX_CELLS

    Image.new("L", (12, 10), 255).save(tmp_path / "m.png")
    with pytest.raises(ScenarioError, match=rf"more than the limit of {MAX_CELLS:,}.*about [\d,.]+ GB"):
        load_scenario(_scenario_file(tmp_path, map_lines=f'image = "m.png"\n{extra}'))


@pytest.mark.parametrize("size", [(20000, 20000), (10000, 10000), (8000, 8000)])
def test_issue9_huge_png_refused_before_decoding(tmp_path, size):
    # 20000 x 20000 raised PIL's DecompressionBombError; 10000 x 10000 made PIL warn; 8000 x 8000
    # passes PIL's checks but needs gigabytes once planned on.
    from tlnav_lib.errors import MapError
    from tlnav_lib.world.maps import MAX_CELLS, load_image_map

    path = _png_header(tmp_path / "big.png", *size)
    pixels = size[0] * size[1]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and nothing is printed or warned
        with pytest.raises(MapError, match=rf"{pixels:,} pixels, more than the limit of {MAX_CELLS:,}.*GB"):
            load_image_map(path)


def test_issue9_oversized_occupancy_array_is_refused():
    from tlnav_lib.errors import MapError
    from tlnav_lib.world.maps import MAX_CELLS

    with pytest.raises(MapError, match=f"more than the limit of {MAX_CELLS:,}"):
        GridMap(np.zeros((MAX_CELLS // 1000 + 1, 1000), bool))


MOVINGAI = "type octile\nheight {h}\nwidth {w}\nmap\n" + "....\n" * 3


@pytest.mark.parametrize("text, where", [
    ("type octile\nheight 3\nheight 3\nwidth 4\nmap\n" + "....\n" * 3, "line 3: a second 'height' line"),
    (MOVINGAI.format(h="３", w=4), "line 2: header 'height ３' is not a positive integer"),
    (MOVINGAI.format(h=3, w="４"), "line 3: header 'width ４' is not a positive integer"),
    (MOVINGAI.format(h="²", w=4), "line 2: header 'height ²'"),
    (MOVINGAI.format(h=100000, w=100000), "more than the limit"),
])
def test_issue9_movingai_header_duplicate_or_non_ascii_digits(tmp_path, text, where):
    from tlnav_lib.errors import MapError
    from tlnav_lib.world.maps import load_movingai_map

    p = tmp_path / "m.map"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(MapError, match=where):
        load_movingai_map(p)


# ---- 5. inflation speed -----------------------------------------------------------------------
def old_inflate(gm: GridMap, radius: float) -> np.ndarray:
    """The definition inflation had before issue 9 (kept as the oracle): the exact distance field
    at every cell centre, one KD-tree search per cell (16.6 s per million cells)."""
    return gm.occupied | (gm.distance_field() < radius)


def _tie_radius(s, a, b):
    """A radius equal to the distance from a centre to a square (a, b) cells away: a tie."""
    return s * float(np.hypot(max(a - 0.5, 0.0), max(b - 0.5, 0.0)))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(occ=arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12)),
                  elements=st.booleans() | st.just(False)),
       s=st.sampled_from([1.0, 0.5, 0.3, 0.1, 0.7, 2.0, 1e-3, 1e3]),
       radius=st.one_of(st.floats(0.0, 8.0),
                        st.tuples(st.integers(0, 8), st.integers(0, 8)).map(lambda t: ("tie", t))))
def test_issue9_fast_inflation_equals_the_old_definition(occ, s, radius):
    r = _tie_radius(s, *radius[1]) if isinstance(radius, tuple) else radius * s
    gm = GridMap(occ, s)
    assert np.array_equal(gm.inflate(r).occupied, old_inflate(gm, r))


@pytest.mark.slow
@pytest.mark.parametrize("s, r", [(1.0, 1.5), (0.3, 0.45), (0.1, 0.73), (1.0, 7.2), (0.5, 2.5), (1.0, 60.0)])
def test_issue9_fast_inflation_equals_the_old_definition_on_a_larger_map(s, r):
    occ = np.random.default_rng(3).random((150, 120)) < 0.03
    gm = GridMap(occ, s)
    assert np.array_equal(gm.inflate(r).occupied, old_inflate(gm, r))


@pytest.mark.slow
def test_issue9_inflating_3000_by_3000_cells_is_fast():
    import time

    rng = np.random.default_rng(0)
    occ = rng.random((3000, 3000)) < 0.002
    for _ in range(300):
        x, y = rng.integers(0, 2900, 2)
        w, h = rng.integers(5, 100, 2)
        occ[x:x + w, y:y + h] = True
    gm = GridMap(occ, 1.0)
    t0 = time.perf_counter()
    inf = gm.inflate(1.5)  # the paper's radius: a tie with many cells (2 cells straight out)
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0  # was about 150 s (16.6 s per million cells); about 0.7 s here
    # a window against the old definition (away from the window's own edge, which is a wall)
    win = GridMap(occ[1000:1200, 1000:1200], 1.0)
    assert np.array_equal(old_inflate(win, 1.5)[3:-3, 3:-3], inf.occupied[1003:1197, 1003:1197])


# ---- 6. controller settings magnitudes --------------------------------------------------------
@pytest.mark.parametrize("name, value, interval", [
    ("dt", 1e308, r"\(0, 60\] s"), ("dt", 61.0, r"\(0, 60\] s"), ("q1", 1e300, r"\[0, 1e\+06\]"),
    ("q2", 2e6, r"\[0, 1e\+06\]"), ("u_max", 1e5, r"\(0, 1000\] m/s²"), ("v_max", 1e4, r"\(0, 1000\] m/s"),
    ("rho_min", 1e3, r"\[0, 1000\) m"),
])
def test_issue9_controller_settings_out_of_range(name, value, interval):
    from tlnav_lib.world.scenario import ControllerSettings

    # Used to end as "bad HiGHS option" from the solver, long after loading.
    with pytest.raises(ScenarioError, match=rf"controller setting {name} = .* out of range.*{interval}"):
        ControllerSettings(**{name: value})
    s = small_scenario()
    with pytest.raises(ScenarioError, match=rf"controller setting {name} = "):
        s.with_changes(controller={name: value})  # what `tlnav plan --dt ...` does


def test_issue9_controller_settings_out_of_range_in_a_scenario_file(tmp_path):
    from tlnav_lib import load_scenario

    p = _scenario_file(tmp_path)
    p.write_text(p.read_text() + "[controller]\ndt = 1e308\n")
    with pytest.raises(ScenarioError, match=r"s\.toml: \[controller\] controller setting dt = 1e\+308 s"):
        load_scenario(p)


def test_issue9_controller_settings_at_the_range_ends_are_accepted():
    from tlnav_lib.world.scenario import ControllerSettings

    ControllerSettings(dt=60.0, q1=1e6, q2=0.0, u_max=1e3, v_max=1e3, rho_min=999.0)


@pytest.mark.slow
def test_issue9_cli_dt_override_out_of_range():
    import subprocess
    import sys

    from tlnav_lib import data_path

    r = subprocess.run([sys.executable, "-m", "tlnav_lib", "plan", str(data_path("scenarios", "simple.toml")),
                        "--dt", "1e308"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    # one line that names the option, its range and the value given
    assert r.stderr.strip().splitlines() == [
        "tlnav plan: error: argument --dt: must lie in (0, 60] s, got '1e308' (see tlnav plan --help)"]


# ---- 7. tlnav smv --chunk --margin -5 ---------------------------------------------------------
def test_issue9_smv_negative_margin_is_refused(small_ts):
    from tlnav_lib.errors import NuSMVError
    from tlnav_lib.planning.nusmv import to_smv

    # used to write 'state : {};', which NuSMV rejects
    for margin in (-5, -1, 1.5, True):
        with pytest.raises(NuSMVError, match=f"margin must be a non-negative whole number of cells, got {margin!r}"):
            to_smv(small_ts, "F g1", chunk=True, margin=margin)
    assert "state : {" in to_smv(small_ts, "F g1", chunk=True, margin=0)


def test_issue9_smv_chunk_without_free_cells_is_refused():
    from tlnav_lib.errors import NuSMVError
    from tlnav_lib.planning.nusmv import to_smv

    occ = np.zeros((6, 4), bool)
    occ[2:4, :] = True
    s = scenario_from_dict(small_doc(regions={"g1": [4.0, 6.0, 0.0, 4.0]}), grid_map=GridMap(occ, 1.0))
    ts = build_transition_system(s)
    with pytest.raises(NuSMVError, match="does not contain the start cell"):
        to_smv(ts, "F g1", chunk=(2, 3, 0, 3))  # only walls
    with pytest.raises(NuSMVError, match="does not contain the start cell"):
        to_smv(ts, "F g1", chunk=(4, 5, 0, 3))


def test_issue9_smv_empty_model_is_never_written(small_ts, monkeypatch):
    # With the margin and start checks no chunk can be empty any more; the writer still refuses one.
    from tlnav_lib.errors import NuSMVError
    from tlnav_lib.planning import nusmv

    monkeypatch.setattr(nusmv, "_chunk_box", lambda *a: (10, 9, 10, 9))
    with pytest.raises(NuSMVError, match="holds no free cell: nothing to model"):
        nusmv.to_smv(small_ts, "F g1", chunk=True)


def test_issue9_smv_long_and_deep_specs_are_written(small_ts):
    from tlnav_lib.planning.nusmv import to_smv

    text = to_smv(small_ts, "F (" + " | ".join(["g1", "g2"] * 2500) + ")")
    spec = next(line for line in text.splitlines() if line.startswith("LTLSPEC"))
    assert spec.count("x.state = ") == 5000 and spec.count("(") == spec.count(")")
    deep = to_smv(small_ts, "X " * 250 + "g1")
    assert "X (" * 250 + "(x.state = 14)" + ")" * 250 in deep


def _old_smv_formula(f, prop):
    """The recursive writer before issue 9, as the oracle for the iterative one."""
    op, ch = f.op, f.children
    ops = {"&": "&", "|": "|", "->": "->", "<->": "<->", "U": "U", "R": "V"}
    if op == "ap":
        return prop(f.name)
    if op in ("true", "false"):
        return op.upper()
    if op in ("!", "X", "F", "G"):
        return f"{op} ({_old_smv_formula(ch[0], prop)})"
    a, b = (_old_smv_formula(c, prop) for c in ch)
    if op in ops:
        return f"({a} {ops[op]} {b})"
    if op == "W":
        return f"(({a} U {b}) | G ({a}))"
    return f"({b} U ({a} & {b}))"


@settings(max_examples=200, deadline=None)
@given(st.recursive(
    st.sampled_from(["a", "b", "true", "false"]).map(parse_ltl),
    lambda sub: st.one_of(
        st.tuples(st.sampled_from(["!", "X", "F", "G"]), sub).map(lambda t: Formula(t[0], (t[1],))),
        st.tuples(st.sampled_from(["&", "|", "->", "<->", "U", "R", "W", "M"]), sub, sub)
        .map(lambda t: Formula(t[0], (t[1], t[2])))),
    max_leaves=12))
def test_issue9_iterative_smv_writer_equals_the_recursive_one(f):
    from tlnav_lib.planning.nusmv import _smv_formula

    def prop(name):
        return f"<{name}>"

    assert _smv_formula(f, prop) == _old_smv_formula(f, prop)


def test_issue9_more_acceptance_sets_than_the_search_supports_is_refused():
    """``F`` x 70 ``G`` x 70: 70 acceptance sets overflowed the int64 mask of the product search."""
    from tlnav_lib import build_transition_system, paper_scenario, plan_reference
    from tlnav_lib.errors import NoPlanError

    ts = build_transition_system(paper_scenario("simple"))
    with pytest.raises(NoPlanError, match="70 acceptance sets"):
        plan_reference(ts, "F " * 70 + "G " * 70 + "g1")


def test_issue14_load_scenario_refuses_a_spec_naming_an_unknown_region(tmp_path):
    """A saved file whose spec names a region it does not define is refused when loaded."""
    from tlnav_lib.io.scenario_toml import load_scenario

    (tmp_path / "g.txt").write_text("....\n....\n")
    toml = tmp_path / "s.toml"
    toml.write_text('name = "s"\n[map]\ngrid = "g.txt"\n[start]\nposition = [0.5, 0.5]\n'
                    '[regions]\na = [1.0, 2.0, 0.0, 1.0]\n[spec]\nltl = "F a & F g1"\n')
    with pytest.raises(ScenarioError, match=r"spec\.ltl.*unknown proposition 'g1'"):
        load_scenario(toml)
