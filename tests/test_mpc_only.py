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
