"""``exp`` of moderate negative arguments as plain arithmetic, so that the quadrature loops vectorise.

The Owen's T rules (:mod:`riskplan.risk.owens_t`) evaluate ``exp(-c x_i^2)`` at 4 to 16 nodes
per edge, ``0 <= c x_i^2 <= 45``. A call of the C library's ``exp`` per node keeps those loops
scalar; :func:`vexp` is table-driven arithmetic that the compiler inlines and vectorises:
``exp(x) = 2^(k/64) exp(r)`` with ``k = round(64 x / ln 2)``, ``r = x - k ln2/64`` by a
Cody-Waite split of ln 2 (``ln2_hi`` has 32 significant bits, so ``k ln2_hi / 64`` is exact for
``|k| < 2^21``), ``exp(r)`` by its Taylor polynomial to degree 5 on ``|r| <= ln 2 / 128``
(truncation below 4e-17 relative), ``2^(j/64)`` from a table and ``2^(k >> 6)`` from the
exponent bits. Valid for ``x <= 700`` (0 below -700); relative error below 2.4e-16 (2 ulps) against ``math.exp``
(``tests/risk/test_vexp.py``).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["vexp"]

_N = 64
#: 2^(j/64), j = 0..63 (each correctly rounded but for the last bit of pow)
TABLE = np.array([2.0 ** (j / _N) for j in range(_N)])
_INV = _N / 0.6931471805599453
_LN2_HI = 6.93147180369123816490e-01 / _N  # fdlibm's split of ln 2: 32 significant bits ...
_LN2_LO = 1.90821492927058770002e-10 / _N  # ... and the rest
_C2 = 1.0 / 2.0
_C3 = 1.0 / 6.0
_C4 = 1.0 / 24.0
_C5 = 1.0 / 120.0


@intrinsic
def _bits_to_f64(typingctx, x):
    """Reinterpret an int64 as a float64 (no conversion)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@nb.njit(cache=True, inline="always")
def vexp(x: float) -> float:
    """``exp(x)`` for ``x <= 700`` (see the module docstring); 0 below -700 (exp(-700) = 1e-304)."""
    if x < -700.0:
        return 0.0
    kf = np.floor(x * _INV + 0.5)
    r = (x - kf * _LN2_HI) - kf * _LN2_LO
    k = np.int64(kf)
    q = r * (1.0 + r * (_C2 + r * (_C3 + r * (_C4 + r * _C5))))  # exp(r) - 1
    t = TABLE[k & (_N - 1)]
    return (t + t * q) * _bits_to_f64(((k >> 6) + 1023) << 52)
