"""The MP-RBFN's analytic baseline for inference, in one compiled pass (numba).

:func:`riskplan.primitives.network.baseline_components` is the torch form (training needs its
autograd; it stays the reference): about forty small tensor operations over (B, N + 1), which
took 7-8 ms of CPU for 2000 queries (a busy machine). :func:`add_baseline_into` evaluates the same
formulas per element, in float64 from the float32 queries, and adds the result to the network's
float32 output: 3.5 ms in the same conditions. ``atan`` and ``atan2`` are written out
(:func:`_atan_pos`, branch-free, in place of scalar calls of the C library): two reductions
(``z > 1``: ``pi/2 - atan(1/z)``; ``z > tan(pi/8)``: ``pi/4 + atan((z - 1)/(z + 1))``) and the
Taylor series to ``r^19`` on ``|r| <= tan(pi/8)`` (truncation below 5e-10). The outputs are the
torch form evaluated in float64, rounded once to float32 (``tests/primitives/test_baseline_kernel.py``;
the float32 torch form differs by its own roundings, up to 2e-5 rad of heading on sharp turns).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["add_baseline_into", "add_baseline_rows"]

_TAN_PI_8 = math.tan(math.pi / 8)
_PI_2 = 0.5 * math.pi
_PI_4 = 0.25 * math.pi
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI


@nb.njit(cache=True, inline="always", error_model="numpy")
def _atan_pos(z: float) -> float:
    """atan(z) for z >= 0 (z = inf gives pi/2), branch-free."""
    inv = z > 1.0
    w = 1.0 / z if inv else z
    big = w > _TAN_PI_8
    r = (w - 1.0) / (w + 1.0) if big else w
    r2 = r * r
    p = r * (1.0 + r2 * (-1.0 / 3.0 + r2 * (1.0 / 5.0 + r2 * (-1.0 / 7.0 + r2 * (1.0 / 9.0 + r2 * (
        -1.0 / 11.0 + r2 * (1.0 / 13.0 + r2 * (-1.0 / 15.0 + r2 * (1.0 / 17.0 + r2 * (-1.0 / 19.0))))))))))
    a = p + _PI_4 if big else p
    return _PI_2 - a if inv else a


@nb.njit(cache=True, inline="always", error_model="numpy")
def _atan(x: float) -> float:
    a = _atan_pos(abs(x))
    return -a if x < 0.0 else a


@nb.njit(cache=True, inline="always", error_model="numpy")
def _atan2(y: float, x: float) -> float:
    """atan2 with the C library's quadrants and atan2(+-0, +0) = +-0, atan2(+-0, -0) = +-pi."""
    ax = abs(x)
    ay = abs(y)
    a = _atan_pos(ay / ax) if (ax > 0.0 or ay > 0.0) else 0.0
    a = math.pi - a if math.copysign(1.0, x) < 0.0 else a
    return -a if math.copysign(1.0, y) < 0.0 else a


@nb.njit(cache=True, inline="always", error_model="numpy")
def _curve(u: float, chord: float, xf: float, yf: float, ax: float, ay: float,
           wheelbase: float) -> tuple[float, float, float, float]:
    """Position, heading (not unwrapped) and steering angle of the Hermite curve at ``u``."""
    u2 = u * u
    h01 = u2 * (3.0 - 2.0 * u)
    h11 = u2 * (u - 1.0)
    h10 = u - u2 + h11
    x = h10 * chord + h01 * xf + h11 * ax
    y = h01 * yf + h11 * ay
    g01 = 6.0 * (u - u2)
    g11 = 3.0 * u2 - 2.0 * u
    g10 = g11 - 2.0 * u + 1.0
    dx = g10 * chord + g01 * xf + g11 * ax
    dy = g01 * yf + g11 * ay
    e11 = 6.0 * u - 2.0
    ddx = (e11 - 2.0) * chord + (6.0 - 12.0 * u) * xf + e11 * ax
    ddy = (6.0 - 12.0 * u) * yf + e11 * ay
    sp2 = max(dx * dx + dy * dy, 1e-12)
    kappa = (dx * ddy - dy * ddx) / (sp2 * math.sqrt(sp2))
    return x, y, _atan2(dy, dx), _atan(wheelbase * kappa)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _query(qe: np.ndarray, b: int, bv: np.ndarray, bl: np.ndarray, t0: float, wheelbase: float):
    """The per-query constants of query ``b``: ``(v0, gain, xf, yf, thf, chord, length, len_c,
    zero, ax, ay)``, ``gain = delta0 - delta_first`` the correction that starts the steering angle
    at ``delta0`` (float64 from the float32 query)."""
    v0 = np.float64(qe[b, 0])
    d0 = np.float64(qe[b, 1])
    xf = np.float64(qe[b, 2])
    yf = np.float64(qe[b, 3])
    thf = np.float64(qe[b, 4])
    chord = math.sqrt(xf * xf + yf * yf)
    phi = math.atan2(yf, xf)
    length = chord * (1.0 + (phi * phi + (thf - phi) ** 2) / 12.0)
    zero = length <= 1e-9
    len_c = max(length, 1e-9)
    ax = chord * math.cos(thf)
    ay = chord * math.sin(thf)
    u_first = min(max((v0 * bv[0, 0] + length * bl[0, 0]) / len_c, 0.0), 1.0)
    u_first = t0 if zero else u_first
    delta_first = _curve(u_first, chord, xf, yf, ax, ay, wheelbase)[3]
    return v0, d0 - delta_first, xf, yf, thf, chord, length, len_c, zero, ax, ay


