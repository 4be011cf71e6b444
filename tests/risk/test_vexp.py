"""The arithmetic exp of the Owen's T loops (riskplan.risk.vexp) against the C library's."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from riskplan.risk.vexp import TABLE, vexp


@nb.njit
def _vexp_all(x, out):
    for i in range(x.shape[0]):
        out[i] = vexp(x[i])


def test_relative_error_against_math_exp():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-45.0, 0.0, 400_000), rng.uniform(-700.0, 0.0, 400_000),
                        rng.uniform(-1e-3, 1e-3, 10_000), np.arange(-700, 1) * (math.log(2) / 64),
                        [0.0, -0.0, -1e-300, 1.0, 700.0]])
    out = np.empty_like(x)
    _vexp_all(x, out)
    ref = np.array([math.exp(v) for v in x])
    assert np.max(np.abs(out - ref) / ref) <= 2.4e-16
    assert out[-5] == 1.0 and out[-4] == 1.0


def test_below_the_range_is_zero_and_table_is_exact_enough():
    out = np.empty(3)
    _vexp_all(np.array([-700.5, -1e7, -np.inf]), out)
    assert np.all(out == 0.0)
    j = np.arange(64)
    assert np.all(np.abs(TABLE - 2.0 ** (j / 64)) <= np.spacing(TABLE))
    assert TABLE[0] == 1.0
