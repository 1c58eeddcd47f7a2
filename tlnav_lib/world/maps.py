"""Occupancy-grid maps: loading, saving, inflation and the exact signed distance to walls.

Coordinate convention (everywhere in tlnav): world coordinates in metres, origin at the map's
lower-left corner, x to the right, y up. Cell ``(i, j)`` is column ``i`` (x) and row ``j`` counted
from the bottom; it covers ``[i*s, (i+1)*s) x [j*s, (j+1)*s)`` for cell size ``s``. Images and
text grids are stored top row first, so their row 0 is the map's top row ``j = ny - 1``.

The occupancy array is indexed ``occupied[i, j]`` (shape ``(nx, ny)``); to draw it with
matplotlib use ``imshow(grid_map.occupied.T, origin="lower", extent=grid_map.extent)``.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..errors import MapError
from .files import MAX_MAP_FILE_BYTES, check_map_file, read_limited_text

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "WALL_CHARS", "FREE_CHARS", "MOVINGAI_FREE", "MOVINGAI_BLOCKED", "MAX_CELLS", "BYTES_PER_CELL",
    "MAX_MAP_FILE_BYTES", "check_map_file", "read_limited_text", "check_map_size", "check_cell_size", "Box", "GridMap", "parse_text_map", "load_text_map",
    "save_text_map", "load_movingai_map", "load_image_map", "distance_field_edt",
    "ImageLattice", "image_lattice", "dark_fraction", "LATTICE_PITCH_RANGE", "LATTICE_MIN_GAIN",
]

#: Characters of the text grid format.
WALL_CHARS = frozenset("#@")
FREE_CHARS = frozenset(".")
#: MovingAI benchmark characters (https://movingai.com/benchmarks/formats.html).
MOVINGAI_FREE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")
#: Most cells (or image pixels) a map may have: 50 million, e.g. 7000 x 7000.
MAX_CELLS = 50_000_000
#: Rough memory, bytes per cell, of planning on a map (occupancy, exact distance field, inflated
#: map, transition system arrays): what the refusal message's estimate is based on.
BYTES_PER_CELL = 120
#: Allowed cell sizes, metres (1 mm to 1 km).
MIN_CELL_SIZE, MAX_CELL_SIZE = 1e-3, 1e3
def check_map_size(columns: int, rows: int, source: str = "map") -> None:
    """Raise MapError when a ``columns x rows`` map exceeds :data:`MAX_CELLS` (with a memory estimate).

    Parameters
    ----------
    columns, rows : int
        Cells along x and along y (or pixels of an image) of the map to be built.
    source : str
        What the map comes from (a file name), prefixed to the error message.
    """
    cells = int(columns) * int(rows)
    if cells > MAX_CELLS:
        raise MapError(
            f"{source}: a {columns} x {rows} map has {cells:,} cells, more than the limit of "
            f"{MAX_CELLS:,}; planning on it would need about {cells * BYTES_PER_CELL / 1e9:,.1f} GB "
            "of memory. Use a coarser grid (larger cell size, smaller shape or upsample)"
        )


def check_cell_size(cell_size: object, source: str = "map") -> float:
    """The cell size as a float, or MapError unless it is a number in [1 mm, 1 km].

    Parameters
    ----------
    cell_size : float
        Side of a cell in metres; a finite real number (not a bool) between ``MIN_CELL_SIZE``
        (1e-3) and ``MAX_CELL_SIZE`` (1e3).
    source : str
        What the cell size comes from (a file name), prefixed to the error message.
    """
    if (isinstance(cell_size, bool) or not isinstance(cell_size, (int, float, np.integer, np.floating))
            or not math.isfinite(cell_size)):
        raise MapError(f"{source}: cell size must be a finite number of metres, got {cell_size!r}")
    if not MIN_CELL_SIZE <= cell_size <= MAX_CELL_SIZE:
        raise MapError(f"{source}: cell size must be between {MIN_CELL_SIZE:g} and {MAX_CELL_SIZE:g} m, "
                       f"got {cell_size:g} m")
    return float(cell_size)


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``[x_min, x_max] x [y_min, y_max]`` in metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.y_min, self.y_max)
        if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in values):
            raise MapError(f"box {list(values)} must have four finite coordinates in metres")
        if not (self.x_min <= self.x_max and self.y_min <= self.y_max):
            raise MapError(
                f"box [{self.x_min}, {self.x_max}] x [{self.y_min}, {self.y_max}] is empty: "
                "need x_min <= x_max and y_min <= y_max"
            )

    @property
    def center(self) -> tuple[float, float]:
        """Centre ``(x, y)`` in metres."""
        return (0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max))

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Boolean mask of the points ``(N, 2)`` (or one point) inside the closed box.

        Parameters
        ----------
        points : array_like, shape (N, 2) or (2,)
            Positions ``(x, y)`` in metres.

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return (
            (p[:, 0] >= self.x_min)
            & (p[:, 0] <= self.x_max)
            & (p[:, 1] >= self.y_min)
            & (p[:, 1] <= self.y_max)
        )

    def shrink(self, margin: float) -> "Box | None":
        """The box shrunk by ``margin`` metres on every side, or None if nothing is left.

        Parameters
        ----------
        margin : float
            Metres taken off each of the four sides; a negative margin grows the box.
        """
        b = (self.x_min + margin, self.x_max - margin, self.y_min + margin, self.y_max - margin)
        if b[0] > b[1] or b[2] > b[3]:
            return None
        return Box(*b)

    def as_list(self) -> list[float]:
        """``[x_min, x_max, y_min, y_max]`` in metres (the scenario file's order)."""
        return [self.x_min, self.x_max, self.y_min, self.y_max]


@dataclass(frozen=True, eq=False)
class GridMap:
    """A boolean occupancy grid with square cells.

    Parameters
    ----------
    occupied : bool ndarray, shape (nx, ny)
        ``occupied[i, j]`` is True when cell ``(i, j)`` is a wall.
    cell_size : float
        Side of a cell in metres (> 0).
    """

    occupied: np.ndarray
    cell_size: float = 1.0
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise MapError(f"an occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
        if not (isinstance(self.cell_size, (int, float)) and math.isfinite(self.cell_size)):
            raise MapError(f"cell size must be a finite number of metres, got {self.cell_size!r}")
        if self.cell_size <= 0:
            raise MapError(f"cell size must be positive, got {self.cell_size} m")
        check_cell_size(self.cell_size, "occupancy grid")
        check_map_size(occ.shape[0], occ.shape[1], "occupancy grid")
        occ = occ.astype(bool, copy=True)
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "cell_size", float(self.cell_size))

    # -- geometry -----------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Number of columns (cells along x)."""
        return self.occupied.shape[0]

    @property
    def ny(self) -> int:
        """Number of rows (cells along y)."""
        return self.occupied.shape[1]

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``: columns, rows."""
        return self.occupied.shape

    @property
    def width(self) -> float:
        """Extent along x in metres."""
        return self.nx * self.cell_size

    @property
    def height(self) -> float:
        """Extent along y in metres."""
        return self.ny * self.cell_size

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(0, width, 0, height)`` for matplotlib's ``imshow(extent=...)``."""
        return (0.0, self.width, 0.0, self.height)

    @property
    def num_free(self) -> int:
        return int((~self.occupied).sum())

    def in_bounds(self, i: int, j: int) -> bool:
        """Whether cell ``(i, j)`` lies on the grid.

        Parameters
        ----------
        i, j : int
            Column (along x) and row (along y, from the bottom) of the cell.
        """
        return 0 <= i < self.nx and 0 <= j < self.ny

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The cell ``(i, j)`` containing the point ``(x, y)`` (metres); raises MapError if outside.

        Parameters
        ----------
        x, y : float
            Position in metres, origin at the map's lower-left corner.
        """
        try:
            fx, fy = float(x), float(y)
        except (TypeError, ValueError, OverflowError):
            raise MapError(f"point ({x!r:.40}, {y!r:.40}) is not a pair of finite numbers (metres)") from None
        if not (math.isfinite(fx) and math.isfinite(fy)):
            raise MapError(f"point ({fx:g}, {fy:g}) m is not finite")
        x, y = fx, fy
        i, j = math.floor(x / self.cell_size), math.floor(y / self.cell_size)
        if not self.in_bounds(i, j):
            raise MapError(
                f"point ({x:g}, {y:g}) m is outside the map [0, {self.width:g}] x [0, {self.height:g}] m"
            )
        return (i, j)

    def cells_of(self, points: ArrayLike) -> np.ndarray:
        """Cells ``(N, 2)`` int of the points ``(N, 2)`` metres (clipped to the map).

        Parameters
        ----------
        points : array_like, shape (N, 2) or (2,)
            Positions ``(x, y)`` in metres; points outside the map get the nearest edge cell.
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        c = np.floor(p / self.cell_size).astype(int)
        c[:, 0] = np.clip(c[:, 0], 0, self.nx - 1)
        c[:, 1] = np.clip(c[:, 1], 0, self.ny - 1)
        return c

    def cell_center(self, i: int, j: int) -> tuple[float, float]:
        """Centre ``(x, y)`` in metres of cell ``(i, j)``.

        Parameters
        ----------
        i, j : int
            Column and row of the cell (not checked against the grid).
        """
        return ((i + 0.5) * self.cell_size, (j + 0.5) * self.cell_size)

    def cell_centers(self, cells: ArrayLike) -> np.ndarray:
        """Centres ``(N, 2)`` metres of the cells ``(N, 2)``.

        Parameters
        ----------
        cells : array_like of int, shape (N, 2) or (2,)
            Cells ``(i, j)``, one per row (not checked against the grid).
        """
        return (np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5) * self.cell_size

    def is_free(self, i: int, j: int) -> bool:
        """Whether cell ``(i, j)`` lies on the grid and is not a wall.

        Parameters
        ----------
        i, j : int
            Column and row of the cell; a cell off the grid is not free.
        """
        return self.in_bounds(i, j) and not self.occupied[i, j]

    def cells_in_box(self, box: Box) -> np.ndarray:
        """Cells ``(N, 2)`` whose centre lies in the closed ``box``.

        Parameters
        ----------
        box : Box
            Region in metres; the part outside the map contributes no cells.

        Returns
        -------
        ndarray of int, shape (N, 2)
            Empty ``(0, 2)`` when no cell centre lies in the box.
        """
        s = self.cell_size
        i0 = max(0, math.ceil(box.x_min / s - 0.5))
        i1 = min(self.nx - 1, math.floor(box.x_max / s - 0.5))
        j0 = max(0, math.ceil(box.y_min / s - 0.5))
        j1 = min(self.ny - 1, math.floor(box.y_max / s - 0.5))
        if i0 > i1 or j0 > j1:
            return np.zeros((0, 2), dtype=int)
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        return np.stack([ii.ravel(), jj.ravel()], axis=1)

    def nearest_free_cell(self, i: int, j: int) -> tuple[int, int] | None:
        """The free cell closest (Euclidean, between centres) to cell ``(i, j)``, or None.

        Parameters
        ----------
        i, j : int
            Column and row of the cell (it may be a wall, or off the grid). None is returned only
            when the map has no free cell.
        """
        free = np.argwhere(~self.occupied)
        if len(free) == 0:
            return None
        k = int(np.argmin(((free - np.array([i, j])) ** 2).sum(axis=1)))
        return (int(free[k, 0]), int(free[k, 1]))

    # -- editing ------------------------------------------------------------------------------
    def with_cells(self, cells: Iterable[Sequence[int]], occupied: bool = True) -> "GridMap":
        """A copy with the given cells ``[(i, j), ...]`` set to wall (or free).

        Parameters
        ----------
        cells : iterable of (int, int)
            Cells ``(i, j)`` to change; a cell off the grid raises MapError.
        occupied : bool
            True to make them walls, False to make them free.
        """
        occ = self.occupied.copy()
        for i, j in cells:
            if not self.in_bounds(i, j):
                raise MapError(f"cell ({i}, {j}) is outside the {self.nx} x {self.ny} grid")
            occ[i, j] = occupied
        return GridMap(occ, self.cell_size)

    # -- distances ----------------------------------------------------------------------------
    def inflate(self, radius: float) -> "GridMap":
        """Walls grown by a Euclidean disc of ``radius`` metres.

        A cell becomes a wall when its centre is closer than ``radius`` to a wall of this map or
        to the map's edge, which counts as a wall (``signed_distance(centre) < radius``). So every free cell of the result has its centre at
        least ``radius`` metres from every wall: that is what the symbolic planner relies on.
        ``radius = 0`` returns an equal copy.

        Parameters
        ----------
        radius : float
            Inflation radius in metres (>= 0), e.g. the vehicle's radius plus a safety margin.
        """
        if not (isinstance(radius, (int, float)) and math.isfinite(radius)) or radius < 0:
            raise MapError(f"inflation radius must be a non-negative number of metres, got {radius!r}")
        if radius == 0:
            return GridMap(self.occupied, self.cell_size)
        return GridMap(self._inflated_occupancy(float(radius)), self.cell_size)

    def _inflated_occupancy(self, r: float) -> np.ndarray:
        """``occupied | (distance_field() < r)``, without computing the distance field.

        The distance from the centre of cell ``(i, j)`` to the wall square ``(i + di, j + dj)``
        depends only on the offset: ``s * hypot(max(|di| - 1/2, 0), max(|dj| - 1/2, 0))``. The
        offsets closer than ``r`` form a disc-like stencil, one run ``[-w, w]`` per row offset,
        so the inflated walls are a union of shifted 1-D dilations: boolean ORs of array slices.
        Offsets whose distance ties with ``r`` up to rounding decide only their own cells; those
        few cells are decided by the very floating-point expression of :meth:`_distance_to`, so
        the result is bit-for-bit that of the distance-field definition. The map's edge, a wall
        too, blocks the cells whose centre is closer than ``r`` to it.
        """
        occ, s = self.occupied, self.cell_size
        nx, ny = occ.shape
        x = (np.arange(nx, dtype=float) + 0.5) * s  # cell centres, as cell_centers computes them
        y = (np.arange(ny, dtype=float) + 0.5) * s
        near_edge_x = np.minimum(x, self.width - x) < r
        near_edge_y = np.minimum(y, self.height - y) < r
        out = occ | near_edge_x[:, None] | near_edge_y[None, :]
        if not occ.any():
            return out
        if r > math.hypot(self.width, self.height) + s:
            return np.ones_like(occ)  # every centre is closer than r to any wall
        # Rounding of the reference expression is far below this (coordinates up to (nx + ny) s).
        tol = 1e-9 * (r + s * (nx + ny + 1))
        m = int(math.ceil(r / s)) + 1  # offsets beyond m cells are farther than r
        mi, mj = min(m, nx), min(m, ny)  # and offsets beyond the map change nothing

        def gaps(n):  # per-axis gap, metres, to a square k = 0..n cells away
            return np.maximum(np.arange(n + 1) - 0.5, 0.0) * s

        dist = np.hypot(gaps(mi)[:, None], gaps(mj)[None, :])  # (|di|, |dj|) -> distance
        inside = dist < r - tol
        ties = np.argwhere(np.abs(dist - r) <= tol)
        # For each |dj| the widest |di| inside: row dj of the stencil is [-w, w]. The walls
        # grown along x by w, shifted by dj along y, are the cells that row blocks.
        widths = np.where(inside.any(axis=0), mi - np.argmax(inside[::-1, :], axis=0), -1)
        grown, grown_by = occ.copy(), 0
        for kj in range(mj, -1, -1):  # widths grow as |dj| shrinks: grow incrementally
            w = int(widths[kj])
            if w < 0:
                continue
            while grown_by < w:  # [-c, c] -> [-(c + t), c + t] with two shifted ORs
                t = min(2 * grown_by + 1, w - grown_by)
                grown[t:, :] |= grown[:-t, :]
                grown[:-t, :] |= grown[t:, :]
                grown_by += t
            if kj == 0:
                out |= grown
            else:
                out[:, kj:] |= grown[:, :-kj]
                out[:, :-kj] |= grown[:, kj:]
        if len(ties):
            out |= self._tied_cells(out, r, ties)
        return out

    def _tied_cells(self, blocked: np.ndarray, r: float, ties: np.ndarray) -> np.ndarray:
        """Cells not yet ``blocked`` that a wall at a tied offset puts closer than ``r``, rounded
        exactly as :meth:`_distance_to` does (over the walls it searches: those touching free
        space or the map's edge)."""
        occ, s = self.occupied, self.cell_size
        nx, ny = occ.shape
        half = 0.5 * s
        pad = np.pad(~occ, 1, constant_values=False)
        touches = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
        edge = np.zeros_like(occ)
        edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
        border_wall = occ & (touches | edge)
        extra = np.zeros_like(occ)
        offsets = {(si * a, sj * b) for a, b in ties.tolist() for si in (1, -1) for sj in (1, -1)}
        for di, dj in sorted(offsets):
            # cells (i, j) whose square (i + di, j + dj) is such a wall
            i0, i1 = max(0, -di), min(nx, nx - di)
            j0, j1 = max(0, -dj), min(ny, ny - dj)
            if i0 >= i1 or j0 >= j1:
                continue
            cand = np.zeros_like(occ)
            cand[i0:i1, j0:j1] = border_wall[i0 + di:i1 + di, j0 + dj:j1 + dj]
            cand &= ~blocked & ~extra
            cells = np.argwhere(cand)
            if not len(cells):
                continue
            p = self.cell_centers(cells)
            q = np.abs(self.cell_centers(cells + np.array([di, dj])) - p) - half
            np.maximum(q, 0.0, out=q)
            d = np.sqrt((q * q).sum(axis=1))
            hit = cells[d < r]
            extra[hit[:, 0], hit[:, 1]] = True
        return extra

    def distance_field(self) -> np.ndarray:
        """Signed distance (metres) at every cell centre, shape ``(nx, ny)``; see :meth:`signed_distance`."""
        if "field" not in self._cache:
            ii, jj = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
            pts = self.cell_centers(np.stack([ii.ravel(), jj.ravel()], axis=1))
            f = self.signed_distance(pts).reshape(self.nx, self.ny)
            f.setflags(write=False)
            self._cache["field"] = f
        return self._cache["field"]

    def centre_distance(self, cells: np.ndarray) -> np.ndarray:
        """:meth:`distance_field` at ``cells`` ``(K, 2)`` (valid ``(i, j)``), computed only for the cells
        asked for and kept for the next call: the spec check of a trajectory needs a few thousand
        of a street map's 65,536 cells, whose whole field takes 1.9 s.

        Parameters
        ----------
        cells : ndarray of int, shape (K, 2)
            Cell indices ``(i, j)`` on the map.

        Returns
        -------
        ndarray, shape (K,)
            Metres, as :meth:`signed_distance` at the cells' centres.
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if "field" in self._cache:
            return self._cache["field"][cells[:, 0], cells[:, 1]]
        part = self._cache.get("field_part")
        if part is None:
            part = self._cache["field_part"] = np.full((self.nx, self.ny), np.nan)
        out = part[cells[:, 0], cells[:, 1]]
        miss = np.isnan(out)
        if miss.any():
            new = np.unique(cells[miss], axis=0)
            part[new[:, 0], new[:, 1]] = self.signed_distance(self.cell_centers(new))
            out = part[cells[:, 0], cells[:, 1]]
        return out

    def signed_distance(self, points: ArrayLike) -> np.ndarray:
        """Exact Euclidean signed distance from points to the walls, in metres.

        Walls are the union ``W`` of the occupied cell squares. For a point ``p`` outside ``W`` the
        value is ``dist(p, W) >= 0``; inside ``W`` it is ``-dist(p, free space)``. Points on a wall
        edge give 0. The map's edge is a wall too (the tracking MILP's safe boxes never leave the
        map, and the vehicle must not either): the value is at most the distance to the edge, and
        negative outside the map.

        Parameters
        ----------
        points : array_like, shape (N, 2) or (2,)
            Positions ``(x, y)`` in metres.

        Returns
        -------
        ndarray, shape (N,)
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        if p.shape[1] != 2:
            raise MapError(f"points must have shape (N, 2), got {np.shape(points)}")
        out = np.empty(len(p))
        if len(p) == 0:
            return out
        cells = self.cells_of(p)
        inside = self.occupied[cells[:, 0], cells[:, 1]]
        # Points outside the map grid are never "inside" a wall.
        outside_map = (p[:, 0] < 0) | (p[:, 1] < 0) | (p[:, 0] >= self.width) | (p[:, 1] >= self.height)
        inside &= ~outside_map
        out[~inside] = self._distance_to(p[~inside], wall=True)
        out[inside] = -self._distance_to(p[inside], wall=False)
        edge = np.minimum(np.minimum(p[:, 0], self.width - p[:, 0]), np.minimum(p[:, 1], self.height - p[:, 1]))
        return np.minimum(out, edge)

    def _boundary_tree(self, wall: bool):
        """KD-tree over centres of the wall (or free) cells that touch the other kind.

        The nearest point of a union of cells, seen from outside it, lies on a face or corner of a
        cell with a 4-neighbour of the other kind (or on the map's edge), so these cells suffice
        for exact distances.
        """
        key = ("tree", wall)
        if key not in self._cache:
            occ = self.occupied if wall else ~self.occupied
            other = ~occ
            pad = np.pad(other, 1, constant_values=False)
            touches = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
            # cells on the map's edge also touch the free space beyond it
            edge = np.zeros_like(occ)
            edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
            cells = np.argwhere(occ & (touches | edge))
            centers = self.cell_centers(cells) if len(cells) else np.zeros((0, 2))
            self._cache[key] = (cKDTree(centers) if len(centers) else None, centers)
        return self._cache[key]

    def _distance_to(self, p: np.ndarray, wall: bool) -> np.ndarray:
        """Exact distance from ``p`` (M, 2) to the union of wall (or free) squares."""
        out = np.full(len(p), np.inf)
        if len(p) == 0:
            return out
        tree, centers = self._boundary_tree(wall)
        if tree is not None:
            half = 0.5 * self.cell_size
            d0, _ = tree.query(p)
            # The nearest square has centre distance <= d0 + half*sqrt(2): search that ball exactly.
            radii = d0 + half * math.sqrt(2.0) + 1e-9
            for k, idx in enumerate(tree.query_ball_point(p, radii)):
                q = np.abs(centers[idx] - p[k]) - half
                np.maximum(q, 0.0, out=q)
                out[k] = math.sqrt(float((q * q).sum(axis=1).min()))
        if not wall:
            # Beyond the map edge everything is free: distance to leave the map through the border.
            to_edge = np.minimum.reduce([p[:, 0], p[:, 1], self.width - p[:, 0], self.height - p[:, 1]])
            out = np.minimum(out, np.maximum(to_edge, 0.0))
        return out

    # -- text ---------------------------------------------------------------------------------
    def to_text(self) -> str:
        """The map in the text grid format: ``#`` wall, ``.`` free, first line = top row."""
        rows = []
        for j in range(self.ny - 1, -1, -1):
            rows.append("".join("#" if self.occupied[i, j] else "." for i in range(self.nx)))
        return "\n".join(rows) + "\n"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        return self.cell_size == other.cell_size and np.array_equal(self.occupied, other.occupied)

    def __hash__(self) -> int:
        return hash((self.cell_size, self.occupied.shape, self.occupied.tobytes()))


