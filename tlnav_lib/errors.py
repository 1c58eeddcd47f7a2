"""The library's own exceptions.

Every error a user can cause (a bad file, a bad spec, an impossible plan) is raised as a
subclass of :class:`TlnavError` with a message that names the cause and where it is, so the
command line can print it as one readable line and notebooks can show it as is. A broken
internal invariant (a bug in tlnav, not the user's mistake) is a ``RuntimeError`` or an
``AssertionError`` instead, so it is never reported as bad input.

The hierarchy (as networkx and python-control do it)::

    TlnavError
    ├── ConfigError (also a ValueError)      a bad argument or setting
    ├── MapError, ScenarioError, NuSMVError  a bad or unusable file or tool
    ├── SpecError                            a bad temporal-logic spec
    │   ├── SpecSyntaxError
    │   └── UnknownPropositionError
    ├── NoSolutionError                      a well-posed problem without a solution
    │   ├── NoPlanError                      ... no path of the transition system
    │   ├── InfeasibleError                  ... no safe trajectory (the MILP)
    │   └── TimeLimitError                   ... none found in the time allowed
    ├── SolverError                          the MILP solver failed
    │   └── TimeLimitError
    └── SpecViolationError                   a result failed its own check (a bug)

    SolveCancelledError (not a TlnavError)   a solve stopped on request (tlnav_lib.tracking.highs)

Examples
--------
>>> issubclass(ConfigError, ValueError), issubclass(NoPlanError, NoSolutionError)
(True, True)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "TlnavError",
    "ConfigError",
    "MapError",
    "ScenarioError",
    "SpecError",
    "SpecSyntaxError",
    "UnknownPropositionError",
    "NoSolutionError",
    "NoPlanError",
    "InfeasibleError",
    "SolverError",
    "TimeLimitError",
    "TimingError",
    "SpecViolationError",
    "NuSMVError",
    "SolveCancelledError",
]


class TlnavError(Exception):
    """Base class of every error raised on purpose by tlnav_lib."""


class ConfigError(TlnavError, ValueError):
    """A function got a bad argument or setting (an unknown stage or engine, a negative spacing).

    It is also a ``ValueError``, so code that catches ``ValueError`` for bad arguments keeps
    working.
    """


class MapError(TlnavError):
    """A map file is missing, unreadable or malformed (the message names the file and cell/line)."""


class ScenarioError(TlnavError):
    """A scenario file is missing keys, has mistyped values or describes an impossible setup."""


class SpecError(TlnavError):
    """Base class of errors in a temporal-logic specification."""


class SpecSyntaxError(SpecError):
    """A formula does not parse; the message shows line, column and a caret under the text."""

    def __init__(self, message: str, text: str = "", line: int = 1, column: int = 1):
        self.text = text
        self.line = line
        self.column = column
        self.reason = message
        super().__init__(_with_caret(message, text, line, column))


class UnknownPropositionError(SpecError):
    """A formula names a proposition the scenario does not define.

    ``name`` is the first unknown name and ``defined`` the names the scenario has; when the spec
    was text, ``text``, ``line`` and ``column`` say where the name is, and the message ends with
    that line and a caret under the name.
    """

    name: str
    defined: tuple[str, ...]
    text: str = ""
    line: int = 0
    column: int = 0


class NoSolutionError(TlnavError):
    """No solution exists (or none was found in the time allowed): catch this to handle every
    "no plan" answer at once."""


class NoPlanError(NoSolutionError):
    """No path of the transition system satisfies the specification (the message says why)."""


class InfeasibleError(NoSolutionError):
    """The tracking MILP has no solution; the message names the cause the user can act on.

    Attributes
    ----------
    kind : str
        ``"passage"`` (the safe corridor breaks at ``step``: a passage too narrow for rho_min),
        ``"dynamics"`` (the geometry passed its checks; more time steps may help), or ``""``.
    step : int or None
        The MILP step where a ``"passage"`` breaks.
    steps_per_move, waypoint_of_step : int, ndarray or None
        Set by :func:`tlnav_lib.pipeline.run`: MILP steps per grid move, and the reference
        waypoint of each MILP step, to find the grid cell of ``step``.
    label_step : int or None
        The reference step where the safe corridor misses the reference's label, when that is the
        cause (the tracker then tries moving the label changes, ``MilpSettings.label_shift_steps``).
    """

    kind: str = ""
    step: int | None = None
    label_step: int | None = None
    steps_per_move: int = 1
    waypoint_of_step: np.ndarray | None = None


class TimingError(InfeasibleError):
    """A timed spec's window cannot be met: the message names the deadline and the earliest possible arrival."""


class SolverError(TlnavError):
    """The MILP solver failed for a reason other than infeasibility (time limit, numerical trouble)."""


class TimeLimitError(SolverError, NoSolutionError):
    """The MILP solver reached its time limit without any solution (raise the limit: ``--time-limit``)."""


class SpecViolationError(TlnavError):
    """A result failed its own independent check: the trajectory does not satisfy the spec.

    This is a bug in tlnav, never an answer: ``result`` holds the offending result (its
    ``verdict`` says which part of the spec fails and where) so it can be reported.
    """

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class NuSMVError(TlnavError):
    """NuSMV is not installed, failed, or printed something that is not a counterexample."""


class SolveCancelledError(Exception):
    """A HiGHS solve was stopped because its plan was superseded (:class:`tlnav_lib.tracking.highs.CancelToken`).

    Neither a result nor an answer: not a :class:`TlnavError`, so no ``except TlnavError`` fallback
    (a diagnosis re-solve, a re-route, a skipped preview) takes it for infeasibility or bad input.
    ``model_status`` is HiGHS's status of the stopped solve (``"kInterrupt"`` when it stopped
    mid-run), None when the solve was cancelled before it started.
    """

    def __init__(self, message: str, model_status: str | None = None):
        super().__init__(message)
        self.model_status = model_status


def _with_caret(message: str, text: str, line: int, column: int) -> str:
    """Format ``message`` with the offending line of ``text`` and a caret under ``column``."""
    if not text:
        return message
    lines = text.splitlines() or [""]
    src = lines[min(max(line, 1), len(lines)) - 1]
    return f"{message} (line {line}, column {column})\n  {src}\n  {' ' * (column - 1)}^"
