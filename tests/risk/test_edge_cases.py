"""Edge cases of the closed form, validation errors, broadcasting, pruning."""

import numpy as np
import pytest
from risk_oracles import box_mass_diag, quad_polygon_mass, region
from scipy import special

from riskplan.risk import (
    DEFAULT_PRUNE_TOL,
    collision_probability,
    collision_probability_polygon,
    rectangle_polygon,
)

E = dict(ego_xy=[0.0, 0.0], ego_heading=0.0, ego_cov=0.2 * np.eye(2), ego_size=[4.0, 2.0])
O = dict(obs_xy=[3.0, 1.0], obs_heading=0.0, obs_cov=0.3 * np.eye(2), obs_size=[4.0, 2.0])


def test_parallel_headings_zero_length_edges():
    # parallel rectangles: four of the eight merged edges have zero length
    for th in (0.0, np.pi / 2, np.pi, 0.7):
        p = collision_probability([0, 0], th, 0.25 * np.eye(2), [4, 2], [0, 0], th + np.pi, 0.25 * np.eye(2), [4, 2])
        # C is the 8 x 4 rectangle about the mean, rotated; S = 0.5 I is isotropic
        ref = box_mass_diag(np.array([-4, -2]), np.array([4, 2]), np.zeros(2), np.array([0.5, 0.5]))
        assert abs(p - ref) <= 1e-14


def test_zero_size_footprints():
    # a segment (zero width) against a rectangle, continuous with a thin rectangle
    a = collision_probability(**E | dict(ego_size=[4.0, 0.0]), **O)
    b = collision_probability(**E | dict(ego_size=[4.0, 1e-12]), **O)
    assert abs(a - b) <= 1e-11
    # two points: the collision set has no area
    assert collision_probability(**E | dict(ego_size=[0.0, 0.0]), **O | dict(obs_size=[0.0, 0.0])) == 0.0


@pytest.mark.parametrize("mu,expected", [
    ((4.0, 0.0), 0.5),   # on an edge of C = [-4, 4] x [-2, 2]
    ((4.0, 2.0), 0.25),  # on a vertex
    ((0.0, 2.0), 0.5),
])
def test_mean_exactly_on_the_boundary(mu, expected):
    # identity covariances -> Cholesky is exact and the edge lines pass exactly through the mean
    p = collision_probability([0, 0], 0.0, 0.5e-6 * np.eye(2), [4, 2], mu, 0.0, 0.5e-6 * np.eye(2), [4, 2])
    assert abs(p - expected) <= 1e-12
    p = collision_probability([0, 0], 0.0, 0.5 * np.eye(2), [4, 2], mu, 0.0, 0.5 * np.eye(2), [4, 2])
    ref = box_mass_diag(np.array([-4.0, -2.0]), np.array([4.0, 2.0]), np.asarray(mu), np.ones(2))
    assert abs(p - ref) <= 1e-14


def test_edge_line_through_the_mean_outside():
    # the mean lies on the extension of the top edge (y = 2), outside C
    p = collision_probability([0, 0], 0.0, 0.5 * np.eye(2), [4, 2], [7.0, 2.0], 0.0, 0.5 * np.eye(2), [4, 2])
    ref = box_mass_diag(np.array([-4.0, -2.0]), np.array([4.0, 2.0]), np.array([7.0, 2.0]), np.ones(2))
    assert abs(p - ref) <= 1e-14


@pytest.mark.parametrize("cov", [
    np.zeros((2, 2)),
    np.diag([1.0, 0.0]),
    np.array([[1.0, 1.0], [1.0, 1.0]]),          # rho = 1 exactly
    np.array([[1.0, -1.0], [-1.0, 1.0]]) * 1e-4,  # rho = -1
    np.diag([4.0, 1e-30]),
])
def test_singular_covariance(cov):
    ep, op = rectangle_polygon([4.5, 1.8]), rectangle_polygon([4.0, 2.0])
    mu = np.array([3.0, 1.3])
    p = collision_probability_polygon([0, 0], 0.4, cov, ep, mu, -0.3, np.zeros((2, 2)), op)
    assert 0.0 <= p <= 1.0
    # reference: the limit of a slightly regularised covariance
    reg = region(ep, 0.4, op, -0.3)
    ref = quad_polygon_mass(np.array(reg.exterior.coords)[:-1], mu, cov + 1e-13 * np.eye(2))
    assert abs(p - ref) <= 1e-6


def test_near_singular_matches_quadrature():
    s = np.array([[1.0, 0.999999], [0.999999, 1.0]])
    ep, op = rectangle_polygon([4.5, 1.8]), rectangle_polygon([4.0, 2.0])
    mu = np.array([2.0, 2.5])
    p = collision_probability_polygon([0, 0], 0.4, s, ep, mu, -0.3, np.zeros((2, 2)), op)
    reg = region(ep, 0.4, op, -0.3)
    ref = quad_polygon_mass(np.array(reg.exterior.coords)[:-1], mu, s)
    assert abs(p - ref) <= 1e-10


def test_result_is_clipped_and_exactly_one_deep_inside():
    p = collision_probability([0, 0], 0.0, 1e-4 * np.eye(2), [4, 2], [0, 0], 0.3, 1e-4 * np.eye(2), [4, 2])
    assert p == 1.0
    p = collision_probability([0, 0], 0.0, 1e-4 * np.eye(2), [4, 2], [100, 0], 0.3, 1e-4 * np.eye(2), [4, 2],
                              prune=False)
    assert p == 0.0


