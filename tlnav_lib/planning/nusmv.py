"""NuSMV interchange: the authors' model file (the paper's Figure 1) and NuSMV's counterexamples.

The paper's symbolic planner writes the grid as a NuSMV model, asks NuSMV to check ``! spec``
and reads the counterexample back as the reference path. tlnav plans with its own product search
(:mod:`tlnav_lib.planning.product`); this module keeps the interchange so the two can be compared:

* :func:`to_smv` writes a model in the authors' format: ``MODULE main`` with ``VAR x : grid;`` and
  ``LTLSPEC ! (...)``, each proposition becoming the disjunction of ``x.state = N`` over the cells
  where it holds, then ``MODULE grid`` with ``state : {...}``, ``init(state) := start`` and
  ``next(state) := case state = c : {neighbours}; ... TRUE : state; esac;``. Cells are numbered
  row-major from the bottom-left, 1-based: ``N = j * nx + i + 1``, as in the authors' code.
* :func:`parse_trace` reads NuSMV's printed counterexample; :func:`run_nusmv` runs NuSMV when it is
  installed (it is optional).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Mapping

import numpy as np

from ..errors import ConfigError, NuSMVError, UnknownPropositionError
from ..logic import ltl

if TYPE_CHECKING:
    from ..world.scenario import Scenario
    from .transition_system import TransitionSystem

__all__ = [
    "NuSMVTrace", "cell_number", "number_cell", "to_smv", "parse_trace", "find_nusmv", "run_nusmv",
    "plan_with_nusmv",
]

_NUSMV_OPS = {"&": "&", "|": "|", "->": "->", "<->": "<->", "U": "U", "R": "V"}


@dataclass(frozen=True)
class NuSMVTrace:
    """A counterexample printed by NuSMV.

    Attributes
    ----------
    states : tuple of int
        Value of ``x.state`` at each step (cell numbers).
    cells : tuple of (int, int)
        The same states as grid cells ``(i, j)``.
    loop_start : int or None
        Index where the lasso's cycle starts (the last ``-- Loop starts here`` marker; the state
        there equals the last state), ``None`` if NuSMV printed no loop.
    """

    states: tuple
    cells: tuple
    loop_start: int | None


def cell_number(cell: tuple[int, int], nx: int) -> int:
    """The authors' 1-based row-major cell number ``j * nx + i + 1`` of cell ``(i, j)``.

    Parameters
    ----------
    cell : tuple of int
        The cell ``(i, j)``.
    nx : int
        Cells per row of the map.
    """
    i, j = cell
    return int(j) * int(nx) + int(i) + 1


def number_cell(number: int, nx: int) -> tuple[int, int]:
    """Inverse of :func:`cell_number`.

    Parameters
    ----------
    number : int
        The 1-based cell number.
    nx : int
        Cells per row of the map.
    """
    k = int(number) - 1
    return (k % int(nx), k // int(nx))


def _transition_system(ts_or_scenario):
    if hasattr(ts_or_scenario, "csr"):
        return ts_or_scenario
    from .transition_system import build_transition_system

    return build_transition_system(ts_or_scenario)


def _chunk_box(ts, spec_atoms, chunk, margin: int):
    """Inclusive cell box ``(i_min, i_max, j_min, j_max)`` of the chunk, or ``None``."""
    if chunk is None or chunk is False:
        return None
    if chunk is True or chunk == "auto":
        if isinstance(margin, bool) or not isinstance(margin, (int, np.integer)) or margin < 0:
            raise NuSMVError(f"the chunk margin must be a non-negative whole number of cells, got {margin!r}")
        pts = [np.asarray(ts.cells[ts.start_index])[None, :]]
        for name in spec_atoms:
            if name in ts.propositions:
                k = ts.states_with(name)
                if k.size:
                    pts.append(np.asarray(ts.cells)[k])
        allpts = np.concatenate(pts)
        lo, hi = allpts.min(axis=0) - margin, allpts.max(axis=0) + margin
        return (int(lo[0]), int(hi[0]), int(lo[1]), int(hi[1]))
    i0, i1, j0, j1 = (int(v) for v in chunk)
    si, sj = ts.start_cell
    if not (i0 <= si <= i1 and j0 <= sj <= j1):
        raise NuSMVError(f"the chunk i {i0}..{i1}, j {j0}..{j1} does not contain the start cell [{si}, {sj}]")
    return (i0, i1, j0, j1)


def to_smv(ts_or_scenario: TransitionSystem | Scenario, spec: str | ltl.Formula, *,
           chunk: bool | Literal["auto"] | tuple[int, int, int, int] | None=None, margin: int = 1) -> str:
    """NuSMV model of the grid and ``! spec`` in the authors' format (the paper's Figure 1).

    Parameters
    ----------
    ts_or_scenario : TransitionSystem or Scenario
        A scenario is turned into its transition system on the inflated map.
    spec : str or ltl.Formula
        LTL over the transition system's propositions.
    chunk : None, True, "auto" or (i_min, i_max, j_min, j_max)
        Model only the cells of a rectangle (inclusive cell indices), as the authors did to keep
        NuSMV fast. ``True``/``"auto"``: the bounding box of the start and the spec's regions,
        grown by ``margin`` cells.
    margin : int
        Cells added around the automatic chunk.

    Returns
    -------
    str
        The model text; a proposition true at no modelled cell (``obstacle``) becomes ``FALSE``.
    """
    ts = _transition_system(ts_or_scenario)
    f = spec if isinstance(spec, ltl.Formula) else ltl.parse_ltl(spec, ts.propositions)
    unknown = sorted(set(f.atoms()) - set(ts.propositions))
    if unknown:
        raise UnknownPropositionError(
            f"spec names undefined proposition(s) {', '.join(unknown)} (defined: {', '.join(ts.propositions)})"
        )
    nx = ts.grid_map.nx
    cells = np.asarray(ts.cells)
    box = _chunk_box(ts, f.atoms(), chunk, margin)
    if box is None:
        inside = np.ones(len(cells), dtype=bool)
    else:
        i0, i1, j0, j1 = box
        inside = (cells[:, 0] >= i0) & (cells[:, 0] <= i1) & (cells[:, 1] >= j0) & (cells[:, 1] <= j1)
    numbers = cells[:, 1] * nx + cells[:, 0] + 1
    keep = np.flatnonzero(inside)
    if keep.size == 0:  # NuSMV rejects 'state : {};'
        raise NuSMVError(f"the chunk i {box[0]}..{box[1]}, j {box[2]}..{box[3]} holds no free cell: "
                         "nothing to model")
    if not inside[ts.start_index]:
        si, sj = ts.start_cell
        raise NuSMVError(f"the chunk i {box[0]}..{box[1]}, j {box[2]}..{box[3]} does not contain the "
                         f"start cell [{si}, {sj}]")
    labels = np.asarray(ts.labels, dtype=np.int64)

    texts: dict[str, str] = {}

    def prop(name: str) -> str:
        if name not in texts:
            texts[name] = _prop_text(name)
        return texts[name]

    def _prop_text(name: str) -> str:
        b = ts.propositions.index(name)
        ks = keep[(labels[keep] >> b) & 1 == 1]
        if ks.size == 0:
            return "FALSE"
        return "(" + " | ".join(f"x.state = {int(numbers[k])}" for k in ks) + ")"

    # Propositions true at no modelled cell (obstacle: walls are not states) are FALSE on every
    # run; substituting them first keeps the spec as short as the authors' (G !obstacle vanishes).
    empty = {p: False for p in f.atoms() if prop(p) == "FALSE"}
    body = _smv_formula(f.substitute(empty) if empty else f, prop)
    csr = ts.csr.tocsr()
    lines = ["MODULE main", "VAR", "x : grid;", f"LTLSPEC ! ({body})", "MODULE grid", "VAR"]
    lines.append("state : {" + ", ".join(str(int(numbers[k])) for k in keep) + "};")
    lines += ["ASSIGN", f"init(state) := {int(numbers[ts.start_index])};", "next(state) :=", "case"]
    for k in keep:
        nb = csr.indices[csr.indptr[k] : csr.indptr[k + 1]]
        nb = [int(numbers[m]) for m in nb if inside[m]]
        if nb:
            lines.append(f"state = {int(numbers[k])} : {{{', '.join(map(str, nb))}}};")
    lines += ["TRUE : state;", "esac;"]
    return "\n".join(lines) + "\n"


def _smv_formula(f, prop) -> str:
    """NuSMV LTL syntax of ``f`` (fully parenthesised); ``prop(name)`` gives each atom's text.

    Written with an explicit stack of pieces, so long or deep formulas are no problem.
    """
    out: list[str] = []
    stack: list = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, str):
            out.append(g)
            continue
        op, ch = g.op, g.children
        if op == "ap":
            out.append(prop(g.name))
        elif op in ("true", "false"):
            out.append(op.upper())
        elif op in ("!", "X", "F", "G"):
            stack.extend(reversed([f"{op} (", ch[0], ")"]))
        elif op in _NUSMV_OPS:
            stack.extend(reversed(["(", ch[0], f" {_NUSMV_OPS[op]} ", ch[1], ")"]))
        elif op == "W":  # a W b = (a U b) | G a
            stack.extend(reversed(["((", ch[0], " U ", ch[1], ") | G (", ch[0], "))"]))
        elif op == "M":  # a M b = b U (a & b)
            stack.extend(reversed(["(", ch[1], " U (", ch[0], " & ", ch[1], "))"]))
        else:
            raise NuSMVError(f"operator {op} has no NuSMV equivalent")
    return "".join(out)


_STATE_RE = re.compile(r"^\s*->\s*State:\s*\S+\s*<-\s*$")
_VALUE_RE = re.compile(r"^\s*x\.state\s*=\s*(-?\d+)\s*$")
_LOOP_RE = re.compile(r"^\s*--\s*Loop starts here\s*$")
_SPEC_RE = re.compile(r"^\s*--\s*specification\s+(.*)\s+is\s+(true|false)\s*$")


def parse_trace(text: str, numbering: int | Mapping[int, tuple[int, int]], *, ny: int | None = None) -> NuSMVTrace:
    """Read NuSMV's counterexample for ``x.state`` from its printed output.

    Parameters
    ----------
    text : str
        What ``NuSMV model.smv`` printed.
    numbering : int or mapping
        The grid width ``nx`` (cells numbered ``j * nx + i + 1``) or a mapping number -> cell.
    ny : int, optional
        The grid height, with an integer ``numbering``: a number beyond the ``nx * ny`` cells is
        refused (numbers below 1 always are).

    Returns
    -------
    NuSMVTrace

    Notes
    -----
    NuSMV prints only the variables that changed, so a state without an ``x.state = N`` line
    repeats the previous value. ``-- Loop starts here`` may appear several times, even before the
    first state; each marked state equals the last one, and the last marker gives the shortest
    cycle, which is the ``loop_start`` returned.

    Raises
    ------
    NuSMVError
        The specification was true (no counterexample: no path satisfies the spec), the text
        holds no trace, or the trace visits a number that is not a cell of the map (the message
        names it).
    ConfigError
        ``text`` is not a ``str``, or ``numbering`` / ``ny`` is not a positive integer or a mapping.
    """
    if not isinstance(text, str):
        raise ConfigError(f"parse_trace needs NuSMV's printed output as text (str), got {type(text).__name__}")
    if not isinstance(numbering, Mapping) and (isinstance(numbering, bool) or not isinstance(numbering, (int, np.integer))
                                               or numbering < 1):
        raise ConfigError(f"parse_trace's numbering must be the grid width nx (a positive integer) or a mapping "
                          f"number -> cell, got {numbering!r}")
    if ny is not None and (isinstance(ny, bool) or not isinstance(ny, (int, np.integer)) or ny < 1):
        raise ConfigError(f"parse_trace's ny must be the grid height (a positive integer), got {ny!r}")
    states: list[int | None] = []  # None: a state that does not give x.state (copied below)
    loop_start = None
    pending_loop = False
    verdict = None
    for line in text.splitlines():
        m = _SPEC_RE.match(line)
        if m:
            verdict = m.group(2)
            if verdict == "true":
                raise NuSMVError(
                    f"NuSMV found the specification {m.group(1).strip()} true: no counterexample, so no "
                    "path of the model satisfies the planning spec"
                )
            continue
        if _LOOP_RE.match(line):
            pending_loop = True
            continue
        if _STATE_RE.match(line):
            if pending_loop:
                loop_start = len(states)
                pending_loop = False
            states.append(states[-1] if states else None)
            continue
        m = _VALUE_RE.match(line)
        if m and states:
            states[-1] = int(m.group(1))
    if not states:
        raise NuSMVError("NuSMV's output holds no counterexample trace (no '-> State:' lines)")
    if states[0] is None:
        raise NuSMVError("NuSMV's trace does not give x.state in its first state")
    known = [s for s in states if s is not None]  # all of them: a state without x.state copies the last
    assert len(known) == len(states)
    if isinstance(numbering, (int, np.integer)):
        top = None if ny is None else int(numbering) * int(ny)
        bad = next((s for s in known if s < 1 or (top is not None and s > top)), None)
        if bad is not None:
            size = "" if ny is None else f" (a map of {int(numbering)} x {int(ny)} cells numbers them 1..{top})"
            raise NuSMVError(f"NuSMV's trace visits x.state = {bad}, which is not a cell of the map{size}")
        cells = tuple(number_cell(s, int(numbering)) for s in known)
    else:
        try:
            cells = tuple((int(numbering[s][0]), int(numbering[s][1])) for s in known)
        except KeyError as e:
            raise NuSMVError(f"NuSMV's trace visits state {e.args[0]}, which is not a cell of the model") from None
    return NuSMVTrace(states=tuple(known), cells=cells, loop_start=loop_start)


def find_nusmv(executable: str | None=None) -> str:
    """Path of the NuSMV executable: ``executable``, else ``$TLNAV_NUSMV``, else ``NuSMV`` on PATH.

    Parameters
    ----------
    executable : str, optional
        Path or name of the executable.
    """
    exe = executable or os.environ.get("TLNAV_NUSMV") or shutil.which("NuSMV")
    if not exe or not (Path(exe).is_file() or shutil.which(exe)):
        raise NuSMVError("NuSMV is not installed (put NuSMV on PATH or set TLNAV_NUSMV)")
    return str(exe)


def run_nusmv(model_text: str, executable: str | None=None, timeout: float | None = None) -> str:
    """Run NuSMV on a model and return what it printed.

    Parameters
    ----------
    model_text : str
        A model from :func:`to_smv`.
    executable : str, optional
        NuSMV binary; default ``$TLNAV_NUSMV`` or ``NuSMV`` on PATH.
    timeout : float, optional
        Seconds before giving up.

    Raises
    ------
    NuSMVError
        NuSMV is missing, timed out or failed.
    """
    exe = find_nusmv(executable)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.smv"
        path.write_text(model_text)
        try:
            out = subprocess.run([exe, str(path)], capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise NuSMVError(f"NuSMV did not finish within {timeout} s") from None
        except OSError as e:
            raise NuSMVError(f"could not run NuSMV ({exe}): {e}") from None
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no message"])[-1]
        raise NuSMVError(f"NuSMV failed with exit code {out.returncode}: {last}")
    return out.stdout


def plan_with_nusmv(ts_or_scenario: TransitionSystem | Scenario, spec: str, *, chunk: bool | None=None, executable: str | None=None, timeout: float | None=None) -> NuSMVTrace:
    """The authors' planner: write the model, run NuSMV, read the counterexample as a path.

    Parameters
    ----------
    ts_or_scenario : TransitionSystem or Scenario
        What to model.
    spec : str
        The LTL spec.
    chunk : bool, optional
        Model only the bounding box of the start and the spec's regions (default: for large maps).
    executable : str, optional
        The NuSMV executable (see :func:`find_nusmv`).
    timeout : float, optional
        Seconds NuSMV may run.
    """
    ts = _transition_system(ts_or_scenario)
    return parse_trace(run_nusmv(to_smv(ts, spec, chunk=chunk), executable, timeout), ts.grid_map.nx,
                       ny=ts.grid_map.ny)
