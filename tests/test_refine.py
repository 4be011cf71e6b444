"""MPC refinement: acados + HPIPM against casadi + IPOPT (and fatrop) on the same OCP."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.planning.refine import AcadosRefiner, CasadiRefiner, RefineConfig, build_refiner
from riskplan.vehicle import check_limits
from riskplan.vehicle.model import rollout


def _lane_change(v: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """A quintic lane change (not exactly feasible for the model) as a reference."""
    t = np.linspace(0, 3, 31)
    tau = t / 3
    ref = np.zeros((31, 5))
    ref[:, 0] = v * t
    ref[:, 1] = offset * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    ref[:, 2] = v
    ref[:, 4] = np.arctan2(np.gradient(ref[:, 1]), np.gradient(ref[:, 0]))
    curv = np.gradient(ref[:, 4]) / np.maximum(np.gradient(ref[:, 0]), 1e-6)
    ref[:, 3] = np.arctan(curv * 2.5788)
    return np.array([0.0, 0.0, v, 0.0, 0.0]), ref


@pytest.fixture(scope="module")
def tight():
    cfg = RefineConfig(tol=1e-9, max_iter=100)
    return AcadosRefiner(cfg), CasadiRefiner(cfg, solver="ipopt")


@pytest.mark.parametrize("v, offset", [(10.0, 3.5), (20.0, -2.0), (4.0, 1.0)])
def test_acados_matches_ipopt(tight, v, offset):
    acados, ipopt = tight
    x0, ref = _lane_change(v, offset)
    a = acados.refine(x0, ref)
    b = ipopt.refine(x0, ref)
    assert a.success and b.success, (a.status, b.status)
    np.testing.assert_allclose(a.states, b.states, atol=1e-6)
    np.testing.assert_allclose(a.controls, b.controls, atol=1e-5)


def test_fatrop_backend_agrees_with_ipopt():
    cfg = RefineConfig()
    x0, ref = _lane_change(12.0, 3.0)
    a = CasadiRefiner(cfg, solver="fatrop").refine(x0, ref)
    b = CasadiRefiner(cfg, solver="ipopt").refine(x0, ref)
    assert a.success and b.success
    np.testing.assert_allclose(a.states, b.states, atol=1e-5)


def test_refined_trajectory_satisfies_every_limit_and_is_consistent():
    refiner = build_refiner("acados")
    x0, ref = _lane_change(25.0, 10.0)  # aggressive: the reference itself violates the ellipse
    ref_limits = check_limits(ref, np.diff(ref[:, 2:4], axis=0) / 0.1)
    assert not ref_limits.ok
    res = refiner.refine(x0, ref)
    assert res.success, res.status
    assert check_limits(res.states, res.controls).ok
    np.testing.assert_allclose(res.states, rollout(x0, res.controls, 0.1), atol=1e-12)
    np.testing.assert_allclose(res.states[0], x0)


def test_exact_reference_is_reproduced():
    x0 = np.array([0.0, 0.0, 8.0, 0.05, 0.2])
    u = np.tile([0.5, -0.02], (30, 1))
    ref = rollout(x0, u, 0.1)
    res = build_refiner("acados", RefineConfig(r_diag=(1e-6, 1e-6), tol=1e-9, max_iter=50)).refine(x0, ref, u)
    assert res.success
    np.testing.assert_allclose(res.states, ref, atol=1e-3)


def test_unknown_backend():
    with pytest.raises(ValueError, match="unknown refinement backend"):
        build_refiner("nope")


def test_jerk_term_smooths_a_jerky_reference_and_matches_ipopt(tight):
    """A reference whose acceleration alternates +-1.5 m/s^2 every step: the refined accelerations
    jump far less (mean |da/dt| at most half the reference's), the first one leans towards the
    acceleration executed before (a_prev), and acados agrees with IPOPT on the same OCP."""
    acados, ipopt = tight
    x0 = np.array([0.0, 0.0, 10.0, 0.0, 0.0])
    u = np.zeros((30, 2))
    u[:, 0] = 1.5 * (-1.0) ** np.arange(30)
    ref = rollout(x0, u, 0.1)
    a = acados.refine(x0, ref, u, a_prev=-3.0)
    b = ipopt.refine(x0, ref, u, a_prev=-3.0)
    assert a.success and b.success, (a.status, b.status)
    np.testing.assert_allclose(a.controls, b.controls, atol=1e-5)
    jerk_ref = np.abs(np.diff(u[:, 0])).mean() / 0.1
    jerk_ref_free = np.abs(np.diff(a.controls[:, 0])).mean() / 0.1
    assert jerk_ref_free < 0.5 * jerk_ref
    free = acados.refine(x0, ref, u)              # a_prev = the reference's first, +1.5
    assert a.controls[0, 0] < free.controls[0, 0]
    no_jerk = AcadosRefiner(RefineConfig(tol=1e-9, max_iter=100, jerk_weight=0.0)).refine(x0, ref, u)
    assert np.abs(np.diff(no_jerk.controls[:, 0])).mean() > np.abs(np.diff(free.controls[:, 0])).mean()


def test_rti_first_keeps_the_first_step_only_within_the_limits():
    """``rti_first``: the first SQP step is kept when its re-simulated trajectory is within the
    limits (then it is close to the converged solution), and otherwise the SQP iterates on to the
    converged solution (oracle: the default refiner, which always iterates to ``tol``)."""
    sqp, rti = AcadosRefiner(RefineConfig()), AcadosRefiner(RefineConfig(rti_first=True))
    cases = [_lane_change(v, off) for v in (4.0, 10.0, 18.0, 25.0) for off in (-3.5, 1.0, 3.5, 8.0, 12.0)]
    kinds = set()
    for x0, ref in cases:
        a, b = sqp.refine(x0, ref), rti.refine(x0, ref)
        if not a.success:
            continue
        assert b.success, b.status
        assert check_limits(b.states, b.controls).ok
        np.testing.assert_allclose(b.states, rollout(x0, b.controls, 0.1), atol=1e-12)
        if b.status == "acados first SQP step":
            kinds.add("first")
            assert b.iterations == 1
            assert np.abs(b.states[:, :2] - a.states[:, :2]).max() < 0.3
        else:
            kinds.add("iterated")
            assert "after the first step" in b.status and b.iterations > 1
            np.testing.assert_allclose(b.states, a.states, atol=1e-3)
    assert kinds == {"first", "iterated"}, kinds


@pytest.mark.parametrize("v, offset", [(10.0, 3.5), (20.0, -2.0), (4.0, 1.0), (15.0, 0.5)])
def test_condensed_qp_and_hpipm_presets_reach_the_same_refinement(v, offset):
    """The default partial condensing (5 stages) solves the same QPs as no condensing (the horizon);
    HPIPM's SPEED preset (the default) and its BALANCE preset reach the same SQP solution within the
    tolerance; IPOPT is the oracle."""
    x0, ref = _lane_change(v, offset)
    base = RefineConfig(tol=1e-9, max_iter=100)
    plain = AcadosRefiner(RefineConfig(tol=1e-9, max_iter=100, qp_cond_n=30)).refine(x0, ref)
    cond = AcadosRefiner(base).refine(x0, ref)
    balance = AcadosRefiner(RefineConfig(tol=1e-9, max_iter=100, hpipm_mode="BALANCE")).refine(x0, ref)
    ipopt = CasadiRefiner(base, solver="ipopt").refine(x0, ref)
    assert plain.success and cond.success and balance.success and ipopt.success
    np.testing.assert_allclose(cond.states, plain.states, atol=1e-9)
    np.testing.assert_allclose(balance.states, ipopt.states, atol=1e-6)
    np.testing.assert_allclose(cond.states, ipopt.states, atol=1e-6)


def test_bad_qp_settings_are_refused():
    with pytest.raises(ValueError, match="qp_cond_n"):
        AcadosRefiner(RefineConfig(qp_cond_n=0))
    with pytest.raises(ValueError, match="hpipm_mode"):
        AcadosRefiner(RefineConfig(hpipm_mode="FAST"))
