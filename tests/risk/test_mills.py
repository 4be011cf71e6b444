"""q_tail_e (Mills-ratio table, riskplan/risk/mills.py) against mpmath and scipy.special.ndtr."""

import math

import mpmath as mp
import numba as nb
import numpy as np
import pytest
from scipy import special

from riskplan.risk.mills import X_MAX, q_tail_e, q_tail_pos


@nb.njit(cache=False)
def _eval_given_e(x, e):
    out = np.empty_like(x)
    for k in range(x.size):
        out[k] = q_tail_e(x[k], e[k])
    return out


@nb.njit(cache=False)
def _eval_exp(x):
    """As the callers use it: e from the float64 exp of the same x."""
    out = np.empty_like(x)
    for k in range(x.size):
        xk = x[k]
        out[k] = q_tail_e(xk, math.exp(-0.5 * xk * xk))
    return out


def _grid() -> np.ndarray:
    rng = np.random.default_rng(12345)
    bounds = np.arange(0, 308) / 32.0  # every interval boundary
    x = np.concatenate([
        rng.uniform(0.0, X_MAX, 20_000),
        rng.uniform(0.0, 1.0, 5_000),  # Q ~ 0.5: the absolute error is at the rounding level
        bounds, np.nextafter(bounds, -1.0), np.nextafter(bounds, 10.0),
        [0.0, 5e-324, 1e-300, 1e-12, X_MAX, np.nextafter(X_MAX, 0.0)],
    ])
    return np.unique(x[(x >= 0.0) & (x <= X_MAX)])


@pytest.fixture(scope="module")
def ref():
    """x, Q(x) as mpf at 30 digits, and exp(-x^2/2) correctly rounded to float64."""
    x = _grid()
    with mp.workdps(30):
        xm = [mp.mpf(float(v)) for v in x]
        q = [mp.erfc(v / mp.sqrt(2)) / 2 for v in xm]
        e = np.array([float(mp.exp(-v * v / 2)) for v in xm])
    return x, q, e


def _errors(got: np.ndarray, q: list) -> tuple[np.ndarray, np.ndarray]:
    with mp.workdps(30):
        d = [abs(mp.mpf(float(g)) - qi) for g, qi in zip(got, q, strict=True)]
        rel = np.array([float(di / qi) for di, qi in zip(d, q, strict=True)])
        ab = np.array([float(di) for di in d])
    return rel, ab


def test_q_tail_e_exact_e(ref):
    """The error the table and its evaluation add, given a correctly rounded e."""
    x, q, e = ref
    rel, ab = _errors(_eval_given_e(x, e), q)
    assert rel.max() <= 2e-15
    assert ab.max() <= 1e-16


def test_q_tail_e_float64_exp(ref):
    """End to end with e = math.exp(-0.5*x*x): rounding x*x alone moves e by x^2/2 * 2^-53."""
    x, q, _ = ref
    rel, ab = _errors(_eval_exp(x), q)
    assert np.all(rel <= 2e-15 + 0.5 * x * x * 2.0**-52)
    assert ab.max() <= 1e-16


def test_q_tail_e_vs_ndtr(ref):
    """Against scipy (whose ndtr rounds x/sqrt(2), so its own error grows to ~1e-14 near 9.6)."""
    x, _, _ = ref
    got = _eval_exp(x)
    want = special.ndtr(-x)
    assert np.all(np.abs(got - want) <= 2e-16)
    assert np.all(np.abs(got - want) <= want * (2e-15 + 1.5 * x * x * 2.0**-52))
    # negative x: Q(-x) = 1 - Q(x) = Phi(x)
    neg = _eval_exp(-x)
    assert np.all(np.abs(neg - special.ndtr(x)) <= 4.5e-16)  # Q in [0.5, 1]: 2 ulps


def test_q_tail_e_cutoff_and_specials():
    x = np.array([np.nextafter(X_MAX, 20.0), 10.0, 40.0, np.inf, -10.0, -np.inf, np.nan])
    got = _eval_exp(x)
    assert np.array_equal(got[:4], np.zeros(4))
    assert np.array_equal(got[4:6], np.ones(2))
    assert np.isnan(got[6])
    assert np.all(np.abs(_eval_exp(np.array([0.0, -0.0])) - 0.5) <= 1e-16)


@nb.njit(cache=False)
def _eval_pos(x, e):
    out = np.empty_like(x)
    for k in range(x.size):
        out[k] = q_tail_pos(x[k], e[k])
    return out


def test_q_tail_pos_is_q_tail_e_without_the_branch(ref):
    """The branch-free form of the batched kernel's vectorised loop: the same bits on [0, X_MAX]
    (every interval boundary included), 0 beyond and for NaN."""
    x, _, e = ref
    np.testing.assert_array_equal(_eval_pos(x, e), _eval_given_e(x, e))
    far = np.array([np.nextafter(X_MAX, 20.0), 10.0, 1e300, np.inf, np.nan])
    np.testing.assert_array_equal(_eval_pos(far, np.zeros(5)), np.zeros(5))
