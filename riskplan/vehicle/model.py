"""Kinematic single-track model (paper eq. veh_mod): numpy (any batch) and a casadi twin.

State ``x = [x, y, v, delta, theta]`` (position of the rear axle [m], velocity [m/s], steering
angle [rad], heading [rad]); control ``u = [a, v_delta]`` ([m/s^2], [rad/s]). This is the state
layout of the MP-RBFN output and of every trajectory in the package.
"""

from __future__ import annotations

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams

STATE_NAMES = ("x", "y", "v", "delta", "theta")
CONTROL_NAMES = ("a", "v_delta")
IX, IY, IV, IDELTA, ITHETA = range(5)


def dynamics(state: np.ndarray, control: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Time derivative of the state.

    Parameters
    ----------
    state : (..., 5) [x, y, v, delta, theta]
    control : (..., 2) [a, v_delta]; broadcasts against ``state``'s batch shape

    Returns
    -------
    (..., 5) state derivative
    """
    state = np.asarray(state, dtype=float)
    control = np.asarray(control, dtype=float)
    out = np.empty(np.broadcast_shapes(state.shape[:-1], control.shape[:-1]) + (5,))
    v, delta, theta = state[..., IV], state[..., IDELTA], state[..., ITHETA]
    out[..., 0] = v * np.cos(theta)
    out[..., 1] = v * np.sin(theta)
    out[..., 2] = control[..., 0]
    out[..., 3] = control[..., 1]
    out[..., 4] = v / params.wheelbase * np.tan(delta)
    return out


def rk4_step(state: np.ndarray, control: np.ndarray, dt: float,
             params: VehicleParams = BMW_320I) -> np.ndarray:
    """One classical Runge-Kutta step with the control held constant over ``dt`` [s].

    Parameters
    ----------
    state : (..., 5); control : (..., 2)

    Returns
    -------
    (..., 5) state after ``dt``
    """
    k1 = dynamics(state, control, params)
    k2 = dynamics(state + 0.5 * dt * k1, control, params)
    k3 = dynamics(state + 0.5 * dt * k2, control, params)
    k4 = dynamics(state + dt * k3, control, params)
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rollout(state0: np.ndarray, controls: np.ndarray, dt: float,
            params: VehicleParams = BMW_320I, substeps: int = 1) -> np.ndarray:
    """Forward-simulate piecewise-constant controls with RK4.

    Parameters
    ----------
    state0 : (..., 5) initial state
    controls : (..., N, 2) controls, held over each step of ``dt`` [s]
    substeps : RK4 steps per interval

    Returns
    -------
    (..., N + 1, 5) states, the first one ``state0``
    """
    state = np.asarray(state0, dtype=float)
    controls = np.asarray(controls, dtype=float)
    if state.ndim == 1 and controls.ndim == 2:
        return _rollout_single(state, controls, dt / substeps, substeps, params.wheelbase)
    out = [state]
    h = dt / substeps
    for k in range(controls.shape[-2]):
        for _ in range(substeps):
            state = rk4_step(state, controls[..., k, :], h, params)
        out.append(state)
    return np.stack(np.broadcast_arrays(*out), -2)


def _rollout_single(x0: np.ndarray, controls: np.ndarray, h: float, substeps: int, wheelbase: float) -> np.ndarray:
    """:func:`rollout` of one trajectory with Python floats (same RK4 scheme, ~10x faster)."""
    from math import cos, sin, tan

    def f(v, d, th, a, vd):
        return v * cos(th), v * sin(th), a, vd, v / wheelbase * tan(d)

    out = np.empty((controls.shape[0] + 1, 5))
    out[0] = x0
    x, y, v, d, th = (float(c) for c in x0)
    for k, (a, vd) in enumerate(controls.tolist()):
        for _ in range(substeps):
            k1 = f(v, d, th, a, vd)
            k2 = f(v + 0.5 * h * k1[2], d + 0.5 * h * k1[3], th + 0.5 * h * k1[4], a, vd)
            k3 = f(v + 0.5 * h * k2[2], d + 0.5 * h * k2[3], th + 0.5 * h * k2[4], a, vd)
            k4 = f(v + h * k3[2], d + h * k3[3], th + h * k3[4], a, vd)
            w = h / 6.0
            x += w * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            y += w * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            v += w * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            d += w * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
            th += w * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        out[k + 1] = (x, y, v, d, th)
    return out


def casadi_dynamics(state, control, params: VehicleParams = BMW_320I):
    """The same equations as :func:`dynamics` for casadi symbols (SX or MX column vectors).

    Parameters
    ----------
    state : casadi (5, 1); control : casadi (2, 1)

    Returns
    -------
    casadi (5, 1) state derivative
    """
    import casadi as ca

    v, delta, theta = state[IV], state[IDELTA], state[ITHETA]
    return ca.vertcat(
        v * ca.cos(theta),
        v * ca.sin(theta),
        control[0],
        control[1],
        v / params.wheelbase * ca.tan(delta),
    )


def casadi_rk4_step(state, control, dt: float, params: VehicleParams = BMW_320I):
    """RK4 step of :func:`casadi_dynamics` (casadi expression, same scheme as :func:`rk4_step`)."""
    k1 = casadi_dynamics(state, control, params)
    k2 = casadi_dynamics(state + 0.5 * dt * k1, control, params)
    k3 = casadi_dynamics(state + 0.5 * dt * k2, control, params)
    k4 = casadi_dynamics(state + dt * k3, control, params)
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
