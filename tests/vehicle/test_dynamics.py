"""Double integrator ZOH, feedback linearization and the unicycle simulation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from tlnav_lib.errors import TlnavError
from tlnav_lib.vehicle.dynamics import (
    accelerations_from_unicycle,
    continuous_double_integrator,
    feedback_linearize,
    linear_rollout,
    simulate_unicycle,
    zoh_double_integrator,
)

METHODS = ["closed_form", "adaptive"]


@pytest.mark.parametrize("dt", [0.01, 0.1, 0.5, 1.0, 2.7])
def test_zoh_matches_matrix_exponential(dt):
    A, B = continuous_double_integrator()
    # Van Loan: expm([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]]
    M = np.zeros((6, 6))
    M[:4, :4] = A
    M[:4, 4:] = B
    E = expm(M * dt)
    A_d, B_d = zoh_double_integrator(dt)
    np.testing.assert_allclose(A_d, E[:4, :4], atol=1e-12)
    np.testing.assert_allclose(B_d, E[:4, 4:], atol=1e-12)


def test_continuous_model_is_the_papers():
    A, B = continuous_double_integrator()
    assert A.tolist() == [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]
    assert B.tolist() == [[0, 0], [0, 0], [1, 0], [0, 1]]


@pytest.mark.parametrize("dt", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_dt_is_our_error(dt):
    with pytest.raises(TlnavError, match="dt"):
        zoh_double_integrator(dt)


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-10, 10), v=st.floats(0.05, 5).flatmap(lambda s: st.sampled_from([s, -s])),
       v_dot=st.floats(-3, 3), omega=st.floats(-3, 3))
def test_linearization_round_trip(theta, v, v_dot, omega):
    ax, ay = accelerations_from_unicycle(theta, v, v_dot, omega)
    v_dot2, omega2 = feedback_linearize(theta, v, ax, ay)
    assert v_dot2 == pytest.approx(v_dot, abs=1e-9)
    assert omega2 == pytest.approx(omega, abs=1e-9)


def test_linearization_against_finite_differences():
    # d²/dt² of (v cos θ, v sin θ)-integrated position equals the forward map.
    theta, v, v_dot, omega, h = 0.7, 1.3, 0.4, -0.9, 1e-5
    vel = lambda s: (v + v_dot * s) * np.array([np.cos(theta + omega * s), np.sin(theta + omega * s)])  # noqa: E731
    acc_fd = (vel(h) - vel(-h)) / (2 * h)
    np.testing.assert_allclose(accelerations_from_unicycle(theta, v, v_dot, omega), acc_fd, atol=1e-8)


def test_singular_speed_gives_zero_turn_rate():
    v_dot, omega = feedback_linearize(0.0, 0.0, 1.0, 2.0)
    assert v_dot == 1.0 and omega == 0.0


@pytest.mark.parametrize("method", METHODS)
def test_straight_line_acceleration_closed_form(method):
    # From rest facing the wrong way: the vehicle turns in place once, then p = a t²/2 exactly.
    a = np.array([0.6, -0.8])
    K, dt = 5, 1.0
    traj = simulate_unicycle(np.full(K, a[0]), np.full(K, a[1]), dt, 2.0, 3.0, theta0=2.0, method=method)
    t = traj.t
    np.testing.assert_allclose(traj.x, 2.0 + 0.5 * a[0] * t**2, atol=1e-7)
    np.testing.assert_allclose(traj.y, 3.0 + 0.5 * a[1] * t**2, atol=1e-7)
    np.testing.assert_allclose(traj.v, np.linalg.norm(a) * t, atol=1e-7)
    assert traj.heading_resets == 1
    assert traj.max_deviation < 1e-7


@pytest.mark.parametrize("method", METHODS)
def test_zero_input_straight_line_and_turn_rate_law(method):
    # Zero input keeps the speed; a sideways command v²/R asks for the turn rate v/R of a circle of radius R.
    v, R, dt = 2.0, 5.0, 0.05
    K = 200
    traj = simulate_unicycle(np.zeros(K), np.zeros(K), dt, 0.0, 0.0, theta0=0.0, v0=v, method=method)
    np.testing.assert_allclose(traj.x, v * traj.t, atol=1e-9)  # zero input: straight line
    # the turn rate of a circle of radius R
    v_dot, omega = feedback_linearize(0.0, v, 0.0, v**2 / R)
    assert omega == pytest.approx(v / R) and v_dot == pytest.approx(0.0)


def test_linear_rollout_matches_closed_form():
    dt, K = 0.3, 12
    ax, ay = np.full(K, 0.5), np.full(K, -0.2)
    states = linear_rollout(ax, ay, dt, [1.0, 2.0, 0.1, 0.0])
    t = dt * np.arange(K + 1)
    np.testing.assert_allclose(states[:, 0], 1.0 + 0.1 * t + 0.25 * t**2, atol=1e-12)
    np.testing.assert_allclose(states[:, 3], -0.2 * t, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_smooth_inputs_small_deviation(method):
    # MILP-like inputs (dt = 1 s, |a| <= 1 m/s^2) from a smooth reference: the unicycle follows the
    # linear model to integration accuracy because the linearization is exact away from v = 0.
    dt, K = 1.0, 60
    t = dt * np.arange(K)
    ax = np.clip(0.4 * np.cos(0.15 * t), -1, 1)
    ay = np.clip(0.4 * np.sin(0.15 * t) + 0.1, -1, 1)
    traj = simulate_unicycle(ax, ay, dt, 5.0, 5.0, substeps=5, method=method)
    assert traj.max_deviation < 1e-5
    assert traj.deviation.shape == (K + 1,)
    assert traj.t.shape == (K * 5 + 1,)
    np.testing.assert_allclose(traj.t[traj.sample_index], dt * np.arange(K + 1))
    # speed = norm of linear model's velocity at the samples
    np.testing.assert_allclose(np.abs(traj.v[traj.sample_index]),
                               np.hypot(traj.linear_states[:, 2], traj.linear_states[:, 3]), atol=1e-5)


@pytest.mark.parametrize("method", METHODS)
def test_stop_and_reverse_goes_through_the_singularity(method):
    # Accelerate east, brake to a stop, then accelerate north: passes v = 0 at t = 2 s.
    ax = np.array([1.0, -1.0, 0.0, 0.0])
    ay = np.array([0.0, 0.0, 1.0, 1.0])
    traj = simulate_unicycle(ax, ay, 1.0, 0.0, 0.0, theta0=0.0, method=method)
    assert traj.heading_resets == 1
    assert traj.max_deviation < 1e-3
    assert np.isfinite(traj.omega).all()


def test_bad_inputs_are_named():
    with pytest.raises(TlnavError, match="same length"):
        simulate_unicycle([1.0, 2.0], [1.0], 1.0, 0.0, 0.0)
    with pytest.raises(TlnavError, match="sample 1"):
        simulate_unicycle([1.0, np.nan], [1.0, 1.0], 1.0, 0.0, 0.0)
    with pytest.raises(TlnavError, match="x0"):
        linear_rollout([1.0], [1.0], 1.0, [0.0, 0.0])


@pytest.mark.parametrize("method", METHODS)
def test_braking_then_reversing_needs_no_turn(method):
    traj = simulate_unicycle([1.0, -1.0, -1.0], [0.0, 0.0, 0.0], 1.0, 0.0, 0.0, theta0=0.0, method=method)
    assert traj.heading_resets == 0
    assert traj.v[-1] == pytest.approx(-1.0, abs=1e-9)  # driving backwards
    assert traj.max_deviation < 1e-9


@pytest.mark.parametrize("method", METHODS)
def test_regression_braking_to_rest_at_interval_end_does_not_stall(method):
    # Braking along the heading to v = 0 exactly at a sample boundary used to re-fire the
    # slow-down event forever; then a sideways command needs exactly one turn in place.
    traj = simulate_unicycle([1.0, -1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, -1.0], 1.0, 0.0, 0.0, method=method)
    assert traj.heading_resets == 1
    assert traj.max_deviation < 1e-6
    # east: 0.5 m + 0.5 m braking to rest; north: 0.5 m, 1 m coasting, 0.5 m braking to rest
    assert (traj.x[-1], traj.y[-1]) == (pytest.approx(1.0, abs=1e-6), pytest.approx(2.0, abs=1e-6))
    assert abs(traj.v[-1]) < 1e-6


# --- the closed form against a tight-tolerance adaptive solve ------------------------------------

V_EPS = 1e-3


def random_commands(rng, n_steps, vel0, dt=1.0, a_max=1.0):
    """Accelerations, shape (n_steps, 2): smooth driving mixed with stops at a sample, braking along
    the velocity through v = 0 into reverse, sideways braking that passes |V| < v_eps in mid-interval
    (a turn in place there), commands of the order of v_eps, and rest.  ``vel0`` aims the stops."""
    a = []
    vel = np.array(vel0, float)  # the linear model's velocity
    while len(a) < n_steps:
        kind = rng.choice(["smooth", "stop", "reverse", "swerve", "tiny", "rest"])
        speed = np.hypot(*vel)
        if kind == "smooth":
            cmd = [rng.uniform(-a_max, a_max, 2) for _ in range(rng.integers(1, 5))]
        elif kind == "stop" and speed > 0:
            cmd = [-vel / dt]
        elif kind == "reverse" and speed > 0:
            cmd = [-vel / dt * rng.uniform(1.2, 3.0)] * int(rng.integers(1, 3))
        elif kind == "swerve" and speed > 0:
            tau = rng.uniform(0.2, 0.8) * dt
            normal = np.array([-vel[1], vel[0]]) / speed
            cmd = [(rng.uniform(-0.7, 0.7) * V_EPS * normal - vel) / tau]
        elif kind == "tiny":
            cmd = [rng.uniform(-3, 3, 2) * V_EPS for _ in range(rng.integers(1, 4))]
        elif kind == "rest":
            cmd = ([-vel / dt] if speed > 0 else []) + [np.zeros(2)] * int(rng.integers(1, 3))
        else:
            continue
        for c in cmd:
            a.append(np.asarray(c, float))
            vel = vel + a[-1] * dt
    return np.array(a[:n_steps])


def tight_adaptive(ax, ay, *args, **kwargs):
    return simulate_unicycle(ax, ay, *args, method="adaptive", rtol=1e-11, atol=1e-11, **kwargs)


def assert_same_motion(fast, oracle):
    np.testing.assert_array_equal(fast.t, oracle.t)
    np.testing.assert_array_equal(fast.sample_index, oracle.sample_index)
    assert fast.heading_resets == oracle.heading_resets
    assert np.hypot(fast.x - oracle.x, fast.y - oracle.y).max() <= 1e-6
    np.testing.assert_allclose(fast.v, oracle.v, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.theta, oracle.theta, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.v_dot, oracle.v_dot, rtol=0, atol=1e-6)
    # ω = a_⊥ / v is ill-conditioned right at the speed floor: compare it where the vehicle moves
    moving = np.abs(oracle.v) > 1e-2
    np.testing.assert_allclose(fast.omega[moving], oracle.omega[moving], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.deviation, oracle.deviation, rtol=0, atol=1e-6)
    assert abs(fast.max_deviation - oracle.max_deviation) <= 1e-6


@pytest.mark.parametrize("seed", range(16))
def test_closed_form_matches_tight_adaptive_solve_on_random_commands(seed):
    rng = np.random.default_rng(seed)
    n_steps = int(rng.integers(5, 30))
    theta0 = rng.uniform(-np.pi, np.pi)
    v0 = 0.0 if seed % 2 == 0 else rng.uniform(-1, 1)  # half start from rest
    a = random_commands(rng, n_steps, vel0=(v0 * np.cos(theta0), v0 * np.sin(theta0)))
    args = (a[:, 0], a[:, 1], 1.0, 1.0, 2.0)
    kwargs = dict(theta0=theta0, v0=v0, substeps=int(rng.integers(1, 12)))
    fast = simulate_unicycle(*args, **kwargs)
    assert_same_motion(fast, tight_adaptive(*args, **kwargs))


def test_random_commands_reach_the_singular_cases():
    # the generator above does exercise what it claims: resets (several per run) and reverse driving
    runs = []
    for seed in range(16):
        rng = np.random.default_rng(seed)
        n_steps, theta0 = int(rng.integers(5, 30)), rng.uniform(-np.pi, np.pi)
        v0 = 0.0 if seed % 2 == 0 else rng.uniform(-1, 1)
        a = random_commands(rng, n_steps, vel0=(v0 * np.cos(theta0), v0 * np.sin(theta0)))
        runs.append(simulate_unicycle(a[:, 0], a[:, 1], 1.0, 1.0, 2.0, theta0=theta0, v0=v0))
    assert sum(r.heading_resets >= 2 for r in runs) >= 8
    assert sum((r.v < -V_EPS).any() for r in runs) >= 8
    assert sum((np.abs(r.v) < V_EPS).any() for r in runs) >= 8


@pytest.mark.slow
@settings(max_examples=25, deadline=None, derandomize=True)
@given(speed=st.floats(0.05, 2.0), heading=st.floats(-np.pi, np.pi), tau=st.floats(0.05, 0.95),
       miss=st.floats(0.01, 0.99), side=st.sampled_from([-1.0, 1.0]),
       after=st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
def test_sideways_braking_through_the_speed_floor(speed, heading, tau, miss, side, after):
    # Braking with a sideways part so that |V| passes within miss * v_eps of zero at time tau: the
    # speed falls below v_eps in mid-interval (a root of a quadratic), the vehicle turns in place there.
    e = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-e[1], e[0]])
    brake = (side * miss * V_EPS * n - speed * e) / tau
    ax, ay = np.array([brake[0], after[0]]), np.array([brake[1], after[1]])
    args = (ax, ay, 1.0, 0.0, 0.0)
    fast = simulate_unicycle(*args, theta0=heading, v0=speed)
    assert_same_motion(fast, tight_adaptive(*args, theta0=heading, v0=speed))
    assert fast.heading_resets >= 1


@pytest.mark.parametrize("method", METHODS)
def test_tiny_command_from_rest_crosses_the_speed_floor_in_mid_interval(method):
    # |a| = 4e-4 m/s² from rest: one turn, then v reaches v_eps = 1e-3 m/s at t = 2.5 s; p = a t²/2 throughout.
    a = np.array([-2.4e-4, 3.2e-4])
    K = 6
    traj = simulate_unicycle(np.full(K, a[0]), np.full(K, a[1]), 1.0, 0.0, 0.0, theta0=1.0, method=method)
    assert traj.heading_resets == 1
    np.testing.assert_allclose(traj.x, 0.5 * a[0] * traj.t**2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(traj.y, 0.5 * a[1] * traj.t**2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(traj.v, 4e-4 * traj.t, rtol=0, atol=1e-10)
    np.testing.assert_allclose(traj.theta, np.arctan2(a[1], a[0]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_reversing_in_mid_interval_keeps_the_heading(method):
    # 1 m/s east, braking at 1.5 m/s²: v = 1 - 1.5 t passes 0 at t = 2/3 s, heading stays 0.
    traj = simulate_unicycle([-1.5, -1.5], [0.0, 0.0], 1.0, 0.0, 0.0, theta0=0.0, v0=1.0, method=method)
    assert traj.heading_resets == 0
    np.testing.assert_allclose(traj.theta, 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.v, 1.0 - 1.5 * traj.t, atol=1e-9)
    np.testing.assert_allclose(traj.x, traj.t - 0.75 * traj.t**2, atol=1e-9)


def test_closed_form_is_the_default_and_integrates_nothing(monkeypatch):
    import tlnav_lib.vehicle.dynamics as dyn

    def no_integration(*_args, **_kwargs):
        raise AssertionError("the default path must not call solve_ivp")

    monkeypatch.setattr(dyn, "solve_ivp", no_integration)
    traj = simulate_unicycle([1.0, -1.0, 0.0, 0.5], [0.0, 0.0, 1.0, -0.5], 1.0, 0.0, 0.0)
    assert traj.heading_resets == 1


def test_unknown_method_is_named():
    with pytest.raises(TlnavError, match="unknown unicycle simulation method 'rk4'"):
        simulate_unicycle([1.0], [0.0], 1.0, 0.0, 0.0, method="rk4")


def test_empty_input_gives_the_start_only():
    for method in METHODS:
        traj = simulate_unicycle([], [], 1.0, 3.0, 4.0, method=method)
        assert traj.t.tolist() == [0.0] and (traj.x[0], traj.y[0]) == (3.0, 4.0) and traj.heading_resets == 0
