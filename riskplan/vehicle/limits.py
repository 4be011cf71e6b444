"""Limits of the vehicle (paper eq. const and Table "Parameters and limits").

The elliptic combined-acceleration constraint
``(a / a_bar)^2 + (theta_dot v / a_lat_max)^2 - 1 <= 0`` uses
``a_bar = a_max`` when braking and ``a_max * min(1, v_s / v)`` when accelerating. It is written
as ``max(a, 0)^2 / a_acc(v)^2 + min(a, 0)^2 / a_max^2 + ...`` which is the same function and is
continuously differentiable in ``a`` (the OCPs need that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams


def available_acceleration(v: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Maximum forward acceleration a_max * min(1, v_s / v) [m/s^2] for velocities ``v`` (...)."""
    v = np.asarray(v, dtype=float)
    return params.a_max * params.v_switch / np.maximum(v, params.v_switch)


def lateral_acceleration(v: np.ndarray, delta: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """theta_dot * v = v^2 tan(delta) / l_wb [m/s^2], shape of the broadcast inputs."""
    v = np.asarray(v, dtype=float)
    return v * v * np.tan(delta) / params.wheelbase


def combined_acceleration(v: np.ndarray, delta: np.ndarray, a: np.ndarray,
                          params: VehicleParams = BMW_320I) -> np.ndarray:
    """Left-hand side c of the combined-acceleration constraint ``c <= 0`` (...)."""
    a = np.asarray(a, dtype=float)
    a_acc = available_acceleration(v, params)
    lon = np.maximum(a, 0.0) ** 2 / a_acc**2 + np.minimum(a, 0.0) ** 2 / params.a_max**2
    lat = (lateral_acceleration(v, delta, params) / params.a_lat_max) ** 2
    return lon + lat - 1.0


def casadi_combined_acceleration(v, delta, a, params: VehicleParams = BMW_320I):
    """casadi twin of :func:`combined_acceleration` (same formula, smooth in ``a``)."""
    import casadi as ca

    a_acc = params.a_max * params.v_switch / ca.fmax(v, params.v_switch)
    lon = ca.fmax(a, 0) ** 2 / a_acc**2 + ca.fmin(a, 0) ** 2 / params.a_max**2
    lat = (v * v * ca.tan(delta) / params.wheelbase / params.a_lat_max) ** 2
    return lon + lat - 1.0


@dataclass(frozen=True)
class LimitReport:
    """Which limits a trajectory violates (each a bool array of the batch shape).

    Attributes
    ----------
    velocity, steering, steering_rate, acceleration, combined : ndarray of bool (...)
        True where the limit is violated at some step.
    max_combined : ndarray (...)
        Largest value of the combined-acceleration constraint function (<= 0 is feasible).
    """

    velocity: np.ndarray
    steering: np.ndarray
    steering_rate: np.ndarray
    acceleration: np.ndarray
    combined: np.ndarray
    max_combined: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """True where no limit is violated (...)."""
        return ~(self.velocity | self.steering | self.steering_rate | self.acceleration | self.combined)


def check_limits(states: np.ndarray, controls: np.ndarray, params: VehicleParams = BMW_320I,
                 tol: float = 1e-6) -> LimitReport:
    """Check a batch of trajectories against the vehicle limits.

    Parameters
    ----------
    states : (..., N + 1, 5) [x, y, v, delta, theta]
    controls : (..., N, 2) [a, v_delta], control k acting from state k to state k + 1
    tol : absolute tolerance on each bound

    Returns
    -------
    LimitReport with arrays of the batch shape (...)
    """
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float)
    v, delta = states[..., 2], states[..., 3]
    a, v_delta = controls[..., 0], controls[..., 1]
    vel = ((v < params.v_min - tol) | (v > params.v_max + tol)).any(-1)
    steer = (np.abs(delta) > params.delta_max + tol).any(-1)
    rate = (np.abs(v_delta) > params.v_delta_max + tol).any(-1)
    v_k = v[..., :-1]
    acc = ((a < -params.a_max - tol) | (a > available_acceleration(v_k, params) + tol)).any(-1)
    comb_values = combined_acceleration(v_k, delta[..., :-1], a, params)
    comb_max = comb_values.max(-1)
    return LimitReport(vel, steer, rate, acc, comb_max > tol, comb_max)


def casadi_combined_acceleration_smooth(v, delta, a, params: VehicleParams = BMW_320I, width: float = 0.5):
    """:func:`casadi_combined_acceleration` with max(v, v_s) replaced by a softplus upper bound.

    ``v_s + width log(1 + exp((v - v_s) / width)) >= max(v, v_s)``, so the available acceleration
    is never overestimated (the constraint is at most slightly tighter near v_s), and the function
    is twice differentiable in v; SQP solvers converge where the kink made them cycle.
    """
    import casadi as ca

    v_eff = params.v_switch + width * ca.log(1 + ca.exp((v - params.v_switch) / width))
    a_acc = params.a_max * params.v_switch / v_eff
    lon = ca.fmax(a, 0) ** 2 / a_acc**2 + ca.fmin(a, 0) ** 2 / params.a_max**2
    lat = (v * v * ca.tan(delta) / params.wheelbase / params.a_lat_max) ** 2
    return lon + lat - 1.0
