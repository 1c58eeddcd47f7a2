"""Vehicle models: the unicycle, its feedback-linearized double integrator, and their link.

The paper (Sec. 3.1) plans with the linear model

    x = [p_x, p_y, v_x, v_y]^T,   u = [a_x, a_y]^T,   p̈ = u,

which is the unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` seen through its position output
after one dynamic extension (``v`` becomes a state, ``v̇`` an input).  The MILP needs the model
in discrete time; :func:`zoh_double_integrator` gives the exact zero-order-hold discretisation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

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
    dt = _check_dt(dt)
    eye = np.eye(2)
    A_d = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    B_d = np.vstack([0.5 * dt * dt * eye, dt * eye])
    return A_d, B_d


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise TlnavError(f"sampling period dt must be a finite positive number of seconds, got {dt!r}")
    return dt


def _check_inputs(ax, ay) -> tuple[np.ndarray, np.ndarray]:
    ax = np.asarray(ax, dtype=float)
    ay = np.asarray(ay, dtype=float)
    if ax.ndim != 1 or ay.shape != ax.shape:
        raise TlnavError(
            f"inputs ax and ay must be 1-D arrays of the same length, got shapes {ax.shape} and {ay.shape}")
    bad = np.flatnonzero(~(np.isfinite(ax) & np.isfinite(ay)))
    if bad.size:
        raise TlnavError(f"inputs ax, ay must be finite; sample {int(bad[0])} is not")
    return ax, ay


def accelerations_from_unicycle(theta, v, v_dot, omega) -> tuple[np.ndarray, np.ndarray]:
    """Forward map of the feedback linearization (paper eq. 6).

    Differentiating ``ẋ = v cos θ, ẏ = v sin θ`` once more gives the Cartesian accelerations

        [a_x, a_y]^T = R(θ) [v̇, v ω]^T,   R(θ) = [[cos θ, -sin θ], [sin θ, cos θ]].

    Parameters
    ----------
    theta : array_like
        Heading in radians.
    v : array_like
        Forward speed in m/s.
    v_dot : array_like
        Forward acceleration in m/s².
    omega : array_like
        Turn rate in rad/s.  All four broadcast against each other.

    Returns
    -------
    a_x, a_y : ndarray
        Accelerations in m/s², broadcast shape of the inputs.
    """
    theta, v, v_dot, omega = np.broadcast_arrays(*(np.asarray(z, dtype=float) for z in (theta, v, v_dot, omega)))
    c, s = np.cos(theta), np.sin(theta)
    lateral = v * omega
    return c * v_dot - s * lateral, s * v_dot + c * lateral


def feedback_linearize(theta, v, a_x, a_y, *, v_eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Inverse map (paper eq. 7): unicycle inputs that realise commanded accelerations.

    ``[v̇, v ω]^T = R(θ)^T [a_x, a_y]^T``, so

        v̇ = cos θ a_x + sin θ a_y,    ω = (-sin θ a_x + cos θ a_y) / v.

    Parameters
    ----------
    theta : array_like
        Heading in radians.
    v : array_like
        Forward speed in m/s (may be negative: driving backwards).
    a_x, a_y : array_like
        Commanded accelerations of the double integrator in m/s².
    v_eps : float, optional
        Speed floor in m/s.  The law is singular at ``v = 0`` (a vehicle at rest cannot accelerate
        sideways); where ``|v| < v_eps`` this function returns ``ω = 0`` and only the part of the
        command along the heading is realised.  :func:`simulate_unicycle` removes that loss by
        turning the vehicle in place toward the command first (see its Notes).

    Returns
    -------
    v_dot : ndarray
        Forward acceleration in m/s².
    omega : ndarray
        Turn rate in rad/s (0 where ``|v| < v_eps``).
    """
    theta, v, a_x, a_y = np.broadcast_arrays(*(np.asarray(z, dtype=float) for z in (theta, v, a_x, a_y)))
    c, s = np.cos(theta), np.sin(theta)
    v_dot = c * a_x + s * a_y
    lateral = -s * a_x + c * a_y
    moving = np.abs(v) >= v_eps
    omega = np.where(moving, lateral / np.where(moving, v, 1.0), 0.0)
    return v_dot, omega


