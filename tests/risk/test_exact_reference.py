"""Exact probability against deterministic references (absolute error <= 1e-10).

References: the closed-form product of normal CDF differences (axis-aligned box, diagonal S);
``scipy.stats.multivariate_normal.cdf`` with abseps = releps = 1e-12 for axis-aligned boxes with
correlated S (in 2-D scipy agrees with the quadrature oracle to ~1e-15 here); and adaptive
quadrature of the density over the polygon (risk_oracles.quad_polygon_mass, epsabs 1e-15)
for the general cases. Default error budget (``prune_tol`` 1e-12): absolute error <= 1e-10 (the
issue's floor) and within the budget; precise rules (``prune_tol`` 1e-15): relative accuracy in
the tail as well.
"""

import numpy as np
import pytest
from risk_oracles import box_mass_diag, quad_polygon_mass, region
from scipy.stats import multivariate_normal

from riskplan.risk import collision_probability, collision_probability_polygon, rectangle_polygon

TOL = 1e-10
BUDGET = 1e-12
PRECISE = 1e-15


def _cov(sx, sy, rho, theta=0.0):
    c, s = np.cos(theta), np.sin(theta)
    r = np.array([[c, -s], [s, c]])
    return r @ np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]]) @ r.T


@pytest.mark.parametrize("sig", [0.01, 0.1, 0.5, 1.0, 3.0])
@pytest.mark.parametrize("mu", [(0.0, 0.0), (4.5, 0.3), (4.0, 2.0), (3.0, 1.9), (6.0, 3.0), (30.0, 0.0)])
def test_axis_aligned_diagonal(sig, mu):
    es, os_ = np.array([4.5, 1.8]), np.array([3.5, 2.2])
    half = 0.5 * (es + os_)
    se = np.diag([sig**2, (0.6 * sig) ** 2])
    so = np.diag([(0.5 * sig) ** 2, (0.9 * sig) ** 2])
    p = collision_probability([0, 0], 0.0, se, es, mu, np.pi, so, os_)
    ref = box_mass_diag(-half, half, np.asarray(mu), np.diag(se + so))
    assert abs(p - ref) <= min(TOL, BUDGET)
    pp = collision_probability([0, 0], 0.0, se, es, mu, np.pi, so, os_, prune_tol=PRECISE)
    if ref > 1e-250:
        assert abs(pp - ref) <= 1e-9 * ref + 1e-16


@pytest.mark.parametrize("rho", [-0.99, -0.6, 0.3, 0.9, 0.99])
@pytest.mark.parametrize("mu", [(0.5, -0.2), (4.0, 2.0), (4.0, 0.0), (7.0, -3.0)])
def test_axis_aligned_correlated_mvn(rho, mu):
    es, os_ = np.array([4.0, 2.0]), np.array([4.0, 2.0])
    s = _cov(1.2, 0.7, rho)
    p = collision_probability([0, 0], 0.0, 0.3 * s, es, mu, np.pi / 2 * 2, 0.7 * s, os_)
    ref = multivariate_normal(mean=mu, cov=s, abseps=1e-12, releps=1e-12, maxpts=10**6).cdf(
        [4.0, 2.0], lower_limit=[-4.0, -2.0])
    assert abs(p - ref) <= TOL


def _general_cases():
    rng = np.random.default_rng(2024)
    cases = []
    footprints = [
        (rectangle_polygon([4.5, 1.8]), rectangle_polygon([4.8, 2.0])),
        (rectangle_polygon([4.5, 1.8], [1.4, 0.0]), rectangle_polygon([4.0, 1.9], [1.2, 0.1])),
        (np.array([[0.0, 0.0], [3.0, -1.0], [3.5, 1.0], [1.0, 1.5]]), rectangle_polygon([2.0, 2.0])),
    ]
    for sig in [0.01, 0.05, 0.3, 1.0, 3.0]:
        for rho in [-0.99, 0.0, 0.7, 0.99]:
            for where in ["inside", "edge", "vertex", "near", "tail"]:
                ep, op = footprints[len(cases) % 3]
                eh, oh = rng.uniform(-np.pi, np.pi, 2)
                se = _cov(sig, sig * rng.uniform(0.3, 1.0), rho, rng.uniform(0, np.pi))
                so = _cov(sig * rng.uniform(0.2, 1.0), sig * rng.uniform(0.2, 1.0), -0.5 * rho, rng.uniform(0, np.pi))
                cases.append((sig, rho, where, ep, eh, se, op, oh, so, len(cases)))
    return cases


def _place(where, reg, s, rng):
    v = np.array(reg.exterior.coords)[:-1]
    k = rng.integers(len(v))
    a, b = v[k], v[(k + 1) % len(v)]
    n = np.array([b[1] - a[1], a[0] - b[0]])  # outward normal of a CCW... (sign fixed below)
    n /= np.linalg.norm(n)
    mid = 0.5 * (a + b)
    cen = np.array(reg.centroid.coords[0])
    if np.dot(n, mid - cen) < 0:
        n = -n
    sd = np.sqrt(n @ s @ n)
    if where == "inside":
        return cen + 0.3 * (mid - cen)
    if where == "edge":
        return mid
    if where == "vertex":
        return a
    if where == "near":
        return mid + 1.5 * sd * n
    # tail: P around 1e-12
    return mid + 6.5 * sd * n


@pytest.mark.parametrize("case", _general_cases(), ids=lambda c: f"s{c[0]}-r{c[1]}-{c[2]}")
def test_general_quadrature(case):
    sig, rho, where, ep, eh, se, op, oh, so, seed = case
    rng = np.random.default_rng(seed)
    reg = region(ep, eh, op, oh)
    s = se + so
    mu = _place(where, reg, s, rng)
    ego_xy = np.array([10.0, -5.0])
    p = collision_probability_polygon(ego_xy, eh, se, ep, ego_xy + mu, oh, so, op)
    ref = quad_polygon_mass(np.array(reg.exterior.coords)[:-1], mu, s)
    assert abs(p - ref) <= min(TOL, BUDGET)
    if where == "tail":
        assert ref < 1e-9
        pp = collision_probability_polygon(ego_xy, eh, se, ep, ego_xy + mu, oh, so, op, prune_tol=PRECISE)
        if ref > 1e-15:
            assert abs(pp - ref) <= 1e-6 * ref
