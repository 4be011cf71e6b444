"""Error budget (prune_tol) and the threaded pair loop."""

import numpy as np
import pytest

from riskplan.risk import collision_probability
from riskplan.risk.exact import FAST_RULES_MIN_TOL, error_budget
from riskplan.risk.owens_t import D2_CUT


def _scene(seed=0, c=60, t=12, m=5):
    """Candidates (C, T, 1) against obstacles (1, T, M): near, far and overlapping pairs."""
    rng = np.random.default_rng(seed)
    tt = np.arange(1, t + 1) * 0.25
    v = rng.uniform(2.0, 12.0, c)
    k = rng.uniform(-0.08, 0.08, c)
    hd = k[:, None] * v[:, None] * tt
    kk = np.where(np.abs(k) < 1e-9, 1e-9, k)[:, None]
    exy = np.stack([np.sin(hd) / kk, (1 - np.cos(hd)) / kk], -1)[:, :, None]
    ecov = (0.05 + 0.05 * tt)[None, :, None, None, None] * np.eye(2)
    oxy = (rng.uniform(-25, 25, (m, 2))[None] + rng.uniform(-6, 6, (m, 2))[None] * tt[:, None, None])[None]
    ohd = rng.uniform(-np.pi, np.pi, (1, t, m))
    a = rng.uniform(0.1, 2.0, (1, t, m))
    b = rng.uniform(-0.5, 0.5, (1, t, m))
    ocov = np.stack([np.stack([a, b * np.sqrt(a)], -1), np.stack([b * np.sqrt(a), 1.2 * np.ones_like(a)], -1)], -2)
    return exy, hd[:, :, None], ecov, [4.5, 1.8], oxy, ohd, ocov, [4.8, 2.0]


def test_budget_selects_rules():
    assert error_budget(1e-12)[0] is True and error_budget(1e-12)[1] < D2_CUT
    assert error_budget(FAST_RULES_MIN_TOL / 10) == (False, D2_CUT)


@pytest.mark.parametrize("tol", [1e-12, 1e-9, 1e-6])
def test_default_budget_is_kept(tol):
    """Oracle: the same batch with the precise rules, no pruning (<= ~1e-15 of exact)."""
    sc = _scene()
    ref = collision_probability(*sc, prune=False, prune_tol=1e-15)
    for prune in (True, False):
        p = collision_probability(*sc, prune=prune, prune_tol=tol)
        assert np.abs(p - ref).max() <= tol
    assert (ref > 1e-3).any() and (ref < 1e-12).any()     # the scene has both kinds of pair


def test_threads_give_the_same_result():
    sc = _scene(1, c=200)
    one = collision_probability(*sc)
    two = collision_probability(*sc, threads=2)
    np.testing.assert_array_equal(one, two)
    empty = collision_probability(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2, 2)), [4, 2],
                                  [0.0, 0.0], 0.0, np.eye(2), [4, 2], threads=2)
    assert empty.shape == (0,)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_threads_bad_value(bad):
    sc = _scene()
    with pytest.raises(ValueError, match="threads"):
        collision_probability(*sc, threads=bad)