@nb.njit(cache=True, inline="always", error_model="numpy")
def _step(tk: float, bv0: float, bl0: float, bv1: float, bl1: float, first: bool, last: bool, v0: float,
          gain: float, xf: float, yf: float, thf: float, chord: float, length: float, len_c: float, zero: bool,
          ax: float, ay: float, wheelbase: float, delta_max: float, v_max: float):
    """``(x, y, v, delta, theta)`` of one query (the constants of :func:`_query`) at one step
    (normalised time ``tk``, profile basis values ``bv0, bl0, bv1, bl1``)."""
    s = v0 * bv0 + length * bl0
    v = v0 * bv1 + length * bl1
    v = min(max(v, 0.0), v_max)
    u = min(max(s / len_c, 0.0), 1.0)
    u = tk if zero else u
    x, y, th, delta = _curve(u, chord, xf, yf, ax, ay, wheelbase)
    th = th + _TWO_PI * np.rint((thf * u - th) * _INV_TWO_PI)
    th = 0.0 if first else th
    th = thf if last else th
    delta = delta + gain * (1.0 - tk)
    delta = min(max(delta, -delta_max), delta_max)
    return x, y, v, delta, th


@nb.njit(cache=True, error_model="numpy")
def add_baseline_into(qe: np.ndarray, bv: np.ndarray, bl: np.ndarray, t: np.ndarray, wheelbase: float,
                      delta_max: float, v_max: float, out: np.ndarray) -> None:
    """Add the Hermite baseline of start-frame queries to ``out`` (in place), vectorised.

    The same formulas (:func:`_query`, :func:`_step`) as :func:`add_baseline_rows`, so bit for bit
    the same result, with the loops turned round: the per-query constants first, then for each
    step ``k`` one loop over the queries, which the compiler vectorises (the step loop of 31
    iterations left most points to the scalar remainder of the vectorised loop), into a
    (5, N + 1, B) float64 buffer that is added to ``out`` at the end.

    Parameters
    ----------
    qe : (B, 5) float32 [v0, delta0, xf, yf, thetaf] in the start frame [m/s, rad, m, m, rad]
    bv, bl : (2, N + 1) float32 minimum-jerk profile basis (position and speed rows)
    t : (N + 1,) float32 normalised time of the steps (torch.linspace(0, 1, N + 1))
    wheelbase, delta_max, v_max : [m, rad, m/s]
    out : (B, 5, N + 1) float32 state-major [x, y, v, delta, theta]; the baseline is added
    """
    n_b = qe.shape[0]
    n1 = t.shape[0]
    const = np.empty((10, n_b))  # v0, gain, xf, yf, thf, chord, length, len_c, ax, ay
    zeroa = np.empty(n_b, dtype=np.bool_)
    t0 = np.float64(t[0])
    for b in range(n_b):
        v0, gain, xf, yf, thf, chord, length, len_c, zero, ax, ay = _query(qe, b, bv, bl, t0, wheelbase)
        const[0, b] = v0
        const[1, b] = gain
        const[2, b] = xf
        const[3, b] = yf
        const[4, b] = thf
        const[5, b] = chord
        const[6, b] = length
        const[7, b] = len_c
        const[8, b] = ax
        const[9, b] = ay
        zeroa[b] = zero
    acc = np.empty((5, n1, n_b))
    for k in range(n1):
        tk = np.float64(t[k])
        bv0 = np.float64(bv[0, k])
        bl0 = np.float64(bl[0, k])
        bv1 = np.float64(bv[1, k])
        bl1 = np.float64(bl[1, k])
        first = k == 0
        last = k == n1 - 1
        for b in range(n_b):
            x, y, v, delta, th = _step(tk, bv0, bl0, bv1, bl1, first, last, const[0, b], const[1, b],
                                       const[2, b], const[3, b], const[4, b], const[5, b], const[6, b],
                                       const[7, b], zeroa[b], const[8, b], const[9, b], wheelbase,
                                       delta_max, v_max)
            acc[0, k, b] = x
            acc[1, k, b] = y
            acc[2, k, b] = v
            acc[3, k, b] = delta
            acc[4, k, b] = th
    for b in range(n_b):
        for i in range(5):
            for k in range(n1):
                out[b, i, k] += acc[i, k, b]


@nb.njit(cache=True, error_model="numpy")
def add_baseline_rows(qe: np.ndarray, bv: np.ndarray, bl: np.ndarray, t: np.ndarray, wheelbase: float,
                      delta_max: float, v_max: float, out: np.ndarray) -> None:
    """Add the Hermite baseline of start-frame queries to ``out`` (in place), query by query (the
    reference form of :func:`add_baseline_into`, kept for the tests).

    Parameters: as :func:`add_baseline_into`.
    """
    n_b = qe.shape[0]
    n1 = t.shape[0]
    t0 = np.float64(t[0])
    for b in range(n_b):
        v0, gain, xf, yf, thf, chord, length, len_c, zero, ax, ay = _query(qe, b, bv, bl, t0, wheelbase)
        for k in range(n1):
            x, y, v, delta, th = _step(np.float64(t[k]), np.float64(bv[0, k]), np.float64(bl[0, k]),
                                       np.float64(bv[1, k]), np.float64(bl[1, k]), k == 0, k == n1 - 1, v0,
                                       gain, xf, yf, thf, chord, length, len_c, zero, ax, ay, wheelbase,
                                       delta_max, v_max)
            out[b, 0, k] += x
            out[b, 1, k] += y
            out[b, 2, k] += v
            out[b, 3, k] += delta
            out[b, 4, k] += th
