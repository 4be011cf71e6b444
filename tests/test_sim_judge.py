"""The judge's four outcomes on crafted CommonRoad scenarios, with scripted planners."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim import SimConfig, simulate
from riskplan.types import PlanResult, Trajectory
from riskplan.vehicle.model import rollout


class Scripted:
    """Applies a fixed control (a, v_delta) from the observed state, through the vehicle model."""

    def __init__(self, a: float = 0.0, v_delta: float = 0.0, name: str = "scripted") -> None:
        self.u = np.array([a, v_delta])
        self.name = name

    def reset(self, scenario) -> None:
        pass

    def plan(self, obs) -> PlanResult:
        controls = np.tile(self.u, (30, 1))
        if obs.ego[2] + self.u[0] * 3.0 < 0:  # brake to standstill, then hold
            controls[:, 0] = 0.0
            n = int(obs.ego[2] / -self.u[0] / obs.dt)
            controls[:n, 0] = self.u[0]
            if n < 30:
                controls[n, 0] = -(obs.ego[2] + self.u[0] * n * obs.dt) / obs.dt
        states = rollout(obs.ego, controls, obs.dt)
        return PlanResult(Trajectory(states, controls, obs.dt))


class Raises:
    name = "raises"

    def reset(self, scenario) -> None:
        pass

    def plan(self, obs):
        raise RuntimeError("boom")


class WrongStart(Scripted):
    def plan(self, obs):
        res = super().plan(obs)
        states = res.trajectory.states.copy()
        states[:, 0] += 5.0
        return PlanResult(Trajectory(states, res.trajectory.controls, obs.dt))


def _run(tmp_path, planner, **kw):
    from synthetic import straight_road_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", **kw))
    return sc, simulate(sc, planner, build_predictor("ground-truth"), SimConfig())


def test_success_inside_the_goal_interval(tmp_path):
    # 10 m/s from x = 10 (rear axle 8.6): the goal box x in [145, 155] is entered at ~13 s
    sc, res = _run(tmp_path, Scripted(), goal_time=(100, 200))
    assert res.outcome == "success", res.detail
    assert 100 <= res.steps <= 200
    assert res.feasible is True


def test_collision_with_a_parked_car(tmp_path):
    sc, res = _run(tmp_path, Scripted(), static_obstacles=[(60.0, 0.0)])
    assert res.outcome == "collision" and "obstacle" in res.detail
    # front bumper (centre + 2.254) meets the parked car's rear (60 - 2.25) after ~4.5 s
    assert 40 <= res.steps <= 48


def test_collision_with_the_road_boundary(tmp_path):
    sc, res = _run(tmp_path, Scripted(v_delta=-0.2))
    assert res.outcome == "collision" and "road boundary" in res.detail


def test_time_limit_not_reached_when_standing(tmp_path):
    sc, res = _run(tmp_path, Scripted(a=-3.0), goal_time=(0, 60))
    assert res.outcome == "time_limit" and res.detail == "not reached"
    assert res.steps == sc.max_steps == 102


def test_time_limit_reached_early(tmp_path):
    # passes the goal box at ~14 s, but the interval starts at 25 s; leaves the map afterwards?
    # No: the road is 200 m long and the goal at 150 m, so drive slowly through it early instead.
    sc, res = _run(tmp_path, Scripted(), goal_time=(170, 180), length=400.0)
    assert res.outcome == "time_limit" and res.detail == "reached early"


def test_invalid_when_the_planner_raises(tmp_path):
    sc, res = _run(tmp_path, Raises())
    assert res.outcome == "invalid" and "RuntimeError: boom" in res.detail
    assert res.feasible is None


def test_invalid_when_the_plan_does_not_start_at_the_ego(tmp_path):
    sc, res = _run(tmp_path, WrongStart())
    assert res.outcome == "invalid" and "does not start" in res.detail


def test_replanning_period_replays_the_stored_plan(tmp_path):
    from synthetic import straight_road_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", goal_time=(100, 200)))
    res = simulate(sc, Scripted(), build_predictor("ground-truth"), SimConfig(replan_every=3))
    assert res.outcome == "success"
    assert len(res.plan_times) == pytest.approx(res.steps / 3, abs=1)
