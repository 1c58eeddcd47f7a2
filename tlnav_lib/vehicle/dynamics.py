"""Vehicle models: the unicycle, its feedback-linearized double integrator, and their link.

The paper (Sec. 3.1) plans with the linear model

    x = [p_x, p_y, v_x, v_y]^T,   u = [a_x, a_y]^T,   p̈ = u,

which is the unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` seen through its position output
after one dynamic extension (``v`` becomes a state, ``v̇`` an input).  The MILP needs the model
in discrete time; :func:`zoh_double_integrator` gives the exact zero-order-hold discretisation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import ConfigError, TlnavError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "continuous_double_integrator", "zoh_double_integrator", "accelerations_from_unicycle",
    "feedback_linearize", "linear_rollout", "UnicycleTrajectory", "simulate_unicycle", "simulate_inputs",
]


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
        raise ConfigError(f"sampling period dt must be a finite positive number of seconds, got {dt!r}")
    return dt


def _check_inputs(ax, ay) -> tuple[np.ndarray, np.ndarray]:
    ax = np.asarray(ax, dtype=float)
    ay = np.asarray(ay, dtype=float)
    if ax.ndim != 1 or ay.shape != ax.shape:
        raise ConfigError(
            f"inputs ax and ay must be 1-D arrays of the same length, got shapes {ax.shape} and {ay.shape}")
    bad = np.flatnonzero(~(np.isfinite(ax) & np.isfinite(ay)))
    if bad.size:
        raise ConfigError(f"inputs ax, ay must be finite; sample {int(bad[0])} is not")
    return ax, ay


def accelerations_from_unicycle(theta: ArrayLike, v: ArrayLike, v_dot: ArrayLike,
                                omega: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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


def feedback_linearize(theta: ArrayLike, v: ArrayLike, a_x: ArrayLike, a_y: ArrayLike, *,
                       v_eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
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


def linear_rollout(ax: ArrayLike, ay: ArrayLike, dt: float, x0: ArrayLike) -> np.ndarray:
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
        raise ConfigError(f"initial state x0 must have shape (4,) [p_x, p_y, v_x, v_y], got {x0.shape}")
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


# A command counts as "along the heading" (no turn in place needed) below this relative sideways part.
_SIDEWAYS_RTOL = 1e-9


def _is_sideways(theta: float, a_x: float, a_y: float) -> bool:
    lateral = -math.sin(theta) * a_x + math.cos(theta) * a_y
    return abs(lateral) > _SIDEWAYS_RTOL * math.hypot(a_x, a_y)


def _turn_in_place(theta: float, v: float, a_x: float, a_y: float) -> tuple[float, float]:
    """The reset of the Notes of :func:`simulate_unicycle`: heading onto the command, keep ``v cos Δθ``."""
    turn = (math.atan2(a_y, a_x) - theta + math.pi) % (2.0 * math.pi) - math.pi
    return theta + turn, v * math.cos(turn)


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
    event.terminal = True  # type: ignore[attr-defined]  # solve_ivp reads these attributes of an event
    event.direction = -1.0  # type: ignore[attr-defined]
    return event


def _simulate_adaptive(ax, ay, dt, x0, y0, theta0, v0, substeps, v_eps, rtol, atol):
    """``solve_ivp`` (DOP853) on each sample interval; returns (t, states (M, 4), inputs (M, 2), resets)."""
    n_samples = ax.size
    state = np.array([x0, y0, theta0, v0], dtype=float)
    rows_t: list[np.ndarray] = []
    rows_s: list[np.ndarray] = []
    rows_u: list[np.ndarray] = []
    resets = 0
    event = _slow_down_event(v_eps)
    for k in range(n_samples):
        t_start, t_end = k * dt, (k + 1) * dt
        grid = t_start + dt * np.arange(substeps) / substeps
        a = (ax[k], ay[k])
        rhs = _unicycle_rhs(a[0], a[1], v_eps)
        t_now = t_start
        pending = grid
        stopped = False  # the previous pass ended at the slow-down event
        for _ in range(3):  # a pass ends at the interval end, or at a slow-down event (then a reset)
            # Turn in place only when the command has a sideways part (braking to a stop and
            # reversing along the heading needs no turn: omega = 0 there anyway).
            sideways = _is_sideways(state[2], a[0], a[1])
            if (abs(state[3]) < v_eps or stopped) and sideways:
                resets += 1
                state[2], state[3] = _turn_in_place(state[2], state[3], a[0], a[1])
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
            pending = pending[pending >= t_stop] if sol.status == 1 else pending[:0]
            state = sol.y[:, -1].copy()
            t_now = t_stop
            stopped = sol.status == 1
            if sol.status == 0:
                break
        else:
            raise RuntimeError(f"unicycle integration stalled on sample interval {k} (internal error, please report)")
    rows_t.append(np.array([n_samples * dt]))
    rows_s.append(state[None, :])
    if n_samples:
        rows_u.append(np.column_stack(feedback_linearize(state[2], state[3], ax[-1], ay[-1], v_eps=v_eps)))
    else:
        rows_u.append(np.zeros((1, 2)))
    return np.concatenate(rows_t), np.vstack(rows_s), np.vstack(rows_u), resets


# --- closed form -------------------------------------------------------------------------------
# Between resets the motion is made of *pieces* with a constant command.  On a piece the velocity
# vector V = v (cos θ, sin θ) moves on a straight line, V(τ) = V_a + a_eff τ, so the position is a
# quadratic in τ.  Two regimes:
#   "moving"  (|v| >= v_eps): exact linearization, a_eff = a; the sign of v is fixed and θ follows
#             the direction of ±V (a straight line missing the origin sweeps less than π, so the
#             angle from V_a to V(τ) by atan2 is the unwrapped change of θ).
#   "stopped" (|v| < v_eps):  ω = 0, θ fixed, v̇ = a_∥ = a·(cos θ, sin θ); a_eff = a_∥ (cos θ, sin θ).
# A piece is one row of the table below.
_P_T, _P_X, _P_Y, _P_VX, _P_VY, _P_AX, _P_AY, _P_TH, _P_V, _P_MOVING, _P_APAR = range(11)


def _piece(t, x, y, theta, v, a_x, a_y, moving):
    c, s = math.cos(theta), math.sin(theta)
    if moving:
        return (t, x, y, v * c, v * s, a_x, a_y, theta, v, 1.0, 0.0)
    a_par = c * a_x + s * a_y
    return (t, x, y, v * c, v * s, a_par * c, a_par * s, theta, v, 0.0, a_par)


def _advance(x, y, theta, v, a_x, a_y, moving, tau):
    """The state (x, y, θ, v) after ``tau`` seconds on one piece."""
    c, s = math.cos(theta), math.sin(theta)
    if not moving:
        a_par = c * a_x + s * a_y
        d = v * tau + 0.5 * a_par * tau * tau
        return x + c * d, y + s * d, theta, v + a_par * tau
    vx, vy = v * c, v * s
    wx, wy = vx + a_x * tau, vy + a_y * tau
    return (x + vx * tau + 0.5 * a_x * tau * tau, y + vy * tau + 0.5 * a_y * tau * tau,
            theta + math.atan2(vx * wy - vy * wx, vx * wx + vy * wy), math.copysign(math.hypot(wx, wy), v))


def _slow_down_time(v, theta, a_x, a_y, span, v_eps):
    """First τ in [0, span) at which the moving regime's speed |V + a τ| falls to ``v_eps``, or None.

    ``|V + a τ|² = v_eps²`` is a quadratic in τ; the falling root is the smaller one, taken in the
    cancellation-free form ``c / q``.
    """
    vx, vy = v * math.cos(theta), v * math.sin(theta)
    a2 = a_x * a_x + a_y * a_y
    b = vx * a_x + vy * a_y  # half the slope of |V|² at τ = 0
    if b >= 0.0 or a2 == 0.0:
        return None  # |V| does not decrease on the piece
    cross = vx * a_y - vy * a_x  # |a| times the closest approach of the line V + a τ to the origin
    disc = a2 * v_eps * v_eps - cross * cross
    if disc <= 0.0:
        return None
    tau = max(vx * vx + vy * vy - v_eps * v_eps, 0.0) / (-b + math.sqrt(disc))
    return tau if tau < span else None


def _speed_up_time(v, theta, a_x, a_y, span, v_eps):
    """First τ in [0, span) at which the stopped regime's speed ``v + a_∥ τ`` reaches ±v_eps, or None."""
    a_par = math.cos(theta) * a_x + math.sin(theta) * a_y
    if a_par == 0.0:
        return None
    tau = max((math.copysign(v_eps, a_par) - v) / a_par, 0.0)
    return tau if tau < span else None


