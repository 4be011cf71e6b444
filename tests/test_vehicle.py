"""Vehicle model and limits against closed forms, and the numpy / casadi twins against each other."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.vehicle import BMW_320I, check_limits, combined_acceleration, dynamics, rk4_step, rollout
from riskplan.vehicle.limits import available_acceleration, casadi_combined_acceleration
from riskplan.vehicle.model import casadi_dynamics, casadi_rk4_step

P = BMW_320I


def test_straight_line_constant_acceleration_is_exact():
    x0 = np.array([1.0, -2.0, 5.0, 0.0, 0.3])
    u = np.tile([1.5, 0.0], (30, 1))
    traj = rollout(x0, u, 0.1)
    t = np.arange(31) * 0.1
    dist = 5.0 * t + 0.75 * t**2
    np.testing.assert_allclose(traj[:, 0], 1.0 + dist * np.cos(0.3), atol=1e-12)
    np.testing.assert_allclose(traj[:, 1], -2.0 + dist * np.sin(0.3), atol=1e-12)
    np.testing.assert_allclose(traj[:, 2], 5.0 + 1.5 * t, atol=1e-12)


def test_constant_curvature_follows_the_circle():
    delta, v = 0.2, 8.0
    radius = P.wheelbase / np.tan(delta)
    traj = rollout(np.array([0.0, 0.0, v, delta, 0.0]), np.zeros((30, 2)), 0.1)
    t = np.arange(31) * 0.1
    th = v * t / radius
    np.testing.assert_allclose(traj[:, 4], th, atol=1e-12)
    np.testing.assert_allclose(traj[:, 0], radius * np.sin(th), atol=2e-6)
    np.testing.assert_allclose(traj[:, 1], radius * (1 - np.cos(th)), atol=2e-6)


@pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
def test_batch_shapes_match_single_rollouts(batch):
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=batch + (5,)) * [5, 5, 1, 0.1, 1] + [0, 0, 10, 0, 0]
    u = rng.normal(size=batch + (7, 2)) * [1.0, 0.1]
    out = rollout(x0, u, 0.1)
    assert out.shape == batch + (8, 5)
    flat_x0, flat_u = x0.reshape(-1, 5), u.reshape(-1, 7, 2)
    for i in range(flat_x0.shape[0]):
        np.testing.assert_allclose(out.reshape(-1, 8, 5)[i], rollout(flat_x0[i], flat_u[i], 0.1), atol=1e-14)


def test_numpy_and_casadi_twins_agree():
    import casadi as ca

    xs, us = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    f = ca.Function("f", [xs, us], [casadi_dynamics(xs, us)])
    step = ca.Function("s", [xs, us], [casadi_rk4_step(xs, us, 0.1)])
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = rng.normal(size=5) * [10, 10, 5, 0.3, 2] + [0, 0, 10, 0, 0]
        u = rng.normal(size=2)
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), dynamics(x, u), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(np.asarray(step(x, u)).ravel(), rk4_step(x, u, 0.1), rtol=1e-13, atol=1e-12)


def test_combined_acceleration_at_known_points():
    # on the ellipse: full braking, full acceleration below and above v_s, full lateral load
    assert combined_acceleration(5.0, 0.0, -P.a_max) == pytest.approx(0.0, abs=1e-14)
    assert combined_acceleration(5.0, 0.0, P.a_max) == pytest.approx(0.0, abs=1e-14)
    assert combined_acceleration(2 * P.v_switch, 0.0, P.a_max / 2) == pytest.approx(0.0, abs=1e-14)
    v = 10.0
    delta = np.arctan(P.a_lat_max * P.wheelbase / v**2)
    assert combined_acceleration(v, delta, 0.0) == pytest.approx(0.0, abs=1e-12)
    # inside / outside
    assert combined_acceleration(5.0, 0.0, 0.0) == pytest.approx(-1.0)
    assert combined_acceleration(2 * P.v_switch, 0.0, 0.6 * P.a_max) > 0
    # 45 degrees on the ellipse below v_s
    a = P.a_max / np.sqrt(2)
    delta = np.arctan(P.a_lat_max / np.sqrt(2) * P.wheelbase / v**2)
    assert combined_acceleration(v, delta, -a) == pytest.approx(0.0, abs=1e-12)
    assert available_acceleration(3 * P.v_switch) == pytest.approx(P.a_max / 3)


def test_casadi_constraint_twin_agrees():
    import casadi as ca

    v, d, a = ca.SX.sym("v"), ca.SX.sym("d"), ca.SX.sym("a")
    f = ca.Function("c", [v, d, a], [casadi_combined_acceleration(v, d, a)])
    rng = np.random.default_rng(2)
    for _ in range(100):
        vv, dd, aa = rng.uniform(0, 28), rng.uniform(-0.9, 0.9), rng.uniform(-12, 12)
        assert float(f(vv, dd, aa)) == pytest.approx(float(combined_acceleration(vv, dd, aa)), rel=1e-12)


def test_check_limits_flags_each_violation():
    states = np.tile([0.0, 0.0, 10.0, 0.0, 0.0], (4, 1))
    controls = np.zeros((3, 2))
    assert check_limits(states, controls).ok
    bad = states.copy()
    bad[2, 3] = 1.0
    assert check_limits(bad, controls).steering
    c = controls.copy()
    c[1, 1] = 0.5
    assert check_limits(states, c).steering_rate
    c = controls.copy()
    c[0, 0] = 11.0  # above a_max v_s / v at 10 m/s
    rep = check_limits(states, c)
    assert rep.acceleration and rep.combined and not rep.ok
    fast = states.copy()
    fast[:, 2] = 30.0
    assert check_limits(fast, controls).velocity


def test_params_validation():
    from riskplan.vehicle import VehicleParams

    with pytest.raises(ValueError, match="wheelbase"):
        VehicleParams(wheelbase=-1.0)


def test_single_trajectory_fast_path_matches_the_batched_scheme():
    rng = np.random.default_rng(3)
    x0 = np.array([1.0, 2.0, 9.0, 0.1, 0.4])
    u = rng.normal(size=(30, 2)) * [1.0, 0.1]
    batched = rollout(x0[None], u[None], 0.1)[0]
    np.testing.assert_allclose(rollout(x0, u, 0.1), batched, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(rollout(x0, u, 0.1, substeps=3), rollout(x0[None], u[None], 0.1, substeps=3)[0],
                               rtol=1e-13, atol=1e-12)
