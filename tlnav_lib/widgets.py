"""The playground's widgets: a thin ipywidgets / ipympl layer over :class:`PlaygroundController`.

Build it in a notebook with::

    %matplotlib widget
    from tlnav_lib.widgets import PlaygroundApp
    app = PlaygroundApp()
    app.widget            # display the whole playground

With the ``ipympl`` backend (``%matplotlib widget``) the map is an interactive canvas: press and
drag to paint or erase walls, click to set the start, drag a rectangle to draw a goal region
(mode selector above the map). With any other backend (inline, Agg: no frontend, tests) the figure
is shown as a PNG image widget and the mouse handlers can be called directly
(:meth:`PlaygroundApp.on_press` / ``on_motion`` / ``on_release`` take matplotlib-like events).

Every widget carries a CSS class ``tlnav-<name>`` so browser tests can find it.
"""

from __future__ import annotations

import html
import io
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .errors import TlnavError
from .playground import PlaygroundController, PlaygroundResult, guess_map_kind
from .scenario import data_path

#: Slider ranges: name -> (label, min, max, step).
SLIDERS = {
    "rho_min": ("ρ_min [m]", 0.0, 3.0, 0.1),
    "q1": ("q1", 0.0, 20.0, 0.1),
    "q2": ("q2", 0.0, 5.0, 0.05),
    "dt": ("dt [s]", 0.2, 2.0, 0.1),
    "u_max": ("u_max [m/s²]", 0.1, 3.0, 0.1),
    "inflate_radius": ("inflation [m]", 0.0, 4.0, 0.25),
}
MODES = ("paint", "erase", "start", "region")
MAP_CHOICES = (("Simple (paper, Example A)", "simple"), ("Complex (paper, Example B)", "complex"),
               ("Empty grid", "empty"))


def _interactive_backend() -> bool:
    """Whether figures made with pyplot are ipympl canvases (``%matplotlib widget``)."""
    return "ipympl" in matplotlib.get_backend().lower() or "widget" in matplotlib.get_backend().lower()


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return f"{int(v):d}"
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
    return html.escape(str(v))