# ---- loaders ------------------------------------------------------------------------------------
def _read_text(path: str | Path) -> str:
    return read_limited_text(path)


def _from_rows(rows: list[list[bool]], cell_size: float) -> GridMap:
    """Rows top first -> GridMap indexed [i, j] with j from the bottom."""
    arr = np.array(rows, dtype=bool)  # (ny, nx), top row first
    return GridMap(arr[::-1, :].T, cell_size)


def _parse_rows(lines, first_line, source, wall_chars, free_chars, width_msg, width, char_msg):
    """Rows of booleans (True = wall) from character lines, errors naming the file line/column."""
    rows = []
    for n, line in enumerate(lines, start=first_line):
        if len(line) != width:
            raise MapError(f"{source}: {width_msg(n, len(line))}")
        row = []
        for c, ch in enumerate(line, start=1):
            if ch in wall_chars:
                row.append(True)
            elif ch in free_chars:
                row.append(False)
            else:
                raise MapError(f"{source}: line {n}, column {c}: " + char_msg.format(ch=ch))
        rows.append(row)
    return rows


def parse_text_map(text: str, cell_size: float = 1.0, source: str = "<text>") -> GridMap:
    """Parse the text grid format (``#``/``@`` wall, ``.`` free, first line = top row).

    Parameters
    ----------
    text : str
        The grid, one line per row, all lines of the same length; trailing blank lines are ignored.
    cell_size : float
        Side of a cell in metres.
    source : str
        What the text comes from (a file name), named in error messages with line and column.
    """
    if not isinstance(text, str):
        raise MapError(f"{source}: a text grid must be a string, got {type(text).__name__}")
    lines = [ln.rstrip("\r") for ln in text.splitlines()]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError(f"{source}: the text grid is empty")
    width = len(lines[0])
    check_map_size(width, len(lines), source)
    rows = _parse_rows(lines, 1, source, WALL_CHARS, FREE_CHARS,
                       lambda n, k: f"line {n} has {k} characters but line 1 has {width}: "
                       "all lines of a text grid must have the same length",
                       width, "unknown character {ch!r} (use '#' or '@' for walls, '.' for free cells)")
    return _from_rows(rows, cell_size)


