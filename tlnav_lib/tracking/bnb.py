"""An LP-based branch and bound for the tracking MILP, on one warm-started HiGHS LP.

The tracking MILP has few binaries (which box a segment is in, where the reference changes box),
and its LP relaxation is weak where the corridor turns (a fractional box choice cuts the corner),
so HiGHS spends most of a solve in its root node's cut loop (0.2-0.5 s on the paper's maps and
the Berlin street map) for a proof that a handful of branchings give. Here the relaxation is one
:class:`highspy.Highs` LP, solved once from scratch; every node changes the binaries' bounds and
re-solves it with the dual simplex from the basis it has (no presolve, so the basis is kept).

Best-first search, branching where the LP solution is farthest from every integral choice of one
group of binaries (:meth:`Search.branch_on`: the segment whose points lie farthest outside the
nearest box offered; the corridor's overlaps, where a fractional choice costs nothing, are left
alone); a child starts from its parent's basis. Rows with one coefficient on a continuous column
are given to HiGHS as column bounds. A node is pruned when its LP bound is
within the relative ``gap`` of the incumbent (HiGHS's ``mip_rel_gap`` rule, on the same objective:
cvxpy's constant offset excluded); the proven bound is the least LP value of the open and
gap-pruned nodes. The search gives up after ``max_nodes`` nodes or at the deadline, or when an LP
ends other than optimal or infeasible; the caller then hands the incumbent to HiGHS's MILP.

Inside :func:`tlnav_lib.tracking.highs.cancel_scope` the search stops when the token is cancelled.
"""

from __future__ import annotations

import contextlib
import heapq
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from . import highs

__all__ = ["INT_TOL", "Outcome", "Search", "within_gap"]

#: Integrality tolerance (HiGHS's ``mip_feasibility_tolerance``).
INT_TOL = 1e-6


def within_gap(value: float, bound: float, gap: float) -> bool:
    """Whether ``value`` is proven within the relative ``gap`` by the lower ``bound`` (HiGHS's
    ``mip_rel_gap`` rule: ``value - bound <= gap * |value|``; False for an infinite ``value``).

    Parameters
    ----------
    value : float
        An incumbent's objective.
    bound : float
        A lower bound on the optimum.
    gap : float
        The relative gap.
    """
    return bool(np.isfinite(value)) and value - bound <= gap * max(abs(value), 1e-9)


@dataclass
class Outcome:
    """What :meth:`Search.run` found.

    ``status``: ``"optimal"`` (the incumbent is proven within the gap), ``"infeasible"`` (no node
    has an integral solution), ``"limit"`` (nodes or time ran out) or ``"failed"`` (an LP ended
    neither optimal nor infeasible). ``x``: every column of the incumbent (binaries exactly 0/1),
    ``value`` its objective, ``bound`` the proven lower bound, ``nodes`` the LPs solved, ``raw``
    the incumbent's LP results in the form of cvxpy's HiGHS interface (for ``unpack_results``).
    """

    status: str
    x: np.ndarray | None
    value: float
    bound: float
    nodes: int
    raw: dict | None


