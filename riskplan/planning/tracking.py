"""Path tracking shared by the reference follower and the braking fallback: pure-pursuit
steering and the room the acceleration ellipse leaves for longitudinal acceleration."""

from __future__ import annotations

import math

import numpy as np

from riskplan.geometry import wrap_angle
from riskplan.vehicle.limits import available_acceleration
from riskplan.vehicle.model import rk4_step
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


def track_states(ref: np.ndarray, dt: float, params: VehicleParams = BMW_320I, preview: float = 2.0,
                 preview_gain: float = 0.2, k_s: float = 1.0,
                 lat_acc_fraction: float = 0.98) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop rollout of the vehicle model tracking reference state sequences.

    A network primitive's finite-difference controls break the steering-rate limit in many
    cycles (its steering angle is accurate to a few hundredths of a radian, not smooth to the
    step), and driven open loop they drift by about a metre over 3 s. This tracker follows the
    reference instead, with every control clipped to the vehicle limits, so that the rollout is
    executable by construction and stays close to the reference (network primitives within the
    limits, 2026-12-24: median 4 cm, p95 0.20 m largest distance over 3 s, against 14 cm and
    0.63 m open loop; the defaults are the best of a sweep of preview 2-6 m, gain 0.2-0.5 s,
    ``k_s`` 1-2). Feedforward from the
    reference's own controls, a speed set to the next reference speed plus ``k_s`` times the
    longitudinal position error, and a curvature of the reference plus a critically damped
    correction of the lateral and heading errors over the preview distance
    ``l = preview + preview_gain * v`` (``kappa = kappa_ref + e_lat / l^2 + 2 e_theta / l``, the
    kinematic model's error dynamics in arc length ``e'' + 2 e' / l + e / l^2 = 0``).

    Parameters
    ----------
    ref : (K, N + 1, 5) reference states [x, y, v, delta, theta] (rear axle); the rollouts start
        at ``ref[:, 0]``
    dt : step [s]
    preview, preview_gain : preview distance l = preview + preview_gain * v [m], [s]
    k_s : gain of the longitudinal position error [1/s^2]
    lat_acc_fraction : share of a_lat_max the steering angle may use

    Returns
    -------
    states : (K, N + 1, 5) the rollout (RK4, controls held over each step)
    controls : (K, N, 2) [a, v_delta], within the acceleration, steering-rate, speed and
        combined-acceleration limits wherever the start state is within them
    """
    ref = np.asarray(ref, dtype=float)
    k, n1 = ref.shape[0], ref.shape[1]
    states = np.empty((k, n1, 5))
    controls = np.empty((k, n1 - 1, 2))
    s = ref[:, 0].copy()
    states[:, 0] = s
    p = params
    for i in range(n1 - 1):
        x, y, v, delta, theta = s.T
        c, sn = np.cos(theta), np.sin(theta)
        dx, dy = ref[:, i, 0] - x, ref[:, i, 1] - y
        e_lon, e_lat = c * dx + sn * dy, -sn * dx + c * dy
        e_th = wrap_angle(ref[:, i, 4] - theta)
        # longitudinal: the next reference speed, corrected by the position error; within the
        # room the lateral load of the current state leaves (combined-acceleration ellipse)
        room = longitudinal_room_batch(s, p)
        a = (ref[:, i + 1, 2] - v) / dt + k_s * e_lon
        a = np.clip(a, -p.a_max * room, available_acceleration(v, p) * room)
        a = np.clip(a, (p.v_min - v) / dt, (p.v_max - v) / dt)
        v_next = v + a * dt
        # lateral: reference curvature plus the damped error correction, within the lateral
        # acceleration at the next speed, the steering limit and the steering-rate limit
        ell = preview + preview_gain * v
        kappa = np.tan(ref[:, i + 1, 3]) / p.wheelbase + e_lat / (ell * ell) + 2.0 * e_th / ell
        tan_lim = lat_acc_fraction * p.a_lat_max * p.wheelbase / np.maximum(v_next * v_next, 1e-6)
        d_lim = np.minimum(p.delta_max, np.arctan(tan_lim))
        d_des = np.clip(np.arctan(p.wheelbase * kappa), -d_lim, d_lim)
        rate = np.clip((d_des - delta) / dt, -p.v_delta_max, p.v_delta_max)
        u = np.stack([a, rate], -1)
        s = rk4_step(s, u, dt, p)
        controls[:, i] = u
        states[:, i + 1] = s
    return states, controls
