"""The playground's figure: the map (walls, regions, start, paths) and the robustness plot.

:class:`FigureView` is the drawing part of :class:`~tlnav_lib.apps.widgets.PlaygroundApp`: every
artist is made once (``FigureView._init_artists``) and :meth:`FigureView.redraw` only updates
their data. On the ipympl canvas the static layer (map, axes, ticks) is kept as a background and
a new result draws only the animated artists over it (the fast path); a paint stroke blits only
the map axes.
"""

from __future__ import annotations

import io
import math
import time
from typing import TYPE_CHECKING, Any, Sequence

import matplotlib
import numpy as np
from matplotlib.patches import Rectangle

from .playground import format_number
from .plotting import mark_time_windows

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.backend_bases import DrawEvent, RendererBase
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

    from ..world.maps import Box, GridMap
    from .playground import Debouncer, PlaygroundController, PlaygroundResult

__all__ = ["FigureView"]


def _interactive_backend() -> bool:
    """Whether figures made with pyplot are ipympl canvases (``%matplotlib widget``)."""
    return "ipympl" in matplotlib.get_backend().lower() or "widget" in matplotlib.get_backend().lower()


def _nice_top(value: float) -> float:
    """``value`` rounded up to a quarter of its decade (2.3 -> 2.5, 37 -> 37.5): an axis top that
    a re-plan with a slightly different maximum keeps."""
    if not value > 0:
        return 1.0
    step = 10.0 ** math.floor(math.log10(value)) / 4
    return math.ceil(value / step - 1e-9) * step


