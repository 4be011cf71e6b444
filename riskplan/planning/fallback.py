"""The safe fallback every planner returns when nothing qualifies: brake along the path."""

from __future__ import annotations

import numpy as np

from riskplan.planning.tracking import longitudinal_room, pure_pursuit_steering_rate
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
        v = state[2]
        s = float(road.project(state[None, :2])[0][0])
        v_delta = pure_pursuit_steering_rate(state, road, s, params=params)
        a = -min(decel, params.a_max * longitudinal_room(state, params), v / dt)
        u = np.array([a, v_delta])
        nxt = rk4_step(state, u, dt, params)
        nxt[2] = max(nxt[2], 0.0)
        states.append(nxt)
        controls.append(u)
        state = nxt
    return Trajectory(np.array(states), np.array(controls), dt)
