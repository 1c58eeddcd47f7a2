"""Path metrics: pure functions of a polyline of positions (numpy only).

The heading changes of Table 1's "smoothness" column and the total turning, measured on any
path (the LTL reference, a tracked trajectory, a baseline's path) without knowing who made it.

Examples
--------
>>> heading_changes([(0, 0), (1, 0), (1, 1), (2, 1)])
2
>>> round(total_turning([(0, 0), (1, 0), (1, 1)]), 4)
1.5708
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["HEADING_TOL_DEG", "heading_changes", "total_turning"]

#: Turns smaller than this (degrees) do not count as heading changes.
HEADING_TOL_DEG = 1.0


def heading_changes(path: ArrayLike, tol_deg: float = HEADING_TOL_DEG) -> int:
    """Number of vertices of the polyline where the heading turns by more than ``tol_deg`` degrees.

    Zero-length steps (the vehicle standing still) are skipped.

    Parameters
    ----------
    path : array_like, shape (N, 2)
        Positions in metres.
    tol_deg : float
        Smallest turn that counts, degrees (:data:`HEADING_TOL_DEG`).
    """
    return int((_turns(path) > math.radians(tol_deg)).sum())


def total_turning(path: ArrayLike) -> float:
    """Sum of the absolute heading changes along the polyline, radians.

    Parameters
    ----------
    path : array_like, shape (N, 2)
        Positions in metres.
    """
    return float(_turns(path).sum())


def _turns(path) -> np.ndarray:
    """Absolute heading change (radians, in [0, pi]) at each vertex of the polyline, repeated
    points skipped."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    if len(d) < 2:
        return np.zeros(0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi)
