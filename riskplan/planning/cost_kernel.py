"""The paper's partial cost terms of every candidate in one compiled pass (numba).

:func:`terms_kernel` evaluates, per candidate, the Riemann sums of
:func:`riskplan.planning.cost.cost_terms` from the states and the road frame of
:func:`riskplan.scenario.projection.road_frame`; the formulas are those of the numpy form, term by
term (``tests/test_cost.py`` holds the two to 1e-12 relative).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: columns of :func:`terms_kernel`'s output, in order
TERMS = ("velocity", "acceleration", "jerk", "path", "orientation", "road", "road_excess")


@nb.njit(cache=True, error_model="numpy")
def terms_kernel(states: np.ndarray, frame: np.ndarray, dt: float, w: np.ndarray, a_max: float,
                 v_switch: float, jerk_max: float, out: np.ndarray) -> None:
    """Weighted partial costs of candidates.

    Parameters
    ----------
    states : (C, N + 1, 5) [x, y, v, delta, theta] [m, m, m/s, rad, rad]
    frame : (5, C * N) ``road_frame``'s s, d, v_ref, heading, excess of ``states[:, 1:]``
    dt : step [s]
    w : (9,) CostWeights velocity, velocity_terminal, acceleration, jerk, path, path_terminal,
        orientation, orientation_terminal, road
    a_max, v_switch, jerk_max : vehicle parameters [m/s^2, m/s, m/s^3]
    out : (C, 7) receives the columns of :data:`TERMS` (weighted; ``road_excess`` [m] unweighted)
    """
    n_c = states.shape[0]
    n = states.shape[1] - 1
    two_pi = 2.0 * math.pi
    for c in range(n_c):
        sv = 0.0
        sd = 0.0
        so = 0.0
        sr = 0.0
        ex_max = 0.0
        dv = 0.0
        d = 0.0
        dth = 0.0
        for k in range(n):
            i = c * n + k
            dv = states[c, k + 1, 2] - frame[2, i]
            sv += dv * dv
            d = frame[1, i]
            sd += d * d
            # wrap_angle, (a + pi) % (2 pi) - pi: the modulo is the identity on [0, 2 pi)
            a = (states[c, k + 1, 4] - frame[3, i]) + math.pi
            if not (a >= 0.0 and a < two_pi):
                a = a % two_pi
            dth = a - math.pi
            so += dth * dth
            e = frame[4, i]
            sr += e * e
            if e > ex_max:
                ex_max = e
        sa = 0.0
        sj = 0.0
        acc_prev = 0.0
        for k in range(n):
            v0 = states[c, k, 2]
            acc = (states[c, k + 1, 2] - v0) / dt
            if acc < 0:
                a_bar = a_max
            else:
                a_bar = a_max * v_switch / max(v0, v_switch)
            r = acc / a_bar
            sa += r * r
            if k > 0:
                j = (acc - acc_prev) / dt / jerk_max
                sj += j * j
            acc_prev = acc
        out[c, 0] = w[0] * dt * sv + w[1] * dv * dv
        out[c, 1] = w[2] * dt * sa
        out[c, 2] = w[3] * dt * sj
        out[c, 3] = w[4] * dt * sd + w[5] * d * d
        out[c, 4] = w[6] * dt * so + w[7] * dth * dth
        out[c, 5] = w[8] * dt * sr
        out[c, 6] = ex_max