def _special_interval(k, t, x, y, theta, v, a_x, a_y, t_end, v_eps, pieces):
    """One sample interval that comes near v = 0, as the adaptive path's passes; returns state, resets."""
    resets = 0
    sideways = _is_sideways(theta, a_x, a_y)
    if sideways and abs(v) >= v_eps:
        # moving with a sideways command: the pass ends at the slow-down event, if any
        pieces.append(_piece(t, x, y, theta, v, a_x, a_y, True))
        tau = _slow_down_time(v, theta, a_x, a_y, t_end - t, v_eps)
        if tau is None:
            return (*_advance(x, y, theta, v, a_x, a_y, True, t_end - t), resets)
        x, y, theta, v = _advance(x, y, theta, v, a_x, a_y, True, tau)
        t = min(t + tau, t_end)  # never past the interval end (round-off)
        sideways = _is_sideways(theta, a_x, a_y)
    if sideways:
        resets += 1
        theta, v = _turn_in_place(theta, v, a_x, a_y)
    # The command is now along the heading: no event; the regime switches where |v| crosses v_eps
    # (braking through v = 0 and on into reverse, or speeding up from rest).  Each switch reverses
    # the sign of d|v|/dt, so there are at most two.
    moving = abs(v) >= v_eps
    for _ in range(4):
        pieces.append(_piece(t, x, y, theta, v, a_x, a_y, moving))
        switch = _slow_down_time if moving else _speed_up_time
        tau = switch(v, theta, a_x, a_y, t_end - t, v_eps)
        if tau is None:
            return (*_advance(x, y, theta, v, a_x, a_y, moving, t_end - t), resets)
        x, y, theta, v = _advance(x, y, theta, v, a_x, a_y, moving, tau)
        t = min(t + tau, t_end)  # never past the interval end (round-off)
        moving = not moving
    raise TlnavError(f"closed-form unicycle simulation found too many regime switches on sample interval {k} "
                     "(internal error)")


