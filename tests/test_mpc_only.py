"""The mpc-only variant: executable plans, and the risk term pushes it away from an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.planning.mpc_only import MpcOnlyConfig, MpcOnlyPlanner
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.types import Observation
from riskplan.vehicle import check_limits


@pytest.fixture(scope="module")
def planner():
    return MpcOnlyPlanner()


def _obs(tmp_path, **kw):
    from synthetic import straight_road_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", **kw))
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)
    return sc, Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)


def test_free_road_plan_is_executable_and_follows_the_lane(tmp_path, planner):
    sc, obs = _obs(tmp_path)
    res = planner.plan(obs)
    assert not res.fallback, res.status
    traj = res.trajectory
    assert check_limits(traj.states, traj.controls).ok
    np.testing.assert_allclose(traj.states[0], sc.ego_initial)
    assert np.max(np.abs(traj.y)) < 0.3


def test_risk_term_moves_the_plan_away_from_a_close_obstacle(tmp_path):
    # a parked car slightly to the right of the lane centre, 25 m ahead
    sc, obs = _obs(tmp_path, static_obstacles=[(38.0, -1.2)])
    with_risk = MpcOnlyPlanner().plan(obs)
    no_risk = MpcOnlyPlanner(MpcOnlyConfig(w_coll=0.0)).plan(obs)
    assert not with_risk.fallback and not no_risk.fallback
    k = np.argmin(np.abs(with_risk.trajectory.x + 1.42 - 38.0))
    assert with_risk.trajectory.y[k] > no_risk.trajectory.y[k] + 0.05


def test_iteration_limit_exits_are_not_success_and_give_the_risk_checked_fallback(tmp_path):
    # one SQP iteration per round cannot converge from the reference-path guess near an obstacle
    sc, obs = _obs(tmp_path, static_obstacles=[(38.0, -1.2)])
    res = MpcOnlyPlanner(MpcOnlyConfig(sqp_iterations=1)).plan(obs)
    assert res.fallback and "acados status 2" in res.status and "risk-checked" in res.status
    assert res.counts["candidates"] == 0 and res.counts["fallback_options"] >= 2
    assert check_limits(res.trajectory.states, res.trajectory.controls).ok


def test_warm_start_uses_the_shifted_previous_plan(tmp_path, planner):
    sc, obs = _obs(tmp_path)
    planner.reset(sc)
    first = planner.plan(obs)
    nxt = Observation(1, first.trajectory.states[1].copy(), obs.predictions, sc.road, sc.dt)
    states, controls = planner._initial_guess(nxt, nxt.ego)
    np.testing.assert_allclose(controls[:-1], first.trajectory.controls[1:])
    np.testing.assert_allclose(states[:-1], first.trajectory.states[1:], atol=1e-9)
    assert not planner.plan(nxt).fallback


def test_stage_io_setters_solve_as_the_acados_wrapper(tmp_path):
    """StageIO.set_params / set_rows / get_rows (direct C calls) give the solve of AcadosOcpSolver's own
    set / get, stage by stage (the planner uses the former)."""
    from riskplan.planning.mpc_only import N_PARAM

    sc, obs = _obs(tmp_path, static_obstacles=[(38.0, -1.2)])
    pl = MpcOnlyPlanner()
    s, io_ = pl._solver, pl._io
    n = pl.config.horizon_steps
    ego = np.asarray(obs.ego, float)
    states, controls = pl._initial_guess(obs, ego)
    par = pl._stage_params(states, obs.road)
    rng = np.random.default_rng(3)
    par[:, 6] = 1e-3 * rng.random(n + 1)  # a risk linearisation of some size
    par[:, 7:9] = 1e-3 * rng.standard_normal((n + 1, 2))
    par[:, 9:11] = states[:, :2]
    assert par.shape == (n + 1, N_PARAM)

    def solve(direct: bool) -> tuple[int, np.ndarray, np.ndarray]:
        s.reset()
        s.set(0, "lbx", ego)
        s.set(0, "ubx", ego)
        if direct:
            io_.set_params(np.ascontiguousarray(par))
            io_.set_rows(b"x", np.ascontiguousarray(states))
            io_.set_rows(b"u", np.ascontiguousarray(controls[:n]))
        else:
            for k in range(n + 1):
                s.set(k, "p", par[k])
                s.set(k, "x", states[k])
                if k < n:
                    s.set(k, "u", controls[k])
        status = s.solve()
        u = np.empty((n, 2))
        if direct:
            io_.get_rows(b"u", u)
        else:
            u = np.array([s.get(k, "u") for k in range(n)])
        x = np.array([s.get(k, "x") for k in range(n + 1)])
        return status, x, u

    st_a, x_a, u_a = solve(direct=False)
    st_b, x_b, u_b = solve(direct=True)
    assert st_a == st_b
    np.testing.assert_array_equal(u_a, u_b)
    np.testing.assert_array_equal(x_a, x_b)
    # the parameters reached the solver: other ones give another solution
    par[:, 3] += 2.0  # the reference speed
    st_c, x_c, _ = solve(direct=True)
    assert np.max(np.abs(x_c - x_a)) > 1e-6
