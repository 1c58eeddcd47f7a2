"""The playground's controller and its widgets, driven without a browser.

Oracles: scipy.sparse.csgraph shortest paths on a grid graph built here from the occupancy array,
a brute-force point-to-square distance to every wall cell, and load_scenario reading back what the
playground saved.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse import csgraph

from tlnav_lib import MapError, NoPlanError, ScenarioError, load_scenario
from tlnav_lib.apps.playground import PlaygroundController, guess_map_kind
from tlnav_lib.world.maps import GridMap

from oracles import brute_force_wall_distance


# ---- independent oracles ------------------------------------------------------------------------
def grid_bfs_moves(free: np.ndarray, start, goal_cells) -> int:
    """Fewest 4-connected moves from ``start`` to any of ``goal_cells`` over free cells (csgraph)."""
    nx_, ny_ = free.shape
    idx = -np.ones(free.shape, dtype=int)
    cells = np.argwhere(free)
    idx[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    rows, cols = [], []
    for i, j in cells:
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nx_ and 0 <= b < ny_ and free[a, b]:
                rows.append(idx[i, j])
                cols.append(idx[a, b])
    g = sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(len(cells), len(cells)))
    dist = csgraph.shortest_path(g, unweighted=True, indices=idx[start])
    return int(min(dist[idx[c]] for c in map(tuple, goal_cells) if idx[c] >= 0))


@pytest.fixture
def corridor():
    """A 24 x 12 empty room (border walls), start on the left, g1 on the right, no inflation."""
    c = PlaygroundController()
    c.new_empty_map(24, 12)
    c.set_param("inflate_radius", 0.0)
    c.set_start(2.5, 2.5)
    c.add_region("g1", [20.0, 22.0, 2.0, 4.0])
    assert c.set_spec("F g1 & G !obstacle").ok
    return c


# ---- map editing changes the plan ---------------------------------------------------------------
def test_wall_across_corridor_changes_path(corridor):
    c = corridor
    before = c.plan(stage="ltl")
    goal = c.grid_map.cells_in_box(c.regions["g1"].box)
    assert before.reference.num_moves == grid_bfs_moves(~c.grid_map.occupied, (2, 2), goal)
    # a wall across the room at column 12 with a gap only at the top row j = 10
    wall = [(12, j) for j in range(1, 10)]
    for cell in wall:
        assert c.paint(cell)
    assert not c.paint(wall[0])  # painting twice changes nothing
    after = c.plan(stage="ltl")
    expected = grid_bfs_moves(~c.grid_map.occupied, (2, 2), goal)
    assert after.reference.num_moves == expected > before.reference.num_moves
    assert not set(after.reference.cells) & set(wall)
    assert max(j for _, j in after.reference.cells) == 10  # through the gap
    # erasing the wall again restores the short path
    for cell in wall:
        c.paint(cell, wall=False)
    assert c.plan(stage="ltl").reference.num_moves == before.reference.num_moves


def test_paint_segment_and_bounds(corridor):
    c = corridor
    n = c.paint_segment((5.5, 1.2), (5.5, 9.8))
    assert n == 9 and c.grid_map.occupied[5, 1:10].all()
    with pytest.raises(MapError, match="outside"):
        c.paint((30, 3))
    with pytest.raises(MapError, match="inside a wall"):
        c.set_start(0.5, 0.5)


def test_transition_system_cached_until_map_changes(corridor):
    c = corridor
    ts = c.transition_system()
    c.set_param("rho_min", 0.7)
    c.set_spec("F g1")
    assert c.transition_system() is ts
    c.paint((7, 7))
    ts2 = c.transition_system()
    assert ts2 is not ts and ts2.index((7, 7)) == -1
    c.set_param("inflation", 1.0)
    assert c.transition_system() is not ts2 and c.inflate_radius == 1.0


# ---- re-planning with another rho_min -----------------------------------------------------------
def test_rho_min_replan_keeps_clearance():
    c = PlaygroundController()  # the paper's Simple map, Example A
    c.set_param("rho_min", 1.0)
    r1 = c.plan(stage="milp")
    c.set_param("rho_min", 1.6)
    r2 = c.plan(stage="milp")
    occ = c.grid_map.occupied
    for r, rho_min in ((r1, 1.0), (r2, 1.6)):
        xy = np.column_stack([r.tracking.x, r.tracking.y])
        d = brute_force_wall_distance(GridMap(occ, c.cell_size), xy)
        assert d.min() >= rho_min - 1e-6
        assert r.rho == pytest.approx(d.min(), abs=1e-9)
        assert r.metrics["ρ [m]"] == pytest.approx(d.min(), abs=1e-9)
    assert r1.tracking.J != pytest.approx(r2.tracking.J, rel=1e-6)
    assert r1.rho != pytest.approx(r2.rho, abs=1e-6)
    n = min(len(r1.tracking.x), len(r2.tracking.x))
    assert np.abs(r1.trajectory[:n] - r2.trajectory[:n]).max() > 0.1
    assert r2.metrics["MILP binaries"] > 0 and r2.metrics["MILP constraints"] > 0


# ---- spec feedback --------------------------------------------------------------------------------
def test_spec_feedback(corridor):
    c = corridor
    fb = c.set_spec("F (g1 &")
    assert not fb.ok and fb.line == 1 and fb.column == 8 and "^" in fb.errors[0]
    fb = c.set_spec("F g1 & F g7")
    assert not fb.ok and "g7" in fb.errors[0] and "g1" in fb.errors[0]
    assert not c.set_spec("   ").ok
    fb = c.set_spec("F g1 & (F obstacle -> F g1)")
    assert fb.ok and any("obstacle" in w and "vacuous" in w for w in fb.warnings)
    assert c.spec == "F g1 & (F obstacle -> F g1)"
    fb = c.set_spec("F g1 & G !obstacle")
    assert fb.ok and fb.warnings == () and fb.formula == "F g1 & G !obstacle"


def test_unreachable_region_feedback_and_no_plan(corridor):
    c = corridor
    c.add_region("g2", [16.0, 17.0, 8.0, 9.0])  # cell (16, 8), walled in below
    for cell in [(15, 8), (17, 8), (16, 7), (16, 9)]:
        c.paint(cell)
    fb = c.set_spec("F g1 & F g2")
    assert fb.ok and "no plan: g2 unreachable from the start" in fb.warnings
    assert not any("g1" in w for w in fb.warnings)
    with pytest.raises(NoPlanError, match="g2"):
        c.plan(stage="ltl")
    c.remove_region("g2")
    assert not c.set_spec("F g1 & F g2").ok
    with pytest.raises(ScenarioError, match="g2"):
        c.remove_region("g2")


def test_bad_regions_and_params(corridor):
    c = corridor
    with pytest.raises(ScenarioError, match="reserved"):
        c.add_region("obstacle", [1, 3, 1, 3])
    with pytest.raises(ScenarioError, match="starts with a digit"):
        c.add_region("2x", [1, 3, 1, 3])
    with pytest.raises(ScenarioError, match="ASCII"):  # the spec parser's rule (issue 9)
        c.add_region("zielé", [1, 3, 1, 3])
    with pytest.raises(ScenarioError, match="keywords"):
        c.add_region("TRUE", [1, 3, 1, 3])
    with pytest.raises(ScenarioError, match="outside"):
        c.add_region("g5", [50, 60, 1, 3])
    with pytest.raises(ScenarioError, match="positive"):
        c.set_param("dt", 0.0)
    with pytest.raises(ScenarioError, match="unknown parameter"):
        c.set_param("rho", 1.0)
    r = c.add_region_cells("g3", (5, 6), (3, 4))
    assert r.box.as_list() == [3.0, 6.0, 4.0, 7.0]
    assert c.next_region_name() == "g2"


# ---- map files ------------------------------------------------------------------------------------
def test_load_map_files():
    c = PlaygroundController()
    text = "#####\n#...#\n#.#.#\n#...#\n#####\n"
    c.load_map_file(text.encode(), "grid", name="room.txt")
    assert c.grid_map.shape == (5, 5) and c.grid_map.occupied[2, 2] and not c.grid_map.occupied[1, 3]
    mai = "type octile\nheight 3\nwidth 4\nmap\n@@@@\n@..T\n@@@@\n"
    c.load_map_file(mai.encode(), "movingai", name="x.map")
    assert c.grid_map.shape == (4, 3) and c.grid_map.occupied.sum() == 10
    from PIL import Image

    img = np.full((6, 8), 255, dtype=np.uint8)
    img[0, :] = 0  # top row of the picture = top row j = 5 of the map
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    c.load_map_file(buf.getvalue(), "image", name="pic.png")
    assert c.grid_map.shape == (8, 6) and c.grid_map.occupied[:, 5].all() and c.grid_map.occupied.sum() == 8
    with pytest.raises(MapError, match="line 2"):
        c.load_map_file(b"###\n#x#\n", "grid", name="bad.txt")
    with pytest.raises(MapError, match="unknown map kind"):
        c.load_map_file(b"", "pdf")
    assert [guess_map_kind(n) for n in ("a.map", "b.TXT", "c.png")] == ["movingai", "grid", "image"]


def test_paper_and_empty_maps():
    c = PlaygroundController()
    c.load_paper_map("complex")
    assert set(c.regions) == {"g1", "g2", "g3"} and c.grid_map.shape == (104, 82)
    c.new_empty_map(16, 10)
    assert c.grid_map.occupied[0].all() and c.grid_map.occupied[:, -1].all()
    assert c.grid_map.occupied[1:-1, 1:-1].sum() == 0
    assert c.plan(stage="ltl").reference.region_visits[-1][0] == "g1"
    with pytest.raises(ScenarioError, match="no paper map"):
        c.load_paper_map("medium")
    with pytest.raises(MapError, match="nx"):
        c.new_empty_map(2, 10)


# ---- saving ---------------------------------------------------------------------------------------
def test_save_toml_round_trip(corridor, tmp_path):
    c = corridor
    c.paint_segment((10.5, 1.5), (10.5, 7.5))
    c.add_region("g2", [4.0, 6.0, 8.0, 10.0])
    c.set_spec("F g2 & F g1 & G !obstacle")
    c.set_param("rho_min", 0.8)
    c.set_param("inflation", 0.5)
    toml, grid = c.save_toml(tmp_path / "edited.toml")
    assert grid.exists() and grid.name == "edited_map.txt"
    s = load_scenario(toml)
    assert s.grid_map == c.grid_map
    assert s.inflate_radius == 0.5 and s.inflated_map == c.inflated_map
    assert dict(s.regions) == c.regions
    assert s.spec == "F g2 & F g1 & G !obstacle"
    assert s.start == c.start and s.controller == c.controller


# ---- widgets, headless --------------------------------------------------------------------------
class _Event:
    def __init__(self, ax, x, y, button=1):
        self.inaxes, self.xdata, self.ydata, self.button = ax, x, y, button


@pytest.mark.slow
def test_widgets_plan_button_and_sliders(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    assert not app.interactive  # Agg backend: the figure is an Image widget
    app.plan_button.click()
    first = app.metrics.value
    assert "ρ (safety)" in first and "tlnav-status-ok" in app.status.value
    png_first = app.figure_widget.value
    assert png_first[:4] == b"\x89PNG"
    # a larger inflation radius keeps the LTL path further from the walls
    rho_before = app.ctl.last_result.rho
    app.sliders["inflate_radius"].value = 2.0
    assert app.ctl.inflate_radius == 2.0 and app.ctl.is_stale  # kept, marked out of date
    app.plan_button.click()
    assert app.metrics.value != first
    assert app.ctl.last_result.rho > rho_before
    assert app.figure_widget.value != png_first
    # the MILP stage through the widgets, with ρ_min from the slider
    app.sliders["inflate_radius"].value = 1.5
    app.sliders["rho_min"].value = 1.3
    app.stage.value = "full"
    app.plan_button.click()
    res = app.ctl.last_result
    assert res.tracking is not None and res.scenario.controller.rho_min == 1.3
    assert res.rho >= 1.3 - 1e-6 and "J" in app.metrics.value and not app.plan_button.disabled
    # save buttons write files
    app.save_toml_button.click()
    app.save_fig_button.click()
    app.save_smv_button.click()
    assert (tmp_path / "my_scenario.toml").exists() and (tmp_path / "my_scenario.png").exists()
    assert (tmp_path / "my_scenario.smv").read_text().startswith("MODULE main")
    assert load_scenario(tmp_path / "my_scenario.toml").controller.rho_min == 1.3


@pytest.mark.slow
def test_widgets_mouse_editing_and_errors(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    app.map_choice.value = "empty"
    app.empty_nx.value, app.empty_ny.value = 20, 12
    app.load_button.click()
    assert app.ctl.grid_map.shape == (20, 12)
    ax = app.ax_map
    app.mode.value = "paint"
    app.on_press(_Event(ax, 8.5, 1.5))
    app.on_motion(_Event(ax, 8.5, 4.0))
    app.on_release(_Event(ax, 8.5, 6.5))
    assert app.ctl.grid_map.occupied[8, 1:7].all() and app.ctl.grid_map.occupied[8].sum() == 8
    app.mode.value = "region"
    app.region_name.value = "home"
    app.on_press(_Event(ax, 3.2, 8.1))
    app.on_motion(_Event(ax, 4.0, 9.0))
    app.on_release(_Event(ax, 4.9, 9.9))
    assert app.ctl.regions["home"].box.as_list() == [3.0, 5.0, 8.0, 10.0]
    assert "home" in app.region_remove.options
    app.mode.value = "start"
    app.on_press(_Event(ax, 14.5, 3.5))
    assert app.ctl.start == (14.5, 3.5)
    app.spec_text.value = "F home & F g1"
    assert app.last_feedback.ok and "✓" in app.spec_feedback.value
    app.plan_button.click()
    cells = app.ctl.last_result.reference.cells
    assert not any(i == 8 and 1 <= j <= 6 for i, j in cells)
    # errors end up in the widgets, not as exceptions
    app.spec_text.value = "F (home"
    assert "column" in app.spec_feedback.value
    assert app.plan_button.disabled and "column" in app.plan_button.tooltip
    app.plan()
    assert "tlnav-status-error" in app.status.value and "not planned" in app.status.value
    app.mode.value = "start"
    app.on_press(_Event(ax, 8.5, 3.5))  # a wall
    assert "inside a wall" in app.status.value and app.ctl.start == (14.5, 3.5)


def test_widgets_auto_replan_and_upload(tmp_path):
    import datetime

    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    app.auto_replan.value = True
    app.sliders["inflate_radius"].value = 1.0  # re-plans by itself
    first = app.ctl.last_result
    assert first is not None and first.scenario.inflate_radius == 1.0
    app.sliders["inflate_radius"].value = 2.5
    second = app.ctl.last_result
    assert second is not first and second.rho > first.rho and "2.5" not in first.metrics
    # a text grid through the FileUpload widget (ipywidgets 8 value format)
    grid = "##########\n#........#\n#........#\n#........#\n##########\n"
    app.upload.value = ({"name": "room.txt", "type": "text/plain", "size": len(grid),
                         "content": memoryview(grid.encode()),
                         "last_modified": datetime.datetime.now(datetime.timezone.utc)},)
    assert app.ctl.grid_map.shape == (10, 5) and app.ctl.name == "room.txt"
    assert "loaded room.txt" in app.status.value


def test_export_smv_follows_edits(corridor):
    import re

    c = corridor
    c.paint((6, 4))
    model = c.export_smv()
    nx = c.grid_map.nx
    states = {int(v) for v in re.search(r"state : \{([^}]*)\}", model).group(1).split(",")}
    free = {j * nx + i + 1 for i, j in np.argwhere(~c.inflated_map.occupied)}
    assert states == free and 4 * nx + 6 + 1 not in states
    assert f"init(state) := {2 * nx + 2 + 1};" in model
    assert "LTLSPEC ! (" in model
    goal = {j * nx + i + 1 for i, j in c.grid_map.cells_in_box(c.regions["g1"].box)}
    spec_line = next(line for line in model.splitlines() if line.startswith("LTLSPEC"))
    assert {int(v) for v in re.findall(r"x\.state = (\d+)", spec_line)} == goal


@pytest.mark.slow
def test_plan_button_disabled_and_status_while_planning(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    seen = []
    real_plan = app.ctl.plan

    def spy(**kw):
        seen.append((app.plan_button.disabled, app.status.value))
        return real_plan(**kw)

    app.ctl.plan = spy
    app.plan_button.click()
    assert seen and seen[0][0] is True and "planning" in seen[0][1]
    assert not app.plan_button.disabled and "plan #1 (LTL path) done" in app.status.value
    app.plan_button.click()
    assert "plan #2 (LTL path) done" in app.status.value


# ---- issue 14: the playground as a research tool (state feedback) ---------------------------------
class FakeLoop:
    """A manual stand-in for the kernel's event loop: ``call_later`` queues, ``fire`` runs."""

    class Handle:
        def __init__(self, fn):
            self.fn, self.cancelled = fn, False

        def cancel(self):
            self.cancelled = True

    def __init__(self):
        self.handles = []

    def call_later(self, delay, fn):
        assert delay in (pytest.approx(0.3), pytest.approx(0.05), pytest.approx(1.0))  # spec check, auto re-plan, out-of-date frame
        h = self.Handle(fn)
        self.handles.append(h)
        return h

    def fire(self):
        due, self.handles = self.handles, []
        for h in due:
            if not h.cancelled:
                h.fn()


