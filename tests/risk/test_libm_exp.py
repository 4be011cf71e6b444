"""The kernels' direct C-library exp agrees bit for bit with math.exp."""

import math

import numba as nb
import numpy as np

from riskplan.risk import libm_exp


@nb.njit(cache=False)
def _run(x, out):
    for i in range(x.size):
        out[i] = libm_exp.exp(x[i])


def test_direct_exp_is_bit_identical_to_math_exp():
    assert libm_exp.SOURCE in ("libm __exp_finite", "libm exp", "numba")
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-800.0, 5.0, 20000), rng.uniform(-1e-3, 1e-3, 2000),
                        np.array([0.0, -0.0, -745.1, -708.4, -1e-310, 1.0])])
    out = np.empty_like(x)
    _run(x, out)
    ref = np.array([math.exp(v) for v in x])
    np.testing.assert_array_equal(out, ref)
