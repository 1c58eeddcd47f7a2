"""Safe corridors: obstacle-free axis-aligned boxes along a reference path.

The tracking MILP (:mod:`tlnav_lib.tracking.milp`) keeps the vehicle safe by asking every time step's
motion to stay inside one convex *safe box*. This module builds those boxes from the raw
(non-inflated) occupancy grid.

Construction
------------
1. For every segment ``k`` of the reference path (waypoints ``τ_k -> τ_{k+1}``) the seed is the
   smallest cell rectangle holding both waypoints' cells (two neighbouring cells for a
   4-connected grid path; a longer rectangle for A* or RRT* paths if it is free).
2. Each seed grows into a *maximal free rectangle of cells* (no wall cell inside, the map edge
   is the limit) with three growth orders: round-robin in the four directions, x first then y,
   and y first then x. Different orders give the long box of a corridor and the wide box of a
   room, whose overlaps are where the vehicle may cut corners.
3. Duplicates are removed and boxes contained in another box are dropped (the larger one
   serves every step the smaller one would).

Why a shrunk free box is safe
-----------------------------
A free box ``F`` is a union of free cells, so no wall cell meets its interior; every wall square
lies outside ``F`` and can touch it at most on its boundary. Shrinking ``F`` by ``r`` metres on
every side gives ``F_r``; a point of ``F_r`` is at L∞ distance ``>= r`` from the boundary of
``F``, so the Euclidean disc of radius ``r`` around it (contained in the L∞ ball) lies inside
``F`` and cannot touch a wall: its distance to every wall is ``>= r``. ``F_r`` is convex, so a
whole straight segment (or any curve inside the convex hull of points of ``F_r``) keeps that
distance too. Boxes never leave the map, so the vehicle also stays ``r`` inside the map's edge.

All growth is vectorised over the seeds with 2-D prefix sums (one rectangle emptiness test is
four array look-ups), so building the boxes for a path of a few hundred waypoints takes
milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..world.maps import Box, GridMap

__all__ = ["GROWTH_ORDERS", "FreeBoxes", "grow_free_boxes", "path_seeds", "free_boxes_along"]

#: Growth orders: each phase is a tuple of directions (0 = -x, 1 = +x, 2 = -y, 3 = +y) grown
#: round-robin until none of them can grow any more.
GROWTH_ORDERS: dict[str, tuple[tuple[int, ...], ...]] = {
    "round_robin": ((0, 1, 2, 3),),
    "x_first": ((0, 1), (2, 3)),
    "y_first": ((2, 3), (0, 1)),
}


@dataclass(frozen=True)
class FreeBoxes:
    """Maximal obstacle-free cell rectangles along a reference path.

    Attributes
    ----------
    cells : ndarray, shape (B, 4) int
        ``[i0, i1, j0, j1]`` inclusive cell ranges of each box (columns ``i0..i1``, rows ``j0..j1``).
    bounds : ndarray, shape (B, 4) float
        ``[x_min, x_max, y_min, y_max]`` of each box in metres (cell edges).
    cell_size : float
        Metres per cell.
    """

    cells: np.ndarray
    bounds: np.ndarray
    cell_size: float

    def __len__(self) -> int:
        return len(self.cells)

    def shrunk(self, margin: float) -> np.ndarray:
        """Bounds ``(B, 4)`` of every box shrunk by ``margin`` metres (may be empty: lo > hi).

        Parameters
        ----------
        margin : float
            Metres taken off each side of every box (the safety radius ``r`` of the module
            docstring: a point of the shrunk box is at least ``margin`` from every wall).

        Returns
        -------
        ndarray of float, shape (B, 4)
            ``[x_min, x_max, y_min, y_max]`` per box, a new array; rows with ``x_min > x_max`` or
            ``y_min > y_max`` are boxes shrunk to nothing.
        """
        b = self.bounds.copy()
        b[:, 0] += margin
        b[:, 1] -= margin
        b[:, 2] += margin
        b[:, 3] -= margin
        return b

    def as_boxes(self, margin: float = 0.0) -> tuple[Box | None, ...]:
        """The boxes as :class:`~tlnav_lib.world.maps.Box` values shrunk by ``margin`` (None if empty).

        Parameters
        ----------
        margin : float
            Metres taken off each side of every box (see :meth:`shrunk`); 0 gives the free boxes
            themselves.
        """
        out = []
        for x0, x1, y0, y1 in self.shrunk(margin):
            out.append(Box(x0, x1, y0, y1) if (x0 <= x1 and y0 <= y1) else None)
        return tuple(out)


def _prefix(occupied: np.ndarray) -> np.ndarray:
    """2-D prefix sums ``P`` with ``P[i, j] = #walls in cells [0, i) x [0, j)``."""
    p = np.zeros((occupied.shape[0] + 1, occupied.shape[1] + 1), dtype=np.int64)
    p[1:, 1:] = occupied.astype(np.int64).cumsum(0).cumsum(1)
    return p