def _plain_run(k, x, y, theta, v, a, dt, v_eps, pieces):
    """Intervals k, k+1, ... on which |v| stays >= v_eps throughout, all at once.

    There the position is the double integrator's: velocities and positions at the samples are
    cumulative sums, headings the cumulative turn of V.  Returns (intervals done, x, y, θ, v).
    """
    a = a[k:]
    vel = np.empty((a.shape[0] + 1, 2))
    vel[0] = v * math.cos(theta), v * math.sin(theta)
    np.cumsum(a * dt, axis=0, out=vel[1:])
    vel[1:] += vel[0]
    # the smallest |V| on each interval, at the clipped vertex of the quadratic |V + a τ|²
    a2 = np.einsum("ij,ij->i", a, a)
    b = np.einsum("ij,ij->i", vel[:-1], a)
    tau = np.clip(-b / np.where(a2 > 0.0, a2, 1.0), 0.0, dt)
    closest = vel[:-1] + a * tau[:, None]
    plain = np.einsum("ij,ij->i", closest, closest) >= v_eps * v_eps
    m = a.shape[0] if plain.all() else int(np.argmin(plain))
    if m == 0:
        return 0, x, y, theta, v
    a, vel = a[:m], vel[: m + 1]
    pos = np.empty((m + 1, 2))
    pos[0] = x, y
    np.cumsum(vel[:-1] * dt + 0.5 * dt * dt * a, axis=0, out=pos[1:])
    pos[1:] += pos[0]
    cross = vel[:-1, 0] * vel[1:, 1] - vel[:-1, 1] * vel[1:, 0]
    dot = np.einsum("ij,ij->i", vel[:-1], vel[1:])
    heading = np.empty(m + 1)
    heading[0] = theta
    np.cumsum(np.arctan2(cross, dot), out=heading[1:])
    heading[1:] += theta
    speed = np.copysign(np.hypot(vel[:, 0], vel[:, 1]), v)
    block = np.empty((m, 11))
    block[:, _P_T] = (k + np.arange(m)) * dt
    block[:, _P_X:_P_Y + 1] = pos[:-1]
    block[:, _P_VX:_P_VY + 1] = vel[:-1]
    block[:, _P_AX:_P_AY + 1] = a
    block[:, _P_TH] = heading[:-1]
    block[:, _P_V] = speed[:-1]
    block[:, _P_MOVING] = 1.0
    block[:, _P_APAR] = 0.0
    pieces.append(block)
    return m, float(pos[m, 0]), float(pos[m, 1]), float(heading[m]), float(speed[m])


