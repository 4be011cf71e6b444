"""The MP-RBFN's kernel activations in one compiled pass (numba, float32, vectorised).

:class:`riskplan.primitives.network.FusedMPRBFN` computes ``phi = exp(-max(r^2, 80))`` with
``r = q A + a`` for a block of queries. In torch that is an ``addmm`` with an inner dimension of
5 (memory-bound: it writes the whole (B, K) block) and four elementwise passes (square, neg,
clamp, exp), each reading and writing the block again: about half of an inference call.
:func:`activations_into` does the affine map and the activation per element in registers and
writes each activation once.

``exp`` is computed here, in float32, so that the loop vectorises: ``exp(-u) = 2^n 2^f`` with
``n = round(-u log2 e)``, ``f`` in [-1/2, 1/2], ``2^f`` by its Taylor polynomial to degree 7
(truncation below 6e-9 relative) and ``2^n`` built from the exponent bits. Against float64
``exp(-r^2)`` of the same float32 ``r`` the relative error is below ``1.9 (1 + r^2)`` float32
ulps (measured; the rounding of ``r^2`` and of the exponent grow with it), which is the error of
torch's four float32 passes as well (``tests/primitives/test_activations.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["activations_into"]

#: Arguments of the activation are clamped at -80 (exp(-80) ~ 2e-35), so float32 never computes
#: denormal numbers (the same floor as ``riskplan.primitives.network.EXP_FLOOR``).
FLOOR = 80.0


@intrinsic
def _bits_to_f32(typingctx, x):
    """Reinterpret an int32 as a float32 (no conversion)."""
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


_LOG2E = np.float32(1.0 / math.log(2.0))
# 2^f = exp(f ln 2) = sum (f ln 2)^k / k!, k = 0..7
_E = tuple(np.float32(math.log(2.0) ** k / math.factorial(k)) for k in range(8))
E0, E1, E2, E3, E4, E5, E6, E7 = _E
_FLOOR32 = np.float32(FLOOR)
_HALF = np.float32(0.5)
_ONE = np.float32(1.0)


@nb.njit(cache=True, fastmath={"contract"})
def activations_into(q: np.ndarray, A: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
    """``out[i, k] = exp(-min((q[i] @ A[:, k] + a[k])^2, 80))`` (float32 throughout).

    Parameters
    ----------
    q : (B, D) float32 queries (the network's start-frame input, D = 5)
    A : (D, K) float32 fused affine map
    a : (K,) float32 offsets
    out : (B, K) float32, C-contiguous; receives the activations
    """
    n_b = q.shape[0]
    n_d = q.shape[1]
    n_k = A.shape[1]
    for i in range(n_b):
        row = out[i]
        for k in range(n_k):
            row[k] = a[k]
        for d in range(n_d):
            qd = q[i, d]
            for k in range(n_k):
                row[k] += qd * A[d, k]
        for k in range(n_k):
            r = row[k]
            u = r * r
            if u > _FLOOR32:
                u = _FLOOR32
            t = -u * _LOG2E                    # exp(-u) = 2^t, t in [-115.5, 0]
            n = np.floor(t + _HALF)
            f = t - n                          # [-1/2, 1/2]
            p = E7
            p = p * f + E6
            p = p * f + E5
            p = p * f + E4
            p = p * f + E3
            p = p * f + E2
            p = p * f + E1
            p = p * f + E0
            row[k] = p * _bits_to_f32((np.int32(n) + np.int32(127)) << np.int32(23))
