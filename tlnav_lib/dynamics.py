"""Vehicle models: the unicycle, its feedback-linearized double integrator, and their link.

The paper (Sec. 3.1) plans with the linear model

    x = [p_x, p_y, v_x, v_y]^T,   u = [a_x, a_y]^T,   p̈ = u,

which is the unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` seen through its position output
after one dynamic extension (``v`` becomes a state, ``v̇`` an input).  The MILP needs the model
in discrete time; :func:`zoh_double_integrator` gives the exact zero-order-hold discretisation.
"""

from __future__ import annotations

import numpy as np

from .errors import TlnavError


def continuous_double_integrator() -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time double integrator ``ẋ = A x + B u`` of the paper's eq. (4).

    Returns
    -------
    A : ndarray, shape (4, 4)
        ``[[0, I], [0, 0]]`` acting on ``[p_x, p_y, v_x, v_y]``.
    B : ndarray, shape (4, 2)
        ``[[0], [I]]`` acting on ``[a_x, a_y]``.

    Notes
    -----
    The paper prints this continuous ``A`` next to ``x(k+1) = A x(k) + B u(k)`` as if it were the
    discrete one; the authors' MATLAB code instead discretises it with ``c2d`` (zero-order hold)
    at ``dt = 1 s``, which is what :func:`zoh_double_integrator` reproduces.
    """
    A = np.zeros((4, 4))
    A[0:2, 2:4] = np.eye(2)
    B = np.zeros((4, 2))
    B[2:4, :] = np.eye(2)
    return A, B


def zoh_double_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of the planar double integrator.

    Parameters
    ----------
    dt : float
        Sampling period in seconds, ``dt > 0`` (the authors' code uses 1 s).

    Returns
    -------
    A_d : ndarray, shape (4, 4)
        ``[[I, dt I], [0, I]]``.
    B_d : ndarray, shape (4, 2)
        ``[[dt²/2 I], [dt I]]``.

    Raises
    ------
    TlnavError
        If ``dt`` is not a finite positive number.

    Examples
    --------
    >>> A_d, B_d = zoh_double_integrator(1.0)
    >>> B_d[:, 0].tolist()
    [0.5, 0.0, 1.0, 0.0]
    """
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise TlnavError(f"sampling period dt must be a finite positive number of seconds, got {dt!r}")
    eye = np.eye(2)
    A_d = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    B_d = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return A_d, B_d