def load_text_map(path: str | Path, cell_size: float = 1.0) -> GridMap:
    """Load a text grid file (see :func:`parse_text_map`).

    Parameters
    ----------
    path : path-like
        The UTF-8 text file.
    cell_size : float
        Side of a cell in metres.
    """
    return parse_text_map(_read_text(path), cell_size, source=str(path))


def save_text_map(grid_map: GridMap, path: str | Path) -> None:
    """Write ``grid_map`` in the text grid format.

    Parameters
    ----------
    grid_map : GridMap
        The map to write (``#`` for walls, ``.`` for free cells, top row first).
    path : path-like
        The file to create or overwrite (UTF-8).
    """
    Path(path).write_text(grid_map.to_text(), encoding="utf-8")


def load_movingai_map(path: str | Path, cell_size: float = 1.0) -> GridMap:
    """Load a MovingAI benchmark ``.map`` file.

    Format: ``type octile`` / ``height H`` / ``width W`` / ``map`` then H lines of W characters;
    ``.``, ``G``, ``S`` are free, ``@``, ``O``, ``T``, ``W`` are blocked.

    Parameters
    ----------
    path : path-like
        The ``.map`` file.
    cell_size : float
        Side of a cell in metres (the format itself has no unit).
    """
    text = _read_text(path)
    lines = text.splitlines()
    header: dict[str, tuple[str, int]] = {}  # key -> (value, line number)
    k = 0
    while k < len(lines) and lines[k].strip().lower() != "map":
        parts = lines[k].split()
        if parts:
            if len(parts) != 2 or parts[0].lower() not in ("type", "height", "width"):
                raise MapError(
                    f"{path}: line {k + 1}: expected a header line 'type|height|width VALUE' or 'map', "
                    f"got {lines[k]!r}"
                )
            key = parts[0].lower()
            if key in header:
                raise MapError(f"{path}: line {k + 1}: a second '{key}' line (the first is line "
                               f"{header[key][1]}); the header must give each of type, height, width once")
            header[key] = (parts[1], k + 1)
        k += 1
    if k == len(lines):
        raise MapError(f"{path}: no 'map' line: not a MovingAI .map file")
    for key in ("height", "width"):
        if key not in header:
            raise MapError(f"{path}: header has no '{key}' line")
        value, line = header[key]
        # ASCII digits only: str.isdigit() also accepts '２５６' and '²'.
        if not re.fullmatch(r"[0-9]+", value) or int(value) == 0:
            raise MapError(f"{path}: line {line}: header '{key} {value}' is not a positive integer "
                           "(ASCII digits 0-9)")
    h, w = int(header["height"][0]), int(header["width"][0])
    check_map_size(w, h, str(path))
    body = lines[k + 1 :]
    while body and not body[-1].strip():
        body.pop()
    if len(body) != h:
        raise MapError(f"{path}: header says height {h} but the map has {len(body)} lines")
    rows = _parse_rows([ln.rstrip("\r") for ln in body], k + 2, str(path), MOVINGAI_BLOCKED, MOVINGAI_FREE,
                       lambda n, m: f"line {n} has {m} characters, header says width {w}",
                       w, "unknown MovingAI character {ch!r} (free: . G S; blocked: @ O T W)")
    return _from_rows(rows, cell_size)


