"""The vectorisable arctangent on [0, 1] against math.atan (the C library)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from riskplan.risk.vatan import vatan01


@nb.njit(cache=False)
def _all(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = vatan01(x[i])
    return out


def test_vatan01_against_libm():
    rng = np.random.default_rng(0)
    # dense grid, every reduction point k/8 and its neighbours, random points, tiny values
    k = np.arange(9) / 8.0
    x = np.concatenate([np.linspace(0.0, 1.0, 200001), k, np.nextafter(k, 2.0), np.nextafter(k, -1.0),
                        rng.uniform(0.0, 1.0, 100000), 10.0 ** rng.uniform(-300, 0, 1000)])
    x = x[(x >= 0.0) & (x <= 1.0)]
    got = _all(x)
    ref = np.array([math.atan(v) for v in x])
    assert np.abs(got - ref).max() <= 2.5e-16
    # relative accuracy near 0 (atan(x) ~ x)
    small = x < 1e-3
    assert (np.abs(got[small] - ref[small]) <= 2.3e-16 * ref[small] + 1e-300).all()
    assert got[0] == 0.0 and _all(np.array([1.0]))[0] == math.atan(1.0)


def test_vatan01_clamps_out_of_range():
    got = _all(np.array([-1.0, 2.0, np.inf, -np.inf]))
    np.testing.assert_array_equal(got, [0.0, math.atan(1.0), math.atan(1.0), 0.0])