def _simulate_closed_form(ax, ay, dt, x0, y0, theta0, v0, substeps, v_eps):
    """Exact piecewise solution; same returns as :func:`_simulate_adaptive`."""
    n_samples = ax.size
    a = np.column_stack([ax, ay])
    blocks: list[np.ndarray] = []
    x, y, theta, v = float(x0), float(y0), float(theta0), float(v0)
    resets = 0
    k = 0
    while k < n_samples:
        if abs(v) >= v_eps:
            m, x, y, theta, v = _plain_run(k, x, y, theta, v, a, dt, v_eps, blocks)
            k += m
            if k == n_samples:
                break
        rows: list[tuple] = []
        *end, more = _special_interval(k, k * dt, x, y, theta, v, float(ax[k]), float(ay[k]), (k + 1) * dt,
                                       v_eps, rows)
        x, y, theta, v = end
        resets += more
        blocks.append(np.array(rows))
        k += 1
    end_state = np.array([[x, y, theta, v]])
    if n_samples == 0:
        return np.array([0.0]), end_state, np.zeros((1, 2)), 0

    table = np.vstack(blocks)
    # the output grid, computed as the adaptive path computes it (bit for bit the same times)
    grid = ((np.arange(n_samples) * dt)[:, None] + dt * np.arange(substeps) / substeps).ravel()
    # a grid time at a reset instant belongs to the piece after the turn: the last piece starting at or before it
    row = np.searchsorted(table[:, _P_T], grid, side="right") - 1
    p = table[row]
    tau = grid - p[:, _P_T]
    vel0 = p[:, _P_VX:_P_VY + 1]
    acc = p[:, _P_AX:_P_AY + 1]
    vel = vel0 + acc * tau[:, None]
    pos = p[:, _P_X:_P_Y + 1] + vel0 * tau[:, None] + 0.5 * acc * (tau * tau)[:, None]
    moving = p[:, _P_MOVING] > 0.0
    cross = vel0[:, 0] * vel[:, 1] - vel0[:, 1] * vel[:, 0]
    dot = np.einsum("ij,ij->i", vel0, vel)
    theta_grid = p[:, _P_TH] + np.where(moving, np.arctan2(cross, dot), 0.0)
    v_grid = np.where(moving, np.copysign(np.hypot(vel[:, 0], vel[:, 1]), p[:, _P_V]),
                      p[:, _P_V] + p[:, _P_APAR] * tau)
    states = np.vstack([np.column_stack([pos, theta_grid, v_grid]), end_state])
    a_grid = np.vstack([np.repeat(a, substeps, axis=0), a[-1:]])
    inputs = np.column_stack(feedback_linearize(states[:, 2], states[:, 3], a_grid[:, 0], a_grid[:, 1],
                                                v_eps=v_eps))
    return np.append(grid, n_samples * dt), states, inputs, resets