def load_image_map(
    path: str | Path,
    shape: tuple[int, int] | None = None,
    cell_size: float = 1.0,
    threshold: float = 0.5,
    upsample: int = 1,
) -> GridMap:
    """Load an image as a map: dark pixels are walls.

    Every pixel whose grey level (in [0, 1]) is below ``threshold`` is dark. The picture is then
    resampled to ``shape = (columns, rows)`` cells: a cell is a wall when more than half of its
    area is dark, the area measured exactly (pixels cut by a cell edge count by the part inside).
    ``upsample`` then splits every cell into ``upsample x upsample`` cells (the authors enlarge
    MATLAB's 41 x 52 ``complexMap`` 2x).

    A picture of a grid map need not span the grid exactly: the authors' Simple map is cropped
    through its outer walls, so its cells are 10.28 px, not 544 / 54 = 10.07 px, and stretching it
    onto the grid puts wall edges in the middle of cells, where noise decides (see
    :func:`image_lattice`). The cells are therefore laid on the lattice of the picture's own wall
    edges when that lattice fits them clearly better than the stretch.

    Parameters
    ----------
    path : path-like
        The image file (any format Pillow reads; colour is converted to grey levels).
    shape : (int, int), optional
        Columns and rows before upsampling; default: one cell per pixel.
    cell_size : float
        Metres per (final) cell.
    threshold : float
        Grey level (0 black, 1 white) below which a pixel is dark.
    upsample : int
        Cells per resampled cell along each axis.
    """
    from PIL import Image, UnidentifiedImageError

    path = check_map_file(path, what="map image")
    if shape is not None:
        cols, rows = shape
        if not (isinstance(cols, int) and isinstance(rows, int) and cols > 0 and rows > 0):
            raise MapError(f"{path}: shape must be two positive integers [columns, rows], got {shape!r}")
    if isinstance(upsample, bool) or not isinstance(upsample, int) or upsample < 1:
        raise MapError(f"{path}: upsample must be a positive integer, got {upsample!r}")
    check_cell_size(cell_size, str(path))
    def too_big(size_text: str, pixels: int):
        return MapError(
            f"{path}: the image has {size_text} pixels, more than the limit of {MAX_CELLS:,} "
            f"(decoding it needs about {pixels * 4 / 1e9:,.1f} GB); scale it down first"
        )

    try:
        with warnings.catch_warnings():
            # PIL warns past 89 M pixels and raises past 179 M: both are over our limit anyway.
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            im = Image.open(path)  # reads the header only
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        m = re.search(r"\((\d+) pixels\)", str(exc))
        pixels = int(m.group(1)) if m else 2 * MAX_CELLS
        raise too_big(f"{pixels:,}", pixels) from None
    except (UnidentifiedImageError, OSError) as exc:
        raise MapError(f"{path}: cannot read the image ({exc})") from None
    try:
        with im:
            width_px, height_px = im.size
            if width_px * height_px > MAX_CELLS:  # refused before decoding
                raise too_big(f"{width_px} x {height_px} = {width_px * height_px:,}", width_px * height_px)
            cols, rows = shape if shape is not None else (width_px, height_px)
            check_map_size(cols * upsample, rows * upsample, f"{path} (shape [{cols}, {rows}], upsample {upsample})")
            grey = np.asarray(im.convert("L"), dtype=float) / 255.0  # (rows, cols), top row first
    except (UnidentifiedImageError, OSError) as exc:
        raise MapError(f"{path}: cannot read the image ({exc})") from None
    dark = grey < threshold
    if shape is None:
        wall = dark
    else:
        wall = dark_fraction(dark, image_lattice(dark, (cols, rows))) > 0.5
    if upsample > 1:
        wall = np.kron(wall, np.ones((upsample, upsample), dtype=bool)).astype(bool)
    return GridMap(wall[::-1, :].T, cell_size)


