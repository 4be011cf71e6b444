"""The group maximum (``collision_probability_max``) against the maximum of every pair, and its bound.

Oracles: the pair kernel evaluated on every pair (itself held to quadrature and Monte Carlo in the
other risk tests) followed by ``max``; for the support-function bound, Monte Carlo-free closed
form: the normal tail of the projection ``u . r``, checked against the exact pair values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import ndtr

from riskplan.risk import (
    collision_probability,
    collision_probability_max,
    collision_probability_polygon,
    rectangle_polygon,
)
from riskplan.risk.group_max import _bound_z
from riskplan.risk.kernel import METHOD_EXACT

EGO = np.array([4.508, 1.61])
OBS = np.array([4.8, 2.0])


def _cov(rng, shape, lo, hi):
    s1 = np.exp(rng.uniform(np.log(lo), np.log(hi), shape))
    s2 = s1 * rng.uniform(0.3, 1.0, shape)
    a = rng.uniform(-np.pi, np.pi, shape)
    c, s = np.cos(a), np.sin(a)
    out = np.empty(shape + (2, 2))
    out[..., 0, 0] = (s1 * c) ** 2 + (s2 * s) ** 2
    out[..., 1, 1] = (s1 * s) ** 2 + (s2 * c) ** 2
    out[..., 0, 1] = out[..., 1, 0] = (s1**2 - s2**2) * c * s
    return out


def _planner_like(seed: int, c: int = 60, k: int = 30, m: int = 9, spread: float = 25.0, lo=0.2, hi=1.5):
    """Candidates (C, K, 1) against obstacles (1, K, M): a trajectory batch as the planner builds it."""
    rng = np.random.default_rng(seed)
    exy = rng.uniform(-spread, spread, (c, 1, 1, 2)) + np.linspace(0, 20, k)[None, :, None, None] * [1.0, 0.1]
    eth = rng.uniform(-0.4, 0.4, (c, k, 1))
    oxy = rng.uniform(-spread, spread, (1, 1, m, 2)) + np.linspace(0, 15, k)[None, :, None, None] * [1.0, 0.0]
    oth = rng.uniform(-np.pi, np.pi, (1, 1, m)) * np.ones((1, k, 1))
    ocov = _cov(rng, (1, k, m), lo, hi) * np.linspace(0.2, 1.5, k)[None, :, None, None, None]
    ecov = 0.01 * np.eye(2)
    return exy, eth, ecov, EGO, oxy, oth, ocov, OBS


@pytest.mark.parametrize("seed", range(6))
def test_group_max_equals_max_of_all_pairs(seed):
    args = _planner_like(seed, lo=0.2 if seed % 2 else 0.05, hi=1.5 if seed % 2 else 0.4)
    full = collision_probability(*args)
    ref = full.reshape(full.shape[0], -1).max(1)
    got, n_eval = collision_probability_max(*args, n_reduce=2, return_evaluated=True)
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= 1e-12
    # where the maximum is above the error budget the value is the same pair's, bit for bit, as
    # the pair-by-pair evaluation (the default kernel batches the quadratures: equal to rounding)
    exy, eth, ecov, es, oxy, oth, ocov, os_ = args
    scalar = collision_probability_polygon(exy, eth, ecov, rectangle_polygon(es), oxy, oth, ocov,
                                           rectangle_polygon(os_), _method=METHOD_EXACT)
    assert np.abs(scalar - full).max() <= 1e-14
    ref_scalar = scalar.reshape(scalar.shape[0], -1).max(1)
    big = ref > 1e-10
    assert big.any()
    np.testing.assert_array_equal(got[big], ref_scalar[big])
    # it evaluates fewer pairs than the pair kernel's pruning leaves
    assert 0 < n_eval < int((full > 0).sum())


def test_group_max_over_one_axis_and_three_axes():
    args = _planner_like(11)
    full = collision_probability(*args)
    one = collision_probability_max(*args, n_reduce=1)
    assert one.shape == full.shape[:2]
    assert np.abs(one - full.max(-1)).max() <= 1e-12
    three = collision_probability_max(*args, n_reduce=3)
    assert three.shape == ()
    assert abs(float(three) - full.max()) <= 1e-12


def test_wide_uncertainty_all_pairs_close():
    rng = np.random.default_rng(3)
    g, m = 400, 6
    exy = np.zeros((g, 1, 2))
    eth = rng.uniform(-np.pi, np.pi, (g, 1))
    ang = rng.uniform(-np.pi, np.pi, (g, m))
    d = rng.uniform(0.0, 10.0, (g, m))
    oxy = d[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    oth = rng.uniform(-np.pi, np.pi, (g, m))
    ecov = _cov(rng, (g, 1), 0.5, 1.5)
    ocov = _cov(rng, (g, m), 0.5, 1.5)
    full = collision_probability(exy, eth, ecov, EGO, oxy, oth, ocov, OBS)
    got = collision_probability_max(exy, eth, ecov, EGO, oxy, oth, ocov, OBS, n_reduce=1)
    assert np.abs(got - full.max(1)).max() <= 1e-12
    assert (got > 0.1).mean() > 0.3


def test_coincident_overlapping_and_absent_obstacles():
    # same position (|mu| = 0), overlapping footprints, and obstacles 1e7 m away (the planner's
    # stand-in for "not present"): 1, a value, and exactly 0
    exy = np.zeros((3, 1, 2))
    eth = np.zeros((3, 1))
    oxy = np.array([[[0.0, 0.0]], [[3.0, 0.5]], [[1e7, 1e7]]])
    oth = np.zeros((3, 1))
    cov = np.broadcast_to(0.04 * np.eye(2), (3, 1, 2, 2))
    full = collision_probability(exy, eth, cov, EGO, oxy, oth, cov, OBS)
    got = collision_probability_max(exy, eth, cov, EGO, oxy, oth, cov, OBS, n_reduce=1)
    np.testing.assert_allclose(got, full[:, 0], atol=1e-12)
    assert got[0] > 0.99 and got[2] == 0.0


def test_support_bound_holds_and_is_tighter_than_the_radius_bound():
    rng = np.random.default_rng(8)
    ep, op = rectangle_polygon(EGO), rectangle_polygon(OBS)
    n = 3000
    eth, oth, ang = rng.uniform(-np.pi, np.pi, (3, n))
    d = rng.uniform(0.0, 15.0, n)
    mu = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    ecov = _cov(rng, (n,), 0.1, 1.0)
    ocov = _cov(rng, (n,), 0.1, 1.0)
    p = collision_probability(np.zeros((n, 2)), eth, ecov, EGO, mu, oth, ocov, OBS, prune=False)
    tighter = 0
    for i in range(n):
        rot = lambda poly, t: poly @ np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])  # noqa: E731
        ev, ov = rot(ep, eth[i]), rot(op, oth[i])
        s = ecov[i] + ocov[i]
        z = _bound_z(mu[i, 0], mu[i, 1], s[0, 0], s[0, 1], s[1, 1], ev[None, :, 0].copy(), ev[None, :, 1].copy(), 0,
                     ov[None, :, 0].copy(), ov[None, :, 1].copy(), 0)
        bound = 1.0 if z < -1e299 else float(ndtr(-z))
        assert p[i] <= bound + 1e-13
        u = mu[i] / np.linalg.norm(mu[i])
        rr = np.hypot(*EGO) / 2 + np.hypot(*OBS) / 2
        su = math.sqrt(u @ s @ u)
        radius_bound = 1.0 if d[i] <= rr else float(ndtr(-(d[i] - rr) / su))
        assert bound <= radius_bound + 1e-15
        tighter += bound < 0.5 * radius_bound
    assert tighter > n // 4


@pytest.mark.parametrize("seed", range(4))
def test_weighted_group_max_equals_the_weighted_max_of_all_pairs(seed):
    """row_weights (a discounted trajectory risk): max_k w_k max_m P(k, m) over every pair, and
    fewer evaluations than pairs the pruning leaves; n_reduce=3 weights the (C, K) rows."""
    args = _planner_like(20 + seed, lo=0.2, hi=1.5)
    full = collision_probability(*args)
    k = full.shape[1]
    w = np.exp(-0.1 * np.arange(1, k + 1) / (0.3 + seed))
    ref = (full * w[None, :, None]).max(axis=(1, 2))
    got, n_eval = collision_probability_max(*args, n_reduce=2, row_weights=w, return_evaluated=True)
    assert ref.max() > 1e-3
    assert np.abs(got - ref).max() <= 1e-12
    assert 0 < n_eval < int((full > 0).sum())
    w2 = np.random.default_rng(seed).uniform(0.0, 1.0, full.shape[:2])
    three = collision_probability_max(*args, n_reduce=3, row_weights=w2)
    assert abs(float(three) - (full * w2[..., None]).max()) <= 1e-12


def test_bad_row_weights_are_refused():
    args = _planner_like(0, c=3, k=4, m=2)
    with pytest.raises(ValueError, match="row_weights"):
        collision_probability_max(*args, n_reduce=2, row_weights=np.ones(3))
    with pytest.raises(ValueError, match="row_weights"):
        collision_probability_max(*args, n_reduce=2, row_weights=np.full(4, 1.5))


def test_bad_reduce_axes_are_refused():
    args = _planner_like(0, c=3, k=4, m=2)
    with pytest.raises(ValueError, match="n_reduce"):
        collision_probability_max(*args, n_reduce=0)
    with pytest.raises(ValueError, match="n_reduce"):
        collision_probability_max(*args, n_reduce=4)


def test_trajectory_and_pose_risk_use_it_and_agree():
    from riskplan.planning.risk_eval import pose_risk, trajectory_max_risk, trajectory_risk
    from riskplan.types import Predictions

    rng = np.random.default_rng(4)
    m, n1 = 5, 31
    t = np.arange(n1) * 0.1
    xy = np.stack([rng.uniform(5, 40, m)[:, None] + 8 * t, rng.uniform(-4, 4, m)[:, None] + 0 * t], -1)
    cov = _cov(rng, (m, n1), 0.1, 0.3) * (1 + 3 * t)[None, :, None, None]
    valid = np.ones((m, n1), bool)
    valid[0, 20:] = False                       # an obstacle that leaves the scene
    pred = Predictions(xy=xy, heading=np.zeros((m, n1)), cov=cov, size=np.tile(OBS, (m, 1)), valid=valid,
                       ids=np.arange(m))
    c = 200
    states = np.zeros((c, n1, 5))
    states[..., 0] = rng.uniform(8, 14, c)[:, None] * t
    states[..., 1] = rng.uniform(-4, 4, c)[:, None] * t / 3
    states[..., 4] = rng.uniform(-0.2, 0.2, c)[:, None]
    ref, _ = trajectory_risk(states, pred, 0.1)
    got = trajectory_max_risk(states, pred, 0.1)
    assert np.abs(got - ref).max() <= 1e-12 and ref.max() > 0.01
    g = pose_risk(states[:, -1, :2], states[:, -1, 4], pred, 30, 0.1)
    ref_g = pose_risk(states[:, -1, :2], states[:, -1, 4], pred, 30, 0.1, method="gl21")
    assert np.abs(g - ref_g).max() < 0.05      # a second method (21-node quadrature) agrees
    from riskplan.planning.risk_eval import footprint_centers
    from riskplan.vehicle.params import BMW_320I

    centres = footprint_centers(states[:, -1, :2], states[:, -1, 4])
    full = collision_probability(
        centres[:, None], states[:, -1, None, 4], 0.01 * np.eye(2), np.array(BMW_320I.size),
        np.where(valid[None, :, 30, None], xy[None, :, 30], 1e7), np.zeros((1, m)), cov[None, :, 30], OBS)
    assert np.abs(g - full.max(1)).max() <= 1e-12