class Search:
    """The LP relaxation of compiled cvxpy HiGHS ``data``, and the branch and bound over it.

    Parameters
    ----------
    data : dict
        ``problem.get_problem_data(cp.HIGHS)[0]`` of a problem whose integer variables are all
        boolean (a general integer raises ValueError).
    time_limit_s : float
        HiGHS's time limit for each LP.
    """

    def __init__(self, data: dict, time_limit_s: float):
        import highspy as hp
        from cvxpy import settings as s
        from cvxpy.reductions.solvers.conic_solvers.conic_solver import dims_to_solver_dict

        self._hp = hp
        h = self.h = hp.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")  # a presolved LP would not keep its basis between nodes
        h.setOptionValue("threads", 1)
        # Dantzig pricing: a node starts from its parent's basis (setBasis), where the dual steepest
        # edge weights would be computed again at every node (measured: 2.5 against 4-6 ms a node)
        h.setOptionValue("simplex_dual_edge_weight_strategy", 0)
        h.setOptionValue("time_limit", float(time_limit_s))
        inf = h.inf
        dims = dims_to_solver_dict(data[s.DIMS])
        eq, leq = dims[s.EQ_DIM], dims[s.LEQ_DIM]
        if len(data[s.INT_IDX]):
            raise ValueError("general integer variables: this search handles binaries only")
        n = data[s.A].shape[1]
        lb, ub = data[s.LOWER_BOUNDS], data[s.UPPER_BOUNDS]
        self.lower = np.full(n, -inf) if lb is None else np.array(lb, float)
        self.upper = np.full(n, inf) if ub is None else np.array(ub, float)
        self.bools = np.asarray(list(data[s.BOOL_IDX]), dtype=np.int32)
        self.lower[self.bools] = np.maximum(self.lower[self.bools], 0.0)
        self.upper[self.bools] = np.minimum(self.upper[self.bools], 1.0)
        A0 = data[s.A].tocsr()
        self._branching_data(A0, np.asarray(data[s.B], float), eq)
        A, row_lo, row_up = self._singletons_to_bounds(A0, np.concatenate([data[s.B][:eq], np.full(leq, -inf)]),
                                                       np.asarray(data[s.B], float))
        model = hp.HighsModel()
        lp = model.lp_
        lp.num_col_, lp.num_row_ = A.shape[1], A.shape[0]
        lp.offset_ = 0
        lp.col_cost_ = data[s.C]
        lp.row_lower_, lp.row_upper_ = row_lo, row_up
        lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
        lp.col_lower_, lp.col_upper_ = self.lower, self.upper
        h.passModel(model)
        self.nodes = 0
        self.best_x: np.ndarray | None = None
        self.best = np.inf
        self._best_raw: dict | None = None
        self.root_value = np.nan

    def _singletons_to_bounds(self, A, row_lo: np.ndarray, row_up: np.ndarray):
        """The rows with one coefficient, on a continuous column, as bounds of that column (exact:
        ``lo <= a x <= up`` is ``lo/a <= x <= up/a`` for a > 0); returns the other rows (CSC) and their
        sides. Cvxpy writes a box constraint on one coordinate as such a row; a bound costs the dual
        simplex nothing, a row is one more basic variable in every iteration (a quarter of the
        tracking MILP's rows). Rows on binaries stay (a node fixes the binaries' bounds)."""
        one = np.flatnonzero(np.diff(A.indptr) == 1)
        col = A.indices[A.indptr[one]]
        move = one[~np.isin(col, self.bools)]
        col, a = A.indices[A.indptr[move]], A.data[A.indptr[move]]
        move, col, a = move[a != 0], col[a != 0], a[a != 0]
        lo = np.where(a > 0, row_lo[move], row_up[move]) / a
        up = np.where(a > 0, row_up[move], row_lo[move]) / a
        lower, upper = self.lower.copy(), self.upper.copy()
        np.maximum.at(lower, col, lo)
        np.minimum.at(upper, col, up)
        if np.any(lower > upper + 1e-9):  # crossing: the rows stay, and HiGHS reports the LP infeasible
            return A.tocsc(), row_lo, row_up
        self.lower, self.upper = np.minimum(lower, upper), upper  # round-off (a fixed column's row)
        keep = np.ones(A.shape[0], bool)
        keep[move] = False
        return A[keep].tocsc(), row_lo[keep], row_up[keep]

    def _branching_data(self, A, b: np.ndarray, eq: int):
        """What :meth:`branch_on` reads: the inequality rows ``A x <= b`` that hold a binary, and the
        binaries' groups (the binaries of one "choose one" row ``z_1 + ... + z_m = 1``, the boxes of
        one segment; a binary in no such row is a group of its own)."""
        nb = len(self.bools)
        B = A[:, self.bools].tocsr()  # the binaries' columns of every row
        nnz_bool = np.diff(B.indptr)
        rows = np.arange(eq, A.shape[0])
        rows = rows[nnz_bool[rows] > 0]
        self._A_rows, self._b_rows = A[rows], b[rows]
        Ab = B[rows].tocsc()
        self._nz_col = np.repeat(np.arange(nb), np.diff(Ab.indptr))
        self._nz_row, self._nz_val = Ab.indices, Ab.data
        E = A[:eq]
        nnz, nnz_bool = np.diff(E.indptr), nnz_bool[:eq]
        first = np.minimum(E.indptr[:-1], max(E.nnz - 1, 0))
        same = np.ones(eq, bool)
        if E.nnz:
            lo, hi = np.minimum.reduceat(E.data, first), np.maximum.reduceat(E.data, first)
            same = (lo == hi) & (b[:eq] == lo)
        choose_one = np.flatnonzero((nnz > 1) & (nnz_bool == nnz) & same)
        group = np.full(A.shape[1], -1)
        Ec = E[choose_one]
        group[Ec.indices] = np.repeat(choose_one, np.diff(Ec.indptr))
        group = group[self.bools]
        alone = group < 0
        group[alone] = A.shape[0] + np.flatnonzero(alone)
        self._group = np.unique(group, return_inverse=True)[1]

    def branch_on(self, x: np.ndarray) -> int:
        """The binary to branch on at a node whose LP solution is ``x`` (one with a fractional binary).

        For each binary, how far its rows are violated if it alone is set to 1 (for a box choice:
        how far the segment's points lie outside that box, in metres); a group's score is the
        least of its binaries' (how far the points are from the nearest box offered). The group
        that scores highest, among those holding a fractional binary, is branched on, at its
        fractional binary of largest value; with every score 0 (the points lie where the choice
        does not matter), the most fractional binary. Measured on the 91 windows of 24 street and
        game map tasks, this needs a quarter of the nodes of most-fractional branching
        (2234 against 8684 to a proof within 1 %): a fractional choice whose points lie in the
        overlap of its boxes costs nothing and its branches do not move the bound.

        Parameters
        ----------
        x : ndarray
            Every column's value.
        """
        zb = x[self.bools]
        frac = np.abs(zb - np.round(zb))
        fractional = frac > INT_TOL
        act = self._A_rows @ x - self._b_rows
        v = np.maximum(act[self._nz_row] + self._nz_val * (1.0 - zb[self._nz_col]), 0.0)
        v1 = np.zeros(len(zb))
        np.maximum.at(v1, self._nz_col, v)
        ng = int(self._group.max(initial=-1)) + 1
        score = np.full(ng, np.inf)
        np.minimum.at(score, self._group, v1)
        open_group = np.zeros(ng, bool)
        open_group[self._group[fractional]] = True
        score = np.where(open_group, score, -1.0)
        g = int(np.argmax(score))
        if score[g] <= INT_TOL:
            return int(np.argmax(frac))
        members = np.flatnonzero((self._group == g) & fractional)
        return int(members[np.argmax(zb[members])])

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        """The block's LPs are one running solve of the :func:`~tlnav_lib.tracking.highs.cancel_scope`'s
        token (if any): a cancel stops the LP that runs, or the next one before it starts."""
        token = highs._TOKEN.get()
        if token is None:
            yield
            return
        self.h.HandleUserInterrupt = True
        with token._running_solve(self.h):
            yield

    # ---- one LP ---------------------------------------------------------------------------
    def _solve(self, lo: np.ndarray, up: np.ndarray, basis=None) -> tuple[str, float, np.ndarray | None]:
        hp, h = self._hp, self.h
        h.changeColsBounds(len(self.bools), self.bools, lo, up)
        if basis is not None:  # the parent's optimal basis: one bound away from the child's optimum
            h.setBasis(basis)
        token = highs._TOKEN.get()
        if token is not None:  # stopped between two LPs, or during this one: the search was interrupted
            token.check("kInterrupt" if self.nodes else None)
        h.run()
        if token is not None:
            token.check(h.getModelStatus().name)
        self.nodes += 1
        st = h.getModelStatus()
        if st == hp.HighsModelStatus.kOptimal:
            return "optimal", float(h.getInfo().objective_function_value), np.asarray(h.getSolution().col_value, float)
        if st == hp.HighsModelStatus.kInfeasible:
            return "infeasible", np.inf, None
        return "failed", np.nan, None

    def _raw(self, t0: float) -> dict:
        h = self.h
        return {"solution": h.getSolution(), "basis": h.getBasis(), "info": h.getInfo(),
                "model_status": h.getModelStatus().name, "run_time": time.perf_counter() - t0}

    def root(self) -> tuple[str, dict | None]:
        """Solve the LP relaxation: (``"optimal"``, ``"infeasible"`` or ``"failed"``, its raw results or None)."""
        t0 = time.perf_counter()
        st, val, x = self._solve(self.lower[self.bools], self.upper[self.bools])
        self.root_value, self._root_x = val, x
        self._root_basis = self.h.getBasis() if st == "optimal" else None
        self._root_raw = self._raw(t0) if st == "optimal" else None
        return st, self._root_raw

    def try_incumbent(self, zb: np.ndarray) -> float:
        """The LP with every binary fixed at ``zb``: kept as the incumbent if it is better.

        Parameters
        ----------
        zb : ndarray
            A value for each binary (in the order of ``bools``, the binaries' columns), rounded to 0/1.

        Returns
        -------
        float
            The LP's optimum (inf: those binaries admit no solution).
        """
        zb = np.round(np.clip(zb, 0.0, 1.0))
        t0 = time.perf_counter()
        st, val, x = self._solve(zb, zb)
        if st == "optimal" and x is not None and val < self.best:
            self._keep(val, x, zb, self._raw(t0))
        return val if st == "optimal" else np.inf

    def _keep(self, val: float, x: np.ndarray, zb: np.ndarray, raw: dict):
        """An LP's solution ``x`` (value ``val``, binaries integral at ``zb``) is the new incumbent:
        kept with that LP's HiGHS results ``raw`` (its binaries made exactly 0/1), so that no LP is
        solved again for them."""
        x = x.copy()
        x[self.bools] = zb
        self.best, self.best_x = val, x
        raw["solution"].col_value = x.tolist()
        self._best_raw = raw

    # ---- the search -----------------------------------------------------------------------
    def run(self, gap: float, deadline: float, max_nodes: int) -> Outcome:
        """Branch and bound from the root (call :meth:`root` first).

        Parameters
        ----------
        gap : float
            Relative gap at which a node is closed (HiGHS's ``mip_rel_gap``).
        deadline : float
            ``time.perf_counter()`` value after which no node is branched on.
        max_nodes : int
            LPs (counting the root and the incumbents tried) after which the search stops.

        Returns
        -------
        Outcome
        """
        lo0, up0 = self.lower[self.bools].copy(), self.upper[self.bools].copy()
        if self._root_x is None:
            return Outcome("failed", None, np.inf, -np.inf, self.nodes, None)

        def closed(v: float) -> bool:  # a node's bound proves the incumbent within the gap
            return within_gap(self.best, v, gap)

        pruned = np.inf  # the least LP value of the nodes pruned by the gap
        heap: list = []
        count = 0

        def push(v, lo, up, x, basis, raw):
            nonlocal count, pruned
            zb = x[self.bools]
            frac = np.abs(zb - np.round(zb))
            if frac.max(initial=0.0) <= INT_TOL:  # integral: a new incumbent (its own optimum)
                if v < self.best:
                    self._keep(v, x, np.round(zb), raw if raw is not None else self._raw(time.perf_counter()))
                return
            if closed(v):
                pruned = min(pruned, v)
                return
            j = self.branch_on(x)
            heapq.heappush(heap, (v, count, lo, up, j, float(np.round(x[self.bools[j]])), basis))
            count += 1

        push(self.root_value, lo0, up0, self._root_x, self._root_basis, self._root_raw)
        status = "optimal"
        while heap:
            v, _, lo, up, j, first, basis = heap[0]
            if closed(v):
                break  # every open node is within the gap: proven
            if self.nodes >= max_nodes or time.perf_counter() > deadline:
                status = "limit"
                break
            heapq.heappop(heap)
            for side in (first, 1.0 - first):
                lo2, up2 = lo.copy(), up.copy()
                lo2[j] = up2[j] = side
                st, v2, x2 = self._solve(lo2, up2, basis)
                if st == "failed":
                    return Outcome("failed", self.best_x, self.best, -np.inf, self.nodes, None)
                if st == "optimal" and x2 is not None:
                    push(v2, lo2, up2, x2, self.h.getBasis(), None)  # None: this LP's results, if kept
        bound = min([n[0] for n in heap] + [pruned, self.best])
        if status == "optimal" and self.best_x is None:
            return Outcome("infeasible", None, np.inf, np.inf, self.nodes, None)
        raw = self._best_raw if status == "optimal" else None
        return Outcome(status, self.best_x, self.best, bound, self.nodes, raw)
