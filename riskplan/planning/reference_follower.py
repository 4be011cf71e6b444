"""The sanity baseline: follow the reference path at the reference speed, brake for a leader.

Steering by pure pursuit on the reference path, speed by the Intelligent Driver Model towards
the road's reference velocity, with the closest predicted obstacle in the ego's corridor as the
leader. The 3 s plan is a closed-loop rollout of this controller through the vehicle model
(RK4), with every control clipped to the vehicle limits, so it is executable by construction.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from riskplan.planning.tracking import longitudinal_room, pure_pursuit_steering_rate
from riskplan.types import Observation, PlanResult, Trajectory
from riskplan.vehicle.limits import available_acceleration
from riskplan.vehicle.model import rk4_step
from riskplan.vehicle.params import BMW_320I, VehicleParams


@dataclass(frozen=True)
class FollowerConfig:
    """Controller gains (IDM: Treiber et al. 2000 typical urban values).

    Attributes
    ----------
    a_comfort : IDM maximum acceleration [m/s^2]
    b_comfort : IDM comfortable deceleration [m/s^2]
    gap_min : IDM standstill gap [m]
    headway : IDM time headway [s]
    lookahead_min, lookahead_gain : pure-pursuit lookahead = min + gain * v [m], [s]
    steer_response : time constant of the steering-rate command [s]
    corridor_margin : lateral margin added to the half widths for the leader corridor [m]
    horizon_steps : plan length [steps] (paper T = 3 s at 0.1 s)
    lat_acc_fraction : fraction of a_lat_max the steering may use
    """

    a_comfort: float = 2.0
    b_comfort: float = 3.0
    gap_min: float = 4.0
    headway: float = 1.5
    lookahead_min: float = 4.0
    lookahead_gain: float = 0.8
    steer_response: float = 0.3
    corridor_margin: float = 0.5
    horizon_steps: int = 30
    lat_acc_fraction: float = 0.9


class ReferenceFollower:
    """Pure pursuit + IDM planner (planner name ``follow``)."""

    name = "follow"

    def __init__(self, config: FollowerConfig = FollowerConfig(), params: VehicleParams = BMW_320I) -> None:
        self.config = config
        self.params = params

    def reset(self, scenario) -> None:
        self._road = scenario.road

    def _leader_gap(self, obs: Observation, s_ego: float, d_ego: float, v_ego: float) -> tuple[float, float]:
        """Gap to the leader along the path [m] and its speed along the path [m/s]."""
        pred = obs.predictions
        road = obs.road
        if pred.n_obstacles == 0:
            return math.inf, 0.0
        s, d = road.project(pred.xy)  # (M, K)
        half = 0.5 * (self.params.width + pred.size[:, 1])[:, None] + self.config.corridor_margin
        in_corr = (np.abs(d - d_ego) < half) & pred.valid & (s > s_ego)
        if not in_corr.any():
            return math.inf, 0.0
        length_gap = 0.5 * (self.params.length + pred.size[:, 0])[:, None]
        center_s = s_ego + self.params.rear_axle_to_center
        gaps = np.where(in_corr, s - center_s - length_gap, np.inf)
        # an obstacle entering the corridor later is treated as standing where it enters
        j = int(np.argmin(gaps.min(axis=1)))
        k = int(np.argmin(gaps[j]))
        speed = 0.0
        if k == 0 and pred.n_steps > 1 and in_corr[j, 1]:
            speed = max((s[j, 1] - s[j, 0]) / obs.dt, 0.0)
        return float(gaps[j, k]), speed

    def _control(self, state: np.ndarray, gap: float, v_lead: float) -> np.ndarray:
        cfg, p = self.config, self.params
        road = self._road
        v = state[2]
        s_ego = float(road.project(state[None, :2])[0][0])
        v0 = max(float(road.velocity_at(s_ego)), 0.1)
        s_star = cfg.gap_min + v * cfg.headway + v * (v - v_lead) / (2.0 * math.sqrt(cfg.a_comfort * cfg.b_comfort))
        a = cfg.a_comfort * (1.0 - (v / v0) ** 4 - (max(s_star, 0.0) / max(gap, 0.1)) ** 2)
        v_delta = pure_pursuit_steering_rate(state, road, s_ego, cfg.lookahead_min, cfg.lookahead_gain,
                                             cfg.lat_acc_fraction, cfg.steer_response, p)
        room = longitudinal_room(state, p)
        a = float(np.clip(a, -p.a_max * room, float(available_acceleration(v, p)) * room))
        return np.array([a, v_delta])

    def plan(self, obs: Observation) -> PlanResult:
        t0 = time.perf_counter()
        dt = obs.dt
        state = np.asarray(obs.ego, float).copy()
        s_ego, d_ego = obs.road.project(state[None, :2])
        gap, v_lead = self._leader_gap(obs, float(s_ego[0]), float(d_ego[0]), float(state[2]))
        states, controls = [state], []
        for _ in range(self.config.horizon_steps):
            u = self._control(state, gap, v_lead)
            if state[2] + u[0] * dt < 0.0:  # stop exactly at standstill, never reverse
                u[0] = -state[2] / dt
            nxt = rk4_step(state, u, dt, self.params)
            nxt[2] = max(nxt[2], 0.0)
            gap -= max(state[2] - v_lead, 0.0) * dt if math.isfinite(gap) else 0.0
            states.append(nxt)
            controls.append(u)
            state = nxt
        traj = Trajectory(np.array(states), np.array(controls), dt)
        return PlanResult(traj, "ok", False, {"total": time.perf_counter() - t0}, {"candidates": 1})
