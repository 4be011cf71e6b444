"""Cosine and sine of many angles at once, compiled so that the loop vectorises (numba).

numpy 1.26 evaluates float64 ``cos`` and ``sin`` one element at a time through the C library
(about 10 ns per element and function here): for the cost stage's 24,000 headings (800
candidates x 30 steps) that was 0.43 of its 2.2 ms. :func:`sincos` computes both in one pass of
plain arithmetic that the compiler turns into SIMD code:

* Cody-Waite reduction ``r = x - k pi/2`` with ``k = round(2 x / pi)`` and pi/2 split into three
  parts (the first two with trailing zero bits, so ``k * part`` is exact for ``|k| < 2^20``);
* Taylor polynomials of ``sin r`` (to r^17) and ``cos r`` (to r^18) on ``|r| <= pi/4`` (truncation
  below 5e-17), Horner in ``r^2``;
* the quadrant ``k mod 4`` selects and signs the two results without branches.

Measured (``tests/test_sincos.py``): within 1.2e-16 of mpmath's values and of numpy's, 0.05 ms
for 24,000 angles against numpy's 0.7 ms (one core). Angles with ``|x| > MAX_ARG`` (never
headings) take the C library's scalar routines.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["sincos", "sincos_into", "MAX_ARG"]

#: Largest |angle| [rad] reduced here; larger ones go to numpy (exact reduction needs more bits).
MAX_ARG = 1.0e5

_TWO_OVER_PI = 2.0 / math.pi
# pi/2 = P1 + P2 + P3: P1 and P2 keep 33 significant bits, so k * P1 and k * P2 are exact for
# |k| < 2^20 (|x| < 1.6e6); P3 is the rest, rounded (checked in tests/test_sincos.py)
_P1 = 1.57079632673412561417e00
_P2 = 6.07710050630396597660e-11
_P3 = 2.02226624879595063154e-21
# Taylor coefficients: sin r = r (1 + r^2 (S1 + r^2 (S2 + ...))), cos r = 1 + r^2 (C1 + ...)
_S = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9))
_C = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(1, 10))
S1, S2, S3, S4, S5, S6, S7, S8 = _S
C1, C2, C3, C4, C5, C6, C7, C8, C9 = _C


@nb.njit(cache=True, fastmath={"contract"})
def _sincos_kernel(x: np.ndarray, c_out: np.ndarray, s_out: np.ndarray) -> None:
    """The vectorised loop; every ``|x[i]| <= MAX_ARG``."""
    for i in range(x.shape[0]):
        xi = x[i]
        k = math.floor(xi * _TWO_OVER_PI + 0.5)
        r = ((xi - k * _P1) - k * _P2) - k * _P3
        z = r * r
        sr = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * (S6 + z * (S7 + z * S8)))))))
        cr = 1.0 + z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * (C6 + z * (C7 + z * (C8 + z * C9))))))))
        q = np.int64(k) & 3
        # quadrant q: (cos, sin) = (cr, sr), (-sr, cr), (-cr, -sr), (sr, -cr)
        swap = (q & 1) == 1
        cv = sr if swap else cr
        sv = cr if swap else sr
        c_out[i] = -cv if (q == 1 or q == 2) else cv
        s_out[i] = -sv if q >= 2 else sv


@nb.njit(cache=True)
def sincos_into(x: np.ndarray, c_out: np.ndarray, s_out: np.ndarray) -> None:
    """``c_out, s_out = cos(x), sin(x)`` for 1-D float64 arrays of one length (compiled; callable
    from other numba kernels). Falls back to the C library's scalar routines for the whole call
    where any ``|x| > MAX_ARG`` or is NaN."""
    for i in range(x.shape[0]):
        if not abs(x[i]) <= MAX_ARG:
            for j in range(x.shape[0]):
                c_out[j] = math.cos(x[j])
                s_out[j] = math.sin(x[j])
            return
    _sincos_kernel(x, c_out, s_out)


def sincos(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine of angles.

    Parameters
    ----------
    theta : array_like, any shape [rad]

    Returns
    -------
    (cos, sin) : two float64 arrays of theta's shape; absolute error <= 2.3e-16 against numpy
        (the C library's values where any |theta| > :data:`MAX_ARG` or is not finite)
    """
    x = np.ascontiguousarray(theta, dtype=np.float64)
    flat = x.reshape(-1)
    c = np.empty_like(flat)
    s = np.empty_like(flat)
    sincos_into(flat, c, s)
    return c.reshape(x.shape), s.reshape(x.shape)
