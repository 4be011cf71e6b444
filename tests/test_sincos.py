"""The vectorised cosine and sine (riskplan.sincos) against mpmath and the C library."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from riskplan import sincos as sc


def _significant_bits(x: float) -> int:
    m, _ = math.frexp(abs(x))
    mant = int(m * 2**53)
    return 53 - (len(bin(mant)) - len(bin(mant).rstrip("0")))


def test_reduction_constants_split_pi_over_two():
    # the first two parts have short mantissas, so k * part is exact for |k| < 2^20
    assert _significant_bits(sc._P1) <= 33
    assert _significant_bits(sc._P2) <= 33
    with mpmath.workdps(60):
        err = mpmath.mpf(sc._P1) + mpmath.mpf(sc._P2) + mpmath.mpf(sc._P3) - mpmath.pi / 2
        assert abs(err) < mpmath.mpf("2e-37")  # P3 rounded to double
    # the Taylor remainders on |r| <= pi/4 are below 5e-17
    r = math.pi / 4
    assert r**19 / math.factorial(19) < 5e-17
    assert r**20 / math.factorial(20) < 5e-17


@pytest.mark.parametrize("limit", [0.8, 4.0, 40.0, 1000.0, sc.MAX_ARG])
def test_against_mpmath(limit):
    rng = np.random.default_rng(int(limit))
    x = np.concatenate([rng.uniform(-limit, limit, 3000),
                        # near the quadrant boundaries, where the reduction is delicate
                        np.arange(-40, 41) * (math.pi / 4) + rng.uniform(-1e-9, 1e-9, 81)])
    x = x[np.abs(x) <= limit]
    c, s = sc.sincos(x)
    with mpmath.workdps(40):
        c_ref = np.array([float(mpmath.cos(mpmath.mpf(v))) for v in x])
        s_ref = np.array([float(mpmath.sin(mpmath.mpf(v))) for v in x])
    assert np.abs(c - c_ref).max() <= 2.3e-16
    assert np.abs(s - s_ref).max() <= 2.3e-16
    # and within one rounding of numpy's values on a large sample
    y = rng.uniform(-limit, limit, 200_000)
    cy, sy = sc.sincos(y)
    assert np.abs(cy - np.cos(y)).max() <= 2.3e-16
    assert np.abs(sy - np.sin(y)).max() <= 2.3e-16


def test_exact_values_and_shape():
    x = np.array([[0.0, -0.0], [math.pi / 2, -math.pi]])
    c, s = sc.sincos(x)
    assert c.shape == s.shape == (2, 2)
    assert c[0, 0] == 1.0 and s[0, 0] == 0.0
    assert abs(c[1, 0]) < 1e-16 and s[1, 0] == 1.0
    assert c[1, 1] == -1.0 and abs(s[1, 1]) < 2e-16
    c0, s0 = sc.sincos(np.empty(0))
    assert c0.shape == s0.shape == (0,)


def test_large_or_non_finite_arguments_take_the_c_library():
    x = np.array([0.3, 2.0e6, -7.5e9, 1.0])
    c, s = sc.sincos(x)
    assert np.array_equal(c, [math.cos(v) for v in x])
    assert np.array_equal(s, [math.sin(v) for v in x])
    c, s = sc.sincos(np.array([0.1, np.nan, np.inf]))
    assert c[0] == math.cos(0.1) and np.isnan(c[1:]).all() and np.isnan(s[1:]).all()