# ---------------------------------------------------------------- broadcasting and shapes

def test_planning_batch_shapes_and_broadcasting():
    rng = np.random.default_rng(0)
    c, t, m = 5, 4, 3
    exy = rng.uniform(-5, 5, (c, t, 1, 2))
    ehd = rng.uniform(-3, 3, (c, t, 1))
    ecov = 0.3 * np.eye(2)
    oxy = rng.uniform(-5, 5, (1, t, m, 2))
    ohd = rng.uniform(-3, 3, (1, t, m))
    ocov = np.broadcast_to(0.5 * np.eye(2), (1, t, m, 2, 2))
    p = collision_probability(exy, ehd, ecov, [4.5, 1.8], oxy, ohd, ocov, [4.0, 2.0])
    assert p.shape == (c, t, m)
    for i, j, k in [(0, 0, 0), (4, 3, 2), (2, 1, 0), (3, 0, 2)]:
        q = collision_probability(exy[i, j, 0], ehd[i, j, 0], ecov, [4.5, 1.8], oxy[0, j, k], ohd[0, j, k],
                                  ocov[0, j, k], [4.0, 2.0])
        assert q.shape == ()
        assert abs(p[i, j, k] - q) <= 1e-15  # numpy cos/sin on arrays may round differently


def test_validate_false_and_prune_false_agree():
    rng = np.random.default_rng(1)
    exy = rng.uniform(-30, 30, (200, 2))
    args = (exy, rng.uniform(-3, 3, 200), 0.5 * np.eye(2), [4.5, 1.8], [0, 0], 0.2, 0.8 * np.eye(2), [4, 2])
    a = collision_probability(*args)
    b = collision_probability(*args, validate=False)
    c = collision_probability(*args, prune=False)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() <= DEFAULT_PRUNE_TOL
    assert (a == 0).sum() > 50 and (a > 1e-3).sum() > 3


def test_pruning_bound_is_rigorous():
    rng = np.random.default_rng(5)
    n = 20000
    exy = rng.uniform(-25, 25, (n, 2))
    sig = np.exp(rng.uniform(np.log(0.05), np.log(3.0), n))
    ecov = sig[:, None, None] ** 2 * np.eye(2)
    args = (exy, rng.uniform(-3, 3, n), ecov, [4.5, 1.8], [0, 0], 0.2, 0.5 * np.eye(2), [4, 2])
    raw = collision_probability(*args, prune=False)
    for tol in (1e-15, 1e-8, 1e-3):
        pr = collision_probability(*args, prune_tol=tol)
        pruned = (pr == 0) & (raw > 0)
        assert raw[pruned].max(initial=0.0) <= tol
    # the documented bound itself
    mu = -exy
    m = np.linalg.norm(mu, axis=1)
    s = ecov + 0.5 * np.eye(2)
    u = mu / m[:, None]
    sd = np.sqrt(np.einsum("ni,nij,nj->n", u, s, u))
    rr = np.hypot(2.25, 0.9) + np.hypot(2.0, 1.0)
    bound = np.where(m > rr, special.ndtr(-(m - rr) / sd), 1.0)
    assert (raw <= bound * (1 + 1e-9) + 1e-300).all()


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("override,name", [
    (dict(ego_cov=[[1.0, 0.5], [0.4, 1.0]]), "ego_cov"),
    (dict(obs_cov=[[1.0, 2.0], [2.0, 1.0]]), "obs_cov"),
    (dict(obs_cov=[[-1.0, 0.0], [0.0, 1.0]]), "obs_cov"),
    (dict(ego_xy=[np.nan, 0.0]), "ego_xy"),
    (dict(obs_heading=np.inf), "obs_heading"),
    (dict(ego_size=[-1.0, 2.0]), "ego_size"),
    (dict(obs_size=[4.0, np.nan]), "obs_size"),
    (dict(ego_xy=np.zeros((3, 2)), ego_heading=np.zeros(4)), "ego_heading"),
    (dict(obs_xy=np.zeros((3, 2)), ego_xy=np.zeros((4, 2))), "obs_"),
    (dict(ego_cov=np.eye(3)), "ego_cov"),
    (dict(ego_xy=[1.0, 2.0, 3.0]), "ego_xy"),
])
def test_invalid_input_raises_naming_the_argument(override, name):
    kw = E | O | override
    with pytest.raises(ValueError, match=name):
        collision_probability(**kw)


def test_invalid_polygon():
    bad = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]])  # not convex
    with pytest.raises(ValueError, match="obs_polygon"):
        collision_probability_polygon([0, 0], 0.0, np.eye(2), rectangle_polygon([1, 1]), [0, 0], 0.0, np.eye(2), bad)
    with pytest.raises(ValueError, match="ego_polygon"):
        collision_probability_polygon([0, 0], 0.0, np.eye(2), np.zeros((2, 2)), [0, 0], 0.0, np.eye(2), bad[:3])


def test_clockwise_polygon_is_accepted():
    ccw = rectangle_polygon([4.0, 2.0], [1.0, 0.0])
    a = collision_probability_polygon([0, 0], 0.3, np.eye(2), ccw, [2, 1], 1.0, np.eye(2), ccw)
    b = collision_probability_polygon([0, 0], 0.3, np.eye(2), ccw[::-1], [2, 1], 1.0, np.eye(2), ccw[::-1])
    assert a == b


def test_import_riskplan_stays_light():
    import subprocess
    import sys

    code = "import sys, riskplan; assert 'numba' not in sys.modules and 'scipy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
