"""The grid transition system of the symbolic planner (the paper's NuSMV ``MODULE grid``).

One state per free cell of the *inflated* map; 4-connected moves (up, down, left, right) as
edges, none into walls or off the map; each state is labelled with the atomic propositions true
there: the regions whose box contains the cell centre. ``obstacle`` (the inflated walls) is a
proposition too, but it is true at no state, since wall cells are not states: "always not
obstacle" holds by construction, as in the authors' model.

Two equivalent representations are kept:

* ``graph``: a networkx ``DiGraph`` (the reference representation; nodes are cells ``(i, j)``
  with attributes ``cell``, ``pos`` (metres) and ``props`` (frozenset of names));
* compiled arrays for fast searches: ``cells`` (n, 2), ``csr`` (scipy CSR adjacency, n x n) and
  ``labels`` (n,) bitmasks over ``propositions``.

The networkx graph is built on first access, so code that only searches pays for the arrays only.

A move between two cells is flown as a (nearly) straight arc between their centres. Where it
crosses the edges of several regions at different points (nested or overlapping regions, a gap
between two regions, a region thinner than a cell), the motion passes labels that neither cell
has: :attr:`TransitionSystem.passing_labels` lists them for every such move, so that the product
(:func:`tlnav_lib.planning.product.plan_reference`) reads them too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ..errors import ScenarioError
from ..world.maps import GridMap
from ..world.scenario import MAX_REGIONS, OBSTACLE, Region, Scenario

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["MOVES", "TransitionSystem", "build_transition_system"]

#: The four moves (di, dj): right, left, up, down.
MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


@dataclass(frozen=True, eq=False)
class TransitionSystem:
    """A labelled 4-connected grid transition system.

    Attributes
    ----------
    grid_map : GridMap
        The (inflated) map whose free cells are the states.
    propositions : tuple of str
        Region names then ``"obstacle"``; bit ``k`` of a label is ``propositions[k]``.
    cells : int ndarray, shape (n, 2)
        Cell ``(i, j)`` of each state, in row-major order from the bottom-left.
    csr : scipy.sparse.csr_array, shape (n, n)
        Adjacency: ``csr[a, b] = 1`` iff a move leads from state a to state b.
    labels : int64 ndarray, shape (n,)
        Bitmask of the propositions true at each state (so at most
        :data:`~tlnav_lib.world.scenario.MAX_REGIONS` regions).
    start_index : int
        State of the start cell.
    build_s : float
        Seconds it took to build the arrays.
    """

    grid_map: GridMap
    propositions: tuple[str, ...]
    regions: tuple[Region, ...]
    cells: np.ndarray
    csr: sp.csr_array
    labels: np.ndarray
    start_index: int
    build_s: float = 0.0
    _index: np.ndarray | None = field(default=None, repr=False)  # (nx, ny) -> state or -1

    @property
    def num_states(self) -> int:
        return len(self.cells)

    @property
    def num_edges(self) -> int:
        return int(self.csr.nnz)

    @property
    def start_cell(self) -> tuple[int, int]:
        i, j = self.cells[self.start_index]
        return int(i), int(j)

    def index(self, cell: tuple[int, int]) -> int:
        """State number of cell ``(i, j)``, or -1 if it is not a state (wall or off the map).

        Parameters
        ----------
        cell : tuple of int
            The cell ``(i, j)``.
        """
        i, j = cell
        if not self.grid_map.in_bounds(i, j):
            return -1
        assert self._index is not None  # set by build_transition_system
        return int(self._index[i, j])

    @cached_property
    def index_of(self) -> dict[tuple[int, int], int]:
        """Dictionary cell -> state number."""
        return {(int(i), int(j)): k for k, (i, j) in enumerate(self.cells)}

    def props_of(self, k: int) -> frozenset[str]:
        """Propositions true at state ``k``.

        Parameters
        ----------
        k : int
            A state number.
        """
        return self.props_of_mask(int(self.labels[k]))

    def props_of_mask(self, mask: int) -> frozenset[str]:
        """Propositions whose bit is set in the label bitmask ``mask``.

        Parameters
        ----------
        mask : int
            A label bitmask (bit ``k`` is ``propositions[k]``).
        """
        return frozenset(p for b, p in enumerate(self.propositions) if mask >> b & 1)

    def states_with(self, prop: str) -> np.ndarray:
        """State numbers where proposition ``prop`` holds.

        Parameters
        ----------
        prop : str
            A proposition name.
        """
        b = self.propositions.index(prop)
        return np.flatnonzero(self.labels >> b & 1)

    @cached_property
    def passing_labels(self) -> dict[tuple[int, int], tuple[int, ...]]:
        """Labels passed *between* the two cells of a move, for the moves that pass any.

        The move from state ``a`` to state ``b`` is read along the straight segment between the
        cell centres, on the closed region boxes: its labels in order, repeats removed, are
        ``labels[a], *passing_labels[a, b], labels[b]``. A point on an edge belongs to the box,
        so two regions sharing the edge a move crosses are both held at that instant. Moves that
        only pass their own two labels (every move that crosses at most one region edge) are
        left out.

        Returns
        -------
        dict
            ``(a, b) -> (mask, ...)``: the intermediate label bitmasks (over
            :attr:`propositions`), in the order the move passes them.
        """
        return _passing_labels(self)

    @cached_property
    def positions(self) -> np.ndarray:
        """Cell centres (n, 2) in metres."""
        return self.grid_map.cell_centers(self.cells)

    @cached_property
    def graph(self) -> nx.DiGraph:
        """The networkx DiGraph (nodes are cells ``(i, j)``; attributes cell, pos, props)."""
        import networkx as nx  # ~0.2 s to import, and planning only needs the CSR arrays
        names = [tuple(c) for c in self.cells.tolist()]
        indptr, ind = self.csr.indptr.tolist(), self.csr.indices.tolist()
        # dict-of-dicts construction is ~2x faster than add_edges_from for grid-sized graphs
        g = nx.DiGraph({names[a]: {names[b]: {} for b in ind[indptr[a]:indptr[a + 1]]}
                        for a in range(len(names))})
        label_sets = {int(m): self.props_of_mask(int(m)) for m in np.unique(self.labels)}
        for n, p, m in zip(names, self.positions.tolist(), self.labels.tolist()):
            g.nodes[n].update(cell=n, pos=(p[0], p[1]), props=label_sets[m])
        g.graph["start"] = self.start_cell
        g.graph["propositions"] = self.propositions
        return g


#: Tolerance (in units of the move's length) that puts a point computed on a region's edge on it.
_EDGE_EPS = 1e-9


def _passing_labels(ts: TransitionSystem) -> dict[tuple[int, int], tuple[int, ...]]:
    """See :attr:`TransitionSystem.passing_labels`."""
    if not ts.regions or ts.num_edges == 0:
        return {}
    coo = ts.csr.tocoo()
    src, dst = np.asarray(coo.row, dtype=np.int64), np.asarray(coo.col, dtype=np.int64)
    # only moves with an end within a cell of some region can cross its edges
    pos = ts.positions
    near = np.zeros(len(pos), dtype=bool)
    h = float(ts.grid_map.cell_size) * (1 + 1e-6)
    for reg in ts.regions:
        b = reg.box
        near |= ((pos[:, 0] >= b.x_min - h) & (pos[:, 0] <= b.x_max + h)
                 & (pos[:, 1] >= b.y_min - h) & (pos[:, 1] <= b.y_max + h))
    cand = near[src] | near[dst]
    src, dst = src[cand], dst[cand]
    p, q = pos[src], pos[dst]
    d = q - p
    lo = np.zeros((len(ts.regions), len(src)))
    hi = np.ones((len(ts.regions), len(src)))
    for r, reg in enumerate(ts.regions):
        b = reg.box
        for axis, (m0, m1) in enumerate(((b.x_min, b.x_max), (b.y_min, b.y_max))):
            da, pa = d[:, axis], p[:, axis]
            moving = da != 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = np.where(moving, (m0 - pa) / np.where(moving, da, 1.0), -np.inf)
                t1 = np.where(moving, (m1 - pa) / np.where(moving, da, 1.0), np.inf)
            still_in = (pa >= m0) & (pa <= m1)
            lo[r] = np.maximum(lo[r], np.where(moving, np.minimum(t0, t1), np.where(still_in, -np.inf, np.inf)))
            hi[r] = np.minimum(hi[r], np.where(moving, np.maximum(t0, t1), np.where(still_in, np.inf, -np.inf)))
    empty = lo > hi + _EDGE_EPS
    inner = lambda t: (t > _EDGE_EPS) & (t < 1 - _EDGE_EPS)  # noqa: E731
    breaks = ~empty & (inner(lo) | inner(hi))
    out: dict[tuple[int, int], tuple[int, ...]] = {}
    # one edge crossed on a move passes no other letter: look at moves with two or more
    crossings = (~empty & inner(lo)).sum(axis=0) + (~empty & inner(hi)).sum(axis=0)
    for e in np.flatnonzero(crossings >= 2):
        ts_ = sorted({0.0, 1.0} | {float(t) for t in np.concatenate([lo[:, e], hi[:, e]])[
            np.concatenate([breaks[:, e], breaks[:, e]])] if _EDGE_EPS < t < 1 - _EDGE_EPS})
        samples = [t for a, b in zip(ts_[:-1], ts_[1:]) for t in (a, 0.5 * (a + b))][1:]
        seq = [int(ts.labels[src[e]])]
        for t in samples:
            inside = ~empty[:, e] & (lo[:, e] <= t + _EDGE_EPS) & (hi[:, e] >= t - _EDGE_EPS)
            mask = int(sum(1 << int(r) for r in np.flatnonzero(inside)))
            if mask != seq[-1]:
                seq.append(mask)
        last = int(ts.labels[dst[e]])
        if seq[-1] == last:
            seq.pop()
        if len(seq) > 1:
            out[int(src[e]), int(dst[e])] = tuple(seq[1:])
    return out


def build_transition_system(scenario: Scenario, grid_map: GridMap | None = None,
                            start: tuple[float, float] | None=None) -> TransitionSystem:
    """Build the transition system of ``scenario`` on its inflated map.

    Parameters
    ----------
    scenario : Scenario
    grid_map : GridMap, optional
        Use this map instead of ``scenario.inflated_map`` (e.g. to re-plan on an edited map).
    start : (x, y), optional
        Start position in metres instead of ``scenario.start``.
    """
    t0 = time.perf_counter()
    gm = grid_map if grid_map is not None else scenario.inflated_map
    start = scenario.start if start is None else start
    regions = tuple(scenario.regions.values())
    if len(regions) > MAX_REGIONS:
        raise ScenarioError(
            f"{len(regions)} regions, but at most {MAX_REGIONS} are supported (each state's "
            "propositions are bits of one 64-bit label); merge regions or split the task"
        )
    propositions = tuple(r.name for r in regions) + (OBSTACLE,)
    free = ~gm.occupied
    nx_, ny_ = gm.shape
    # Row-major from the bottom-left: state order = j * nx + i (the authors' cell numbering).
    jj, ii = np.nonzero(free.T)
    cells = np.stack([ii, jj], axis=1).astype(np.int64)
    n = len(cells)
    index = np.full((nx_, ny_), -1, dtype=np.int64)
    index[ii, jj] = np.arange(n)
    rows, cols = [], []
    for di, dj in MOVES:
        ti, tj = ii + di, jj + dj
        ok = (ti >= 0) & (ti < nx_) & (tj >= 0) & (tj < ny_)
        ok[ok] &= free[ti[ok], tj[ok]]
        rows.append(np.flatnonzero(ok))
        cols.append(index[ti[ok], tj[ok]])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    csr = sp.csr_array((np.ones(len(r), dtype=np.int8), (r, c)), shape=(n, n))
    csr.sort_indices()
    labels = np.zeros(n, dtype=np.int64)
    centers = gm.cell_centers(cells)
    for b, reg in enumerate(regions):
        labels[reg.box.contains(centers)] |= 1 << b
    si, sj = gm.cell_of(*start)
    start_index = int(index[si, sj])
    if start_index < 0:
        near = gm.nearest_free_cell(si, sj)
        raise ScenarioError(
            f"start ({start[0]:g}, {start[1]:g}) m (cell [{si}, {sj}]) is a wall of the planning map"
            + (f"; the nearest free cell is [{near[0]}, {near[1]}]" if near else "")
        )
    index.setflags(write=False)
    cells.setflags(write=False)
    labels.setflags(write=False)
    return TransitionSystem(
        grid_map=gm, propositions=propositions, regions=regions, cells=cells, csr=csr,
        labels=labels, start_index=start_index, build_s=time.perf_counter() - t0, _index=index,
    )
