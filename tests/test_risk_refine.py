"""Risk-aware refinement (riskplan.planning.risk_refine) and its use in the hybrid planner."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.planning.refine import AcadosRefiner, RefineConfig
from riskplan.planning.risk_eval import risk_linearisation, trajectory_risk
from riskplan.planning.risk_refine import RiskAwareRefiner, RiskRefineConfig
from riskplan.types import Predictions
from riskplan.vehicle import check_limits


def _straight(v: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 3.0, 31)
    ref = np.zeros((31, 5))
    ref[:, 0] = v * t
    ref[:, 2] = v
    return np.array([0.0, 0.0, v, 0.0, 0.0]), ref


def _obstacle(xy: tuple[float, float], sigma: float, n: int = 31) -> Predictions:
    """One parked car (length 4.5 m, width 1.8 m) at ``xy`` with an isotropic position sigma [m]."""
    return Predictions(ids=np.array([7]), xy=np.tile(np.asarray(xy, float), (1, n, 1)), heading=np.zeros((1, n)),
                       cov=np.tile(sigma**2 * np.eye(2), (1, n, 1, 1)), size=np.array([[4.5, 1.8]]),
                       valid=np.ones((1, n), dtype=bool))


def _empty(n: int = 31) -> Predictions:
    return Predictions(ids=np.zeros(0, int), xy=np.zeros((0, n, 2)), heading=np.zeros((0, n)),
                       cov=np.zeros((0, n, 2, 2)), size=np.zeros((0, 2)), valid=np.zeros((0, n), bool))


@pytest.fixture(scope="module")
def refiners():
    return AcadosRefiner(RefineConfig()), RiskAwareRefiner(RiskRefineConfig(), RefineConfig())


def test_linearisation_matches_a_finer_difference_and_the_exact_risk():
    x0, ref = _straight()
    pred = _obstacle((20.0, 2.6), 0.8)
    lin, p_max = risk_linearisation(ref, pred, 0.1)
    p_traj, p_steps = trajectory_risk(ref[None], pred, 0.1)
    assert p_max == pytest.approx(float(p_traj[0]))
    np.testing.assert_allclose(lin[1:, 0], p_steps[0])
    assert lin[0].tolist() == [0.0, 0.0, 0.0]
    fine, _ = risk_linearisation(ref, pred, 0.1, step=0.005)  # a second difference quotient
    k = int(np.argmax(lin[:, 0]))
    assert lin[k, 2] > 0.0  # towards the obstacle (+y) the risk grows
    np.testing.assert_allclose(lin[:, 1:], fine[:, 1:], rtol=0.02, atol=1e-4)


def test_without_obstacles_it_is_the_plain_refinement(refiners):
    plain, risky = refiners
    x0, ref = _straight(12.0)
    ref[:, 1] = np.linspace(0.0, 1.0, 31) ** 2  # a drift the model cannot follow exactly
    a = plain.refine(x0, ref)
    assert a.success, a.status
    b, p, steps = risky.refine(x0, ref, a, _empty(), 0.1)
    assert b.success, b.status
    assert p == 0.0 and not steps.any()
    # the same OCP (the risk residual is 0): the same optimum, reached from the plain solution
    np.testing.assert_allclose(b.states, a.states, atol=2e-3)


def test_it_lowers_the_exact_risk_of_a_refined_trajectory_near_an_obstacle(refiners):
    plain, risky = refiners
    x0, ref = _straight(10.0)
    pred = _obstacle((20.0, 2.4), 0.6)  # a car beside the lane, uncertain: the straight line is risky
    a = plain.refine(x0, ref)
    p_a = float(trajectory_risk(a.states[None], pred, 0.1)[0][0])
    assert p_a > 0.05
    b, p_b, steps = risky.refine(x0, ref, a, pred, 0.1)
    assert b.success, b.status
    assert b.info["p_start"] == pytest.approx(p_a)
    # the returned P is the exact one of the returned states (not the linear model's)
    p_check, steps_check = trajectory_risk(b.states[None], pred, 0.1)
    assert p_b == pytest.approx(float(p_check[0])) and np.allclose(steps, steps_check[0])
    assert p_b < 0.5 * p_a
    assert check_limits(b.states, b.controls).ok
    assert b.states[:, 1].min() < -0.1  # it moved away from the obstacle (towards -y)
    assert np.abs(b.states[:, 1]).max() < 2.0  # and still tracks the primitive's lane


def test_hybrid_risk_refine_is_registered_and_only_adds_the_second_stage():
    from riskplan.planning.config import HybridConfig
    from riskplan.planning.registry import planner_names

    assert "hybrid-risk-refine" in planner_names()
    assert not HybridConfig().risk_refine
    with pytest.raises(ValueError):
        RiskRefineConfig(outer_iterations=0)


def test_a_refined_trajectory_above_the_threshold_is_risk_refined(tmp_path):
    """The plain refinement is replaced by one that holds 10 m/s into a parked car 20 m ahead (as if
    the MPC had cut the safe primitive into a risky trajectory). With ``risk_refine`` the second,
    risk-aware stage tracks the primitive again with the exact risk in the OCP: its trajectory is
    below P_coll,max (closed form, evaluated here) and is returned without a fallback; without it
    the planner falls back."""
    from test_hybrid import _HoldSpeedRefiner, _obs, _scene

    from riskplan.planning.config import HybridConfig
    from riskplan.planning.hybrid import HybridPlanner
    from riskplan.primitives import load_model

    sc = _scene(tmp_path, static_obstacles=[(32.0, 0.0)])
    obs = _obs(sc)
    model = load_model()
    runs = {}
    for on in (False, True):
        refiner = _HoldSpeedRefiner(sc.road, sc.dt)
        runs[on] = (HybridPlanner(HybridConfig(risk_refine=on), model=model, refiner=refiner).plan(obs), refiner)
    off, (on, refiner) = runs[False][0], runs[True]
    p_held = float(trajectory_risk(refiner.last.states[None], obs.predictions, 0.1)[0][0])
    p_on = float(trajectory_risk(on.trajectory.states[None], obs.predictions, 0.1)[0][0])
    assert p_held > 0.5
    assert off.fallback and "risk_refine_tried" not in off.counts
    assert not on.fallback and on.status.startswith("ok") and "risk-aware" in on.status, on.status
    assert on.counts["risk_refine_tried"] >= 1 and on.counts["risk_refined"] == 1
    assert p_on <= HybridConfig().sampling.p_coll_max
    assert check_limits(on.trajectory.states, on.trajectory.controls).ok


def test_in_degraded_mode_the_less_risky_refinement_competes(tmp_path):
    """A huge uncertainty beside the ego and a tiny threshold make every candidate risky (degraded
    mode): each refined candidate is risk-refined too and the less risky one competes, so what is
    returned is never riskier, by the degraded mode's measure (the discounted probability), than
    without the second stage."""
    from test_hybrid import _obstacle_beside_ego

    from riskplan.planning.config import HybridConfig, SamplingConfig
    from riskplan.planning.hybrid import HybridPlanner
    from riskplan.primitives import load_model

    _, pred, obs = _obstacle_beside_ego(tmp_path, 4000.0)
    model = load_model()
    res = {}
    for on in (False, True):
        cfg = HybridConfig(sampling=SamplingConfig(p_coll_max=1e-6, min_goals=0), risk_refine=on)
        res[on] = HybridPlanner(cfg, model=model).plan(obs)
    assert res[True].counts["degraded"] == 1 and res[True].counts["risk_refine_tried"] >= 1
    tau = HybridConfig().degraded_tau
    p = {}
    for k, r in res.items():
        steps = trajectory_risk(r.trajectory.states[None], pred, 0.1)[1][0]
        p[k] = float((steps * np.exp(-0.1 * np.arange(1, len(steps) + 1) / tau)).max())
    assert p[True] <= p[False] + 1e-9, p
    assert check_limits(res[True].trajectory.states, res[True].trajectory.controls).ok
