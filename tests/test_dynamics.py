"""Double integrator ZOH, feedback linearization and the unicycle simulation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import expm

from tlnav_lib.dynamics import (
    accelerations_from_unicycle, continuous_double_integrator, feedback_linearize, linear_rollout,
    simulate_unicycle, zoh_double_integrator,
)
from tlnav_lib.errors import TlnavError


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


def test_straight_line_acceleration_closed_form():
    # From rest facing the wrong way: the vehicle turns in place once, then p = a t²/2 exactly.
    a = np.array([0.6, -0.8])
    K, dt = 5, 1.0
    traj = simulate_unicycle(np.full(K, a[0]), np.full(K, a[1]), dt, 2.0, 3.0, theta0=2.0)
    t = traj.t
    np.testing.assert_allclose(traj.x, 2.0 + 0.5 * a[0] * t**2, atol=1e-7)
    np.testing.assert_allclose(traj.y, 3.0 + 0.5 * a[1] * t**2, atol=1e-7)
    np.testing.assert_allclose(traj.v, np.linalg.norm(a) * t, atol=1e-7)
    assert traj.heading_resets == 1
    assert traj.max_deviation < 1e-7


def test_zero_input_straight_line_and_turn_rate_law():
    # Zero input keeps the speed; a sideways command v²/R asks for the turn rate v/R of a circle of radius R.
    v, R, dt = 2.0, 5.0, 0.05
    K = 200
    traj = simulate_unicycle(np.zeros(K), np.zeros(K), dt, 0.0, 0.0, theta0=0.0, v0=v)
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


def test_smooth_inputs_small_deviation():
    # MILP-like inputs (dt = 1 s, |a| <= 1 m/s^2) from a smooth reference: the unicycle follows the
    # linear model to integration accuracy because the linearization is exact away from v = 0.
    dt, K = 1.0, 60
    t = dt * np.arange(K)
    ax = np.clip(0.4 * np.cos(0.15 * t), -1, 1)
    ay = np.clip(0.4 * np.sin(0.15 * t) + 0.1, -1, 1)
    traj = simulate_unicycle(ax, ay, dt, 5.0, 5.0, substeps=5)
    assert traj.max_deviation < 1e-5
    assert traj.deviation.shape == (K + 1,)
    assert traj.t.shape == (K * 5 + 1,)
    np.testing.assert_allclose(traj.t[traj.sample_index], dt * np.arange(K + 1))
    # speed = norm of linear model's velocity at the samples
    np.testing.assert_allclose(np.abs(traj.v[traj.sample_index]),
                               np.hypot(traj.linear_states[:, 2], traj.linear_states[:, 3]), atol=1e-5)


def test_stop_and_reverse_goes_through_the_singularity():
    # Accelerate east, brake to a stop, then accelerate north: passes v = 0 at t = 2 s.
    ax = np.array([1.0, -1.0, 0.0, 0.0])
    ay = np.array([0.0, 0.0, 1.0, 1.0])
    traj = simulate_unicycle(ax, ay, 1.0, 0.0, 0.0, theta0=0.0)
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


def test_braking_then_reversing_needs_no_turn():
    traj = simulate_unicycle([1.0, -1.0, -1.0], [0.0, 0.0, 0.0], 1.0, 0.0, 0.0, theta0=0.0)
    assert traj.heading_resets == 0
    assert traj.v[-1] == pytest.approx(-1.0, abs=1e-9)  # driving backwards
    assert traj.max_deviation < 1e-9


def test_regression_braking_to_rest_at_interval_end_does_not_stall():
    # Braking along the heading to v = 0 exactly at a sample boundary used to re-fire the
    # slow-down event forever; then a sideways command needs exactly one turn in place.
    traj = simulate_unicycle([1.0, -1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, -1.0], 1.0, 0.0, 0.0)
    assert traj.heading_resets == 1
    assert traj.max_deviation < 1e-6
    # east: 0.5 m + 0.5 m braking to rest; north: 0.5 m, 1 m coasting, 0.5 m braking to rest
    assert (traj.x[-1], traj.y[-1]) == (pytest.approx(1.0, abs=1e-6), pytest.approx(2.0, abs=1e-6))
    assert abs(traj.v[-1]) < 1e-6
