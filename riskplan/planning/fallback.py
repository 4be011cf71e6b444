"""The safe fallback every planner returns when nothing qualifies: brake along the path."""

from __future__ import annotations

import math

import numpy as np

from riskplan.types import Trajectory
from riskplan.vehicle.model import rk4_step
from riskplan.vehicle.params import BMW_320I, VehicleParams


def braking_trajectory(ego: np.ndarray, road, dt: float, n_steps: int, decel: float = 8.0,
                       params: VehicleParams = BMW_320I) -> Trajectory:
    """Brake at ``decel`` [m/s^2] to standstill while pure pursuit keeps the reference path.

    Controls are clipped to the vehicle limits (steering rate, combined acceleration), so the
    result is executable by the model.
    """
    state = np.asarray(ego, dtype=float).copy()
    states, controls = [state], []
    for _ in range(n_steps):
        v, delta, theta = state[2], state[3], state[4]
        s = float(road.project(state[None, :2])[0][0])
        look = 4.0 + 0.8 * v
        target, _ = road.pose_at(s + look)
        alpha = math.atan2(target[1] - state[1], target[0] - state[0]) - theta
        delta_des = math.atan2(2.0 * params.wheelbase * math.sin(alpha), look)
        tan_lim = 0.9 * params.a_lat_max * params.wheelbase / max(v * v, 1e-6)
        lim = min(params.delta_max, math.atan(tan_lim))
        delta_des = float(np.clip(delta_des, -lim, lim))
        v_delta = float(np.clip((delta_des - delta) / 0.3, -params.v_delta_max, params.v_delta_max))
        lat = (v * v * math.tan(delta) / params.wheelbase / params.a_lat_max) ** 2
        room = math.sqrt(max(0.0, 1.0 - lat)) * 0.999
        a = -min(decel, params.a_max * room, v / dt)
        u = np.array([a, v_delta])
        nxt = rk4_step(state, u, dt, params)
        nxt[2] = max(nxt[2], 0.0)
        states.append(nxt)
        controls.append(u)
        state = nxt
    return Trajectory(np.array(states), np.array(controls), dt)
