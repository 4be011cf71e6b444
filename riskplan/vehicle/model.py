"""Kinematic single-track model (paper eq. veh_mod): numpy (any batch) and a casadi twin.

State ``x = [x, y, v, delta, theta]`` (position of the rear axle [m], velocity [m/s], steering
angle [rad], heading [rad]); control ``u = [a, v_delta]`` ([m/s^2], [rad/s]). This is the state
layout of the MP-RBFN output and of every trajectory in the package.
"""

from __future__ import annotations

import math

import numba as nb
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
        return _rollout_single(np.ascontiguousarray(state), np.ascontiguousarray(controls), dt / substeps,
                               int(substeps), float(params.wheelbase))
    out = [state]
    h = dt / substeps
    for k in range(controls.shape[-2]):
        for _ in range(substeps):
            state = rk4_step(state, controls[..., k, :], h, params)
        out.append(state)
    return np.stack(np.broadcast_arrays(*out), -2)


@nb.njit(cache=True)
def _rollout_single(x0: np.ndarray, controls: np.ndarray, h: float, substeps: int, wheelbase: float) -> np.ndarray:
    """:func:`rollout` of one trajectory, compiled (the same RK4 scheme and operation order as
    :func:`rk4_step` on scalars; ``tests/test_vehicle.py`` holds it to the batched numpy form)."""
    n = controls.shape[0]
    out = np.empty((n + 1, 5))
    x = x0[0]
    y = x0[1]
    v = x0[2]
    d = x0[3]
    th = x0[4]
    out[0, 0] = x
    out[0, 1] = y
    out[0, 2] = v
    out[0, 3] = d
    out[0, 4] = th
    w = h / 6.0
    for k in range(n):
        a = controls[k, 0]
        vd = controls[k, 1]
        for _ in range(substeps):
            k1x = v * math.cos(th)
            k1y = v * math.sin(th)
            k1t = v / wheelbase * math.tan(d)
            # stages 2 and 3 share the midpoint's v and delta (the controls are held), so their
            # yaw rates are equal
            vm = v + 0.5 * h * a
            km = vm / wheelbase * math.tan(d + 0.5 * h * vd)
            t2 = th + 0.5 * h * k1t
            k2x = vm * math.cos(t2)
            k2y = vm * math.sin(t2)
            t3 = th + 0.5 * h * km
            k3x = vm * math.cos(t3)
            k3y = vm * math.sin(t3)
            v4 = v + h * a
            d4 = d + h * vd
            t4 = th + h * km
            k4x = v4 * math.cos(t4)
            k4y = v4 * math.sin(t4)
            k4t = v4 / wheelbase * math.tan(d4)
            x += w * (k1x + 2 * k2x + 2 * k3x + k4x)
            y += w * (k1y + 2 * k2y + 2 * k3y + k4y)
            v += w * (a + 2 * a + 2 * a + a)
            d += w * (vd + 2 * vd + 2 * vd + vd)
            th += w * (k1t + 2 * km + 2 * km + k4t)
        out[k + 1, 0] = x
        out[k + 1, 1] = y
        out[k + 1, 2] = v
        out[k + 1, 3] = d
        out[k + 1, 4] = th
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
