"""HiGHS solves of cvxpy problem data that another thread can interrupt.

cvxpy's HiGHS interface (``cvxpy.reductions.solvers.conic_solvers.highs_conif.HIGHS``) makes its
``highspy.Highs`` object inside ``solve_via_data`` and keeps it there, so a running solve cannot be
stopped: a superseded plan in the playground had to run to the end before the next one could
start. :func:`solve_via_data` is a drop-in for ``chain.solver.solve_via_data`` at tlnav's solve
call sites (:mod:`tlnav_lib.tracking.milp`, :mod:`tlnav_lib.tracking.stl_milp`):

- outside a :func:`cancel_scope` it calls cvxpy's own ``solve_via_data`` (nothing changes);
- inside one it builds the same HiGHS model from the same data (the lines of cvxpy 1.9's
  ``HIGHS.solve_via_data``), with highspy's user interrupt switched on (``HandleUserInterrupt``:
  the simplex, IPM and MIP interrupt callbacks), and registers the ``Highs`` object with the scope's
  :class:`CancelToken`, whose :meth:`~CancelToken.cancel` (from any thread) calls
  ``Highs.cancelSolve``. It returns the same results dict, for ``Problem.unpack_results``.

A solve whose token was cancelled raises :class:`~tlnav_lib.errors.SolveCancelledError` (before
HiGHS starts, or after it stopped), never a result or a status: an interrupted MILP is neither
optimal nor infeasible.

The token travels in a ``contextvars.ContextVar`` rather than as an argument, so the solve call
sites keep their signatures: a thread that plans inside ``with cancel_scope(token):`` (the
playground's worker) gets cancellable solves, every other thread is unaffected.

Examples
--------
>>> token = CancelToken()
>>> token.cancelled
False
>>> token.cancel()
>>> token.cancelled
True
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import SolveCancelledError

__all__ = ["CancelToken", "cancel_scope", "highs_session", "solve_via_data"]

_TOKEN: contextvars.ContextVar[CancelToken | None] = contextvars.ContextVar("tlnav_highs_cancel", default=None)


class CancelToken:
    """A flag that stops the HiGHS solves run under it (:func:`cancel_scope`), settable from any thread.

    Attributes
    ----------
    cancelled : bool
        True once :meth:`cancel` was called (it stays True).
    started : int
        HiGHS solves begun under this token.
    interrupted : int
        Solves that were running when :meth:`cancel` stopped them.
    on_solve_start : callable or None
        Called as ``on_solve_start(h, n)`` in the solving thread when a solve (a ``highspy.Highs``
        ``h``, the ``n``-th under this token) has been registered and is about to run; None (the
        default) does nothing. For tests: a hook can hold that solve (e.g. subscribe to
        ``h.cbMipInterrupt`` and wait) until another thread has called :meth:`cancel`, so a cancel
        lands inside a running solve whatever the machine's load.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._running: set = set()
        self._cancelled = False
        self.started = 0
        self.interrupted = 0
        self.on_solve_start: Callable[[Any, int], None] | None = None

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    def cancel(self) -> None:
        """Stop the running solve (if any) and make every later solve under this token raise at once."""
        with self._lock:
            self._cancelled = True
            running = list(self._running)
            self.interrupted += len(running)
        for h in running:
            h.cancelSolve()

    def check(self, model_status: str | None = None) -> None:
        """Raise :class:`~tlnav_lib.errors.SolveCancelledError` if cancelled.

        Parameters
        ----------
        model_status : str, optional
            HiGHS's status of the solve that stopped (None: it had not started), for the error.
        """
        if self._cancelled:
            where = "before it started" if model_status is None else f"HiGHS status {model_status}"
            raise SolveCancelledError(f"the HiGHS solve was cancelled ({where})", model_status)

    @contextlib.contextmanager
    def _running_solve(self, h):
        with self._lock:
            self._running.add(h)
            self.started += 1
            n = self.started
            cancelled = self._cancelled
        if cancelled:  # cancel() ran before h was registered: it did not reach h
            h.cancelSolve()
        try:
            if self.on_solve_start is not None:
                self.on_solve_start(h, n)
            yield
        finally:
            with self._lock:
                self._running.discard(h)


@contextlib.contextmanager
def cancel_scope(token: CancelToken):
    """Run the block's HiGHS solves (in this thread or context) under ``token``.

    Parameters
    ----------
    token : CancelToken
        Its :meth:`~CancelToken.cancel`, called from another thread, interrupts them.
    """
    reset = _TOKEN.set(token)
    try:
        yield token
    finally:
        _TOKEN.reset(reset)


