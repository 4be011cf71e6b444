"""Owen's T (numba implementation) against scipy.special.owens_t and mpmath."""

import mpmath as mp
import numpy as np
import pytest
from scipy import special

from riskplan.risk import owens_t


def _grid():
    h = np.concatenate([np.linspace(0.0, 12.0, 601), [1e-300, 1e-12, 1e-6, 1e-3, 20.0, 40.0]])
    a = np.concatenate([
        np.linspace(0.0, 1.0, 401),
        [1e-300, 1e-12, 1 - 1e-12, 1 - 1e-6, 1 + 1e-12, 1 + 1e-6],
        np.geomspace(1.0, 1e8, 200),
        [np.inf],
    ])
    return np.meshgrid(h, a, indexing="ij")


def test_owens_t_dense_grid_absolute():
    hh, aa = _grid()
    ref = special.owens_t(hh, aa)
    got = owens_t(hh, aa)
    assert np.abs(got - ref).max() <= 2e-16


def test_owens_t_relative_in_the_tail():
    hh, aa = _grid()
    ref = special.owens_t(hh, aa)
    got = owens_t(hh, aa)
    m = ref > 1e-15
    assert (np.abs(got - ref)[m] / ref[m]).max() <= 1e-8
    m = (ref > 1e-12) & (aa <= 1.0)
    assert (np.abs(got - ref)[m] / ref[m]).max() <= 1e-9


def test_owens_t_symmetries():
    rng = np.random.default_rng(1)
    h = rng.uniform(-6, 6, 2000)
    a = rng.standard_cauchy(2000)
    np.testing.assert_array_equal(owens_t(-h, a), owens_t(h, a))
    np.testing.assert_array_equal(owens_t(h, -a), -owens_t(h, a))
    np.testing.assert_allclose(owens_t(h, a), special.owens_t(h, a), rtol=0, atol=2e-16)


def test_owens_t_special_values():
    a = np.array([0.0, 0.3, 1.0, 5.0])
    # T(0, a) = atan(a) / (2 pi)
    np.testing.assert_allclose(owens_t(0.0, a), np.arctan(a) / (2 * np.pi), rtol=0, atol=5e-17)
    # T(h, 1) = Phi(h) (1 - Phi(h)) / 2
    h = np.linspace(0, 8, 33)
    np.testing.assert_allclose(owens_t(h, 1.0), 0.5 * special.ndtr(h) * special.ndtr(-h), rtol=1e-9, atol=1e-17)
    # T(h, inf) = (1 - Phi(|h|)) / 2
    np.testing.assert_allclose(owens_t(h, np.inf), 0.5 * special.ndtr(-h), rtol=1e-12, atol=0)


@pytest.mark.parametrize("h,a", [(0.1, 0.999), (1.5, 0.5), (2.5, 1.0), (4.0, 0.2), (6.5, 0.95), (8.5, 1.0),
                                 (0.7, 3.0), (3.0, 50.0)])
def test_owens_t_mpmath(h, a):
    mp.mp.dps = 40
    ref = mp.quad(lambda x: mp.exp(-mp.mpf(h) ** 2 * (1 + x * x) / 2) / (1 + x * x), [0, a]) / (2 * mp.pi)
    got = float(owens_t(h, a))
    assert abs(got - float(ref)) <= 1e-17 + 1e-9 * float(ref)


@pytest.mark.parametrize("rules", ["precise", "fast"])
def test_edge_term_all_branches(rules):
    """D = T(h, tb/h) - T(h, ta/h) for every branch (same sign, straddling, ends beyond h), with
    the precise rules (<= 5e-16) and the kernels' fast rules (<= 1e-14 per Owen's T, so <= 2e-14)."""
    import numba as nb

    from riskplan.risk.owens_t import D2_CUT, edge_term

    fast, tol = (False, 5e-16) if rules == "precise" else (True, 2e-14)

    @nb.njit
    def run(h, ta, tb, out):
        for i in range(h.size):
            out[i] = edge_term(h[i], ta[i], tb[i], fast, D2_CUT)

    rng = np.random.default_rng(11)
    n = 20000
    h = np.concatenate([rng.uniform(0, 9.5, n), rng.uniform(0, 0.05, n // 4)])
    ta = rng.uniform(-12, 12, h.size)
    tb = ta + rng.exponential(3.0, h.size)
    out = np.empty(h.size)
    run(h, ta, tb, out)
    with np.errstate(divide="ignore"):
        ref = special.owens_t(h, tb / h) - special.owens_t(h, ta / h)
    assert np.abs(out - ref).max() <= tol
