"""Path tracking shared by the reference follower and the braking fallback: pure-pursuit
steering and the room the acceleration ellipse leaves for longitudinal acceleration."""

from __future__ import annotations

import math

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams


def pure_pursuit_steering_rate(state: np.ndarray, road, s_ego: float, lookahead_min: float = 4.0,
                               lookahead_gain: float = 0.8, lat_acc_fraction: float = 0.9,
                               response: float = 0.3, params: VehicleParams = BMW_320I,
                               lateral_offset: float = 0.0) -> float:
    """Steering rate [rad/s] towards the pure-pursuit angle on the reference path.

    Parameters
    ----------
    state : (5,) [x, y, v, delta, theta] (rear axle); s_ego : its arc length on ``road`` [m]
    lookahead_min, lookahead_gain : lookahead = min + gain * v [m], [s]
    lat_acc_fraction : share of a_lat_max the commanded angle may use
    response : time constant of the steering-rate command [s]
    lateral_offset : track the path shifted by this much to the left [m] (0: the path itself)
    """
    x, y, v, delta, theta = state
    lookahead = lookahead_min + lookahead_gain * v
    if lateral_offset:
        target = road.to_global(np.asarray(s_ego + lookahead), np.asarray(lateral_offset))
    else:
        target, _ = road.pose_at(s_ego + lookahead)
    alpha = math.atan2(target[1] - y, target[0] - x) - theta
    delta_des = math.atan2(2.0 * params.wheelbase * math.sin(alpha), lookahead)
    tan_lim = lat_acc_fraction * params.a_lat_max * params.wheelbase / max(v * v, 1e-6)
    delta_lim = min(params.delta_max, math.atan(tan_lim))
    delta_des = float(np.clip(delta_des, -delta_lim, delta_lim))
    return float(np.clip((delta_des - delta) / response, -params.v_delta_max, params.v_delta_max))


def longitudinal_room(state: np.ndarray, params: VehicleParams = BMW_320I) -> float:
    """Fraction (< 1) of the longitudinal limits left by the lateral load of ``state`` (5,)."""
    v, delta = state[2], state[3]
    lat = (v * v * math.tan(delta) / params.wheelbase / params.a_lat_max) ** 2
    return math.sqrt(max(0.0, 1.0 - lat)) * 0.999


def pure_pursuit_steering_rate_batch(states: np.ndarray, road, s_ego: np.ndarray, lookahead_min: float = 4.0,
                                     lookahead_gain: float = 0.8, lat_acc_fraction: float = 0.9,
                                     response: float = 0.3, params: VehicleParams = BMW_320I,
                                     lateral_offset: np.ndarray | float = 0.0) -> np.ndarray:
    """:func:`pure_pursuit_steering_rate` for a batch: states (K, 5), arc lengths (K,) [m],
    lateral offsets (K,) or scalar [m]; returns (K,) steering rates [rad/s]."""
    x, y, v, delta, theta = states.T
    lookahead = lookahead_min + lookahead_gain * v
    off = np.broadcast_to(np.asarray(lateral_offset, dtype=float), v.shape)
    target = road.to_global(s_ego + lookahead, off)
    alpha = np.arctan2(target[:, 1] - y, target[:, 0] - x) - theta
    delta_des = np.arctan2(2.0 * params.wheelbase * np.sin(alpha), lookahead)
    tan_lim = lat_acc_fraction * params.a_lat_max * params.wheelbase / np.maximum(v * v, 1e-6)
    delta_lim = np.minimum(params.delta_max, np.arctan(tan_lim))
    delta_des = np.clip(delta_des, -delta_lim, delta_lim)
    return np.clip((delta_des - delta) / response, -params.v_delta_max, params.v_delta_max)


def longitudinal_room_batch(states: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """:func:`longitudinal_room` for states (K, 5): (K,) fractions."""
    v, delta = states[:, 2], states[:, 3]
    lat = (v * v * np.tan(delta) / params.wheelbase / params.a_lat_max) ** 2
    return np.sqrt(np.maximum(0.0, 1.0 - lat)) * 0.999