class FigureView:
    """Drawing of the playground's figure (the base of :class:`~tlnav_lib.apps.widgets.PlaygroundApp`).

    The app builds the figure, its two axes and the canvas; this class makes the artists on the
    first :meth:`redraw` and updates them from the controller's state and last result.
    """

    ctl: PlaygroundController
    stale_redraw: Debouncer
    interactive: bool
    figure: Figure
    canvas: Any  # ipympl's Canvas or matplotlib's FigureCanvasAgg
    figure_widget: Any  # the canvas itself, or an ipywidgets Image of its PNG
    ax_map: Axes
    ax_rho: Axes
    _map_image: AxesImage | None

    # -- drawing --------------------------------------------------------------------------------
    #: Seconds between two picture updates during a stroke (the stroke's end always redraws).
    STROKE_FRAME_S = 0.1

    def _map_picture(self) -> np.ndarray:
        """The map as the image shows it: 1 wall, 0.5 inflation, 0 free; shape (ny, nx)."""
        gm = self.ctl.grid_map
        if self.ctl.inflate_radius <= 0:
            return gm.occupied.T.astype(float)
        return np.where(gm.occupied.T, 1.0, np.where(self.ctl.inflated_map.occupied.T, 0.5, 0.0))

    def _init_artists(self) -> None:
        """Create every artist once; :meth:`redraw` only updates them (no ``ax.clear()`` per plan)."""
        from matplotlib.colors import ListedColormap

        ax, r = self.ax_map, self.ax_rho
        gm = self.ctl.grid_map
        self._map_image = ax.imshow(np.zeros(gm.occupied.T.shape), origin="lower", extent=gm.extent,
                                    cmap=ListedColormap(["white", "#c8c8c8", "black"]), vmin=0, vmax=1,
                                    interpolation="nearest", zorder=0)
        self._map_key: tuple[GridMap, float] | None = None
        self._region_artists: list[Artist] = []
        self._region_key: tuple[tuple[str, Box], ...] | None = None
        (self._start_dot,) = ax.plot([], [], "o", color="tab:blue", markersize=7, zorder=6)
        (self._ref_line,) = ax.plot([], [], "-", color="tab:blue", lw=1.2, label="LTL path", zorder=3)
        (self._milp_line,) = ax.plot([], [], ".-", color="tab:red", lw=1.2, ms=3, label="MILP trajectory", zorder=4)
        (self._uni_line,) = ax.plot([], [], "--", color="tab:purple", lw=1.0, label="unicycle", zorder=4)
        ax.set_xlabel("x [m]", fontsize=9)
        ax.set_ylabel("y [m]", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.set_aspect("equal")
        (self._d_uni,) = r.plot([], [], "--", color="tab:purple", lw=1.0, label="unicycle")
        (self._d_samples,) = r.plot([], [], ".-", color="tab:red", ms=3, label="MILP samples")
        (self._d_min,) = r.plot([], [], "v", color="k")
        self._rho_min_line = r.axhline(0.0, color="k", ls=":", lw=1, label="ρ_min")
        self._rho_label = r.annotate("", (0, 0), textcoords="offset points", xytext=(8, -16), fontsize=9,
                                     va="top", bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85})
        r.set_xlabel("path step", fontsize=9)
        r.set_ylabel("distance to walls d(x) [m]", fontsize=9)
        r.tick_params(labelsize=8)
        self._press_plan = r.text(0.5, 0.5, "press Plan", ha="center", va="center", transform=r.transAxes,
                                  color="gray")
        self._stale_texts = [axis.text(0.5, 0.5, "out of date:\npress Plan", ha="center", va="center",
                                       transform=axis.transAxes, fontsize=13, color="#a60", zorder=10,
                                       bbox={"boxstyle": "round", "fc": "#fff3cd", "ec": "#e0b84c", "alpha": 0.9})
                             for axis in (ax, r)]
        self._legend_key: tuple | None = None
        self._band: Rectangle | None = None
        self._window_artists: list = []  # a timed spec's windows on the robustness plot (mark_time_windows)
        self._window_key: tuple | None = None  # (result, alpha) the window marks were drawn for
        # What changes with every plan is "animated": the result lines, curves, labels and legends of
        # both axes and the robustness plot's title. A full render draws the rest (map, axes, ticks)
        # once and keeps it as the background (_on_draw); a new result restores it and draws only
        # these (redraw's fast path). The robustness axes' limits are rounded up (_nice_top), so a
        # re-plan usually keeps them and with them the background.
        for art in (self._ref_line, self._milp_line, self._uni_line, *self._stale_texts, self._d_uni,
                    self._d_samples, self._d_min, self._rho_min_line, self._rho_label, r.title):
            art.set_animated(True)
        self._rho_limits: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._static_version = 0  # bumped whenever the background (map layer) changes
        self._background: tuple[object, int, tuple[float, float]] | None = None  # (pixels, static version, size)
        self.fast_frames = 0  # frames sent by the fast path (tests, benchmark)
        self.canvas.mpl_connect("draw_event", self._on_draw)

    def _animated_map_artists(self) -> list[Artist]:
        arts: list[Artist] = [self._ref_line, self._milp_line, self._uni_line, self._stale_texts[0]]
        legend = self.ax_map.get_legend()
        if legend is not None:
            arts.append(legend)
        return sorted(arts, key=lambda a: a.get_zorder())

    def _animated_rho_artists(self) -> list[Artist]:
        r = self.ax_rho
        arts = [self._d_uni, self._d_samples, self._d_min, self._rho_min_line, self._rho_label, self._stale_texts[1],
                *self._window_artists, r.title]
        if r.get_legend() is not None:
            arts.append(r.get_legend())
        return sorted(arts, key=lambda a: a.get_zorder())

    def _draw_animated(self, renderer: RendererBase) -> None:
        for art in (*self._animated_map_artists(), *self._animated_rho_artists()):
            if art.get_visible():
                art.draw(renderer)

    def _on_draw(self, event: DrawEvent) -> None:
        """After every full render: keep the background, then draw the animated artists on top."""
        renderer = event.renderer
        if self.canvas.is_saving():  # savefig: the axes draw their animated artists themselves
            self._settle()
            return
        if renderer is getattr(self.canvas, "renderer", None) and hasattr(self.canvas, "copy_from_bbox"):
            self._background = (self.canvas.copy_from_bbox(self.figure.bbox), self._static_version,
                                (renderer.width, renderer.height))
        self._draw_animated(renderer)
        self._settle()

    def _settle(self) -> None:
        """Mark the figure drawn: the app sends (or asks for) every frame itself.

        IPython's ``post_execute`` hook, which ipykernel runs after every widget message, redraws
        every pyplot figure still marked stale; drawing the animated artists after the figure's own
        draw (a legend placing itself) marks it stale again, so without this each frame would ask
        for another one, for ever.
        """
        self.figure.stale = False

    def _fast_frame(self) -> bool:
        """Send a frame drawing only the animated artists over the kept background; False if it cannot."""
        if not (self.interactive and getattr(self.canvas, "syncing_data_url", True) is False):
            return False
        bg = self._background
        if bg is None or bg[1] != self._static_version:
            return False
        renderer = self.canvas.get_renderer()
        if (renderer.width, renderer.height) != bg[2]:
            return False
        self.canvas.restore_region(bg[0])
        self._draw_animated(renderer)
        self.canvas.blit(self.figure.bbox)
        self.fast_frames += 1
        self._settle()
        return True

    def _map_layer_key(self) -> tuple:
        return (self.ctl.grid_map, self.ctl.inflate_radius)

    def _update_map_layer(self) -> None:
        """Map picture, regions and start: only what changed since the last call."""
        ax, gm = self.ax_map, self.ctl.grid_map
        key = self._map_layer_key()
        image = self._map_image
        assert image is not None  # made by _init_artists
        if key != self._map_key:
            if self._map_key is None or self._map_key[0].shape != gm.shape or self._map_key[0].cell_size != gm.cell_size:
                image.set_extent(gm.extent)
                ax.set_xlim(0, gm.width)
                ax.set_ylim(0, gm.height)
            image.set_data(self._map_picture())
            self._map_key = key
            self._static_version += 1
        regions = tuple((n, reg.box) for n, reg in self.ctl.regions.items())
        if regions != self._region_key:
            for a in self._region_artists:
                a.remove()
            self._region_artists = []
            for name, b in regions:
                self._region_artists.append(ax.add_patch(Rectangle(
                    (b.x_min, b.y_min), b.x_max - b.x_min, b.y_max - b.y_min, facecolor=(0.2, 0.7, 0.2, 0.45),
                    edgecolor="black", linewidth=0.8, zorder=2)))
                self._region_artists.append(ax.text(b.x_max + 0.5, b.y_max + 0.5, name, fontsize=8, zorder=5))
            self._region_key = regions
            self._static_version += 1
        start = (self.ctl.start[0], self.ctl.start[1])
        if tuple(np.ravel(self._start_dot.get_xdata())) != (start[0],) or \
                tuple(np.ravel(self._start_dot.get_ydata())) != (start[1],):
            self._start_dot.set_data([start[0]], [start[1]])
            self._static_version += 1
        if self.ax_map.get_title() != self.ctl.name:
            ax.set_title(self.ctl.name, fontsize=10)
            self._static_version += 1

    def _update_map_image(self) -> None:
        """While a stroke is drawn: update only the map picture (the inflation follows on release).

        On the ipympl canvas only the map axes' artists are re-drawn onto the last frame and
        blitted (no full-figure render per mouse move), at most every :attr:`STROKE_FRAME_S`.
        """
        gm = self.ctl.grid_map
        image = self._map_image
        shown = None if image is None else image.get_array()
        if image is None or shown is None or shown.shape != gm.occupied.T.shape:
            self.redraw()
            return
        old = np.asarray(shown)
        img = np.where(gm.occupied.T, 1.0, np.where(old == 1.0, 0.0, old))
        if self.ctl.inflate_radius <= 0:
            img = gm.occupied.T.astype(float)
        image.set_data(img)
        self._map_key = None  # the inflation is redrawn on release
        self._static_version += 1
        # counted from the end of the last frame, so queued mouse moves are handled between frames
        if time.perf_counter() - getattr(self, "_last_frame", 0.0) < self.STROKE_FRAME_S:
            self._settle()  # the next frame (or the release) draws it: no full draw per mouse move
            return
        if not (self.interactive and self._blit_map()):
            self._show()
        self._last_frame = time.perf_counter()

    def _blit_map(self) -> bool:
        """Draw the map axes' artists onto the canvas's last frame and send only that part."""
        try:
            ax = self.ax_map
            artists: list[Artist] = [a for a in (self._map_image,) if a is not None]
            artists += [*ax.patches, *ax.lines, *ax.texts]
            legend = ax.get_legend()
            if legend is not None:
                artists.append(legend)
            self.canvas.get_renderer()
            for a in sorted(artists, key=lambda a: a.get_zorder()):
                if a.get_visible():
                    ax.draw_artist(a)
            # a whole frame, not a diff: a diff the front end drops would corrupt the picture
            self.canvas._force_full = True
            self.canvas.blit(ax.bbox)
            self._settle()
            return True
        except Exception:  # a backend without blitting: fall back to a full draw
            return False

    def _draw_rubber_band(self, p0: tuple[float, float], p1: tuple[float, float]) -> None:
        band = self._band
        if band is None:
            band = self._band = Rectangle((0, 0), 0, 0, fill=False, ls="--", ec="tab:orange", lw=1.5, zorder=7)
            self.ax_map.add_patch(band)
        band.set_bounds(min(p0[0], p1[0]), min(p0[1], p1[1]), abs(p1[0] - p0[0]), abs(p1[1] - p0[1]))
        band.set_visible(True)
        self._static_version += 1
        self._show()

    def redraw(self, now: bool = False) -> None:
        """Update the map, regions, start, the last result (dimmed when out of date) and the robustness plot.

        Only the artists' data change (``set_data``); the figure is built once.

        Parameters
        ----------
        now : bool
            Render and send the frame at once (after a plan) instead of asking the front end for a
            draw.
        """
        self.stale_redraw.cancel()  # this frame shows the state: no deferred out-of-date frame after it
        if getattr(self, "_map_image", None) is None:
            self._init_artists()
        self._update_map_layer()
        if self._band is not None and self._band.get_visible():
            self._band.set_visible(False)
            self._static_version += 1
        r = self.ax_rho
        res = self.ctl.last_result
        stale = self.ctl.is_stale
        a = 0.25 if stale else 1.0  # out-of-date results are dimmed
        title = "safety robustness" + (" (out of date)" if stale else "")
        if r.get_title() != title:
            r.set_title(title, fontsize=10, color="#a60" if stale else "black")
        shown = res is not None and res.scenario.grid_map.shape == self.ctl.grid_map.shape
        self._mark_windows(res if shown else None, a)
        if res is not None and shown:
            self._draw_result(res, stale, a)
        else:
            self._hide_result()
        if not self._fast_frame():
            self._show(now)

    def _hide_result(self) -> None:
        """No result for this map: hide the result's artists, show "press Plan"."""
        for art in (self._ref_line, self._milp_line, self._uni_line, self._d_uni, self._d_samples,
                    self._d_min, self._rho_min_line, self._rho_label, *self._stale_texts):
            art.set_visible(False)
        self._set_static_visible(self._press_plan, True)
        self._set_legends(())

    def _draw_result(self, res: PlaygroundResult, stale: bool, a: float) -> None:
        """The result's paths on the map and its distances on the robustness plot, with alpha ``a``."""
        self._set_static_visible(self._press_plan, False)
        t, du = self._draw_paths(res, a)
        self._draw_rho_marker(res, t, a)
        self._set_rho_axes(res, t, du)
        for text in self._stale_texts:
            text.set_visible(stale)
        self._set_legends([art for art in (self._ref_line, self._milp_line, self._uni_line) if art.get_visible()],
                          [art for art in (self._d_uni, self._d_samples, self._rho_min_line) if art.get_visible()])

    def _draw_paths(self, res: PlaygroundResult, a: float) -> tuple[np.ndarray, Any]:
        """Reference, MILP and unicycle paths and their distance curves; returns the samples' times and
        the unicycle's distances (None without a unicycle)."""
        ref = np.asarray(res.reference.path)
        self._ref_line.set_data(ref[:, 0], ref[:, 1])
        self._ref_line.set_alpha(0.8 * a)
        self._ref_line.set_visible(True)
        tr = res.tracking
        uni = None if tr is None else tr.unicycle
        if tr is not None:
            self._milp_line.set_data(tr.x, tr.y)
            t = np.asarray(tr.t, dtype=float)
            self._d_samples.set_color("tab:red")
            self._d_samples.set_label("MILP samples")
        else:
            t = np.arange(len(res.distances), dtype=float)
            self._d_samples.set_color("tab:blue")
            self._d_samples.set_label("LTL path")
        self._milp_line.set_visible(tr is not None)
        self._d_samples.set_data(t, res.distances)
        du = None
        if uni is not None:
            if res.unicycle_curve is not None:
                tu, du = res.unicycle_curve
            else:
                tu, du = uni.t, res.scenario.grid_map.signed_distance(np.column_stack([uni.x, uni.y]))
            self._uni_line.set_data(uni.x, uni.y)
            self._d_uni.set_data(tu, du)
        self._uni_line.set_visible(uni is not None)
        self._d_uni.set_visible(uni is not None)
        return t, du

    def _draw_rho_marker(self, res: PlaygroundResult, t: np.ndarray, a: float) -> None:
        """The ρ_min line and the marker and label of the smallest distance."""
        rho_min = res.scenario.controller.rho_min
        self._rho_min_line.set_ydata([rho_min, rho_min])
        self._rho_min_line.set_label(f"ρ_min = {format_number(rho_min)} m")
        k = int(np.argmin(res.distances))
        self._d_min.set_data([t[k]], [res.distances[k]])
        right = t[k] > 0.6 * t[-1]  # keep the label inside the axes
        # below the marker, on a white box, so the dotted ρ_min line does not strike it through
        lab = self._rho_label
        lab.xy = (t[k], res.distances[k])
        lab.set_text(f"ρ = {format_number(res.rho)} m")
        lab.set_position((-8 if right else 8, -16))
        lab.set_horizontalalignment("right" if right else "left")
        for art in (self._milp_line, self._uni_line, self._d_uni, self._d_samples, self._d_min,
                    self._rho_min_line, lab):
            art.set_alpha(a)
        self._d_samples.set_visible(True)
        self._d_min.set_visible(True)
        self._rho_min_line.set_visible(True)
        lab.set_visible(True)

    def _set_rho_axes(self, res: PlaygroundResult, t: np.ndarray, du: Any) -> None:
        """The robustness plot's limits (from the data: its time axis changes with dt and the plan) and x label."""
        r = self.ax_rho
        tr = res.tracking
        uni = None if tr is None else tr.unicycle
        rho_min = res.scenario.controller.rho_min
        t_end = float(max(t[-1], uni.t[-1] if uni is not None else 0.0, 1.0))
        d_top = float(max(np.max(res.distances), rho_min, np.max(du) if uni is not None else 0.0))
        limits = ((-0.02 * t_end, 1.02 * t_end), (0.0, _nice_top(1.08 * d_top + 0.05)))
        if limits != self._rho_limits:  # new ticks: the background is drawn again
            r.set_xlim(*limits[0])
            r.set_ylim(*limits[1])
            self._rho_limits = limits
            self._static_version += 1
        xlabel = "time [s]" if tr is not None else "path step"
        if r.get_xlabel() != xlabel:
            r.set_xlabel(xlabel, fontsize=9)
            self._static_version += 1

    def _set_static_visible(self, art: Artist, visible: bool) -> None:
        if art.get_visible() != visible:
            art.set_visible(visible)
            self._static_version += 1

    def _mark_windows(self, res: PlaygroundResult | None, alpha: float) -> None:
        """Shade a timed spec's time windows on the robustness plot (and where each is satisfied)."""
        key = (res, alpha)  # the result itself (not its id, which a new result could reuse)
        if self._window_key is not None and key[0] is self._window_key[0] and alpha == self._window_key[1]:
            return  # the same result, equally dimmed: its marks are already there
        self._window_key = key
        for art in self._window_artists:
            art.remove()
        self._window_artists = []
        timed = None if res is None or res.pipeline is None else res.pipeline.timed
        if not timed or res is None or res.tracking is None:
            return
        r = self.ax_rho
        before = set(r.get_children())
        mark_time_windows(r, timed["operators"])
        self._window_artists = [c for c in r.get_children() if c not in before]
        for art in self._window_artists:
            art.set_alpha(alpha * (art.get_alpha() if art.get_alpha() is not None else 1.0))
            art.set_animated(True)

    def _set_legends(self, map_artists: Sequence[Artist], rho_artists: Sequence[Artist] = ()) -> None:
        """Legends of both axes, rebuilt only when their entries change."""
        key = (tuple(a.get_label() for a in map_artists), tuple(a.get_label() for a in rho_artists),
               tuple(round(float(a.get_alpha() or 1.0), 2) for a in map_artists))
        if key == self._legend_key:
            return
        self._legend_key = key
        for axis, arts, kw in ((self.ax_map, map_artists, {"framealpha": 0.8}), (self.ax_rho, rho_artists, {})):
            old = axis.get_legend()
            if old is not None:
                old.remove()
            if arts:
                leg = axis.legend(arts, [str(x.get_label()) for x in arts], fontsize=7, loc="best", **kw)
                leg.set_animated(True)

    def _show(self, now: bool = False) -> None:
        if self.interactive:
            # render and send the frame at once (no round trip to the front end), but only once the
            # front end is there: before that, ipympl would store the frame as an unusable data URL
            if now and getattr(self.canvas, "syncing_data_url", True) is False:
                self.canvas.draw()
            else:
                self.canvas.draw_idle()
            self._settle()  # drawn, or asked for: post_execute must not ask again
        else:
            buf = io.BytesIO()
            self.figure.savefig(buf, format="png", dpi=80)
            self.figure_widget.value = buf.getvalue()
