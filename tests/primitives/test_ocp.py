"""Minimum-jerk OCP: exact cases, constraints, dropped failures, fatrop vs IPOPT."""

import numpy as np
import pytest

from riskplan.primitives.domain import DEFAULT_DOMAIN
from riskplan.primitives.ocp import (
    STATUS_OK,
    STATUS_RECHECK_FAILED,
    OCPConfig,
    recheck,
    solve_min_jerk,
)
from riskplan.vehicle.limits import check_limits
from riskplan.vehicle.model import rollout


@pytest.mark.parametrize("solver", ["fatrop", "ipopt"])
def test_straight_constant_speed_is_exact(solver):
    v = 12.0
    q = np.array([0, 0, 0, v, 0, 3.0 * v, 0, 0])
    r = solve_min_jerk(q, solver)
    assert r.status == STATUS_OK
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(r.states[:, 0], v * t, atol=1e-6)
    np.testing.assert_allclose(r.states[:, 1:], np.tile([0, v, 0, 0], (31, 1)), atol=1e-6)
    np.testing.assert_allclose(r.controls, 0, atol=1e-6)
    assert r.cost < 1e-10


def test_start_from_standstill_turn():
    r = solve_min_jerk(np.array([0, 0, 0, 0.0, 0.0, 8.0, 4.0, 0.9]))
    assert r.ok
    assert r.states[:, 2].min() >= -1e-6


def test_solutions_satisfy_bounds_and_constraints():
    cfg = OCPConfig()
    qs = DEFAULT_DOMAIN.sample(12, np.random.default_rng(11))
    n_ok = 0
    for q in qs:
        r = solve_min_jerk(q, "fatrop")
        if not r.ok:
            continue
        n_ok += 1
        # independent re-simulation with the numpy model (the returned states are it)
        sim = rollout(np.array([0, 0, q[3], q[4], 0]), r.controls, cfg.dt)
        np.testing.assert_allclose(sim, r.states, atol=1e-9)
        assert check_limits(r.states, r.controls, tol=1e-5).ok
        np.testing.assert_allclose(r.states[-1, [0, 1, 4]], q[[5, 6, 7]], atol=1e-4)
        np.testing.assert_allclose(r.states[0], [0, 0, q[3], q[4], 0], atol=1e-9)
        assert np.abs(np.diff(r.controls[:, 0])).max() <= cfg.vehicle.jerk_max * cfg.dt + 1e-5
        np.testing.assert_allclose(r.controls[-1], 0, atol=1e-6)
    assert n_ok >= 8


def test_general_start_pose_is_a_rigid_transform():
    q = np.array([0, 0, 0, 8.0, 0.05, 20.0, 3.0, 0.3])
    a = solve_min_jerk(q)
    th = 0.7
    c, s = np.cos(th), np.sin(th)
    q2 = np.array([5.0, -2.0, th, 8.0, 0.05, 5.0 + c * 20 - s * 3, -2.0 + s * 20 + c * 3, th + 0.3])
    b = solve_min_jerk(q2)
    assert a.ok and b.ok
    np.testing.assert_allclose(b.states[:, 0], 5 + c * a.states[:, 0] - s * a.states[:, 1], atol=1e-5)
    np.testing.assert_allclose(b.states[:, 4], th + a.states[:, 4], atol=1e-6)


def test_infeasible_goal_is_reported_failed():
    # 40 m sideways at 3 m ahead from 20 m/s: impossible
    r = solve_min_jerk(np.array([0, 0, 0, 20.0, 0, 3.0, 40.0, 0]))
    assert not r.ok


def test_recheck_rejects_tampered_solution():
    q = np.array([0, 0, 0, 10.0, 0, 32.0, 1.0, 0.05])
    r = solve_min_jerk(q)
    assert r.ok
    ok, _ = recheck(q[3:], r.states, r.controls, OCPConfig())
    assert ok
    bad = r.controls.copy()
    bad[5, 1] = 0.5  # beyond the steering-rate bound 0.4
    ok, _ = recheck(q[3:], r.states, bad, OCPConfig())
    assert not ok


def test_recheck_failure_is_reported_with_its_status():
    # a goal tolerance no real solve meets: the solver succeeds, the re-check must refuse it
    q = np.array([0, 0, 0, 10.0, 0, 32.0, 1.0, 0.05])
    r = solve_min_jerk(q, cfg=OCPConfig(goal_tol=-1.0))
    assert r.status == STATUS_RECHECK_FAILED
    assert not r.ok