def _all_texts(c, app=None):
    """Every text the playground shows for the controller's current state."""
    from tlnav_lib.apps.playground import result_details, result_summary

    out = [c.status.text, c.stale_message(), c.plan_blocker() or "", c.spec_feedback.message]
    if c.last_result is not None:
        out += [f"{k}: {v}" for k, v, _ in result_summary(c.last_result)]
        out += [f"{k}: {v}" for k, v in result_details(c.last_result)]
    if app is not None:
        out += [app.status.value, app.stale_badge.value, app.metrics.value, app.details_html.value,
                app.spec_feedback.value, app.plan_button.tooltip]
    return out


def test_issue14_stale_result_marked_after_any_setting_change(corridor):
    c = corridor
    c.plan(stage="ltl")
    assert c.stale_reasons() == () and c.stale_message() == ""
    edits = [
        (lambda: c.set_param("rho_min", 0.6), "ρ_min 1 → 0.6 m"),
        (lambda: c.set_param("q1", 8), "q1 7 → 8"),
        (lambda: c.set_param("inflation", 0.5), "inflation 0 → 0.5 m"),
        (lambda: c.paint((12, 5)), "walls edited"),
        (lambda: c.set_start(3.5, 2.5), "start moved to (3.5, 2.5) m"),
        (lambda: c.add_region("g2", [4.0, 6.0, 8.0, 10.0]), "regions: g2 added"),
        (lambda: c.set_spec("F g1"), "spec edited"),
        (lambda: c.set_stage("milp"), "stage LTL path → LTL + MILP"),
    ]
    for edit, reason in edits:
        before = c.last_result
        edit()
        assert c.last_result is before  # the result stays on screen ...
        assert reason in c.stale_reasons() and c.is_stale  # ... marked out of date, saying why
        assert "settings changed" in c.stale_message() and "press Plan" in c.stale_message()
        c.plan()
        assert not c.is_stale
    # changing a setting back makes the result current again
    c.set_param("rho_min", 0.7)
    c.set_param("rho_min", 0.6)
    assert not c.is_stale


