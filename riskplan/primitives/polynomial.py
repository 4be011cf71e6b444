"""Analytic primitives: the Hermite baseline of the network and polynomial comparison primitives.

* :func:`hermite_baseline`: a cubic Hermite curve through the start and goal poses (tangent
  lengths equal to the chord), travelled with the 1-D minimum-jerk distance profile
  (:func:`min_jerk_profile_basis`) that covers the estimated path length in the horizon. The
  network learns the residual to it; the OCP uses it as a warm start.
* :func:`quintic_primitive`: what a Frenet sampling planner such as Frenetix does on a straight
  reference line (the ego x axis): independent quintic polynomials for the longitudinal
  position x(t) and the lateral offset y(t) between the boundary conditions, heading from the
  velocity direction, steering from the curvature.
* :func:`quartic_primitive`: longitudinal velocity-keeping quartic (Frenetix's velocity
  sampling) to the terminal speed, lateral quintic in the travelled distance.

All functions are vectorised over a batch of queries ``q`` (B, 8) in the ego frame
``[0, 0, 0, v0, delta0, xf, yf, thetaf]`` and return states (B, N + 1, 5)
[x, y, v, delta, theta].
"""

from __future__ import annotations

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams


def min_jerk_profile_basis(horizon: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Basis of the 1-D minimum-jerk distance profile over the horizon.

    The profile minimises the integral of the squared jerk with s(0) = 0, s'(0) = v0, a free
    initial acceleration (natural condition: zero third derivative at 0), s(T) = L, a(T) = 0
    and a free terminal speed (natural condition: zero fourth derivative at T): a quintic that
    is linear in (v0, L), ``s(t) = v0 * bv[0] + L * bl[0]`` and ``s'(t) = v0 * bv[1] + L * bl[1]``.

    Returns
    -------
    bv, bl : (2, N + 1) distance and speed coefficients at t = 0, dt, ..., T
    """

    def row(t: float, der: int) -> np.ndarray:
        r = np.zeros(6)
        for i in range(der, 6):
            f = 1.0
            for j in range(der):
                f *= i - j
            r[i] = f * t ** (i - der)
        return r

    T = float(horizon)
    A = np.stack([row(0, 0), row(0, 1), row(0, 3), row(T, 0), row(T, 2), row(T, 4)])
    Ai = np.linalg.inv(A)
    tt = np.linspace(0.0, T, n_steps + 1)
    Bt = np.stack([np.stack([row(t, 0) for t in tt]), np.stack([row(t, 1) for t in tt])])
    return Bt @ Ai[:, 1], Bt @ Ai[:, 3]


def _speed_profile(v0: np.ndarray, length: np.ndarray, horizon: float, n_steps: int):
    """Distance s(t) and speed v(t) (B, N + 1) of the minimum-jerk profile, s clipped to [0, L]."""
    bv, bl = min_jerk_profile_basis(horizon, n_steps)
    s = v0[:, None] * bv[0] + length[:, None] * bl[0]
    v = v0[:, None] * bv[1] + length[:, None] * bl[1]
    s = np.clip(s, 0.0, length[:, None])
    return s, np.maximum(v, 0.0)


def hermite_baseline(q: np.ndarray, horizon: float = 3.0, n_steps: int = 30,
                     params: VehicleParams = BMW_320I) -> np.ndarray:
    """Cubic Hermite baseline trajectory between the boundary poses.

    Parameters
    ----------
    q : (B, 8) ego-frame queries [0, 0, 0, v0, delta0, xf, yf, thetaf]
    horizon : T [s]; n_steps : N

    Returns
    -------
    (B, N + 1, 5) states [x, y, v, delta, theta]; exact start pose, speed and steering, exact
    goal pose.
    """
    q = np.asarray(q, dtype=float)
    v0, d0, xf, yf, thf = q[:, 3], q[:, 4], q[:, 5], q[:, 6], q[:, 7]
    chord = np.hypot(xf, yf)
    phi = np.where(chord > 1e-9, np.arctan2(yf, xf), 0.0)
    length = chord * (1.0 + (phi**2 + (thf - phi) ** 2) / 12.0)
    t = np.linspace(0.0, horizon, n_steps + 1)
    s, v = _speed_profile(v0, length, horizon, n_steps)
    u = np.clip(s / np.maximum(length, 1e-9)[:, None], 0.0, 1.0)
    u = np.where(length[:, None] > 1e-9, u, t[None, :] / horizon)
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    d = chord[:, None]
    c1, s1 = np.cos(thf)[:, None], np.sin(thf)[:, None]
    x = h10 * d + h01 * xf[:, None] + h11 * d * c1
    y = h01 * yf[:, None] + h11 * d * s1
    # derivatives w.r.t. u
    g10 = 3 * u**2 - 4 * u + 1
    g01 = -6 * u**2 + 6 * u
    g11 = 3 * u**2 - 2 * u
    dx = g10 * d + g01 * xf[:, None] + g11 * d * c1
    dy = g01 * yf[:, None] + g11 * d * s1
    e10 = 6 * u - 4
    e01 = -12 * u + 6
    e11 = 6 * u - 2
    ddx = e10 * d + e01 * xf[:, None] + e11 * d * c1
    ddy = e01 * yf[:, None] + e11 * d * s1
    speed2 = dx**2 + dy**2
    theta = np.arctan2(dy, dx)
    # unwrap relative to the straight-line interpolation so that theta stays continuous
    lin = thf[:, None] * u
    theta = theta + 2.0 * np.pi * np.round((lin - theta) / (2.0 * np.pi))
    theta[:, 0] = 0.0
    theta[:, -1] = thf
    kappa = (dx * ddy - dy * ddx) / np.maximum(speed2, 1e-12) ** 1.5
    delta = np.arctan(params.wheelbase * kappa)
    delta = delta + (d0[:, None] - delta[:, :1]) * (1.0 - t[None, :] / horizon)
    delta = np.clip(delta, -params.delta_max, params.delta_max)
    v = np.clip(v, params.v_min, params.v_max)
    return np.stack([x, y, v, delta, theta], -1)


def hermite_guess(q: np.ndarray, horizon: float, n_steps: int,
                  params: VehicleParams = BMW_320I) -> tuple[np.ndarray, np.ndarray]:
    """Warm start for the OCP from :func:`hermite_baseline` for one query ``q`` (8,).

    Returns
    -------
    states (N + 1, 5) and controls (N, 2) (finite differences of v and delta, last one zero)
    """
    st = hermite_baseline(np.asarray(q, dtype=float)[None], horizon, n_steps, params)[0]
    dt = horizon / n_steps
    ctl = np.stack([np.diff(st[:, 2]) / dt, np.diff(st[:, 3]) / dt], -1)
    ctl[-1] = 0.0
    return st, ctl


def _quintic_coeffs(p0, v0, a0, p1, v1, a1, T):
    """Coefficients (B, 6) of the quintic with the given position/velocity/acceleration at 0 and T."""
    c0, c1, c2 = p0, v0, 0.5 * a0
    T2, T3, T4, T5 = T**2, T**3, T**4, T**5
    r0 = p1 - (c0 + c1 * T + c2 * T2)
    r1 = v1 - (c1 + 2 * c2 * T)
    r2 = a1 - 2 * c2
    c3 = (10 * r0 - 4 * r1 * T + 0.5 * r2 * T2) / T3
    c4 = (-15 * r0 + 7 * r1 * T - r2 * T2) / T4
    c5 = (6 * r0 - 3 * r1 * T + 0.5 * r2 * T2) / T5
    return np.stack([c0, c1, c2, c3, c4, c5], -1)


def _poly_eval(c, t, der=0):
    """Evaluate polynomials with coefficients c (B, m) (increasing powers) at t (K,) -> (B, K)."""
    m = c.shape[-1]
    out = np.zeros(c.shape[:-1] + t.shape)
    for i in range(der, m):
        fac = 1.0
        for j in range(der):
            fac *= i - j
        out += fac * c[..., i: i + 1] * t[None, :] ** (i - der)
    return out


def _states_from_xy(x, y, xd, yd, xdd, ydd, q, params: VehicleParams):
    v = np.hypot(xd, yd)
    theta = np.unwrap(np.arctan2(yd, xd), axis=-1)
    theta = np.where(v > 1e-6, theta, q[:, 7:8] * 0.0 + theta)
    kappa = np.where(v > 1e-6, (xd * ydd - yd * xdd) / np.maximum(v, 1e-6) ** 3, 0.0)
    delta = np.arctan(params.wheelbase * kappa)
    return np.stack([x, y, v, delta, theta], -1)


def quintic_primitive(q: np.ndarray, vf: np.ndarray | None = None, horizon: float = 3.0,
                      n_steps: int = 30, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Cartesian quintic primitive: quintic x(t) and y(t) between the boundary conditions.

    Parameters
    ----------
    q : (B, 8) ego-frame queries
    vf : (B,) terminal speed [m/s]; default: the constant-acceleration estimate
        ``2 s / T - v0`` (clipped to [0, v_max]) from the path-length estimate ``s``
    horizon, n_steps : T [s], N

    Returns
    -------
    (B, N + 1, 5) states [x, y, v, delta, theta]
    """
    q = np.asarray(q, dtype=float)
    v0, d0, xf, yf, thf = q[:, 3], q[:, 4], q[:, 5], q[:, 6], q[:, 7]
    if vf is None:
        chord = np.hypot(xf, yf)
        phi = np.where(chord > 1e-9, np.arctan2(yf, xf), 0.0)
        s = chord * (1.0 + (phi**2 + (thf - phi) ** 2) / 12.0)
        vf = np.clip(2.0 * s / horizon - v0, 0.0, params.v_max)
    z = np.zeros_like(v0)
    a_lat0 = v0**2 * np.tan(d0) / params.wheelbase
    cx = _quintic_coeffs(z, v0, z, xf, vf * np.cos(thf), z, horizon)
    cy = _quintic_coeffs(z, z, a_lat0, yf, vf * np.sin(thf), z, horizon)
    t = np.linspace(0.0, horizon, n_steps + 1)
    return _states_from_xy(_poly_eval(cx, t), _poly_eval(cy, t), _poly_eval(cx, t, 1),
                           _poly_eval(cy, t, 1), _poly_eval(cx, t, 2), _poly_eval(cy, t, 2), q, params)


def quartic_primitive(q: np.ndarray, vf: np.ndarray | None = None, horizon: float = 3.0,
                      n_steps: int = 30, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Frenet-style primitive: longitudinal quartic speed profile and lateral quintic in s.

    The travelled distance s(t) is Frenetix's velocity-keeping quartic (s(0) = 0, s' = v0,
    s'' = 0 at the start, s' = vf, s'' = 0 at T), the path is the quintic y(x) with the
    boundary offsets, slopes and curvatures, and the state follows the path at speed s'(t)
    (x from arc length). The goal position is reached only if s(T) equals the path length,
    which is why ``vf`` defaults to the constant-acceleration estimate.

    Returns
    -------
    (B, N + 1, 5) states [x, y, v, delta, theta]
    """
    q = np.asarray(q, dtype=float)
    v0, d0, xf, yf, thf = q[:, 3], q[:, 4], q[:, 5], q[:, 6], q[:, 7]
    chord = np.hypot(xf, yf)
    phi = np.where(chord > 1e-9, np.arctan2(yf, xf), 0.0)
    s_est = chord * (1.0 + (phi**2 + (thf - phi) ** 2) / 12.0)
    if vf is None:
        vf = np.clip(2.0 * s_est / horizon - v0, 0.0, params.v_max)
    T = horizon
    # quartic s(t): s = v0 t + c3 t^3 + c4 t^4 with s'(T) = vf, s''(T) = 0
    dv = vf - v0
    c3 = dv / T**2
    c4 = -dv / (2 * T**3)
    t = np.linspace(0.0, T, n_steps + 1)
    s_t = v0[:, None] * t + c3[:, None] * t**3 + c4[:, None] * t**4
    sd_t = v0[:, None] + 3 * c3[:, None] * t**2 + 4 * c4[:, None] * t**3
    # path y(x) quintic in x over [0, xf]: y' = tan(theta), y'' = kappa (1 + y'^2)^1.5
    X = np.maximum(xf, 1e-3)
    slope1 = np.tan(np.clip(thf, -1.5, 1.5))
    k0 = np.tan(d0) / params.wheelbase
    z = np.zeros_like(v0)
    cy = _quintic_coeffs(z, z, k0, yf, slope1, z, X)
    xs = np.linspace(0.0, 1.0, 401)[None, :] * X[:, None]
    ys = np.sum(cy[:, None, :] * xs[..., None] ** np.arange(6), -1)
    arc = np.concatenate([np.zeros((len(q), 1)),
                          np.cumsum(np.hypot(np.diff(xs, axis=1), np.diff(ys, axis=1)), 1)], 1)
    scale = arc[:, -1:] / np.maximum(s_t[:, -1:], 1e-9)  # stretch s(t) to the path length
    s_path = s_t * scale
    x = np.stack([np.interp(s_path[i], arc[i], xs[i]) for i in range(len(q))])
    y = np.sum(cy[:, None, :] * x[..., None] ** np.arange(6), -1)
    yp = np.sum(cy[:, None, 1:] * np.arange(1, 6) * x[..., None] ** np.arange(5), -1)
    ypp = np.sum(cy[:, None, 2:] * np.arange(2, 6) * np.arange(1, 5) * x[..., None] ** np.arange(4), -1)
    theta = np.arctan(yp)
    kappa = ypp / (1 + yp**2) ** 1.5
    delta = np.arctan(params.wheelbase * kappa)
    v = sd_t * scale
    return np.stack([x, y, v, delta, theta], -1)
