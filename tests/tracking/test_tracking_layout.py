"""The tracking MILP's split into modules (issue 24): the public names stay importable from
``tlnav_lib.tracking.milp``, the helpers shared with the STL MILP are public, a TrackingResult
carries one :class:`~tlnav_lib.vehicle.trajectory.Trajectory`, and the controller is checked once.
All fast: the tracks below are tasks done at the start (no solve)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from tlnav_lib import paper_scenario
from tlnav_lib.errors import ConfigError
from tlnav_lib.tracking import milp, results, settings, tracker
from tlnav_lib.vehicle.trajectory import Trajectory


def test_milp_re_exports_the_public_names_of_the_split():
    assert milp.MilpSettings is settings.MilpSettings
    assert milp.HIGHS_DEFAULTS is settings.HIGHS_DEFAULTS and milp.MODES is settings.MODES
    assert milp.TrackingResult is results.TrackingResult
    assert milp.TrackingSizes is results.TrackingSizes and milp.TrackingTimings is results.TrackingTimings
    assert milp.Tracker is tracker.Tracker
    for name in milp.__all__:
        assert getattr(milp, name) is not None


def test_shared_helpers_are_public():
    from tlnav_lib.tracking.highs import highs_session
    from tlnav_lib.vehicle.dynamics import simulate_inputs

    with highs_session():
        pass
    X = np.zeros((3, 4))
    U = np.array([[1.0, 1e-9], [-1.0, 0.0]])  # 1e-9: solver round-off, dropped
    uni = simulate_inputs(X, U, SimpleNamespace(dt=1.0))
    assert uni.heading_resets == 0 and abs(float(uni.x[-1]) - 1.0) < 1e-9


def _at_rest(controller):
    sc = paper_scenario("simple")
    return milp.track(sc.grid_map, np.array([sc.start]), start=sc.start, controller=controller)


def test_tracking_result_carries_one_trajectory():
    res = _at_rest(paper_scenario("simple").controller)
    tr = res.trajectory
    assert isinstance(tr, Trajectory)
    for k in ("t", "x", "y", "vx", "vy", "ax", "ay"):
        assert getattr(res, k) is getattr(tr, k)
    assert res.positions.shape == (1, 2) and np.array_equal(res.positions, tr.positions)
    assert "x" not in {f.name for f in dataclasses.fields(res)}
    with pytest.raises(AttributeError):
        res.x = np.zeros(1)  # type: ignore[misc]  # read-only


def test_controller_is_converted_once_and_refused_by_type():
    sc = paper_scenario("simple")
    c = sc.controller
    like = SimpleNamespace(dt=c.dt, u_max=c.u_max, v_max=c.v_max, rho_min=c.rho_min, q1=c.q1, q2=c.q2)
    assert _at_rest(like).J == _at_rest(c).J == 0.0
    with pytest.raises(ConfigError, match="must be a ControllerSettings.*got int:"):
        _at_rest(5)
