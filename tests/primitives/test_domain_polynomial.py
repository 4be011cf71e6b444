"""Training domain, sampling, mirror symmetry and the analytic primitives."""

import numpy as np

from riskplan.primitives.domain import DEFAULT_DOMAIN, Domain, mirror
from riskplan.primitives.polynomial import (
    hermite_baseline,
    min_jerk_profile_basis,
    quartic_primitive,
    quintic_primitive,
)


def test_sample_is_deterministic_and_in_domain():
    a = DEFAULT_DOMAIN.sample(500, np.random.default_rng(1))
    b = DEFAULT_DOMAIN.sample(500, np.random.default_rng(1))
    # equal up to rounding (numpy's SIMD transcendental functions may differ by 1 ulp with
    # memory alignment)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert a.shape == (500, 8)
    assert DEFAULT_DOMAIN.contains(a).all()
    np.testing.assert_array_equal(a[:, :3], 0)
    p = DEFAULT_DOMAIN.vehicle
    assert (a[:, 3] >= 0).all() and (a[:, 3] <= 28).all()
    lat = a[:, 3] ** 2 * np.tan(np.abs(a[:, 4])) / p.wheelbase
    assert (lat <= p.a_lat_max + 1e-6).all()
    assert (np.abs(a[:, 7]) <= 1.6 + 1e-9).all()


def test_contains_rejects_outside_and_nan():
    d = DEFAULT_DOMAIN
    good = np.array([0, 0, 0, 10.0, 0.0, 30.0, 0.0, 0.0])
    assert d.contains(good[None])[0]
    bad = np.stack([good] * 5)
    bad[0, 3] = 35.0          # too fast
    bad[1, 4] = 0.5           # steering beyond the lateral-acceleration reach at 10 m/s
    bad[2, 5] = 200.0         # goal beyond the full-acceleration distance
    bad[3, 7] = 2.0           # heading beyond 1.6 rad
    bad[4, 5] = np.nan
    assert not d.contains(bad).any()
    # a goal needing a turning radius below the minimum
    tight = np.array([[0, 0, 0, 1.0, 0.0, 1.0, 1.5, 1.5]])
    assert d.turning_radius(tight)[0] < d.r_min
    assert not d.contains(tight)[0]


def test_s_limits_physics():
    d = DEFAULT_DOMAIN
    lo, hi = d.s_limits(np.array([0.0, 28.0]))
    # from standstill the jerk-limited full acceleration covers less than a_max T^2 / 2
    assert 0 <= lo[0] < 1.0 and hi[0] < 0.5 * 11.5 * 9
    assert hi[1] <= 28 * 3 and lo[1] > 28**2 / (2 * 11.5)


def test_domain_roundtrip():
    d = Domain(phi_max=1.0)
    assert Domain.from_dict(d.to_dict()) == d


def test_mirror_is_an_involution():
    q = DEFAULT_DOMAIN.sample(20, np.random.default_rng(2))
    st = hermite_baseline(q)
    mq, ms, _ = mirror(q, st)
    q2, s2, _ = mirror(mq, ms)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(s2, st)
    # the baseline itself is mirror-symmetric
    np.testing.assert_allclose(hermite_baseline(mq), ms, atol=1e-9)


def test_hermite_baseline_hits_boundary_conditions():
    q = DEFAULT_DOMAIN.sample(200, np.random.default_rng(3))
    b = hermite_baseline(q)
    assert b.shape == (200, 31, 5)
    np.testing.assert_allclose(b[:, 0, :], np.c_[np.zeros((200, 2)), q[:, 3:5], np.zeros(200)], atol=1e-9)
    np.testing.assert_allclose(b[:, -1, [0, 1, 4]], q[:, 5:8], atol=1e-6)


def test_min_jerk_basis_oracle():
    # independent oracle: the discretised problem (third differences on a fine grid, equality
    # constrained least squares solved through its KKT system)
    bv, bl = min_jerk_profile_basis(3.0, 30)
    v0, L = 5.0, 30.0
    s = v0 * bv[0] + L * bl[0]
    m, h = 600, 3.0 / 600
    D3 = np.zeros((m - 2, m + 1))
    for i in range(m - 2):
        D3[i, i:i + 4] = [-1, 3, -3, 1]
    # (the scale of the objective does not move the minimiser; rows are kept O(1))
    A = np.zeros((4, m + 1))
    A[0, 0] = 1                          # s(0) = 0
    A[1, :3] = [-1.5, 2, -0.5]           # s'(0) h = v0 h (second order)
    A[2, m] = 1                          # s(T) = L
    A[3, m - 2:] = [1, -2, 1]            # s''(T) h^2 = 0
    rhs = np.array([0, v0 * h, L, 0])
    K = np.block([[D3.T @ D3, A.T], [A, np.zeros((4, 4))]])
    sol = np.linalg.solve(K, np.concatenate([np.zeros(m + 1), rhs]))[: m + 1]
    np.testing.assert_allclose(s, sol[::20], atol=2e-2)


def test_quintic_primitive_boundary_conditions():
    q = np.array([[0, 0, 0, 10.0, 0.0, 35.0, 3.0, 0.2]])
    st = quintic_primitive(q, vf=np.array([12.0]))
    np.testing.assert_allclose(st[0, 0], [0, 0, 10, 0, 0], atol=1e-9)
    np.testing.assert_allclose(st[0, -1, [0, 1, 2, 4]], [35, 3, 12, 0.2], atol=1e-9)
    st4 = quartic_primitive(q)
    assert st4.shape == (1, 31, 5)
    np.testing.assert_allclose(st4[0, -1, [0, 1]], [35, 3], atol=0.05)


def test_s_limit_table_matches_direct_computation():
    v = np.random.default_rng(4).uniform(0, 28, 200)
    lo, hi = DEFAULT_DOMAIN.s_limits(v)
    lo2, hi2 = DEFAULT_DOMAIN.s_limits_exact(v)
    np.testing.assert_allclose(lo, lo2, atol=5e-4)
    np.testing.assert_allclose(hi, hi2, atol=5e-4)


def test_rollout_goals_are_mostly_feasible():
    # goals drawn as end poses of limited rollouts: the OCP solves them (independent check of
    # the sampler through the solver)
    from riskplan.primitives.ocp import solve_min_jerk

    q = DEFAULT_DOMAIN._draw_rollout(30, np.random.default_rng(9))
    assert len(q) >= 20
    # fatrop first, IPOPT for its failures (the generator's --fallback): feasibility, not one solver
    ok = [solve_min_jerk(qq).ok or solve_min_jerk(qq, "ipopt").ok for qq in q]
    assert np.mean(ok) >= 0.9

