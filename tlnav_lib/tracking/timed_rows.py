"""A timed spec's extra rows for the MILPs: its timed conjuncts on the samples, as big-M constraints.

A timed spec (:mod:`tlnav_lib.logic.timed`: LTL with bounded STL operators, bounds in seconds) is
tracked by the two-stage pipeline with the tracking MILP plus the rows of :class:`TimedConstraints`:
the spec's timed conjuncts encoded on the MILP's position samples by the shared STL encoder
(:class:`tlnav_lib.tracking.stl_encoding.StlEncoder`) with robustness ``>= min_robustness``. The
label-preserving bounds on the samples fold every predicate whose sample cannot be in (or out of)
its region, so binaries appear only on the samples inside ``[a, b]`` that the reference spends in
the region.

The monolithic STL MILP (:mod:`tlnav_lib.tracking.stl_milp`) solves the whole timed spec instead:
:func:`timed_milp_formula` gives it the formula.

In both, ``obstacle`` (closer than ``rho_min`` to a wall) is folded to false: the walls are the
MILPs' own constraints.

Examples
--------
>>> from tlnav_lib.world.maps import Box
>>> str(timed_milp_formula("F[0,2] g & G !obstacle", {"g": Box(0, 1, 0, 1)}, 0.5))
'(F[0,4] (g > 0) & G true)'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import cvxpy as cp
import numpy as np

from ..errors import TimingError, TlnavError
from ..logic.ltl import OBSTACLE
from ..logic.stl import Always, And, Const, Eventually, Formula, Implies, Not, Or, Predicate, Until
from ..logic.timed import DEFAULT_MIN_ROBUSTNESS, TimedSpec, parse_timed_spec
from .stl_encoding import RowSet, StlEncoder

__all__ = ["TimedConstraints", "timed_milp_formula"]


@dataclass
class TimedConstraints:
    """The timed conjuncts of a spec as constraints on the tracking MILP's samples (``track(timing=…)``).

    Built once per timed reference; :meth:`constraints` is called by :func:`tlnav_lib.tracking.milp.track` for
    every MILP it builds (the LP relaxation with ``relax=True``).

    Parameters
    ----------
    spec : TimedSpec
    regions : mapping of str to Box
    sample_bounds : ndarray, shape (K, 4)
        ``[x_lo, x_hi, y_lo, y_hi]`` (m) valid for every sample (label bounds within the map):
        they fold predicates and bound the big-M constants.
    min_robustness : float
        Every predicate of the timed conjuncts holds with this margin (m).
    binaries : int
        Set by :meth:`constraints`: the binaries of the timed conjuncts in the last MILP built.
    """

    spec: TimedSpec
    regions: Mapping
    sample_bounds: np.ndarray
    min_robustness: float = DEFAULT_MIN_ROBUSTNESS
    binaries: int = 0

    def constraints(self, x, offset: int = 0, relax: bool = False) -> tuple[list, int]:
        """Constraints on ``x`` (cvxpy variable (K, 4): px, py, vx, vy per sample) and their binary count.

        Parameters
        ----------
        x : cvxpy.Variable, shape (K, 4)
            The MILP's states: position (m) and velocity (m/s) ``px, py, vx, vy`` per sample; ``K``
            must be the number of rows of ``sample_bounds``.
        offset : int
            Index in the whole horizon of ``x``'s first sample; it must be 0 (the windows are
            absolute times, so a timed spec is tracked in one MILP).
        relax : bool
            Continuous variables in [0, 1] instead of binaries (the LP relaxation).

        Returns
        -------
        (list of cvxpy constraints, int)
            The constraints and the number of binaries they add (0 when ``relax``).

        Raises
        ------
        TlnavError
            ``x`` is not the whole horizon.
        TimingError
            The label bounds already decide that the timed conjuncts cannot hold with
            ``min_robustness``.
        """
        K = x.shape[0]
        if offset != 0 or K != len(self.sample_bounds):
            raise TlnavError(f"a timed spec needs the whole horizon in one MILP (got samples {offset}..{offset + K - 1} "
                             f"of {len(self.sample_bounds)})")
        conj = self.spec.timed_conjuncts()
        if not conj:
            return [], 0
        f = conj[0]
        for c in conj[1:]:
            f = And(f, c)
        b = self.sample_bounds
        lo, hi = b[:, [0, 2]], b[:, [1, 3]]
        boxes = {n: getattr(r, "box", r) for n, r in self.regions.items()}
        m = float(self.min_robustness)
        rows = RowSet()
        enc = StlEncoder(boxes, lo, hi, m, m, rows, K - 1)
        top = enc.encode(_drop_obstacle(f), 0, True, True)
        if top is False:
            raise TimingError(f"the timed part of the spec cannot hold with robustness {m:g} m on this reference "
                              "(decided from the label bounds before solving)")
        self.binaries = enc.nz
        if not rows.const:
            return [], 0
        expr = rows.matrix("x", 4 * K) @ cp.reshape(x, (4 * K,), order="C") + np.array(rows.const)
        if enc.nz:
            z = cp.Variable(enc.nz, name="z_timed", boolean=not relax, bounds=[np.zeros(enc.nz), np.ones(enc.nz)])
            expr = expr + rows.matrix("z", enc.nz) @ z
        if enc.nw:
            w = cp.Variable(enc.nw, name="w_timed", bounds=[np.zeros(enc.nw), np.ones(enc.nw)])
            expr = expr + rows.matrix("w", enc.nw) @ w
        rc = np.asarray(rows.matrix("rho", 1).todense()).ravel()
        expr = expr + rc * m
        return [expr >= 0], 0 if relax else enc.nz


def _drop_obstacle(f):
    """``obstacle`` inside timed conjuncts: the walls are the tracking MILP's own constraints (always kept)."""
    if isinstance(f, Predicate):
        return Const(False) if f.signals() == {OBSTACLE} else f
    if isinstance(f, Not):
        a = _drop_obstacle(f.arg)
        return Const(not a.value) if isinstance(a, Const) else Not(a)
    if isinstance(f, (And, Or, Implies)):
        return type(f)(_drop_obstacle(f.left), _drop_obstacle(f.right))
    if isinstance(f, (Always, Eventually)):
        return type(f)(_drop_obstacle(f.arg), f.lo, f.hi)
    if isinstance(f, Until):
        return Until(_drop_obstacle(f.left), _drop_obstacle(f.right), f.lo, f.hi)
    return f


def timed_milp_formula(text: str, regions, dt: float) -> Formula:
    """A timed spec as the monolithic STL MILP's formula (:mod:`tlnav_lib.tracking.stl_milp`), bounds in samples.

    The same formula as :func:`tlnav_lib.logic.timed.parse_timed_spec`'s, with ``obstacle`` folded
    to false: the STL MILP keeps the walls ``rho_min`` away by its own constraints (as
    :func:`tlnav_lib.tracking.stl_milp.ltl_to_stl`).

    Parameters
    ----------
    text : str
        The timed spec (bounds in seconds; see :func:`tlnav_lib.logic.timed.parse_timed_spec`).
    regions : iterable of str
        The scenario's region names (a mapping gives its keys).
    dt : float
        Sampling period (s): bounds must be whole multiples of it.

    Returns
    -------
    Formula
        A :mod:`tlnav_lib.logic.stl` formula, bounds in samples of ``dt``.
    """
    return _drop_obstacle(parse_timed_spec(text, tuple(regions), dt).formula)
