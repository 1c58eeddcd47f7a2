"""The monolithic STL MILP's limits: its size estimated before it is built, and its time limit while building.

:func:`check_horizon` and :func:`check_wall_rows` refuse a MILP whose estimate
(:func:`wall_rows_estimate` rows x :data:`BYTES_PER_WALL_ROW`) is over
:data:`MAX_STL_MILP_MEMORY_BYTES`, before any row is built; :class:`OutOfTime` stops a build that
outlasts the time limit (:func:`tlnav_lib.tracking.stl_milp.synthesize` counts the build against it).

Examples
--------
>>> MAX_STL_MILP_MEMORY_BYTES / 1e9
2.0
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["MAX_STL_MILP_MEMORY_BYTES", "BYTES_PER_WALL_ROW", "wall_rows_estimate", "check_horizon", "check_wall_rows",
           "OutOfTime"]

#: Most memory the monolithic MILP may need by :func:`wall_rows_estimate` (2 GB): a larger one is
#: refused before it is built, with its horizon, rows and memory.
MAX_STL_MILP_MEMORY_BYTES = 2_000_000_000
#: Memory per row of the wall encoding, bytes, from building the rows to HiGHS's model (cvxpy's
#: canonicalisation included): the Berlin street map (1,149 wall rectangles) at horizon 400 peaked
#: at 7.2 GB for 5.07 million rows by :func:`wall_rows_estimate` (1.4 kB a row; building the rows
#: alone takes 0.2 kB a row).
BYTES_PER_WALL_ROW = 1_500


def wall_rows_estimate(walls, grow: float, lo: np.ndarray, hi: np.ndarray, qlo: np.ndarray, qhi: np.ndarray,
                       H: int) -> int:
    """An upper bound on the wall rows of the monolithic MILP, computed from the bounds alone (vectorised).

    A wall rectangle costs rows at step ``k`` only when the step's points (its two samples and the
    control point) may reach it; it then costs at most one row per side and point and its choice row
    (13). Measured on the Berlin street map at horizon 40: 25,207 estimated, 22,154 built.

    Parameters
    ----------
    walls : sequence of Box
        The wall rectangles.
    grow : float
        Their growth (m): ``rho_min`` and the tolerance.
    lo, hi, qlo, qhi : ndarray, shape (H + 1, 2)
        Per step, the bounds (m) of the samples and of the ZOH control points.
    H : int
        Steps.
    """
    if not walls or H < 1:
        return 0
    w = np.array([[b.x_min - grow, b.x_max + grow, b.y_min - grow, b.y_max + grow] for b in walls], float)
    plo = np.minimum(np.minimum(lo[:-1], lo[1:]), qlo[:-1])  # (H, 2): the step's points' box
    phi = np.maximum(np.maximum(hi[:-1], hi[1:]), qhi[:-1])
    total = 0
    for k0 in range(0, H, 256):  # in blocks: at most 256 x walls booleans at once
        a, b = plo[k0:k0 + 256], phi[k0:k0 + 256]
        near = ((a[:, None, 0] < w[None, :, 1]) & (b[:, None, 0] > w[None, :, 0])
                & (a[:, None, 1] < w[None, :, 3]) & (b[:, None, 1] > w[None, :, 2]))
        total += int(near.sum())
    return total * 13


def check_horizon(H: int) -> None:
    """Refuse (ConfigError) a horizon whose states and inputs alone (6 variables a step) would not fit.

    Parameters
    ----------
    H : int
        Steps.
    """
    need = (H + 1) * 6 * BYTES_PER_WALL_ROW
    if need > MAX_STL_MILP_MEMORY_BYTES:
        raise ConfigError(f"the monolithic STL MILP over a horizon of {H:,} steps would need about {need / 1e9:,.1f} GB "
                          f"of memory for its states and inputs alone, over the limit of "
                          f"{MAX_STL_MILP_MEMORY_BYTES / 1e9:g} GB: shorten the horizon")


def check_wall_rows(walls, grow: float, lo: np.ndarray, hi: np.ndarray, qlo: np.ndarray, qhi: np.ndarray, H: int,
                    dt: float) -> int:
    """:func:`wall_rows_estimate`, refused (ConfigError, with the horizon, rows and memory) over the limit.

    Parameters
    ----------
    walls, grow, lo, hi, qlo, qhi, H :
        As for :func:`wall_rows_estimate`.
    dt : float
        Seconds per step, for the message.

    Returns
    -------
    int
        The estimated rows.
    """
    rows = wall_rows_estimate(walls, grow, lo, hi, qlo, qhi, H)
    need = rows * BYTES_PER_WALL_ROW
    if need > MAX_STL_MILP_MEMORY_BYTES:
        raise ConfigError(
            f"the monolithic STL MILP over a horizon of {H} steps ({H * dt:g} s) near {len(walls)} wall "
            f"rectangles would have up to {rows:,} wall rows and need about {need / 1e9:,.1f} GB of memory, over the "
            f"limit of {MAX_STL_MILP_MEMORY_BYTES / 1e9:g} GB: shorten the horizon (--horizon), use a larger dt, "
            "or plan with the two-stage planner")
    return rows


class OutOfTime(Exception):
    """The time limit passed while the MILP was being built (internal: becomes status ``no_solution``)."""

    def __init__(self, where: str):
        super().__init__(where)
        self.where = where