@contextlib.contextmanager
def highs_session():
    """Run HiGHS with its native banner silenced and a thread pool sized for this solve.

    HiGHS prints a copyright banner from C++ straight to file descriptor 1 (the library must not
    print), and its global thread pool keeps the ``threads`` value of the process's first solve
    (a later solve asking for another count fails), so the pool is reset first.

    Yields
    ------
    None
        The block runs with file descriptor 1 sent to ``os.devnull`` (restored afterwards); where
        the process has no usable descriptor 1 (embedded interpreters) only the pool is reset.

    Examples
    --------
    >>> with highs_session():
    ...     pass
    """
    import highspy

    highspy.Highs.resetGlobalScheduler(True)
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no usable fd 1 (embedded interpreters)
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def solve_via_data(solver, data: dict, warm_start: bool, verbose: bool, solver_opts: dict, solver_cache=None) -> dict:
    """``solver.solve_via_data(...)`` for cvxpy's HiGHS solver, interruptible inside a :func:`cancel_scope`.

    Parameters
    ----------
    solver : cvxpy HIGHS (conic) solver
        ``chain.solver`` of ``problem.get_problem_data(cp.HIGHS)``.
    data, warm_start, verbose, solver_opts, solver_cache
        As cvxpy's ``HIGHS.solve_via_data``: the problem data, whether to start from
        ``solver_cache[solver.name()]``'s solution, HiGHS's console log, HiGHS options
        (``{name: value}``), the cache.

    Returns
    -------
    dict
        The results dict of cvxpy's ``HIGHS.solve_via_data`` (``solution``, ``basis``, ``info``,
        ``model_status``, ``run_time``, and ``dual_ray`` when infeasible).

    Raises
    ------
    SolveCancelledError
        The scope's token was cancelled before the solve started or while it ran.
    ValueError, SolverError
        As cvxpy's: a HiGHS option was refused; HiGHS failed (cvxpy's own ``SolverError``, which
        the callers turn into :class:`~tlnav_lib.errors.SolverError`).
    """
    token = _TOKEN.get()
    if token is None:
        return solver.solve_via_data(data, warm_start, verbose, solver_opts, solver_cache=solver_cache)
    token.check()
    import highspy as hp
    from cvxpy import settings as s
    from cvxpy.error import SolverError
    from cvxpy.reductions.solvers.conic_solvers.conic_solver import dims_to_solver_dict
    from cvxpy.reductions.solvers.conic_solvers.highs_conif import unpack_highs_options_inplace

    h = hp.Highs()
    inf = h.inf
    # -- the model, as cvxpy 1.9's HIGHS.solve_via_data builds it ---------------------------------
    dims = dims_to_solver_dict(data[s.DIMS])
    c = data[s.C]
    A = data[s.A].tocsc()
    data["Ax"] = A
    leq_start = dims[s.EQ_DIM]
    leq_end = dims[s.EQ_DIM] + dims[s.LEQ_DIM]
    data["u"] = upper = data[s.B]
    data["l"] = lower = np.concatenate([data[s.B][:leq_start], -inf * np.ones(data[s.B][leq_start:leq_end].shape)])
    model = hp.HighsModel()
    lp = model.lp_
    lp.num_col_, lp.num_row_ = A.shape[1], A.shape[0]
    lp.offset_ = 0  # cvxpy adds the offset in invert()
    lp.col_cost_, lp.row_lower_, lp.row_upper_ = c, lower, upper
    lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    lb, ub = data[s.LOWER_BOUNDS], data[s.UPPER_BOUNDS]
    col_lower = np.full(lp.num_col_, -inf, dtype=c.dtype) if lb is None else lb.copy()
    col_upper = np.full(lp.num_col_, inf, dtype=c.dtype) if ub is None else ub.copy()
    if data[s.BOOL_IDX] or data[s.INT_IDX]:
        integrality = [hp.HighsVarType.kContinuous] * lp.num_col_
        if data[s.BOOL_IDX]:
            for ind in data[s.BOOL_IDX]:
                integrality[ind] = hp.HighsVarType.kInteger
            mask = np.array(data[s.BOOL_IDX], dtype=int)
            col_lower[mask] = np.maximum(col_lower[mask], 0)
            col_upper[mask] = np.minimum(col_upper[mask], 1)
        for ind in data[s.INT_IDX]:
            integrality[ind] = hp.HighsVarType.kInteger
        lp.integrality_ = integrality
    lp.col_lower_, lp.col_upper_ = col_lower, col_upper

    opts = dict(solver_opts)
    unpack_highs_options_inplace(opts)
    if opts.pop("write_model_file", None):
        raise ValueError("write_model_file is not supported by tlnav's interruptible HiGHS solve")
    h.setOptionValue("log_to_console", verbose)
    for name, value in opts.items():
        if h.setOptionValue(name, value) == hp.HighsStatus.kError:
            raise ValueError(f"HIGHS returned status kError for option (name, value): ({name}, {value})")
    h.passModel(model)
    name = solver.name()
    if warm_start and solver_cache is not None and name in solver_cache:
        old_result = solver_cache[name][2]
        if solver.STATUS_MAP.get(old_result["model_status"], s.SOLVER_ERROR) in s.SOLUTION_PRESENT:
            h.setSolution(old_result["solution"])

    h.HandleUserInterrupt = True  # highspy: the interrupt callbacks stop the solve after cancelSolve()
    with token._running_solve(h):
        try:
            h.run()
        except ValueError as e:
            raise SolverError(e) from None
        # interrupted (kInterrupt), or cancelled just after it finished: either way no result
        token.check(h.getModelStatus().name)
        results = {
            "solution": h.getSolution(),
            "basis": h.getBasis(),
            "info": h.getInfo(),
            "model_status": h.getModelStatus().name,
            "run_time": h.getRunTime(),
        }
        if results["model_status"] == "kInfeasible":
            results["dual_ray"] = h.getDualRay()  # type: ignore[attr-defined]  # in highspy, not in its stubs
    if solver_cache is not None:
        solver_cache[name] = (h, data, results)
    return results