def test_terminal_steering_and_acceleration_are_zero_as_the_reference():
    qs = DEFAULT_DOMAIN.sample(10, np.random.default_rng(21))
    n_ok = 0
    for q in qs:
        r = solve_min_jerk(q)
        if not r.ok:
            continue
        n_ok += 1
        assert abs(r.states[-1, 3]) <= 1e-4  # delta(T) = 0
        np.testing.assert_allclose(r.controls[-1], 0, atol=1e-6)  # a(T) = 0, v_delta(T) = 0
    assert n_ok >= 5
    # the first OCP (delta(T) free) ends with a non-zero steering angle on a turning goal
    q = np.array([0, 0, 0, 6.0, 0.0, 15.0, 3.0, 0.6])
    free = solve_min_jerk(q, cfg=OCPConfig(terminal_steering_zero=False))
    fixed = solve_min_jerk(q)
    assert free.ok and fixed.ok
    assert abs(free.states[-1, 3]) > 1e-2 and abs(fixed.states[-1, 3]) <= 1e-4


def test_cost_is_the_reference_weighting():
    """Oracle: the reported optimum equals j_long^2 / 10 + j_lat^2 / 0.16 summed in numpy."""
    cfg = OCPConfig()
    assert cfg.w_lat == pytest.approx(1 / 0.16) and cfg.w_long == pytest.approx(0.1)
    q = np.array([0, 0, 0, 9.0, 0.05, 25.0, 2.5, 0.2])
    r = solve_min_jerk(q)
    assert r.ok
    x, u, dt, wb = r.states, r.controls, cfg.dt, cfg.vehicle.wheelbase
    a_lat = x[:, 2] ** 2 * np.tan(x[:, 3]) / wb
    a_prev = np.concatenate([[u[0, 0]], u[:-1, 0]])  # a_prev_0 is free: the optimum sets it to a_0
    j_long = (u[:, 0] - a_prev) / dt
    j_lat = np.diff(a_lat) / dt
    ref = np.sum(dt * (j_long**2 / 10 + j_lat**2 / 0.16))
    assert r.cost == pytest.approx(ref, rel=1e-4, abs=1e-8)


def test_fatrop_matches_ipopt():
    qs = DEFAULT_DOMAIN.sample(8, np.random.default_rng(5))
    compared = 0
    for q in qs:
        a = solve_min_jerk(q, "fatrop")
        b = solve_min_jerk(q, "ipopt")
        if a.ok and b.ok:
            compared += 1
            np.testing.assert_allclose(a.states, b.states, atol=1e-4)
            assert abs(a.cost - b.cost) <= 1e-6 * max(1.0, abs(b.cost))
    assert compared >= 5
    # a boundary condition both solve: they must agree (not only when both happen to succeed)
    q = np.array([0, 0, 0, 10.0, 0, 32.0, 1.0, 0.05])
    a, b = solve_min_jerk(q, "fatrop"), solve_min_jerk(q, "ipopt")
    assert a.ok and b.ok
    np.testing.assert_allclose(a.states, b.states, atol=1e-4)


def test_bad_q_raises():
    with pytest.raises(ValueError):
        solve_min_jerk(np.array([0, 0, 0, np.nan, 0, 1, 0, 0]))
    with pytest.raises(ValueError):
        solve_min_jerk(np.zeros(7))


@pytest.mark.slow
def test_jit_compiled_ocp_gives_the_virtual_machines_solutions(tmp_path, monkeypatch):
    """``jit=True`` (casadi's JIT through the C compiler) solves the same problems: the same status,
    iterations and optimum as casadi's virtual machine (oracle), on sampled boundary conditions;
    and it leaves no compiler files in the working directory."""
    from riskplan.primitives.domain import Domain

    monkeypatch.chdir(tmp_path)

    q = Domain().sample(12, np.random.default_rng(21))
    for qi in q:
        a = solve_min_jerk(qi, "fatrop")
        b = solve_min_jerk(qi, "fatrop", jit=True)
        assert a.status == b.status and a.iterations == b.iterations
        if a.ok:
            np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-9)
    assert not list(tmp_path.iterdir())