def metrics_html(metrics: dict, columns: int = 3) -> str:
    """A compact HTML table of ``metrics`` (name -> value), laid out in ``columns`` column pairs."""
    items = list(metrics.items())
    n = -(-len(items) // columns) if items else 0
    cells = "padding:1px 6px;line-height:1.35"
    rows = []
    for r in range(n):
        tds = []
        for c in range(columns):
            k = c * n + r
            if k < len(items):
                name, v = items[k]
                tds.append(f"<td style='{cells}'>{html.escape(name)}</td>"
                           f"<td style='{cells};text-align:right;padding-right:18px'><b>{_fmt(v)}</b></td>")
        rows.append("<tr>" + "".join(tds) + "</tr>")
    return (f"<table class='tlnav-metrics-table' style='font-size:12px;border-collapse:collapse'>"
            f"{''.join(rows)}</table>")


class PlaygroundApp:
    """The playground: map editor, spec box, settings, Plan button, figure and metrics.

    Parameters
    ----------
    controller : PlaygroundController, optional
        The state to edit (default: a new controller on the paper's Simple map).
    stage : {"milp", "ltl"}
        Initial stage of the Plan button (reference path only, or with MILP tracking).
    out_dir : path-like, optional
        Folder the save buttons write to (default: ``playground/`` in the project folder).

    Attributes
    ----------
    widget : ipywidgets.Widget
        The whole app, to display.
    plan_button, status, metrics, spec_text, spec_feedback, mode, sliders (dict name -> slider),
    auto_replan, stage, map_choice, upload, figure, canvas : the parts, for scripts and tests.
    """

    def __init__(self, controller: PlaygroundController | None = None, stage: str = "milp",
                 out_dir=None):
        import ipywidgets as W

        self.ctl = controller if controller is not None else PlaygroundController()
        self.out_dir = Path(out_dir) if out_dir is not None else data_path().parent / "playground"
        self._drag = None  # (mode, first point, last point) while the mouse button is down
        self._result_artists: list = []
        self.busy = False
        self.plans_done = 0

        # -- map choice and upload ------------------------------------------------------------
        self.map_choice = W.Dropdown(options=MAP_CHOICES, value="simple", description="Map",
                                     layout=W.Layout(width="260px"))
        small = {"description_width": "24px"}
        self.empty_nx = W.BoundedIntText(value=30, min=4, max=500, description="nx", style=small,
                                         layout=W.Layout(width="110px"))
        self.empty_ny = W.BoundedIntText(value=20, min=4, max=500, description="ny", style=small,
                                         layout=W.Layout(width="110px"))
        self.load_button = W.Button(description="Load map", icon="folder-open")
        self.upload = W.FileUpload(accept=".png,.jpg,.jpeg,.bmp,.txt,.map,.grid", multiple=False,
                                   description="Upload map")
        self.load_button.on_click(lambda _: self._guard(self._load_choice))
        self.upload.observe(lambda ch: self._guard(self._load_upload), names="value")

        # -- editing ------------------------------------------------------------------------
        self.mode = W.ToggleButtons(options=MODES, value="paint", description="Mouse",
                                    tooltips=["paint walls", "erase walls", "set the start",
                                              "drag a rectangle: new goal region"])
        self.region_name = W.Text(value=self.ctl.next_region_name(), description="Region name",
                                  layout=W.Layout(width="220px"))
        self.region_remove = W.Dropdown(options=list(self.ctl.regions), description="Remove",
                                        layout=W.Layout(width="200px"))
        self.region_remove_button = W.Button(description="Remove region", icon="trash")
        self.region_remove_button.on_click(lambda _: self._guard(self._remove_region))

        # -- spec ---------------------------------------------------------------------------
        self.spec_text = W.Textarea(value=self.ctl.spec, description="LTL spec",
                                    continuous_update=True, layout=W.Layout(width="560px", height="48px"))
        self.spec_feedback = W.HTML()
        self.spec_text.observe(lambda ch: self._spec_changed(), names="value")

        # -- settings -----------------------------------------------------------------------
        self.sliders = {}
        for name, (label, lo, hi, step) in SLIDERS.items():
            v = min(max(self.ctl.get_param(name), lo), hi)
            sl = W.FloatSlider(value=v, min=lo, max=hi, step=step, description=label,
                               continuous_update=False, readout_format=".2f",
                               style={"description_width": "100px"}, layout=W.Layout(width="380px"))
            sl.add_class(f"tlnav-{name}")
            sl.observe(lambda ch, name=name: self._param_changed(name, ch["new"]), names="value")
            self.sliders[name] = sl
        self.stage = W.ToggleButtons(options=(("LTL path", "ltl"), ("LTL + MILP", "milp")), value=stage,
                                     description="Stage")
        self.auto_replan = W.Checkbox(value=False, description="re-plan automatically")
        self.plan_button = W.Button(description="Plan", button_style="primary", icon="play")
        self.plan_button.on_click(lambda _: self.plan())
        self.status = W.HTML(value="ready")
        self.status_message = "ready"  # the status line as plain text
        self.metrics = W.HTML(value="<i>no plan yet: press Plan</i>")

        # -- export -------------------------------------------------------------------------
        self.save_name = W.Text(value="my_scenario", description="File name",
                                layout=W.Layout(width="240px"))
        self.save_toml_button = W.Button(description="Save TOML", icon="save")
        self.save_smv_button = W.Button(description="Export NuSMV", icon="file-code")
        self.save_fig_button = W.Button(description="Save figure", icon="image")
        self.save_toml_button.on_click(lambda _: self._guard(self.save_toml))
        self.save_smv_button.on_click(lambda _: self._guard(self.save_smv))
        self.save_fig_button.on_click(lambda _: self._guard(self.save_figure))

        # -- figure -------------------------------------------------------------------------
        self.interactive = _interactive_backend()
        if self.interactive:
            import matplotlib.pyplot as plt

            with plt.ioff():
                self.figure = plt.figure(figsize=(8.6, 4.0))
            self.canvas = self.figure.canvas
            self.canvas.header_visible = False
            self.canvas.toolbar_visible = False
            self.canvas.footer_visible = False
            self.canvas.resizable = False
            self.canvas.capture_scroll = False
            self.figure_widget = self.canvas
            for ev, fn in (("button_press_event", self.on_press), ("motion_notify_event", self.on_motion),
                           ("button_release_event", self.on_release)):
                self.canvas.mpl_connect(ev, fn)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.figure = Figure(figsize=(8.6, 4.0))
            self.canvas = FigureCanvasAgg(self.figure)
            self.figure_widget = W.Image(format="png")
        self.figure_widget.add_class("tlnav-figure")
        gs = self.figure.add_gridspec(1, 2, width_ratios=(1.35, 1.0), wspace=0.25)
        self.ax_map = self.figure.add_subplot(gs[0])
        self.ax_rho = self.figure.add_subplot(gs[1])
        self.figure.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.92)

        for w, cls in ((self.plan_button, "plan"), (self.status, "status"), (self.metrics, "metrics"),
                       (self.spec_text, "spec"), (self.spec_feedback, "spec-feedback"), (self.mode, "mode"),
                       (self.map_choice, "map"), (self.load_button, "load"), (self.stage, "stage"),
                       (self.auto_replan, "auto-replan"), (self.region_name, "region-name")):
            w.add_class(f"tlnav-{cls}")

        row = W.HBox
        self.widget = W.VBox([
            row([self.map_choice, self.empty_nx, self.empty_ny, self.load_button, self.upload]),
            row([self.mode, self.region_name]),
            row([self.region_remove, self.region_remove_button]),
            self.figure_widget,
            row([self.spec_text]), self.spec_feedback,
            row([W.VBox([self.sliders[k] for k in ("rho_min", "q1", "q2")]),
                 W.VBox([self.sliders[k] for k in ("dt", "u_max", "inflate_radius")])]),
            row([self.stage, self.plan_button, self.auto_replan]),
            self.status,
            self.metrics,
            row([self.save_name, self.save_toml_button, self.save_smv_button, self.save_fig_button]),
        ])
        self.widget.add_class("tlnav-playground")
        self._sync_from_controller()

    # -- helpers --------------------------------------------------------------------------------
    def _set_status(self, text: str, kind: str = "info") -> None:
        self.status_message = text
        color = {"info": "#333", "busy": "#a60", "ok": "#070", "error": "#b00"}[kind]
        body = html.escape(text)
        if "\n" in text:
            body = f"<pre style='margin:0;color:{color}'>{body}</pre>"
        self.status.value = f"<span class='tlnav-status-{kind}' style='color:{color}'>{body}</span>"

    def _guard(self, fn, *args) -> bool:
        """Run an action; show our errors in the status line instead of raising."""
        try:
            fn(*args)
            return True
        except TlnavError as exc:
            self._set_status(str(exc), "error")
            return False

    def _sync_from_controller(self) -> None:
        """Refresh every widget from the controller's state (after loading a map)."""
        self._syncing = True
        try:
            for name, sl in self.sliders.items():
                sl.value = min(max(self.ctl.get_param(name), sl.min), sl.max)
            self.spec_text.value = self.ctl.spec
            self._refresh_regions()
        finally:
            self._syncing = False
        self._spec_changed()
        self._clear_result()
        self.redraw()

    def _refresh_regions(self) -> None:
        self.region_remove.options = list(self.ctl.regions)
        self.region_name.value = self.ctl.next_region_name()

    # -- actions --------------------------------------------------------------------------------
    def _load_choice(self) -> None:
        choice = self.map_choice.value
        if choice == "empty":
            self.ctl.new_empty_map(int(self.empty_nx.value), int(self.empty_ny.value))
        else:
            self.ctl.load_paper_map(choice)
        self._sync_from_controller()
        self._set_status(f"loaded {self.ctl.name}", "ok")

    def _load_upload(self) -> None:
        files = self.upload.value
        if not files:
            return
        f = files[0] if isinstance(files, (tuple, list)) else next(iter(files.values()))
        name = f["name"] if isinstance(f, dict) else f.name
        content = f["content"] if isinstance(f, dict) else f.content
        self.ctl.load_map_file(bytes(content), guess_map_kind(name), name=name)
        self._sync_from_controller()
        self._set_status(f"loaded {name}: {self.ctl.grid_map.nx} x {self.ctl.grid_map.ny} cells", "ok")

    def _remove_region(self) -> None:
        if self.region_remove.value:
            self.ctl.remove_region(self.region_remove.value)
            self._refresh_regions()
            self._spec_changed()
            self._map_edited()

    def _spec_changed(self) -> None:
        if getattr(self, "_syncing", False):
            return
        fb = self.ctl.set_spec(self.spec_text.value)
        parts = [f"<pre style='color:#b00;margin:0'>{html.escape(e)}</pre>" for e in fb.errors]
        parts += [f"<div style='color:#a60'>⚠ {html.escape(w)}</div>" for w in fb.warnings]
        if fb.ok and not fb.warnings:
            parts.append(f"<div style='color:#070'>✓ {html.escape(fb.formula)}</div>")
        self.spec_feedback.value = "".join(parts)
        self.last_feedback = fb

    def _param_changed(self, name: str, value: float) -> None:
        if getattr(self, "_syncing", False):
            return
        if self._guard(self.ctl.set_param, name, float(value)):
            if name == "inflate_radius":
                self._spec_changed()
                self._clear_result()
                self.redraw()
            if self.auto_replan.value:
                self.plan()

    def _map_edited(self) -> None:
        self._clear_result()
        self.redraw()
        if self.auto_replan.value:
            self.plan()

    def plan(self) -> PlaygroundResult | None:
        """Run the chosen stage (the Plan button); errors go to the status line."""
        if self.busy:
            return None
        self.busy = True
        self.plan_button.disabled = True
        stage = self.stage.value
        self._set_status("planning: LTL reference path" + (" + MILP tracking…" if stage == "milp" else "…"),
                         "busy")
        try:
            res = self.ctl.plan(stage=stage)
        except TlnavError as exc:
            self._set_status(str(exc), "error")
            self._clear_result()
            self.redraw()
            return None
        finally:
            self.busy = False
            self.plan_button.disabled = False
        self.plans_done += 1
        self.metrics.value = metrics_html(res.metrics)
        self._set_status(f"plan #{self.plans_done} done in {res.metrics['total time [s]']:.2f} s: "
                         f"ρ = {res.rho:.3f} m"
                         + (f", J = {res.tracking.J:.2f}" if res.tracking is not None else ""), "ok")
        self.redraw()
        return res

    def save_toml(self) -> tuple[Path, Path]:
        """Save the edited scenario as TOML (and its map as a text grid) in ``out_dir``."""
        p, m = self.ctl.save_toml(self.out_dir / f"{self.save_name.value or 'scenario'}.toml")
        self._set_status(f"saved {p} and {m.name}", "ok")
        return p, m

    def save_smv(self) -> Path:
        """Write the scenario's NuSMV model (the paper's Figure 1 format) to ``out_dir``."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        p = self.out_dir / f"{self.save_name.value or 'scenario'}.smv"
        p.write_text(self.ctl.export_smv(), encoding="utf-8")
        self._set_status(f"saved {p}", "ok")
        return p

    def save_figure(self, path=None) -> Path:
        """Save the current figure as PNG (default ``<out_dir>/<file name>.png``)."""
        if path is None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            path = self.out_dir / f"{self.save_name.value or 'scenario'}.png"
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.figure.savefig(path, dpi=110)
        self._set_status(f"saved {path}", "ok")
        return path

    # -- mouse ----------------------------------------------------------------------------------
    def on_press(self, event) -> None:
        """Mouse press on the map: start painting, erasing, placing the start or drawing a region."""
        if event.inaxes is not self.ax_map or event.xdata is None or getattr(event, "button", 1) not in (1, None):
            return
        p = (float(event.xdata), float(event.ydata))
        mode = self.mode.value
        if mode in ("paint", "erase"):
            self._drag = (mode, p, p)
            if self.ctl.paint_segment(p, p, wall=(mode == "paint")):
                self._update_map_image()
        elif mode == "start":
            if self._guard(self.ctl.set_start, *p):
                self._spec_changed()
                self._map_edited()
        else:
            self._drag = (mode, p, p)

    def on_motion(self, event) -> None:
        """Mouse drag on the map: continue the current stroke or region box."""
        if self._drag is None or event.inaxes is not self.ax_map or event.xdata is None:
            return
        mode, p0, last = self._drag
        p = (float(event.xdata), float(event.ydata))
        if mode in ("paint", "erase"):
            if self.ctl.paint_segment(last, p, wall=(mode == "paint")):
                self._update_map_image()
            self._drag = (mode, p0, p)
        else:
            self._drag = (mode, p0, p)
            self._draw_rubber_band(p0, p)

    def on_release(self, event) -> None:
        """Mouse release: finish the stroke (region: add the dragged box) and re-plan if automatic."""
        if self._drag is None:
            return
        mode, p0, last = self._drag
        self._drag = None
        if event.xdata is not None and event.inaxes is self.ax_map:
            p = (float(event.xdata), float(event.ydata))
            if mode in ("paint", "erase"):
                self.ctl.paint_segment(last, p, wall=(mode == "paint"))
            last = p
        if mode == "region":
            gm = self.ctl.grid_map
            a = gm.cells_of([p0])[0]
            b = gm.cells_of([last])[0]
            name = self.region_name.value.strip() or self.ctl.next_region_name()
            if self._guard(self.ctl.add_region_cells, name, a, b):
                self._refresh_regions()
                self._set_status(f"region {name} = {self.ctl.regions[name].box.as_list()} m", "ok")
            self._spec_changed()
        else:
            self._spec_changed()
        self._map_edited()

    # -- drawing --------------------------------------------------------------------------------
    def _clear_result(self) -> None:
        self.ctl.last_result = None
        self.metrics.value = "<i>no plan yet: press Plan</i>"

    def _update_map_image(self) -> None:
        self.redraw()

    def _draw_rubber_band(self, p0, p1) -> None:
        if getattr(self, "_band", None) is not None:
            self._band.remove()
        self._band = self.ax_map.add_patch(Rectangle((min(p0[0], p1[0]), min(p0[1], p1[1])),
                                                     abs(p1[0] - p0[0]), abs(p1[1] - p0[1]),
                                                     fill=False, ls="--", ec="tab:orange", lw=1.5))
        self._show()

    def redraw(self) -> None:
        """Redraw the map, regions, start, the last result and the robustness plot."""
        from .plotting import plot_map

        ax, gm = self.ax_map, self.ctl.grid_map
        ax.clear()
        self._band = None
        inflated = self.ctl.inflated_map if self.ctl.inflate_radius > 0 else None
        plot_map(ax, gm, inflated, regions=self.ctl.regions, start=self.ctl.start,
                 region_color=(0.2, 0.7, 0.2, 0.45))
        res = self.ctl.last_result
        ax.set_title(self.ctl.name, fontsize=10)
        ax.set_xlabel("x [m]", fontsize=9)
        ax.set_ylabel("y [m]", fontsize=9)
        ax.tick_params(labelsize=8)
        r = self.ax_rho
        r.clear()
        r.set_title("safety robustness", fontsize=10)
        r.set_xlabel("time [s]" if res is not None and res.tracking is not None else "path step",
                     fontsize=9)
        r.set_ylabel("distance to walls d(x) [m]", fontsize=9)
        r.tick_params(labelsize=8)
        if res is not None:
            ref = np.asarray(res.reference.path)
            ax.plot(ref[:, 0], ref[:, 1], "-", color="tab:blue", lw=1.2, alpha=0.8, label="LTL path")
            if res.tracking is not None:
                tr = res.tracking
                ax.plot(tr.x, tr.y, ".-", color="tab:red", lw=1.2, ms=3, label="MILP trajectory")
                uni = tr.unicycle
                if uni is not None:
                    ax.plot(uni.x, uni.y, "--", color="tab:purple", lw=1.0, label="unicycle")
                    du = self.ctl.grid_map.signed_distance(np.column_stack([uni.x, uni.y]))
                    r.plot(uni.t, du, "--", color="tab:purple", lw=1.0, label="unicycle")
                t = np.asarray(tr.t, dtype=float)
                r.plot(t, res.distances, ".-", color="tab:red", ms=3, label="MILP samples")
            else:
                t = np.arange(len(res.distances), dtype=float)
                r.plot(t, res.distances, ".-", color="tab:blue", ms=3, label="LTL path")
            rho_min = res.scenario.controller.rho_min
            r.axhline(rho_min, color="k", ls=":", lw=1, label=f"ρ_min = {rho_min:g} m")
            k = int(np.argmin(res.distances))
            r.plot(t[k], res.distances[k], "v", color="k")
            right = t[k] > 0.6 * t[-1]  # keep the label inside the axes
            r.annotate(f"ρ = {res.rho:.2f} m", (t[k], res.distances[k]), textcoords="offset points",
                       xytext=(-6 if right else 6, -12), ha="right" if right else "left", fontsize=9)
            r.set_ylim(bottom=0)
            r.legend(fontsize=7, loc="best")
            ax.legend(fontsize=7, loc="best", framealpha=0.8)
        else:
            r.text(0.5, 0.5, "press Plan", ha="center", va="center", transform=r.transAxes,
                   color="gray")
        self._show()

    def _show(self) -> None:
        if self.interactive:
            self.canvas.draw_idle()
        else:
            buf = io.BytesIO()
            self.figure.savefig(buf, format="png", dpi=80)
            self.figure_widget.value = buf.getvalue()


def playground(**kwargs) -> PlaygroundApp:
    """Build a :class:`PlaygroundApp` (same arguments)."""
    return PlaygroundApp(**kwargs)


__all__ = ["PlaygroundApp", "metrics_html", "playground", "SLIDERS", "MODES"]