@dataclass(frozen=True)
class ImageLattice:
    """Where the cells of a resampled picture lie, in pixels (x right, y down from the top-left).

    Column ``i`` covers pixels ``[x0 + i*px, x0 + (i+1)*px)``, row ``r`` (0 at the top) covers
    ``[y0 + r*py, y0 + (r+1)*py)``; ``x0, y0 <= 0`` when the picture crops the first cells.
    """

    x0: float
    px: float
    y0: float
    py: float
    columns: int
    rows: int


#: How far (relative) the fitted cell pitch may differ from the stretch (picture size / cells).
LATTICE_PITCH_RANGE = 0.06
#: The fitted lattice replaces the stretch when its wall edges lie at least this much closer
#: (mean distance, in cells) to cell edges.
LATTICE_MIN_GAIN = 0.1


def _edge_histogram(dark: np.ndarray, axis: int) -> np.ndarray:
    """Count, per pixel boundary ``k`` (between pixels k-1 and k) along ``axis``, dark/light changes."""
    change = np.diff(dark.astype(np.int8), axis=axis) != 0
    counts = change.sum(axis=1 - axis)
    return np.concatenate([[0], counts, [0]])


def _fit_axis(counts: np.ndarray, n: int) -> tuple[float, float]:
    """Origin and pitch (pixels) of ``n`` cells over ``len(counts) - 1`` pixels that put the edges on cell edges."""
    length = len(counts) - 1
    stretch = length / n
    edges = np.nonzero(counts)[0].astype(float)
    if len(edges) == 0:
        return 0.0, stretch
    w = counts[counts > 0].astype(float)

    def misfit(x0, p):  # mean distance, in cells, of the edges to the nearest cell edge
        u = (edges[None, :] - x0[:, None]) / p[:, None]
        return (np.abs(u - np.round(u)) * w).sum(axis=1) / w.sum()

    pitches = stretch * np.linspace(1 - LATTICE_PITCH_RANGE, 1 + LATTICE_PITCH_RANGE, 481)
    best = (misfit(np.array([0.0]), np.array([stretch]))[0], 0.0, stretch)
    for p in pitches:
        # the cells cover the whole picture (x0 <= 0, x0 + n p >= length), each cell a part of it
        lo, hi = max(-p, length - n * p), min(0.0, length - (n - 1) * p)
        if lo >= hi:
            continue
        x0 = np.linspace(lo, hi, max(2, int((hi - lo) / 0.05) + 1))
        m = misfit(x0, np.full_like(x0, p))
        k = int(np.argmin(m))
        if m[k] < best[0] - 1e-12 and m[k] <= misfit(np.array([0.0]), np.array([stretch]))[0] - LATTICE_MIN_GAIN:
            best = (m[k], float(x0[k]), float(p))
    return best[1], best[2]


