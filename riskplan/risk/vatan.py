"""``atan`` on ``[0, 1]`` as plain arithmetic, so that a loop calling it vectorises.

The split form of the Owen's T jobs (:mod:`riskplan.risk.batched`) needs ``atan(x)`` for
``0 <= x <= 1``; the C library's ``atan`` keeps a loop scalar. Here ``x`` is reduced to the nearest
``c = k / 8`` (``k = 0..8``), ``atan(x) = atan(c) + atan(t)`` with ``t = (x - c) / (1 + x c)``,
``|t| <= 1/16``, and ``atan(t)`` is its Taylor series to ``t^13`` (the first omitted term is below
``t^15 / 15 <= 2e-19 t``); ``atan(c)`` comes from a table. Absolute error below 2.5e-16 on
``[0, 1]`` against ``math.atan`` (``tests/risk/test_vatan.py``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["vatan01"]

#: atan(k / 8), k = 0..8
ATAN_K = np.arctan(np.arange(9) / 8.0)
_C3 = -1.0 / 3.0
_C5 = 1.0 / 5.0
_C7 = -1.0 / 7.0
_C9 = 1.0 / 9.0
_C11 = -1.0 / 11.0
_C13 = 1.0 / 13.0


@nb.njit(cache=True, fastmath=False, inline="always")
def vatan01(x: float) -> float:
    """``atan(x)`` for ``0 <= x <= 1`` (see the module docstring); other ``x`` are clamped to
    ``[0, 1]`` (NaN gives ``atan(1)``): callers pass values in range, masked lanes anything."""
    xc = x if x >= 0.0 else 0.0
    xc = xc if xc <= 1.0 else 1.0
    k = int(xc * 8.0 + 0.5)
    c = k * 0.125
    t = (xc - c) / (1.0 + xc * c)
    s = t * t
    p = s * (_C3 + s * (_C5 + s * (_C7 + s * (_C9 + s * (_C11 + s * _C13)))))
    return ATAN_K[k] + (t + t * p)