def _walls_in(p: np.ndarray, i0, i1, j0, j1) -> np.ndarray:
    """Number of wall cells in the inclusive cell rectangles (vectorised)."""
    return p[i1 + 1, j1 + 1] - p[i0, j1 + 1] - p[i1 + 1, j0] + p[i0, j0]


def _grow_along(p: np.ndarray, r: np.ndarray, axis: int, nx: int, ny: int) -> None:
    """Grow the rectangles ``r`` (in place) to their maximal extent along ``axis`` (0: i, 1: j).

    The two opposite directions of one axis do not interact (the strip beyond one side spans the
    other axis's range, which this growth leaves unchanged), so each side is pushed to its limit at
    once by a vectorised bisection on the wall count: the same rectangles as growing cell by cell
    in round robin, in ``log2(n)`` passes instead of ``n``.
    """
    a, b = (0, 1) if axis == 0 else (2, 3)
    limit = nx if axis == 0 else ny

    def free(lo_idx, hi_idx):
        if axis == 0:
            return _walls_in(p, lo_idx, hi_idx, r[:, 2], r[:, 3]) == 0
        return _walls_in(p, r[:, 0], r[:, 1], lo_idx, hi_idx) == 0

    # the low side: the largest t <= r[a] with cells r[a] - t .. r[a] - 1 free
    lo, hi = np.zeros(len(r), dtype=np.int64), r[:, a].copy()
    while (lo < hi).any():
        mid = (lo + hi + 1) // 2
        ok = (mid <= hi) & free(np.maximum(r[:, a] - mid, 0), r[:, a] - 1) & (lo < hi)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok | (lo >= hi), hi, mid - 1)
    r[:, a] -= lo
    # the high side: the largest t <= limit - 1 - r[b] with cells r[b] + 1 .. r[b] + t free
    lo, hi = np.zeros(len(r), dtype=np.int64), limit - 1 - r[:, b]
    while (lo < hi).any():
        mid = (lo + hi + 1) // 2
        ok = (mid <= hi) & free(r[:, b] + 1, np.minimum(r[:, b] + mid, limit - 1)) & (lo < hi)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok | (lo >= hi), hi, mid - 1)
    r[:, b] += lo


