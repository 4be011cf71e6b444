"""Aggregation over steps; the Mahalanobis and Gauss-Legendre approximations."""

import numpy as np
import pytest

from riskplan.risk import (
    aggregate_steps,
    collision_probability,
    gauss_legendre_probability,
    mahalanobis_distance,
    mahalanobis_probability,
    trajectory_collision_probability,
)


def test_aggregate_max_and_union():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 0.3, (4, 6, 3))
    np.testing.assert_array_equal(aggregate_steps(p, axis=1), p.max(1))
    np.testing.assert_allclose(aggregate_steps(p, axis=1, method="union"), 1 - np.prod(1 - p, axis=1), atol=1e-15)
    tiny = np.full(10, 1e-20)
    assert aggregate_steps(tiny, method="union") == pytest.approx(1e-19, rel=1e-12)
    assert aggregate_steps(np.array([0.2, 1.0]), method="union") == 1.0
    with pytest.raises(ValueError, match="method"):
        aggregate_steps(p, method="mean")


def test_trajectory_collision_probability():
    rng = np.random.default_rng(1)
    exy = rng.uniform(-5, 5, (3, 5, 1, 2))
    oxy = rng.uniform(-5, 5, (1, 5, 2, 2))
    args = (exy, 0.0, 0.3 * np.eye(2), [4.5, 1.8], oxy, 0.5, 0.4 * np.eye(2), [4, 2])
    per_step = collision_probability(*args)
    np.testing.assert_array_equal(trajectory_collision_probability(*args), per_step.max(1))
    u = trajectory_collision_probability(*args, method="union")
    assert u.shape == (3, 2) and (u >= per_step.max(1) - 1e-15).all()


def test_mahalanobis_distance():
    rng = np.random.default_rng(2)
    exy, oxy = rng.normal(0, 5, (2, 50, 2))
    a = rng.normal(0, 1, (50, 2, 2))
    ecov = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(2)
    ocov = 0.2 * np.eye(2)
    d = mahalanobis_distance(exy, ecov, oxy, ocov)
    mu = oxy - exy
    ref = np.sqrt(np.einsum("ni,nij,nj->n", mu, np.linalg.inv(ecov + ocov), mu))
    np.testing.assert_allclose(d, ref, rtol=1e-10)


def test_mahalanobis_probability_small_footprints():
    # point-density approximation is good when the footprints are small against sigma
    args = ([0, 0], 0.3, 4.0 * np.eye(2), [0.2, 0.1], [1.0, 2.0], 1.1, 3.0 * np.eye(2), [0.15, 0.1])
    assert mahalanobis_probability(*args) == pytest.approx(collision_probability(*args), rel=1e-3)
    # and poor for cars with small uncertainty
    args = ([0, 0], 0.3, 0.01 * np.eye(2), [4.5, 1.8], [1.0, 0.5], 1.1, 0.01 * np.eye(2), [4.5, 1.8])
    assert abs(mahalanobis_probability(*args) - collision_probability(*args)) > 0.5


def test_gauss_legendre_close_for_large_sigma_poor_for_small():
    rng = np.random.default_rng(3)
    n = 400
    exy = rng.uniform(-4, 4, (n, 2))
    hd = rng.uniform(-3, 3, n)
    for sig, good in ((1.0, True), (0.05, False)):
        cov = sig**2 * np.eye(2)
        args = (exy, hd, cov, [4.5, 1.8], [0, 0], 0.4, cov, [4.0, 2.0])
        ex = collision_probability(*args)
        gl = gauss_legendre_probability(*args)
        err = np.abs(gl - ex)
        if good:
            assert err.max() < 1e-6
        else:
            assert (err > 1e-3).mean() > 0.05