def test_issue14_stale_marker_in_widgets_dims_result(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    app.plan()
    fresh_png = app.figure_widget.value
    assert app.stale_badge.value == "" and "tlnav-result-stale" not in app.metrics.value
    app.sliders["rho_min"].value = 1.5  # auto re-plan is off
    assert "settings changed (ρ_min 1 → 1.5 m)" in app.stale_badge.value
    assert "tlnav-result-stale" in app.metrics.value and "ρ (safety)" in app.metrics.value
    assert app.figure_widget.value != fresh_png  # dimmed, with an "out of date" label
    assert "out of date" in app.ax_rho.get_title()
    assert "plan #1" not in app.status.value  # the status speaks about the last action
    app.plan()
    assert app.stale_badge.value == "" and "out of date" not in app.ax_rho.get_title()


def test_issue14_plan_with_invalid_spec_keeps_last_result(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    good = app.plan()
    png = app.figure_widget.value
    app.spec_text.value = "F (g1 &"
    c = app.ctl
    assert c.plan_blocker() is not None and "column 8" in c.plan_blocker()
    assert app.plan_button.disabled and "fix the spec" in app.plan_button.tooltip
    assert app.plan() is None and c.last_result is good  # kept
    assert c.status.kind == "error" and c.status.text.startswith("not planned: fix the spec first")
    assert "^" not in c.status.text and "\n" not in c.status.text  # the caret is in the spec box only
    assert "no plan yet" not in app.metrics.value and "ρ (safety)" in app.metrics.value
    assert "spec edited" in app.stale_badge.value
    drawn = [ln for ln in app.ax_map.lines if ln.get_visible() and len(ln.get_xdata()) > 1]
    assert drawn and all(ln.get_alpha() < 0.5 for ln in drawn)  # the old path is still drawn, dimmed
    assert app.figure_widget.value != png
    app.spec_text.value = "F g1 & G !obstacle"
    assert not app.plan_button.disabled and not c.is_stale


def test_issue14_no_numpy_reprs_in_status_text(corridor, tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(controller=corridor, stage="ltl", out_dir=tmp_path)
    c = app.ctl
    seen = []
    f = np.float64
    steps = [
        ("add_region", "g2", [f(3.0), f(9.0), f(8.0), f(10.0)]),
        ("add_region_cells", "g3", np.array([5, 6]), np.array([6, 7])),
        ("set_start", f(3.5), f(2.5)),
        ("set_start", f(0.5), f(0.5)),  # a wall: error
        ("set_param", "rho_min", f(1.25)),
        ("set_param", "dt", f(0.0)),  # error
        ("set_param", "inflation", np.float32(0.5)),
        ("plan",),
        ("paint_segment", (f(10.5), f(1.5)), (f(10.5), f(6.5))),
        ("remove_region", "g3"),
        ("plan", "milp"),
        ("save_toml", tmp_path / "x.toml"),
        ("save_smv", tmp_path / "x.smv"),
        ("new_empty_map", np.int64(12), np.int64(8)),
    ]
    for name, *args in steps:
        c.act(name, *args)
        app._refresh_state()
        seen += _all_texts(c, app)
    on_map = app.ctl.regions
    app.mode.value = "region"
    app.region_name.value = "g4"
    app.on_press(_Event(app.ax_map, np.float64(2.2), np.float64(2.2)))
    app.on_release(_Event(app.ax_map, np.float64(4.9), np.float64(4.9)))
    assert "g4" in on_map
    seen += _all_texts(c, app)
    assert any("region g2 = x 3–9, y 8–10 m" in t for t in seen)
    assert any("ρ (safety)" in t for t in seen)
    for t in seen:
        assert "np." not in t and "float64" not in t and "array(" not in t, t


@pytest.mark.slow
def test_issue14_every_action_writes_its_own_status(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    c, ax = app.ctl, app.ax_map
    app.plan()
    assert app.status_message.startswith("plan #1")
    # paint: the status now speaks about the stroke, and the table still shows the (dimmed) result
    app.mode.value = "paint"
    app.on_press(_Event(ax, 30.5, 27.5))
    app.on_release(_Event(ax, 30.5, 29.5))
    assert app.status_message == "painted 3 wall cells"
    assert "no plan yet" not in app.metrics.value and "walls edited" in app.stale_badge.value
    app.sliders["inflate_radius"].value = 2.0
    assert app.status_message == "inflation = 2 m" and "inflation 1.5 → 2 m" in app.stale_badge.value
    # a bad start, then a good one: the error goes away
    app.mode.value = "start"
    app.on_press(_Event(ax, 0.5, 0.5))
    assert "inside a wall" in app.status_message and c.status.kind == "error"
    app.on_press(_Event(ax, 8.5, 8.5))
    assert app.status_message == "start = (8.5, 8.5) m" and "wall" not in app.status.value
    # a bad region name, then removing a region: the old name error does not stay
    app.mode.value = "region"
    app.region_name.value = "2bad"
    app.on_press(_Event(ax, 20.5, 20.5))
    app.on_release(_Event(ax, 22.5, 22.5))
    assert "starts with a digit" in app.status_message
    app.region_remove.value = "g1"
    app.region_remove_button.click()
    assert app.status_message == "removed region g1"
    # ... and the spec box explains the now unknown g1, with what to do about it
    assert not app.last_feedback.ok and any("region" in h for h in app.last_feedback.hints)
    # typing in the spec box clears the status line (the spec box speaks for the spec)
    app.spec_text.value = "G !obstacle"
    assert app.status_message == "" and app.last_feedback.ok
    # every action name has its own status
    for name in ("set_stage", "set_param", "remove_region"):
        assert c.act(name, *{"set_stage": ("milp",), "set_param": ("q2", 0.5),
                             "remove_region": ("nope",)}[name]).action == name


@pytest.mark.slow
def test_issue14_spec_check_debounced_and_paint_updates_only_the_image(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    loop = FakeLoop()
    app = PlaygroundApp(stage="ltl", out_dir=tmp_path, call_later=loop.call_later)
    checks = []
    real = app.ctl.check_spec
    app.ctl.check_spec = lambda text, advice=True: (checks.append(text), real(text, advice))[1]
    burst = "F g1 & G !obstacle & (F g1 | F g1)  "  # 36 characters, typed one at a time
    assert len(burst) == 36
    for k in range(1, len(burst) + 1):
        app.spec_text.value = burst[:k]
    assert checks == [] and app.spec_debounce.pending  # nothing checked while typing
    loop.fire()
    assert checks == [burst] and app.last_feedback.text == burst and app.last_feedback.ok
    # a paint stroke redraws only the map picture until the button is released
    app.plan()
    redraws = []
    real_redraw = app.redraw
    app.redraw = lambda **kw: (redraws.append(1), real_redraw(**kw))
    app.mode.value = "paint"
    ax = app.ax_map
    assert not app.ctl.grid_map.occupied[30, 3:14].any()
    app.on_press(_Event(ax, 30.5, 3.5))
    for k in range(20):
        app.on_motion(_Event(ax, 30.5, 3.5 + 0.5 * k))
    assert redraws == [] and app.ctl.grid_map.occupied[30, 3:13].all()
    img = np.asarray(app._map_image.get_array())
    assert (img.T[30, 3:13] == 1.0).all()  # the picture follows the stroke (set_data)
    app.on_release(_Event(ax, 30.5, 13.5))
    assert redraws == [1] and app.status_message == "painted 11 wall cells"
    # Plan flushes a spec check that is still waiting
    app.spec_text.value = "F (g1"
    assert app.plan() is None and "not planned" in app.status_message


def test_issue14_auto_replan_coalesced(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    loop = FakeLoop()
    app = PlaygroundApp(stage="ltl", out_dir=tmp_path, call_later=loop.call_later)
    app.plan()
    planned = []
    real = app.ctl.plan
    app.ctl.plan = lambda **kw: (planned.append(app.ctl.controller.rho_min), real(**kw))[1]
    app.auto_replan.value = True
    for v in (1.1, 1.2, 1.3):  # three arrow-key presses on the slider
        app.sliders["rho_min"].value = v
    assert planned == [] and app.ctl.is_stale
    loop.fire()
    assert planned == [1.3] and not app.ctl.is_stale  # one plan, with the last value
    loop.fire()
    assert planned == [1.3]
    # the Debouncer on its own: the last request wins, cancel drops it
    from tlnav_lib.apps.playground import Debouncer

    d, calls = Debouncer(0.3, loop.call_later), []
    for k in range(3):
        d.request(lambda k=k: calls.append(k))
    loop.fire()
    d.request(lambda: calls.append("dropped"))
    d.cancel()
    loop.fire()
    assert calls == [2] and d.calls == 1 and not d.pending


@pytest.mark.slow
def test_issue14_map_picker_loads_on_choice(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="ltl", out_dir=tmp_path)
    assert app.empty_nx.layout.display == "none" and app.empty_ny.layout.display == "none"
    app.map_choice.value = "complex"  # no Load button press
    assert app.ctl.grid_map.shape == (104, 82) and app.status_message.startswith("loaded Complex")
    app.map_choice.value = "empty"
    assert app.ctl.grid_map.shape == (30, 20) and app.empty_nx.layout.display is None
    assert app.load_button.description == "New grid"
    app.empty_nx.value = 16
    app.load_button.click()
    assert app.ctl.grid_map.shape == (16, 20)


@pytest.mark.slow
def test_issue14_layout_and_labels(tmp_path):
    from tlnav_lib.apps.widgets import PlaygroundApp

    app = PlaygroundApp(stage="milp", out_dir=tmp_path)
    assert app.region_name.style.description_width == "initial"  # "Region name" in full
    assert app.mode.style.button_width and app.stage.style.button_width  # compact: label on the same row
    assert app.spec_feedback.layout.height  # fixed height: errors do not push the sliders down
    assert "tlnav-upload" in app.upload._dom_classes and "Upload map" in app.widget.children[0].value
    app.plan()
    # the ρ label does not sit on the dotted ρ_min line
    app.canvas.draw()
    r = app.ax_rho
    label = next(t for t in r.texts if t.get_text().startswith("ρ = "))
    box = label.get_window_extent(app.canvas.get_renderer())
    line_y = r.transData.transform((0, app.ctl.controller.rho_min))[1]
    assert not box.y0 <= line_y <= box.y1
    res = app.ctl.last_result
    rho = brute_force_wall_distance(app.ctl.grid_map, np.column_stack([res.tracking.x, res.tracking.y])).min()
    assert label.get_text() == f"ρ = {rho:.2f} m"


def test_issue14_metrics_table_leads_with_results():
    import re

    from tlnav_lib.apps.playground import result_details, result_summary

    c = PlaygroundController()
    r = c.plan(stage="milp")
    rows = result_summary(r)
    names = [n for n, _, _ in rows]
    assert names[:3] == ["ρ (safety)", "spec satisfied", "J"]
    assert "total time" in names and "trajectory length" in names
    text = dict((n, v) for n, v, _ in rows)
    rho = brute_force_wall_distance(c.grid_map, np.column_stack([r.tracking.x, r.tracking.y])).min()
    assert text["ρ (safety)"] == f"{rho:.2f} m ≥ ρ_min 1 m: pass"
    assert re.fullmatch(r"yes \(F g1 at t = \d+(\.\d)? s\)", text["spec satisfied"])
    details = dict(result_details(r))
    assert "transition system build" in details and "MILP binaries" in details
    assert not set(details) & set(text)
    for v in list(text.values()) + list(details.values()):
        assert not re.search(r"\d\.\d{4,}", v), v  # meaningful digits only
    assert re.fullmatch(r"\d+(\.\d+)? ms", details["transition system build"])


def test_issue14_save_toml_validates(tmp_path, monkeypatch):
    c = PlaygroundController()
    c.remove_region("g1")  # the spec still says F g1
    st = c.act("save_toml", tmp_path / "bad.toml")
    assert st.kind == "error" and st.text.startswith("not saved") and "g1" in st.text
    assert not (tmp_path / "bad.toml").exists() and not (tmp_path / "bad_map.txt").exists()
    with pytest.raises(ScenarioError, match="not saved"):
        c.save_toml(tmp_path / "bad.toml")
    c.set_spec("G !obstacle")
    monkeypatch.chdir(tmp_path)
    st = c.act("save_toml", tmp_path / "out" / "ok.toml")
    assert st.text == "saved out/ok.toml and ok_map.txt"  # relative to the notebook's folder
    assert load_scenario(tmp_path / "out" / "ok.toml").spec == "G !obstacle"


def test_issue14_hint_for_missing_goal_region():
    c = PlaygroundController()
    c.load_map_file(b"######\n#....#\n#....#\n######\n", "grid", name="room.txt")
    assert c.regions == {}
    st = c.act("load_map_file", b"######\n#....#\n#....#\n######\n", "grid", name="room.txt")
    assert "no goal regions yet" in st.text
    fb = c.set_spec("F g1 & G !obstacle")
    assert not fb.ok and "'g1'" in fb.errors[0]
    assert fb.hints and "mouse mode 'region'" in fb.hints[0] and "hint:" in fb.message


def test_issue14_verdict_and_pipeline_errors(monkeypatch):
    from tlnav_lib import pipeline
    from tlnav_lib.errors import SpecViolationError, TimeLimitError

    c = PlaygroundController()
    good = c.plan(stage="ltl")
    assert good.spec_satisfied is True and "spec satisfied" in c.result_status().text
    c.set_param("rho_min", 1.2)
    real_run = pipeline.run

    def timeout(*a, **k):
        raise TimeLimitError("HiGHS stopped at its time limit of 1 s before finding a solution")

    monkeypatch.setattr(pipeline, "run", timeout)
    st = c.act("plan", "milp")
    assert st.kind == "error" and st.text.startswith("MILP time limit reached without a solution")
    assert c.last_result is good and "the last Plan failed" in c.stale_message()

    def violated(scen, **k):
        res = real_run(scen, **k)
        raise SpecViolationError("internal error (please report): the tracked trajectory does not "
                                 "satisfy the spec 'F g1'", res)

    monkeypatch.setattr(pipeline, "run", violated)
    st = c.act("plan", "ltl")
    assert st.kind == "error" and "please report" in st.text
    assert c.last_result is not good and not c.is_stale  # the offending result is shown

    def bug(*a, **k):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(pipeline, "run", bug)
    st = c.act("plan")
    assert st.text == "internal error (please report): ZeroDivisionError: division by zero"


def test_issue14_busy_indicator():
    from tlnav_lib.apps.playground import Status
    from tlnav_lib.apps.widgets import status_html

    assert "tlnav-spinner" in status_html(Status("planning…", "busy"))
    assert "tlnav-spinner" not in status_html(Status("plan #1 done", "ok"))