def grow_free_boxes(grid_map: GridMap, seeds: np.ndarray, orders=tuple(GROWTH_ORDERS)) -> np.ndarray:
    """Grow each free seed rectangle into maximal free rectangles.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) map.
    seeds : ndarray, shape (S, 4) int
        Inclusive cell rectangles ``[i0, i1, j0, j1]``; every seed must be free of walls.
    orders : iterable of str
        Keys of :data:`GROWTH_ORDERS`.

    Returns
    -------
    ndarray, shape (S * len(orders), 4) int
        The grown rectangles (not deduplicated), seed-major within each order.
    """
    occ = grid_map.occupied
    nx, ny = occ.shape
    p = _prefix(occ)
    out = []
    for name in orders:
        r = np.array(seeds, dtype=np.int64, copy=True).reshape(-1, 4)
        for phase in GROWTH_ORDERS[name]:
            if sorted(phase) in ([0, 1], [2, 3]):
                _grow_along(p, r, phase[0] // 2, nx, ny)
                continue
            active = np.ones(len(r), dtype=bool)
            while active.any():
                grew = np.zeros(len(r), dtype=bool)
                for d in phase:
                    c = r.copy()
                    if d == 0:
                        ok = c[:, 0] > 0
                        c[:, 0] -= 1
                    elif d == 1:
                        ok = c[:, 1] < nx - 1
                        c[:, 1] += 1
                    elif d == 2:
                        ok = c[:, 2] > 0
                        c[:, 2] -= 1
                    else:
                        ok = c[:, 3] < ny - 1
                        c[:, 3] += 1
                    ok &= active
                    idx = np.flatnonzero(ok)
                    if len(idx) == 0:
                        continue
                    # Only the new strip can contain a wall: test the whole rectangle anyway (cheap).
                    free = _walls_in(p, c[idx, 0], c[idx, 1], c[idx, 2], c[idx, 3]) == 0
                    idx = idx[free]
                    r[idx] = c[idx]
                    grew[idx] = True
                active = grew
        out.append(r)
    return np.concatenate(out, axis=0) if out else np.zeros((0, 4), dtype=np.int64)


def _drop_contained(cells: np.ndarray) -> np.ndarray:
    """Remove rectangles contained in another (after deduplication)."""
    if len(cells) <= 1:
        return cells
    i0, i1, j0, j1 = (cells[:, k] for k in range(4))
    keep = np.ones(len(cells), dtype=bool)
    # Blocks of rows keep the (B x B) comparison memory small for long paths.
    block = 512
    for s in range(0, len(cells), block):
        a = slice(s, s + block)
        inside = (
            (i0[None, :] <= i0[a, None])
            & (i1[None, :] >= i1[a, None])
            & (j0[None, :] <= j0[a, None])
            & (j1[None, :] >= j1[a, None])
        )
        np.fill_diagonal(inside[:, s : s + block], False)
        keep[a] &= ~inside.any(axis=1)
    return cells[keep]


def path_seeds(grid_map: GridMap, reference: np.ndarray) -> np.ndarray:
    """Seed rectangles ``(S, 4)`` for the segments of a reference path.

    The seed of segment ``k`` is the cell rectangle spanned by the cells of ``τ_k`` and
    ``τ_{k+1}`` when it is free; otherwise (a diagonal or long segment clipping a wall corner)
    each endpoint's own cell is used. Waypoints in wall cells give no seed.

    Parameters
    ----------
    grid_map : GridMap
        The raw (non-inflated) occupancy grid.
    reference : ndarray, shape (K, 2)
        Waypoints ``τ_0 .. τ_{K-1}`` in metres (K >= 1); points off the map are clipped to its
        edge cells.

    Returns
    -------
    ndarray of int, shape (S, 4)
        ``[i0, i1, j0, j1]`` inclusive cell ranges, sorted and without duplicates.
    """
    cells = grid_map.cells_of(reference)
    occ = grid_map.occupied
    p = _prefix(occ)
    a, b = cells[:-1], cells[1:]
    if len(cells) == 1:
        a = b = cells
    i0 = np.minimum(a[:, 0], b[:, 0])
    i1 = np.maximum(a[:, 0], b[:, 0])
    j0 = np.minimum(a[:, 1], b[:, 1])
    j1 = np.maximum(a[:, 1], b[:, 1])
    span = np.stack([i0, i1, j0, j1], axis=1)
    free_span = _walls_in(p, i0, i1, j0, j1) == 0
    single = np.stack([cells[:, 0], cells[:, 0], cells[:, 1], cells[:, 1]], axis=1)
    single = single[~occ[cells[:, 0], cells[:, 1]]]
    return np.unique(np.concatenate([span[free_span], single], axis=0), axis=0)


def free_boxes_along(grid_map: GridMap, reference: np.ndarray) -> FreeBoxes:
    """Maximal free boxes covering the reference path (see the module docstring).

    Parameters
    ----------
    grid_map : GridMap
        Raw (non-inflated) map.
    reference : ndarray, shape (N, 2)
        Reference waypoints in metres.

    Returns
    -------
    FreeBoxes
    """
    ref = np.asarray(reference, dtype=float).reshape(-1, 2)
    seeds = path_seeds(grid_map, ref)
    if len(seeds) == 0:
        cells = np.zeros((0, 4), dtype=np.int64)
    else:
        cells = np.unique(grow_free_boxes(grid_map, seeds), axis=0)
        cells = _drop_contained(cells)
    s = grid_map.cell_size
    bounds = np.stack(
        [cells[:, 0] * s, (cells[:, 1] + 1) * s, cells[:, 2] * s, (cells[:, 3] + 1) * s], axis=1
    ).astype(float)
    return FreeBoxes(cells=cells, bounds=bounds, cell_size=s)