def image_lattice(dark: np.ndarray, shape: tuple[int, int]) -> ImageLattice:
    """The cells of ``shape = (columns, rows)`` laid on a picture whose dark pixels are ``dark``.

    By default the picture is stretched onto the cells (pitch = picture size / cells, origin at
    its corner). A picture drawn from a grid has its wall edges on a lattice of its own; when a
    lattice with a pitch within :data:`LATTICE_PITCH_RANGE` of the stretch and cells covering the
    whole picture puts the edges (per axis, weighted by how many pixel rows change there) closer to
    cell edges by :data:`LATTICE_MIN_GAIN` cells on average, it is used instead. On the authors'
    Simple map the stretch leaves the edges 0.3 cells from cell edges on average (163 cells are
    40-60 % dark); the fitted lattice (pitch 10.28 px, the first 5.6 px cropped) puts them 0.02
    cells away on average and every cell below 7 % or above 94 % dark.

    Parameters
    ----------
    dark : ndarray of bool, shape (rows, columns) of pixels
        The picture's dark pixels, top row first.
    shape : (int, int)
        Columns and rows of cells.

    Returns
    -------
    ImageLattice
    """
    cols, rows = shape
    x0, px = _fit_axis(_edge_histogram(dark, 1), cols)
    y0, py = _fit_axis(_edge_histogram(dark, 0), rows)
    return ImageLattice(x0, px, y0, py, cols, rows)


