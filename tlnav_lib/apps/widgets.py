"""The playground's widgets: a thin ipywidgets / ipympl layer over :class:`PlaygroundController`.

Build it in a notebook with::

    %matplotlib widget
    from tlnav_lib.apps.widgets import PlaygroundApp
    app = PlaygroundApp()
    app.widget            # display the whole playground

With the ``ipympl`` backend (``%matplotlib widget``) the map is an interactive canvas: press and
drag to paint or erase walls, click to set the start, drag a rectangle to draw a goal region
(mode selector above the map). With any other backend (inline, Agg: no frontend, tests) the figure
is shown as a PNG image widget and the mouse handlers can be called directly
(:meth:`PlaygroundApp.on_press` / ``on_motion`` / ``on_release`` take matplotlib-like events).

Every widget carries a CSS class ``tlnav-<name>`` so browser tests can find it.

The figure is drawn by :class:`~tlnav_lib.apps.widgets_figure.FigureView` (the app's base class)
and the HTML pieces come from :mod:`tlnav_lib.apps.widgets_html`; both are re-exported here.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from matplotlib.figure import Figure

from ..errors import SolveCancelledError, TlnavError
from ..io.paths import figures_path
from ..tracking.highs import CancelToken, cancel_scope
from .playground import (
    STAGE_LABELS,
    Debouncer,
    PlanOutcome,
    PlaygroundController,
    PlaygroundResult,
    Status,
    display_path,
    guess_map_kind,
    result_details,
)
from .widgets_figure import FigureView, _interactive_backend
from .widgets_html import _CSS, STATUS_COLORS, metrics_html, result_html, status_html

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor

    from matplotlib.backend_bases import MouseEvent

    from .playground import PlanJob
    from .playground_jobs import _Cancellable


#: A mouse stroke while the button is down: (mode, first point, last point, cells changed so far).
_Drag = tuple[str, tuple[float, float], tuple[float, float], int]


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


class _OwnerThread:
    """The thread (and asyncio loop) that built the app: every widget callback runs there.

    With ipykernel 7 and JupyterLab 4.4+, each widget's comm messages are handled on its own
    subshell thread, so a slider move, a mouse event on the canvas and a finished plan could run
    at the same time: matplotlib's figure is not thread-safe (a full render on one thread and a
    blit on another mix two frames, or keep a background of an older map), and the plan
    bookkeeping is check-then-act (a request could be queued just after the running plan looked,
    and never run). A callback arriving on another thread is posted to the owner's loop
    (``call_soon_threadsafe``: in arrival order), as ipykernel 6 ran them all on the main thread.
    Without a running loop (scripts, tests) callbacks run where they are called.
    """

    def __init__(self):
        import asyncio
        import threading

        self.ident = threading.get_ident()
        self.loop: asyncio.AbstractEventLoop | None
        try:
            self.loop = asyncio.get_running_loop()
        except RuntimeError:
            self.loop = None
        self.posted = 0  # callbacks that arrived on another thread

    def call(self, fn, *args, **kwargs):
        import threading

        if self.loop is None or threading.get_ident() == self.ident or self.loop.is_closed():
            return fn(*args, **kwargs)
        self.posted += 1
        self.loop.call_soon_threadsafe(lambda: fn(*args, **kwargs))
        return None

    def wrap(self, fn):
        def on_owner(*args, **kwargs):
            return self.call(fn, *args, **kwargs)

        return on_owner


class PlaygroundApp(FigureView):
    """The playground: map editor, spec box, settings, Plan button, figure and result panel.

    Parameters
    ----------
    controller : PlaygroundController, optional
        The state to edit (default: a new controller on the paper's Simple map).
    stage : {"full", "ltl"}
        Initial stage of the Plan button (reference path only, or with MILP tracking).
    out_dir : path-like, optional
        Folder the save buttons write to (default: ``playground/`` in the project folder).
    debounce_s : float
        Quiet time (s) before the spec box is checked and before an automatic re-plan runs.
    call_later : callable, optional
        Scheduler of the debounced calls, ``call_later(delay, fn) -> handle`` (default: the
        kernel's asyncio loop; without a running loop the calls run at once).
    background : bool, optional
        Run the Plan button's and the automatic re-plans in a worker thread (default: with the
        interactive ipympl canvas, i.e. in a kernel with a front end); see :meth:`request_plan`.
    post : callable, optional
        ``post(fn)`` runs ``fn`` on the thread that owns the widgets, called from the worker
        (default: the kernel's asyncio loop's ``call_soon_threadsafe``).
    replan_delay_s : float
        Quiet time (s) after a setting change before the automatic re-plan starts (a burst of
        slider steps plans once, with the last value; a plan started too early is stopped by the
        next step, see ``interrupt``).
    stale_delay_s : float
        With automatic re-plan on, how long (s) the shown result may stay undimmed after a change
        before it is redrawn as out of date: the re-plan's preview usually replaces it first, so
        no frame is spent (and no flicker shown) on dimming it.
    interrupt : bool
        Stop a running plan's HiGHS solve when newer settings supersede it (default True; False
        lets it finish first, as before: for measuring the difference).

    Attributes
    ----------
    widget : ipywidgets.Widget
        The whole app, to display.
    plan_button, status, busy_indicator, stale_badge, metrics, details, spec_text, spec_feedback, mode,
    sliders (dict name -> slider), auto_replan, stage, map_choice, upload, figure, canvas :
        the parts, for scripts and tests.
    plans_superseded : int
        Plans whose result was dropped because the settings changed while they ran.
    solves_interrupted : int
        HiGHS solves stopped mid-run because their plan was superseded.
    previews_shown : int
        Live previews drawn before their full MILP (see :meth:`request_plan`).
    fast_frames : int
        Frames sent by drawing only the result over the kept background (ipympl canvas).
    """

    def __init__(self, controller: PlaygroundController | None = None, stage: str = "full",
                 out_dir: str | Path | None = None, debounce_s: float = 0.3,
                 call_later: Callable[[float, Callable[[], None]], _Cancellable] | None = None,
                 background: bool | None = None, post: Callable[[Callable[[], object]], object] | None = None,
                 replan_delay_s: float = 0.05, interrupt: bool = True, stale_delay_s: float = 1.0) -> None:
        import ipywidgets as W

        self._init_state(controller, stage, out_dir, debounce_s, call_later, background, post, replan_delay_s,
                         interrupt, stale_delay_s)
        self._build_map_panel(W)
        self._build_edit_panel(W)
        self._build_spec_panel(W)
        self._build_sliders(W)
        self._build_plan_panel(W)
        self._build_result_panel(W)
        self._build_export_panel(W)
        self._build_figure(W)
        self._tag_widgets()
        self._build_layout(W)
        self._sync_from_controller()

    def _init_state(self, controller: PlaygroundController | None, stage: str, out_dir: str | Path | None,
                    debounce_s: float, call_later: Callable[[float, Callable[[], None]], _Cancellable] | None,
                    background: bool | None, post: Callable[[Callable[[], object]], object] | None,
                    replan_delay_s: float, interrupt: bool, stale_delay_s: float) -> None:
        """The controller, the debouncers and the plan bookkeeping (the constructor's arguments)."""
        self._owner = _OwnerThread()
        self.ctl = controller if controller is not None else PlaygroundController()
        self.ctl.set_stage(stage)
        self.out_dir = Path(out_dir) if out_dir is not None else figures_path().parent / "playground"
        self._drag: _Drag | None = None  # while the button is down
        self._map_image = None  # the artists are made by _init_artists on the first redraw
        self._syncing = False
        self.busy = False
        self.spec_debounce = Debouncer(debounce_s, call_later)
        self.replan_debounce = Debouncer(replan_delay_s, call_later)
        self.stale_redraw = Debouncer(stale_delay_s, call_later)  # the out-of-date frame, while a re-plan runs
        self.background = _interactive_backend() if background is None else bool(background)
        self._post = post
        self._executor: ThreadPoolExecutor | None = None
        self._job: PlanJob | None = None  # running in the worker
        self._cancel: CancelToken | None = None  # its token: a superseding request stops its HiGHS solve
        self.interrupt = bool(interrupt)
        self.solves_interrupted = 0
        self._replan_pending = False
        self._epoch = 0  # bumped when another map is loaded: a plan for the old one is dropped
        self.plans_superseded = 0
        self.previews_shown = 0
        self.last_feedback = self.ctl.spec_feedback

    def _build_map_panel(self, W: Any) -> None:
        """Map choice, empty-grid size, reload and upload."""
        self.map_choice = W.Dropdown(options=MAP_CHOICES, value="simple", description="Map",
                                     style={"description_width": "34px"}, layout=W.Layout(width="290px"))
        small = {"description_width": "22px"}
        self.empty_nx = W.BoundedIntText(value=30, min=4, max=500, description="nx", style=small,
                                         layout=W.Layout(width="100px"))
        self.empty_ny = W.BoundedIntText(value=20, min=4, max=500, description="ny", style=small,
                                         layout=W.Layout(width="100px"))
        self.load_button = W.Button(description="Reload map", icon="rotate-left",
                                    tooltip="load the chosen map again (drops the edits)")
        self.upload = W.FileUpload(accept=".png,.jpg,.jpeg,.bmp,.txt,.map,.grid", multiple=False,
                                   description="Upload map",
                                   tooltip="a picture (dark = wall), a text grid (# wall) or a MovingAI .map")
        self.map_choice.observe(self._owned(lambda ch: self._load_choice()), names="value")
        self.load_button.on_click(self._owned(lambda _: self._load_choice()))
        self.upload.observe(self._owned(lambda ch: self._load_upload()), names="value")

    def _build_edit_panel(self, W: Any) -> None:
        """Mouse mode, region name and region removal."""
        # labels as separate widgets: a ToggleButtons' own description sits on a row of its own
        self.mode = W.ToggleButtons(options=MODES, value="paint",
                                    style={"button_width": "62px"}, layout=W.Layout(width="auto"),
                                    tooltips=["paint walls", "erase walls", "set the start",
                                              "drag a rectangle: new goal region"])
        self.region_name = W.Text(value=self.ctl.next_region_name(), description="Region name",
                                  style={"description_width": "initial"}, layout=W.Layout(width="190px"))
        self.region_remove = W.Dropdown(options=list(self.ctl.regions), description="Remove",
                                        style={"description_width": "initial"}, layout=W.Layout(width="150px"))
        self.region_remove_button = W.Button(description="Remove", icon="trash",
                                             layout=W.Layout(width="90px"), tooltip="delete the chosen region")
        self.region_remove_button.on_click(self._owned(lambda _: self._remove_region()))

    def _build_spec_panel(self, W: Any) -> None:
        """The spec box and its feedback."""
        self.spec_text = W.Textarea(value=self.ctl.spec, description="LTL spec",
                                    continuous_update=True, layout=W.Layout(width="620px", height="48px"))
        # a fixed height, so a multi-line error does not push the settings down while typing
        self.spec_feedback = W.HTML(layout=W.Layout(height="5.4em", overflow="auto", width="720px"))
        self.spec_text.observe(self._owned(lambda ch: self._spec_typed()), names="value")

    def _build_sliders(self, W: Any) -> None:
        """One slider per setting of :data:`SLIDERS`."""
        self.sliders = {}
        for name, (label, lo, hi, step) in SLIDERS.items():
            v = min(max(self.ctl.get_param(name), lo), hi)
            sl = W.FloatSlider(value=v, min=lo, max=hi, step=step, description=label,
                               continuous_update=False, readout_format=".2f",
                               style={"description_width": "100px"}, layout=W.Layout(width="380px"))
            sl.add_class(f"tlnav-{name}")
            sl.observe(self._owned(lambda ch, name=name: self._param_changed(name, ch["new"])), names="value")
            self.sliders[name] = sl

    def _build_plan_panel(self, W: Any) -> None:
        """Stage, Plan button, automatic re-plan, status line, spinner and stale badge."""
        self.stage = W.ToggleButtons(options=tuple((v, k) for k, v in STAGE_LABELS.items()), value=self.ctl.stage,
                                     style={"button_width": "96px"}, layout=W.Layout(width="auto"))
        self.stage.observe(self._owned(lambda ch: self._stage_changed()), names="value")
        self.auto_replan = W.Checkbox(value=False, description="re-plan automatically", indent=False,
                                      layout=W.Layout(width="190px"))
        self.plan_button = W.Button(description="Plan", button_style="primary", icon="play")
        self.plan_button.on_click(self._owned(lambda _: self.request_plan()))
        self.auto_replan.observe(self._owned(self._auto_replan_toggled), names="value")
        self.status = W.HTML()
        self.busy_indicator = W.HTML(layout=W.Layout(width="150px"))
        self.stale_badge = W.HTML()

    def _build_result_panel(self, W: Any) -> None:
        """The result table and the details fold-out."""
        self.metrics = W.HTML()
        self.details_html = W.HTML()
        self.details = W.Accordion(children=[self.details_html], layout=W.Layout(width="720px"))
        self.details.set_title(0, "details: sizes and stage times")
        self.details.selected_index = None

    def _build_export_panel(self, W: Any) -> None:
        """File name and the save buttons."""
        self.save_name = W.Text(value="my_scenario", description="File name",
                                style={"description_width": "initial"}, layout=W.Layout(width="220px"))
        self.save_toml_button = W.Button(description="Save TOML", icon="save")
        self.save_smv_button = W.Button(description="Export NuSMV", icon="file-code")
        self.save_fig_button = W.Button(description="Save figure", icon="image")
        self.save_toml_button.on_click(self._owned(lambda _: self.save_toml()))
        self.save_smv_button.on_click(self._owned(lambda _: self.save_smv()))
        self.save_fig_button.on_click(self._owned(lambda _: self.save_figure()))

    def _build_figure(self, W: Any) -> None:
        """The figure: the map and the robustness plot, on ipympl's canvas or as a PNG image widget."""
        # ipympl's Canvas (an ipywidget and a FigureCanvas; ipympl ships no type information) or
        # matplotlib's FigureCanvasAgg, whose PNG goes into an ipywidgets Image
        self.interactive = _interactive_backend()
        if self.interactive:
            self._build_ipympl_canvas()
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

    def _build_ipympl_canvas(self) -> None:
        """The interactive canvas (``%matplotlib widget``): mouse events, and its messages on the app's thread."""
        import matplotlib.pyplot as plt

        with plt.ioff():
            self.figure = plt.figure(figsize=(8.6, 4.0))
        # The app sends (or asks for) every frame itself; see _settle. The figure leaves
        # pyplot's list (as ipympl's own show() does outside interactive mode): IPython's
        # post_execute hook, run after every widget message on that message's thread, would
        # otherwise find it stale while this app's thread is drawing and ask for a full render.
        self.figure.stale_callback = None
        from matplotlib._pylab_helpers import Gcf

        manager = self.figure.canvas.manager
        if manager is not None:
            Gcf.figs.pop(int(manager.num), None)
            cid = getattr(manager, "_cidgcf", None)
            if cid is not None:  # a click would make it pyplot's active figure again
                self.figure.canvas.mpl_disconnect(cid)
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
        # The front end's canvas messages (mouse events, and "draw" after draw_idle: a full render)
        # are handled on the app's thread too, never beside a frame it is drawing.
        for comm in (self.canvas, getattr(self.canvas, "toolbar", None)):
            if comm is not None and hasattr(comm, "on_msg") and hasattr(self.canvas, "_handle_message"):
                comm.on_msg(self.canvas._handle_message, remove=True)
                comm.on_msg(self._owned(self.canvas._handle_message))
        drag_id = getattr(getattr(self.canvas, "toolbar", None), "_id_drag", None)
        if drag_id is not None:
            # the toolbar is hidden: its coordinate read-out would send one more message per mouse move
            self.canvas.mpl_disconnect(drag_id)

    def _tag_widgets(self) -> None:
        """A CSS class ``tlnav-<name>`` on every widget (for browser tests)."""
        for w, cls in ((self.plan_button, "plan"), (self.status, "status"), (self.metrics, "metrics"),
                       (self.spec_text, "spec"), (self.spec_feedback, "spec-feedback"), (self.mode, "mode"),
                       (self.map_choice, "map"), (self.load_button, "load"), (self.stage, "stage"),
                       (self.auto_replan, "auto-replan"), (self.region_name, "region-name"),
                       (self.upload, "upload"), (self.stale_badge, "stale"), (self.details, "details"),
                       (self.empty_nx, "nx"), (self.empty_ny, "ny"), (self.busy_indicator, "busy")):
            w.add_class(f"tlnav-{cls}")

    def _build_layout(self, W: Any) -> None:
        """The whole app as one widget (:attr:`widget`)."""
        row = W.HBox
        self.widget = W.VBox([
            W.HTML(_CSS),
            row([self.map_choice, self.empty_nx, self.empty_ny, self.load_button, self.upload]),
            row([W.Label("Mouse", layout=W.Layout(width="48px")), self.mode, self.region_name,
                 self.region_remove, self.region_remove_button]),
            self.figure_widget,
            row([self.spec_text]), self.spec_feedback,
            row([W.VBox([self.sliders[k] for k in ("rho_min", "q1", "q2")]),
                 W.VBox([self.sliders[k] for k in ("dt", "u_max", "inflate_radius")])]),
            row([W.Label("Stage", layout=W.Layout(width="48px")), self.stage, self.plan_button,
                 self.auto_replan, self.busy_indicator]),
            self.status,
            self.stale_badge,
            self.metrics,
            self.details,
            row([self.save_name, self.save_toml_button, self.save_smv_button, self.save_fig_button]),
        ])
        self.widget.add_class("tlnav-playground")

    def _auto_replan_toggled(self, change: dict) -> None:
        if change["new"]:
            self._after_edit(redraw=False)

    # -- state -> widgets -----------------------------------------------------------------------
    @property
    def status_message(self) -> str:
        """The status line as plain text."""
        return self.ctl.status.text

    @property
    def plans_done(self) -> int:
        """How many plans succeeded."""
        return self.ctl.plans_done

    def _show_status(self) -> None:
        self.status.value = status_html(self.ctl.status)

    def _refresh_state(self) -> None:
        """Plan button, stale badge and result panel from the controller (cheap; no redraw)."""
        blocker = self.ctl.plan_blocker()
        self.plan_button.tooltip = blocker or "run the chosen stage on the current settings"
        self.plan_button.disabled = self.busy or blocker is not None
        self._show_busy_indicator()
        stale = self.ctl.stale_message()
        self.stale_badge.value = (f"<span class='tlnav-stale-badge'>⚠ {html.escape(stale)}</span>"
                                  if stale else "")
        res = self.ctl.last_result
        self.metrics.value = result_html(res, stale=bool(stale))
        self.details_html.value = metrics_html(result_details(res), columns=3) if res is not None else ""
        self._show_status()

    def _render_feedback(self) -> None:
        fb = self.last_feedback = self.ctl.spec_feedback
        parts = [f"<pre style='color:#b00;margin:0;white-space:pre-wrap'>{html.escape(e)}</pre>" for e in fb.errors]
        parts += [f"<div style='color:#05a'>→ {html.escape(h)}</div>" for h in fb.hints]
        parts += [f"<div style='color:#a60'>⚠ {html.escape(w)}</div>" for w in fb.warnings]
        if fb.ok and not fb.warnings:
            parts.append(f"<div style='color:#070'>✓ {html.escape(fb.formula or '')}</div>")
        self.spec_feedback.value = "".join(parts)

    def _recheck_spec(self) -> None:
        """Re-check the stored spec after an edit (regions, walls, start) without touching the status."""
        self.spec_debounce.cancel()
        self.ctl.set_spec(self.spec_text.value)
        self._render_feedback()

    def _sync_from_controller(self) -> None:
        """Refresh every widget from the controller's state (after loading a map)."""
        self._epoch += 1
        self._cancel_running()
        self._syncing = True
        try:
            for name, sl in self.sliders.items():
                sl.value = min(max(self.ctl.get_param(name), sl.min), sl.max)
            self.spec_text.value = self.ctl.spec
            self.stage.value = self.ctl.stage
            self._refresh_regions()
            empty = self.map_choice.value == "empty"
            for w in (self.empty_nx, self.empty_ny):
                w.layout.display = None if empty else "none"
            self.load_button.description = "New grid" if empty else "Reload map"
        finally:
            self._syncing = False
        self.spec_debounce.cancel()
        self._render_feedback()
        self._refresh_state()
        self.redraw()

    def _refresh_regions(self) -> None:
        self.region_remove.options = list(self.ctl.regions)
        self.region_name.value = self.ctl.next_region_name()

    def _after_edit(self, redraw: bool = True, defer_stale: bool = False) -> None:
        """Every edit ends here: stale marker, Plan button, figure, and the automatic re-plan.

        ``defer_stale`` (a setting that leaves the map as drawn): with an automatic re-plan coming,
        the re-plan is asked for first and the shown result is dimmed only if no new one is drawn
        within ``stale_delay_s`` (the badge says it at once).
        """
        self._refresh_state()
        replan = self.auto_replan.value and (self.ctl.is_stale or self.ctl.last_result is None) \
            and self.ctl.plan_blocker() is None
        if replan:
            self.replan_debounce.request(self.request_plan)
        if redraw:
            if defer_stale and replan and self.ctl.last_result is not None \
                    and getattr(self, "_map_key", None) == self._map_layer_key():
                self.stale_redraw.request(self.redraw)
            else:
                self.redraw()

    # -- actions --------------------------------------------------------------------------------
    def _load_choice(self) -> None:
        if self._syncing:
            return
        choice = self.map_choice.value
        if choice == "empty":
            self.ctl.act("new_empty_map", int(self.empty_nx.value), int(self.empty_ny.value))
        else:
            self.ctl.act("load_paper_map", choice)
        self._sync_from_controller()

    def _load_upload(self) -> None:
        files = self.upload.value
        if not files:
            return
        f = files[0] if isinstance(files, (tuple, list)) else next(iter(files.values()))
        name = f["name"] if isinstance(f, dict) else f.name
        content = f["content"] if isinstance(f, dict) else f.content
        self.ctl.act("load_map_file", bytes(content), guess_map_kind(name), name=name)
        self._sync_from_controller()

    def _remove_region(self) -> None:
        name = self.region_remove.value
        if not name:
            self.ctl.status = Status("no region to remove", "info", "remove_region")
            self._show_status()
            return
        self.ctl.act("remove_region", name)
        self._refresh_regions()
        self._recheck_spec()
        self._after_edit()

    def _spec_typed(self) -> None:
        if self._syncing:
            return
        self.spec_debounce.request(self._check_typed_spec)

    def _check_typed_spec(self) -> None:
        self.ctl.act("set_spec", self.spec_text.value)
        self._render_feedback()
        self._after_edit(redraw=self.ctl.last_result is not None)

    def _param_changed(self, name: str, value: float) -> None:
        if self._syncing:
            return
        st = self.ctl.act("set_param", name, float(value))
        if st.kind != "error" and name == "inflate_radius":
            self._recheck_spec()
        self._after_edit(defer_stale=True)

    def _stage_changed(self) -> None:
        if self._syncing:
            return
        self.ctl.act("set_stage", self.stage.value)
        self._after_edit()

    def plan(self) -> PlaygroundResult | None:
        """Plan now and wait for the result (scripts, the notebook's own cells); errors go to the status line.

        An invalid spec plans nothing and keeps the last result; so does a failed plan. The Plan
        button and the automatic re-plan use :meth:`request_plan` instead, which does not block
        the kernel.
        """
        self.replan_debounce.cancel()
        if self.spec_debounce.pending:  # the spec box has unchecked keystrokes
            self.spec_debounce.flush()
        if self.busy:
            return None
        self.busy = True
        self.plan_button.disabled = True
        self._show_busy()
        try:
            status = self.ctl.act("plan", stage=self.stage.value)
        finally:
            self.busy = False
        self._refresh_state()
        self.redraw(now=True)
        return self.ctl.last_result if status.kind != "error" else None

    def request_plan(self) -> None:
        """Plan without blocking (the Plan button, automatic re-plan).

        With ``background`` (a kernel with a front end) the pipeline runs in a worker thread
        and the result is drawn when it is done, so the kernel keeps taking slider moves and mouse
        events. A request while a plan is running is coalesced: when the running plan finishes
        and the settings have changed since it started, its result is dropped (superseded, never
        drawn) and one plan with the latest settings starts. With ``interrupt`` the superseded
        plan's running HiGHS solve is stopped at once (:mod:`tlnav_lib.tracking.highs`), so the new plan
        starts without waiting for it. Without ``background`` this is :meth:`plan`.

        In the worker, a change of q1, q2 or ρ_min is first answered by a live preview
        (``run_plan`` with ``preview=True``: the last solution's boxes
        re-optimised as an LP, safe and spec-checked), drawn at once with how far its J may be
        from the optimum; the full MILP then refines it and replaces it. A newer request
        arriving before the refinement starts skips it.
        """
        self.replan_debounce.cancel()
        if self.spec_debounce.pending:
            self.spec_debounce.flush()
        if self._job is not None:
            self._replan_pending = True
            if self.ctl.state() != self._job.state:
                self._cancel_running()
            self._show_busy("newer settings queued")
            return
        post = self._poster()
        if post is None:
            self.plan()
            return
        blocker = self.ctl.plan_blocker()
        if blocker:
            self.ctl.act("plan")  # writes "not planned: ..." and keeps the result
            self._refresh_state()
            return
        try:
            job = self.ctl.start_plan(self.stage.value)
        except TlnavError as exc:
            self.ctl.status = self.ctl._error_status("plan", exc)
            self._refresh_state()
            self.redraw()
            return
        self._job, self._replan_pending = job, False
        token = self._cancel = CancelToken()
        self.busy = True
        self.plan_button.disabled = True
        self._show_busy()
        epoch = self._epoch
        last = self.ctl.last_result
        # a preview only after a change (Plan pressed again on the same settings: the MILP at once)
        want_preview = last is None or last.state != job.state

        def work() -> None:
            try:
                with cancel_scope(token):  # the solves below stop when token.cancel() is called
                    early = self.ctl.run_plan(job, preview=True) if want_preview else None
                    if early is not None:
                        post(lambda: self._preview_finished(job, early, epoch))
                    if token.cancelled or (early is not None and self._replan_pending):
                        # newer settings already: the refinement would be dropped
                        post(lambda: self._plan_finished(job, None, epoch))
                        return
                    outcome = self.ctl.run_plan(job)
            except Exception as exc:  # noqa: BLE001 - a bug: show it rather than stay busy for ever
                outcome = PlanOutcome(None, exc)
            post(lambda: self._plan_finished(job, outcome, epoch))

        self._worker().submit(work)

    def _preview_finished(self, job: PlanJob, outcome: PlanOutcome, epoch: int) -> None:
        """Back on the kernel's thread: draw a preview while its full MILP runs (unless already out of date)."""
        if epoch != self._epoch or self._job is not job or (self._replan_pending and self.ctl.state() != job.state):
            return
        self.previews_shown += 1
        self.ctl.finish_plan(job, outcome)
        self._refresh_state()
        self.redraw(now=True)

    def _plan_finished(self, job: PlanJob, outcome: PlanOutcome | None, epoch: int) -> None:
        """Back on the kernel's thread: show the result, or drop it for a newer request.

        ``outcome`` None: the refinement of a preview was skipped for a newer request. An outcome
        whose solve was cancelled (:class:`~tlnav_lib.errors.SolveCancelledError`) is never shown:
        it is superseded too."""
        self._job = None
        self.busy = False
        if self._cancel is not None:
            self.solves_interrupted += self._cancel.interrupted
            self._cancel = None
        if outcome is not None and isinstance(outcome.error, SolveCancelledError):
            outcome = None
        if epoch != self._epoch:  # another map was loaded meanwhile: nothing to show
            self._replan_pending = False
            self.plans_superseded += 1
            self._refresh_state()
            return
        if outcome is None or (self._replan_pending and self.ctl.state() != job.state):
            self.plans_superseded += 1
            self._replan_pending = False
            self.request_plan()
            return
        self._replan_pending = False
        self.ctl.finish_plan(job, outcome)
        self._refresh_state()
        self.redraw(now=True)

    def _cancel_running(self) -> None:
        """Stop the running plan's HiGHS solve (with ``interrupt``); it then finishes as superseded."""
        if self.interrupt and self._cancel is not None:
            self._cancel.cancel()

    def _poster(self) -> Callable[[Callable[[], object]], object] | None:
        """``post(fn)`` that runs ``fn`` on the kernel's event loop from a worker, or None (plan synchronously)."""
        if self._post is not None:
            return self._post
        if not self.background:
            return None
        if self._owner.loop is not None:
            return self._owner.loop.call_soon_threadsafe
        import asyncio

        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return None
        return loop.call_soon_threadsafe

    def _owned(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` as a widget callback that runs on the app's thread (see :class:`_OwnerThread`)."""
        return self._owner.wrap(fn)

    def _worker(self) -> ThreadPoolExecutor:
        if self._executor is None:
            from concurrent.futures import ThreadPoolExecutor

            # one worker: HiGHS runs one solve at a time per process here (milp's fd-1 silencing)
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tlnav-plan")
        return self._executor

    def _show_busy(self, extra: str = "") -> None:
        stage = self.stage.value
        text = "planning: LTL reference path" + (" + MILP tracking…" if stage != "ltl" else "…")
        self.ctl.status = Status(text + (f" ({extra})" if extra else ""), "busy", "plan")
        self._show_status()
        self._show_busy_indicator()

    def _show_busy_indicator(self) -> None:
        """The spinner beside Plan while a plan runs (it fades in after 0.3 s: short plans do not flicker)."""
        if self.busy:
            queued = " (+1 queued)" if self._replan_pending else ""
            self.busy_indicator.value = ("<span class='tlnav-spinner'></span>"
                                         f"<span class='tlnav-busy-text'>planning{queued}</span>")
        else:
            self.busy_indicator.value = ""

    def save_toml(self) -> None:
        """Save the edited scenario as TOML (and its map as a text grid) in ``out_dir``."""
        self.ctl.act("save_toml", self.out_dir / f"{self.save_name.value or 'scenario'}.toml")
        self._show_status()

    def save_smv(self) -> None:
        """Write the scenario's NuSMV model (the paper's Figure 1 format) to ``out_dir``."""
        self.ctl.act("save_smv", self.out_dir / f"{self.save_name.value or 'scenario'}.smv")
        self._show_status()

    def save_figure(self, path: str | Path | None = None) -> Path:
        """Save the current figure as PNG (default ``<out_dir>/<file name>.png``).

        Parameters
        ----------
        path : path-like, optional
            The PNG file (folders created); default: ``out_dir`` and the file name box's name.
        """
        if path is None:
            path = self.out_dir / f"{self.save_name.value or 'scenario'}.png"
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.figure.savefig(path, dpi=110)
        self.ctl.status = Status(f"saved {display_path(path)}", "ok", "save_figure")
        self._show_status()
        return path

    # -- mouse ----------------------------------------------------------------------------------
    def on_press(self, event: MouseEvent) -> None:
        """Mouse press on the map: start painting, erasing, placing the start or drawing a region.

        Parameters
        ----------
        event : matplotlib.backend_bases.MouseEvent
            The canvas event (``inaxes``, ``xdata``, ``ydata`` in metres, ``button``: only the left one acts); events outside
            the map axes are ignored.
        """
        if event.inaxes is not self.ax_map or event.xdata is None or event.ydata is None \
                or getattr(event, "button", 1) not in (1, None):
            return
        p = (float(event.xdata), float(event.ydata))
        mode = self.mode.value
        if mode in ("paint", "erase"):
            n = self.ctl.paint_segment(p, p, wall=(mode == "paint"))
            self._drag = (mode, p, p, n)
            if n:
                self._update_map_image()
        elif mode == "start":
            if self.ctl.act("set_start", *p).kind != "error":
                self._recheck_spec()
            self._after_edit()
        else:
            self._drag = (mode, p, p, 0)

    def on_motion(self, event: MouseEvent) -> None:
        """Mouse drag on the map: continue the current stroke or region box.

        Parameters
        ----------
        event : matplotlib.backend_bases.MouseEvent
            The canvas event (``inaxes``, ``xdata``, ``ydata`` in metres); events outside
            the map axes are ignored.
        """
        if self._drag is None or event.inaxes is not self.ax_map or event.xdata is None or event.ydata is None:
            return
        mode, p0, last, n = self._drag
        p = (float(event.xdata), float(event.ydata))
        if mode in ("paint", "erase"):
            k = self.ctl.paint_segment(last, p, wall=(mode == "paint"))
            if k:
                self._update_map_image()
            self._drag = (mode, p0, p, n + k)
        else:
            self._drag = (mode, p0, p, n)
            self._draw_rubber_band(p0, p)

    def on_release(self, event: MouseEvent) -> None:
        """Mouse release: finish the stroke (region: add the dragged box) and redraw everything.

        Parameters
        ----------
        event : matplotlib.backend_bases.MouseEvent
            The canvas event; its position (metres) ends the stroke when it is on the map axes,
            else the stroke ends at the last position seen.
        """
        if self._drag is None:
            return
        mode, p0, last, n = self._drag
        self._drag = None
        if event.xdata is not None and event.ydata is not None and event.inaxes is self.ax_map:
            p = (float(event.xdata), float(event.ydata))
            if mode in ("paint", "erase"):
                n += self.ctl.paint_segment(last, p, wall=(mode == "paint"))
            last = p
        if mode in ("paint", "erase") and self.interactive:
            self._last_frame = 0.0  # show the whole stroke at once, before the full redraw below
            self._update_map_image()
        if mode == "region":
            gm = self.ctl.grid_map
            a = gm.cells_of([p0])[0]
            b = gm.cells_of([last])[0]
            name = self.region_name.value.strip() or self.ctl.next_region_name()
            if self.ctl.act("add_region_cells", name, a, b).kind != "error":
                self._refresh_regions()
        else:
            self.ctl.stroke_status(n, wall=(mode == "paint"))
        self._recheck_spec()
        self._after_edit()


def playground(**kwargs) -> PlaygroundApp:
    """Build a :class:`PlaygroundApp` (same arguments)."""
    return PlaygroundApp(**kwargs)


__all__ = ["PlaygroundApp", "metrics_html", "result_html", "status_html", "playground", "SLIDERS",
           "MODES", "STATUS_COLORS", "MAP_CHOICES"]