def linear_rollout(ax, ay, dt: float, x0) -> np.ndarray:
    """Roll the discrete double integrator forward under held (ZOH) inputs.

    Parameters
    ----------
    ax, ay : array_like, shape (K,)
        Accelerations in m/s², held constant over ``[k dt, (k+1) dt)``.
    dt : float
        Sampling period in seconds.
    x0 : array_like, shape (4,)
        Initial state ``[p_x, p_y, v_x, v_y]`` (m, m, m/s, m/s).

    Returns
    -------
    states : ndarray, shape (K+1, 4)
        ``states[k]`` is the state at time ``k dt``; exact samples of the continuous model.
    """
    ax, ay = _check_inputs(ax, ay)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,):
        raise TlnavError(f"initial state x0 must have shape (4,) [p_x, p_y, v_x, v_y], got {x0.shape}")
    A_d, B_d = zoh_double_integrator(dt)
    states = np.empty((ax.size + 1, 4))
    states[0] = x0
    u = np.column_stack([ax, ay])
    for k in range(ax.size):
        states[k + 1] = A_d @ states[k] + B_d @ u[k]
    return states


@dataclass(frozen=True)
class UnicycleTrajectory:
    """The nonlinear unicycle driven by the feedback-linearized MILP inputs.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Fine time grid in seconds (``substeps`` points per sample interval plus the final time).
    x, y : ndarray, shape (M,)
        Position in metres.
    theta : ndarray, shape (M,)
        Heading in radians (unwrapped; jumps where a heading reset happened).
    v : ndarray, shape (M,)
        Forward speed in m/s.
    v_dot, omega : ndarray, shape (M,)
        Unicycle inputs in m/s² and rad/s given by the inverse linearization on the grid.
    sample_index : ndarray of int, shape (K+1,)
        Index into the fine grid of each sample time ``k dt``.
    linear_states : ndarray, shape (K+1, 4)
        The double integrator's states at the samples (:func:`linear_rollout`).
    deviation : ndarray, shape (K+1,)
        Distance in metres between the unicycle and the linear model positions at each sample.
    max_deviation : float
        ``deviation.max()`` in metres.
    heading_resets : int
        How many times the vehicle turned in place at ``|v| < v_eps`` (including a first turn at rest).
    dt : float
        Sampling period in seconds.
    v_eps : float
        Speed floor in m/s.
    timings : dict
        ``{"simulate_s": wall-clock seconds}``.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    v_dot: np.ndarray
    omega: np.ndarray
    sample_index: np.ndarray
    linear_states: np.ndarray
    deviation: np.ndarray
    max_deviation: float
    heading_resets: int
    dt: float
    v_eps: float
    timings: dict = field(default_factory=dict)

    @property
    def xy(self) -> np.ndarray:
        """Positions on the fine grid, shape (M, 2), metres."""
        return np.column_stack([self.x, self.y])

    @property
    def xy_samples(self) -> np.ndarray:
        """Positions at the sample times ``k dt``, shape (K+1, 2), metres."""
        return self.xy[self.sample_index]


def _unicycle_rhs(a_x: float, a_y: float, v_eps: float):
    def rhs(_t, s):
        _, _, theta, v = s
        c, sn = np.cos(theta), np.sin(theta)
        v_dot = c * a_x + sn * a_y
        omega = (-sn * a_x + c * a_y) / v if abs(v) >= v_eps else 0.0
        return [v * c, v * sn, omega, v_dot]
    return rhs


def _slow_down_event(v_eps: float):
    def event(_t, s):
        return abs(s[3]) - v_eps
    event.terminal = True
    event.direction = -1.0
    return event


def simulate_unicycle(ax, ay, dt: float, x0: float, y0: float, theta0: float = 0.0, v0: float = 0.0,
                      substeps: int = 10, *, v_eps: float = 1e-3, rtol: float = 1e-9,
                      atol: float = 1e-9) -> UnicycleTrajectory:
    """Simulate the unicycle under the MILP's accelerations through the inverse linearization.

    The state is the dynamically extended unicycle ``(x, y, θ, v)``::

        ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = ω,  v̇ = v̇,

    with ``(v̇, ω)`` from :func:`feedback_linearize` applied to the input ``(a_x[k], a_y[k])``
    held constant over ``[k dt, (k+1) dt)`` (zero-order hold, as the MILP assumes).  Integration is
    adaptive (scipy ``solve_ivp``, DOP853, tolerances ``rtol``/``atol``) on each sample interval.

    Parameters
    ----------
    ax, ay : array_like, shape (K,)
        Accelerations in m/s².
    dt : float
        Sampling period in seconds (the authors' code: 1 s).
    x0, y0 : float
        Start position in metres.
    theta0 : float, optional
        Initial heading in radians.  At rest it is irrelevant: the first command turns the vehicle.
    v0 : float, optional
        Initial forward speed in m/s; the linear model starts with velocity ``v0 (cos θ0, sin θ0)``.
    substeps : int, optional
        Fine-grid points per sample interval for the returned arrays (not the integrator's steps).
    v_eps : float, optional
        Speed floor in m/s below which the vehicle counts as stopped (see Notes).
    rtol, atol : float, optional
        Integrator tolerances.

    Returns
    -------
    UnicycleTrajectory

    Notes
    -----
    **The singularity at v = 0.**  ``ω = a_⊥ / v`` is undefined when the vehicle is stopped: a
    unicycle at rest cannot accelerate sideways, so the exact linearization breaks down there
    (e.g. at the start of every plan).  We use this treatment: whenever ``|v| < v_eps`` and the
    commanded acceleration has a sideways component, the vehicle *turns in place* to the direction of the
    commanded acceleration, ``θ ← atan2(a_y, a_x)``, keeping the part of its (tiny) velocity along
    the new heading, ``v ← v cos(Δθ)``.  A unicycle at rest can rotate freely, so this is physically
    admissible; from then on the command lies along the heading, so ``ω = 0`` and ``v̇ = |a|``
    until the command changes, and the position obeys ``p̈ = a`` exactly.  The only error the reset
    introduces is the dropped sideways velocity, at most ``v_eps`` m/s.  Whenever ``|v| ≥ v_eps`` the
    exact law of eq. (7) is used; the integrator stops when ``|v|`` falls below ``v_eps`` in the
    middle of an interval (a terminal event) and applies the reset there.  Resets are counted in
    ``heading_resets``; the turn itself is instantaneous (an impulse of ω, not in ``omega``).
    A command along the heading needs no turn (``ω = 0`` already), so braking to a stop and
    then accelerating backwards drives the vehicle in reverse (``v < 0``) rather than turning it.

    Why not the alternatives: a plain floor ``v ← max(v, ε)`` in the division makes ω huge and
    drives the vehicle on a wrong curve; setting θ from the linear model's velocity direction
    bypasses the unicycle altogether (it is the linear model with a heading painted on).

    Examples
    --------
    >>> traj = simulate_unicycle([1.0, 0.0], [0.0, 0.0], 1.0, 0.0, 0.0)
    >>> round(float(traj.x[-1]), 6), traj.max_deviation < 1e-9
    (1.5, True)
    """
    started = time.perf_counter()
    ax, ay = _check_inputs(ax, ay)
    dt = _check_dt(dt)
    substeps = int(substeps)
    if substeps < 1:
        raise TlnavError(f"substeps must be a positive integer, got {substeps}")
    if not v_eps > 0.0:
        raise TlnavError(f"v_eps must be a positive speed in m/s, got {v_eps!r}")
    for name, value in (("x0", x0), ("y0", y0), ("theta0", theta0), ("v0", v0)):
        if not np.isfinite(value):
            raise TlnavError(f"initial condition {name} must be finite, got {value!r}")

    n_samples = ax.size
    state = np.array([x0, y0, theta0, v0], dtype=float)
    rows_t: list[np.ndarray] = []
    rows_s: list[np.ndarray] = []
    rows_u: list[np.ndarray] = []
    sample_index = np.empty(n_samples + 1, dtype=int)
    resets = 0
    event = _slow_down_event(v_eps)
    count = 0
    for k in range(n_samples):
        t_start, t_end = k * dt, (k + 1) * dt
        grid = t_start + dt * np.arange(substeps) / substeps
        a = (ax[k], ay[k])
        rhs = _unicycle_rhs(a[0], a[1], v_eps)
        sample_index[k] = count
        t_now = t_start
        pending = grid
        stopped = False  # the previous pass ended at the slow-down event
        for _ in range(3):  # a pass ends at the interval end, or at a slow-down event (then a reset)
            lateral = -np.sin(state[2]) * a[0] + np.cos(state[2]) * a[1]
            # Turn in place only when the command has a sideways part (braking to a stop and
            # reversing along the heading needs no turn: omega = 0 there anyway).
            sideways = abs(lateral) > 1e-9 * np.hypot(a[0], a[1])
            if (abs(state[3]) < v_eps or stopped) and sideways:
                heading = np.arctan2(a[1], a[0])
                turn = (heading - state[2] + np.pi) % (2.0 * np.pi) - np.pi
                resets += 1
                state[3] *= np.cos(turn)
                state[2] += turn
                sideways = False
            # With no sideways command, omega = 0 keeps it so for the whole interval: no reset can
            # be needed, so the slow-down event is off (it would otherwise re-fire at v -> 0).
            sol = solve_ivp(rhs, (t_now, t_end), state, method="DOP853", rtol=rtol, atol=atol,
                            events=event if sideways else None, dense_output=True)
            if sol.status == -1:
                raise TlnavError(f"unicycle integration failed on sample interval {k}: {sol.message}")
            t_stop = sol.t[-1]
            inside = pending[pending < t_stop] if sol.status == 1 else pending
            if inside.size:
                states = sol.sol(inside).T
                rows_t.append(inside)
                rows_s.append(states)
                rows_u.append(np.column_stack(feedback_linearize(states[:, 2], states[:, 3], a[0], a[1],
                                                                 v_eps=v_eps)))
                count += inside.size
            pending = pending[pending >= t_stop] if sol.status == 1 else pending[:0]
            state = sol.y[:, -1].copy()
            t_now = t_stop
            stopped = sol.status == 1
            if sol.status == 0:
                break
        else:
            raise TlnavError(f"unicycle integration stalled on sample interval {k} (internal error)")
    # final point
    sample_index[n_samples] = count
    rows_t.append(np.array([n_samples * dt]))
    rows_s.append(state[None, :])
    if n_samples:
        rows_u.append(np.column_stack(feedback_linearize(state[2], state[3], ax[-1], ay[-1], v_eps=v_eps)))
    else:
        rows_u.append(np.zeros((1, 2)))
    t = np.concatenate(rows_t)
    s = np.vstack(rows_s)
    u = np.vstack(rows_u)

    x_lin0 = np.array([x0, y0, v0 * np.cos(theta0), v0 * np.sin(theta0)])
    linear_states = linear_rollout(ax, ay, dt, x_lin0)
    deviation = np.hypot(s[sample_index, 0] - linear_states[:, 0], s[sample_index, 1] - linear_states[:, 1])
    return UnicycleTrajectory(
        t=t, x=s[:, 0], y=s[:, 1], theta=s[:, 2], v=s[:, 3], v_dot=u[:, 0], omega=u[:, 1],
        sample_index=sample_index, linear_states=linear_states, deviation=deviation,
        max_deviation=float(deviation.max()), heading_resets=resets, dt=dt, v_eps=float(v_eps),
        timings={"simulate_s": time.perf_counter() - started},
    )