def _overlaps(n_pixels: int, origin: float, pitch: float, n: int) -> np.ndarray:
    """``(n, n_pixels)``: length of pixel ``k`` inside cell ``c`` along one axis, in pixels."""
    edges = origin + pitch * np.arange(n + 1)
    k = np.arange(n_pixels)
    return np.clip(np.minimum(edges[1:, None], k[None, :] + 1) - np.maximum(edges[:-1, None], k[None, :]), 0.0, None)


def dark_fraction(dark: np.ndarray, lattice: ImageLattice) -> np.ndarray:
    """Fraction of each cell's area (inside the picture) that is dark; ``(rows, columns)``, top row first.

    Pixels cut by a cell edge count by the part of them inside the cell.

    Parameters
    ----------
    dark : ndarray of bool, shape (h, w)
        The thresholded picture, pixel row 0 at the top: True where a pixel is dark (wall).
    lattice : ImageLattice
        Where the cells lie on the picture (:func:`image_lattice`): origin and cell size in pixels.
    """
    h, w = dark.shape
    ry = _overlaps(h, lattice.y0, lattice.py, lattice.rows)
    cx = _overlaps(w, lattice.x0, lattice.px, lattice.columns)
    area = ry.sum(axis=1)[:, None] * cx.sum(axis=1)[None, :]
    return (ry @ dark.astype(float) @ cx.T) / np.maximum(area, 1e-12)


def distance_field_edt(grid_map: GridMap) -> np.ndarray:
    """Distance from each free cell centre to the nearest wall cell *centre* (scipy EDT), metres.

    A cheaper approximation (centre-to-centre) kept for comparison; :meth:`GridMap.signed_distance`
    is the exact point-to-square distance that ρ is measured on.

    Parameters
    ----------
    grid_map : GridMap
        The map.

    Returns
    -------
    ndarray of float, shape (nx, ny)
        Metres; 0 on wall cells.
    """
    from scipy import ndimage

    return ndimage.distance_transform_edt(~grid_map.occupied) * grid_map.cell_size
