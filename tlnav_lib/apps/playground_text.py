"""What the playground says about numbers and results, for people (no numpy reprs).

:func:`format_number`, :func:`format_seconds`, :func:`format_point`, :func:`format_box`,
:func:`display_path`; a result's summary rows (:func:`result_summary`), its internals
(:func:`result_details`) and the spec check in one line (:func:`verdict_text`). Re-exported by
:mod:`tlnav_lib.apps.playground`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ..world.maps import Box

if TYPE_CHECKING:
    from ..check.spec_check import SpecVerdict
    from .playground_state import PlaygroundResult

__all__ = ["format_number", "format_seconds", "format_point", "format_box", "display_path", "verdict_text",
           "result_summary", "result_details"]


# -- numbers for people ------------------------------------------------------------------------
def format_number(value: object, digits: int = 3, unit: str = "") -> str:
    """``value`` for a person: ``digits`` significant digits, no exponent for everyday sizes.

    Integers (Python or numpy) print as integers, booleans as ``yes``/``no``, NaN as ``–`` and
    infinities as ``∞``; ``unit`` is appended after a space. Never shows a numpy repr.

    Parameters
    ----------
    value : number or object
        A Python or numpy number (bool, int, float); anything else prints as ``str(value)``.
    digits : int, optional
        Significant digits of a float (default 3); a float of ``10**digits`` or more prints
        rounded to an integer.
    unit : str, optional
        Unit appended after a space (default none).

    Examples
    --------
    >>> format_number(np.float64(1.26649)), format_number(0.0004342, unit="s"), format_number(12345.6)
    ('1.27', '0.000434 s', '12346')
    """
    if isinstance(value, (bool, np.bool_)):
        text = "yes" if value else "no"
    elif isinstance(value, (int, np.integer)):
        text = f"{int(value):d}"
    elif isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            text = "–"
        elif math.isinf(v):
            text = "∞" if v > 0 else "−∞"
        elif v == 0:
            text = "0"
        elif abs(v) >= 10 ** digits:
            text = f"{v:.0f}"
        else:
            text = f"{v:.{digits}g}"
            if "e" in text:  # tiny numbers: plain decimals, still `digits` significant
                text = f"{v:.{digits - 1 - int(math.floor(math.log10(abs(v))))}f}"
    else:
        text = str(value)
    return f"{text} {unit}" if unit else text


def format_seconds(seconds: float) -> str:
    """A duration for a person: ``0.43 ms``, ``29 ms``, ``1.41 s``, ``72 s``.

    Parameters
    ----------
    seconds : float
        The duration in seconds; below 1 s it is shown in milliseconds (2 significant digits),
        else in seconds (3); NaN or infinite gives ``–``.
    """
    s = float(seconds)
    if not math.isfinite(s):
        return "–"
    if s < 1.0:
        return format_number(s * 1000.0, 2, "ms")
    return format_number(s, 3, "s")


def format_point(p: Sequence[float], unit: str = "m") -> str:
    """``(14.5, 3.5) m``.

    Parameters
    ----------
    p : sequence of float
        The point ``(x, y)``; only ``p[0]`` and ``p[1]`` are read.
    unit : str, optional
        Unit after the parenthesis (default ``"m"``; ``""`` for none).
    """
    return f"({format_number(p[0])}, {format_number(p[1])}) {unit}".rstrip()


def format_box(box: Box | Sequence[float]) -> str:
    """A box as ``x 3–9, y 9–11 m`` (Box or ``[x0, x1, y0, y1]`` metres).

    Parameters
    ----------
    box : Box or sequence of 4 float
        A :class:`~tlnav_lib.world.maps.Box`, or ``[x_min, x_max, y_min, y_max]`` in metres.
    """
    x0, x1, y0, y1 = (box.x_min, box.x_max, box.y_min, box.y_max) if isinstance(box, Box) else box
    return f"x {format_number(x0)}–{format_number(x1)}, y {format_number(y0)}–{format_number(y1)} m"


def display_path(path: str | os.PathLike, start: str | os.PathLike | None = None) -> str:
    """``path`` relative to ``start`` (default: the working directory, i.e. the notebook's folder).

    Parameters
    ----------
    path : path-like
        The path to show.
    start : path-like, optional
        The folder it is shown relative to; default: the current working directory. A relative
        path climbing more than two folders up (``..``), or one on another drive, is shown as
        ``path`` itself.
    """
    path = Path(path)
    try:
        rel = os.path.relpath(path, Path(start) if start is not None else Path.cwd())
    except ValueError:  # another drive
        return str(path)
    return rel if rel.count("..") <= 2 else str(path)


def _when(t: float | None, k: int | None) -> str:
    if t is not None:
        return f"t = {format_number(float(t), 3)} s"
    if k is not None:
        return f"step {int(k)}"
    return "never"


def verdict_text(verdict: SpecVerdict | None) -> str:
    """The independent spec check in one short line: yes/no and the witnesses.

    ``spec satisfied: yes (F g1 at t = 42 s)`` or
    ``spec satisfied: NO (G !obstacle fails at t = 3.5 s)``.

    Parameters
    ----------
    verdict : SpecVerdict or None
        The check (:class:`~tlnav_lib.check.spec_check.SpecVerdict`); None gives ``not checked``.
    """
    if verdict is None:
        return "not checked"
    if verdict.satisfied:
        found = [text if t is None and k is None else f"{text} at {_when(t, k)}"
                 for text, t, k in verdict.witnesses]
        return "yes" + (f" ({'; '.join(found)})" if found else "")
    why = [f"{text} fails at {_when(t, k)}" for text, t, k in verdict.invariant_failures]
    why += [f"{text} never reached" for text, t, _ in verdict.witnesses if t is None and _ is None]
    return "NO" + (f" ({'; '.join(why)})" if why else "")


def result_summary(result: PlaygroundResult) -> list[tuple[str, str, str]]:
    """The rows a researcher reads first: ``(name, value text, kind)``, kind ``ok``/``fail``/``""``.

    ρ against ρ_min (pass or fail), the spec verdict, J, the total time and the path length.

    Parameters
    ----------
    result : PlaygroundResult
        A finished plan (its ``metrics`` must hold ``total time [s]`` and ``path length [m]``).
    """
    m = result.metrics
    rho_min = result.scenario.controller.rho_min
    safe = result.rho >= rho_min - 1e-6
    rows = [("ρ (safety)", f"{format_number(result.rho)} m {'≥' if safe else '<'} ρ_min "
             f"{format_number(rho_min)} m: {'pass' if safe else 'FAIL'}", "ok" if safe else "fail")]
    sat = result.spec_satisfied
    rows.append(("spec satisfied", verdict_text(result.verdict),
                 "" if sat is None else ("ok" if sat else "fail")))
    if result.tracking is not None:
        rows.append(("J", format_number(result.tracking.J), ""))
        goal = m.get("ρ goal [m]")
        if goal is not None:
            rows.append(("goal depth", format_number(goal, unit="m"), ""))
    rows.append(("total time", format_seconds(m["total time [s]"]), ""))
    label = "trajectory length" if result.tracking is not None else "path length"
    rows.append((label, format_number(m["path length [m]"], unit="m"), ""))
    if result.tracking is not None:
        rows.append(("duration", format_number(float(result.tracking.t[-1]), unit="s"), ""))
    return rows


#: Detail rows: metric key -> (label, formatter).
_DETAILS = (
    ("path moves", "LTL path moves", format_number),
    ("automaton states", "automaton states", format_number),
    ("TS states", "transition system states", format_number),
    ("TS build [s]", "transition system build", format_seconds),
    ("LTL time [s]", "LTL stage", format_seconds),
    ("spec check time [s]", "spec check", format_seconds),
    ("ρ unicycle [m]", "ρ of the unicycle", lambda v: format_number(v, unit="m")),
    ("Σ‖u‖₁ [m/s²]", "Σ‖u‖₁", lambda v: format_number(v, unit="m/s²")),
    ("Σ‖y−τ‖₁ [m]", "Σ‖y−τ‖₁", lambda v: format_number(v, unit="m")),
    ("MILP status", "MILP status", str),
    ("preview gap [%]", "preview: J above the LP bound", lambda v: f"≤ {format_number(v, 2)} %"),
    ("Algorithm 1 rounds", "Algorithm 1 rounds", format_number),
    ("MILP horizon", "MILP horizon (steps)", format_number),
    ("MILP variables", "MILP variables", format_number),
    ("MILP binaries", "MILP binaries", format_number),
    ("MILP constraints", "MILP constraints", format_number),
    ("compile time [s]", "MILP compile", format_seconds),
    ("solve time [s]", "MILP solve", format_seconds),
    ("milp time [s]", "MILP stage", format_seconds),
)


def result_details(result: PlaygroundResult) -> list[tuple[str, str]]:
    """The internals (sizes, stage times, MILP status) as ``(name, value text)``, for a fold-out.

    Parameters
    ----------
    result : PlaygroundResult
        A finished plan; only the metrics it has are listed.
    """
    m = result.metrics
    return [(label, fmt(m[key])) for key, label, fmt in _DETAILS if key in m]
