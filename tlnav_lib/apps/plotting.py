"""Figures of the paper: maps with the four planners' paths, robustness over time, the NuSMV file.

Every function draws on a matplotlib ``Axes`` it is given, or returns a new
:class:`matplotlib.figure.Figure` built without pyplot (no global figure state, safe in scripts,
tests and notebooks, where ``display(fig)`` shows it). Colours, legends and labels follow the
paper's figures: "A*" black dashed, "RRT*" magenta dashed, "LTL" blue, "LTL + MILP" red,
axes "X [meters]" / "Y [meters]".
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..world.maps import GridMap
    from ..world.scenario import Scenario

__all__ = [
    "PLANNER_STYLE", "LEGEND_ORDER", "plot_map", "plot_planners", "plot_robustness", "smv_snapshot",
    "figure_smv", "figure_planners", "figure_robustness", "save_figure",
    "mark_time_windows", "plot_timed_robustness",
]

#: Line styles of the four planners, as in the paper's Figures 2-5.
PLANNER_STYLE: dict[str, dict[str, Any]] = {
    "A*": dict(color="black", linestyle="--", linewidth=1.5),
    "RRT*": dict(color="magenta", linestyle="--", linewidth=1.5),
    "LTL": dict(color="blue", linestyle="-", linewidth=1.5),
    "LTL + MILP": dict(color="red", linestyle="-", linewidth=1.5),
}
#: Legend order of the paper.
LEGEND_ORDER = ("A*", "RRT*", "LTL", "LTL + MILP")


def plot_map(ax: Axes, grid_map: GridMap, inflated: GridMap | None=None, regions: Mapping[str, Any] | None=None, start: tuple[float, float] | None=None, *, region_color: str="green",
             show_labels: bool = True) -> Axes:
    """Draw an occupancy grid (walls black), optionally its inflation (grey), regions and start.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    grid_map : GridMap
        The raw map; walls are drawn black.
    inflated : GridMap, optional
        The inflated map; cells it adds are drawn light grey.
    regions : mapping name -> Region (or Box), optional
        Goal regions, drawn as filled boxes with their names.
    start : (x, y), optional
        Start position (m), drawn as a blue dot.
    region_color : str
    show_labels : bool
        Write the region names.

    Returns
    -------
    ax
    """
    img = grid_map.occupied.T.astype(float)
    if inflated is not None:
        img = np.where(grid_map.occupied.T, 1.0, np.where(inflated.occupied.T, 0.5, 0.0))
    cmap = ListedColormap(["white", "#c8c8c8", "black"]) if inflated is not None else ListedColormap(["white", "black"])
    ax.imshow(img, origin="lower", extent=grid_map.extent, cmap=cmap, vmin=0, vmax=1,
              interpolation="nearest", zorder=0)
    for name, reg in (regions or {}).items():
        b = getattr(reg, "box", reg)
        ax.add_patch(Rectangle((b.x_min, b.y_min), b.x_max - b.x_min, b.y_max - b.y_min,
                               facecolor=region_color, edgecolor="black", linewidth=0.8, zorder=2))
        if show_labels:
            ax.text(b.x_max + 0.5, b.y_max + 0.5, name, fontsize=8, zorder=5)
    if start is not None:
        ax.plot([start[0]], [start[1]], "o", color="tab:blue", markersize=7, zorder=6)
    ax.set_xlim(0, grid_map.width)
    ax.set_ylim(0, grid_map.height)
    ax.set_aspect("equal")
    ax.set_xlabel("X [meters]")
    ax.set_ylabel("Y [meters]")
    return ax


def plot_planners(ax: Axes, scenario: Scenario, runs: dict, title: str | None = None) -> Axes:
    """Map with each planner's path (the paper's Figures 2 and 3).

    A*, RRT* and LTL are drawn as planned (``raw_path``); LTL + MILP as the tracked trajectory.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    scenario : Scenario
    runs : dict planner -> PlannerRun
    title : str, optional
    """
    plot_map(ax, scenario.grid_map, regions=scenario.regions, start=scenario.start)
    for name in LEGEND_ORDER:
        if name not in runs:
            continue
        r = runs[name]
        p = r.path if name == "LTL + MILP" else r.raw_path
        ax.plot(p[:, 0], p[:, 1], label=name, zorder=4, **PLANNER_STYLE[name])
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title, fontweight="bold")
    return ax


def plot_robustness(ax: Axes, runs: dict, rho_min: float, title: str | None = None, dt: float = 1.0) -> Axes:
    """Distance to the walls d(t) along each planner's path, with the ρ_min line (Figures 4, 5).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    runs : dict planner -> PlannerRun
        Uses ``distances`` (one per time step).
    rho_min : float
        Required clearance (m), drawn as a cyan dashed line.
    dt : float
        Time step (s) for the x axis.
    title : str, optional
        Axes title.
    """
    for name in LEGEND_ORDER:
        if name in runs:
            d = runs[name].distances
            ax.plot(np.arange(len(d)) * dt, d, label=name, **PLANNER_STYLE[name])
    ax.axhline(rho_min, color="cyan", linestyle="--", linewidth=1.5, label=rf"$\rho_{{min}}$ = {rho_min:g}")
    ax.set_xlabel("Time Stamps (s)")
    ax.set_ylabel(r"Robustness $d(t)$ [meters]")
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontweight="bold")
    return ax


def mark_time_windows(ax, operators, *, color: str = "orange", label: bool = True):
    """Shade the time windows of a timed spec's bounded operators and mark where each is satisfied.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        A plot with time (s) on its x axis (e.g. :func:`plot_robustness`, :func:`plot_timed_robustness`).
    operators : list of dict
        ``PipelineResult.timed["operators"]`` (:func:`tlnav_lib.logic.timed.witnesses`): ``window_s``
        (absolute ``[t + a, t + b]``, s), ``time_s`` (the witness sample's time), ``operator``,
        ``satisfied``.
    color : str
    label : bool
        Write each operator's text above its window.

    Returns
    -------
    ax
    """
    for n, op in enumerate(operators):
        a, b = op["window_s"]
        ax.axvspan(a, b, color=color, alpha=0.12 + 0.06 * (n % 2), zorder=0)
        for edge in (a, b):
            ax.axvline(edge, color=color, linewidth=0.8, linestyle=":", zorder=1)
        if op.get("time_s") is not None:
            ax.axvline(op["time_s"], color="green" if op.get("satisfied") else "red", linewidth=1.2, zorder=2)
        if label:
            ax.annotate(op["operator"], xy=(a, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12 - 10 * n),
                        textcoords="offset points", fontsize=7, color="black")
    return ax


def plot_timed_robustness(ax, t, signals: dict, operators=(), min_robustness: float | None = None,
                          title: str | None = None, floor: float | None = -5.0):
    """The region signals a timed spec reads (box margin, m) over time, with its windows marked.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : array_like, shape (N,)
        Sample times (s).
    signals : dict of str to array_like (N,)
        E.g. :func:`tlnav_lib.logic.timed.timed_signals` of the tracked samples (``obstacle`` is skipped:
        its robustness is the distance plot's).
    operators : list of dict
        ``PipelineResult.timed["operators"]``, shaded by :func:`mark_time_windows`.
    min_robustness : float, optional
        The required margin (m), drawn as a dashed line.
    title : str, optional
    floor : float or None
        Lowest robustness shown (m; far outside a region the margin only says "far"); None: all.

    Returns
    -------
    ax
    """
    t = np.asarray(t, float)
    for name, v in signals.items():
        if name == "obstacle":
            continue
        ax.plot(t, np.asarray(v, float), linewidth=1.3, label=f"{name} (box margin)")
    ax.axhline(0.0, color="black", linewidth=0.6)
    if min_robustness is not None:
        ax.axhline(min_robustness, color="cyan", linestyle="--", linewidth=1.2, label=f"required margin {min_robustness:g} m")
    if floor is not None:
        top = max([float(np.max(v)) for n, v in signals.items() if n != "obstacle"] + [0.0])
        ax.set_ylim(floor, top + 0.5)
    mark_time_windows(ax, list(operators))
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Robustness [meters]")
    ax.legend(loc="lower right", fontsize=8)
    if title:
        ax.set_title(title, fontweight="bold")
    return ax


def smv_snapshot(smv_text: str, head: int = 28, tail: int = 6, width: int = 96) -> str:
    """The first ``head`` and last ``tail`` lines of a NuSMV file, each cut to ``width`` characters,
    with a note of how many lines were left out.

    Parameters
    ----------
    smv_text : str
        The NuSMV file's text.
    head, tail : int
        Lines kept from the start and from the end.
    width : int
        Characters kept per line.
    """
    lines = smv_text.rstrip("\n").splitlines()
    if len(lines) > head + tail + 1:
        cut = len(lines) - head - tail
        lines = lines[:head] + [f"    -- ... {cut} more lines ..."] + lines[-tail:]
    return "\n".join(ln if len(ln) <= width else ln[: width - 4] + " ..." for ln in lines)


def figure_smv(smv_text: str, title: str = r"NuSMV file for $\phi_2$", head: int = 28, tail: int = 6) -> Figure:
    """Figure 1: a snapshot of the NuSMV model rendered as monospaced text.

    Parameters
    ----------
    smv_text : str
        The NuSMV file's text.
    title : str
        Figure title.
    head, tail : int
        Lines kept from the start and from the end.
    """
    text = smv_snapshot(smv_text, head, tail)
    n = text.count("\n") + 1
    width = max(len(s) for s in text.splitlines())
    fig = Figure(figsize=(0.072 * width + 0.4, 0.15 * n + 0.6))
    ax = fig.add_axes((0.01, 0.01, 0.98, 0.98 - 0.35 / (0.15 * n + 0.6)))
    ax.axis("off")
    ax.text(0.0, 1.0, text, family="monospace", fontsize=8, va="top", ha="left", transform=ax.transAxes)
    fig.suptitle(title, y=0.995, va="top")
    return fig


def figure_planners(scenario: Scenario, runs: dict, title: str) -> Figure:
    """Figures 2 and 3 as a new Figure.

    Parameters
    ----------
    scenario : Scenario
        The map, regions and start drawn under the paths.
    runs : dict planner -> PlannerRun
        The planners' paths.
    title : str
        Figure title.
    """
    fig = Figure(figsize=(6.4, 5.2))
    plot_planners(fig.add_subplot(111), scenario, runs, title)
    fig.tight_layout()
    return fig


def figure_robustness(runs: dict, rho_min: float, title: str, dt: float = 1.0) -> Figure:
    """Figures 4 and 5 as a new Figure.

    Parameters
    ----------
    runs : dict planner -> PlannerRun
        Uses ``distances`` (one per time step).
    rho_min : float
        Required clearance (m), drawn as a line.
    title : str
        Figure title.
    dt : float
        Time step (s) for the x axis.
    """
    fig = Figure(figsize=(6.4, 4.8))
    plot_robustness(fig.add_subplot(111), runs, rho_min, title, dt)
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, out_dir: str | Path, stem: str, formats: Sequence[str]=("png", "pdf"), dpi: int = 150) -> tuple[Path, ...]:
    """Save ``fig`` as ``out_dir/stem.png`` and ``.pdf``; returns the paths written.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    out_dir : str or Path
        Folder (created if missing).
    stem : str
        File name without the suffix.
    formats : tuple of str
        File formats (suffixes).
    dpi : int
        Resolution of the raster formats.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in formats:
        p = out / f"{stem}.{ext}"
        # no creation date in PDFs: regenerating an unchanged figure leaves git clean
        meta = {"CreationDate": None} if ext == "pdf" else None
        fig.savefig(p, dpi=dpi, metadata=meta)
        paths.append(p)
    return tuple(paths)