def simulate_unicycle(ax: ArrayLike, ay: ArrayLike, dt: float, x0: float, y0: float, theta0: float = 0.0,
                      v0: float = 0.0, substeps: int = 10, *, v_eps: float = 1e-3, method: str = "closed_form",
                      rtol: float = 1e-9, atol: float = 1e-9) -> UnicycleTrajectory:
    """Simulate the unicycle under the MILP's accelerations through the inverse linearization.

    The state is the dynamically extended unicycle ``(x, y, θ, v)``::

        ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = ω,  v̇ = v̇,

    with ``(v̇, ω)`` from :func:`feedback_linearize` applied to the input ``(a_x[k], a_y[k])``
    held constant over ``[k dt, (k+1) dt)`` (zero-order hold, as the MILP assumes).  By default the
    solution is computed in closed form (see Notes); ``method="adaptive"`` integrates instead
    (scipy ``solve_ivp``, DOP853, tolerances ``rtol``/``atol``) on each sample interval.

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
    method : {"closed_form", "adaptive"}, optional
        ``"closed_form"`` (default): the exact piecewise solution, vectorised over the intervals
        (about 1e-12 m from the exact motion).  ``"adaptive"``: per-interval ``solve_ivp``, about
        100 times slower; the tests use it with tight tolerances as the oracle.
    rtol, atol : float, optional
        Integrator tolerances (``method="adaptive"`` only).

    Returns
    -------
    UnicycleTrajectory

    Raises
    ------
    TlnavError
        If the inputs are not finite 1-D arrays of one length, ``dt``, ``substeps`` or ``v_eps`` are
        not positive, an initial condition is not finite, or ``method`` is unknown.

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
    exact law of eq. (7) is used; when ``|v|`` falls below ``v_eps`` in the middle of an interval
    under a sideways command (a terminal event of the integrator) the reset is applied there.
    Resets are counted in ``heading_resets``; the turn itself is instantaneous (an impulse of ω,
    not in ``omega``).  A command along the heading (sideways part at most 1e-9 of ``|a|``) needs
    no turn (``ω = 0`` already), so braking to a stop and then accelerating backwards drives the
    vehicle in reverse (``v < 0``) rather than turning it.

    **Closed form.**  With ``|v| ≥ v_eps`` the velocity vector ``V = v (cos θ, sin θ)`` obeys
    ``V̇ = a`` exactly, so on an interval ``V`` moves on a straight line and the position is a
    quadratic in time; ``v = ±|V|`` with the sign it started with, and ``θ`` turns with the
    direction of ``V`` (less than π per interval, since that line misses the origin by
    ``v_eps``).  With ``|v| < v_eps`` and no sideways command, ``θ`` is fixed and ``v`` is linear in
    time.  The instants where ``|v|`` reaches ``v_eps`` are roots of a quadratic (moving) or linear
    (stopped) equation in time.  Runs of intervals that stay clear of ``|v| < v_eps`` are cumulative
    sums; only intervals that come near a stop are handled one by one.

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
        raise ConfigError(f"substeps must be a positive integer, got {substeps}")
    if not v_eps > 0.0:
        raise ConfigError(f"v_eps must be a positive speed in m/s, got {v_eps!r}")
    for name, value in (("x0", x0), ("y0", y0), ("theta0", theta0), ("v0", v0)):
        if not np.isfinite(value):
            raise ConfigError(f"initial condition {name} must be finite, got {value!r}")
    if method == "closed_form":
        t, s, u, resets = _simulate_closed_form(ax, ay, dt, x0, y0, theta0, v0, substeps, v_eps)
    elif method == "adaptive":
        t, s, u, resets = _simulate_adaptive(ax, ay, dt, x0, y0, theta0, v0, substeps, v_eps, rtol, atol)
    else:
        raise ConfigError(f"unknown unicycle simulation method {method!r}; use 'closed_form' or 'adaptive'")
    sample_index = substeps * np.arange(ax.size + 1)

    x_lin0 = np.array([x0, y0, v0 * np.cos(theta0), v0 * np.sin(theta0)])
    linear_states = linear_rollout(ax, ay, dt, x_lin0)
    deviation = np.hypot(s[sample_index, 0] - linear_states[:, 0], s[sample_index, 1] - linear_states[:, 1])
    return UnicycleTrajectory(
        t=t, x=s[:, 0], y=s[:, 1], theta=s[:, 2], v=s[:, 3], v_dot=u[:, 0], omega=u[:, 1],
        sample_index=sample_index, linear_states=linear_states, deviation=deviation,
        max_deviation=float(deviation.max()), heading_resets=resets, dt=dt, v_eps=float(v_eps),
        timings={"simulate_s": time.perf_counter() - started},
    )


def simulate_inputs(X, U, controller, simulator: Callable | None = None):
    """Simulate the real unicycle under a MILP's accelerations, starting at rest at ``x_0``.

    Solver round-off (``|a| < 1e-7`` m/s²) is dropped first: at rest it would make the vehicle spin
    in place.

    Parameters
    ----------
    X : ndarray, shape (H+1, 4)
        The MILP's states ``px, py, vx, vy`` (m, m/s); only the start ``X[0, :2]`` is read.
    U : ndarray, shape (H, 2)
        Accelerations ``ax, ay`` (m/s²) held over each step.
    controller : ControllerSettings
        Gives ``dt`` (s).
    simulator : callable, optional
        ``simulator(ax, ay, dt, x0, y0)``; default :func:`simulate_unicycle`.

    Returns
    -------
    UnicycleTrajectory
        (or what ``simulator`` returns).
    """
    sim = simulator or simulate_unicycle
    # Solver round-off (|a| ~ 1e-9) at rest would make the vehicle spin in place: drop it.
    a = np.where(np.abs(U) < 1e-7, 0.0, U)
    return sim(a[:, 0], a[:, 1], float(controller.dt), float(X[0, 0]), float(X[0, 1]))
