"""Predictors on a synthetic scenario whose true motion is known."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.scenario.prediction import ConstantVelocityPredictor, CovarianceModel, GroundTruthPredictor


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    from synthetic import straight_road_scenario

    from riskplan.scenario import load_scenario

    k = np.arange(120)
    traj = np.stack([40 + 8.0 * 0.1 * k, np.full(120, 3.5), np.zeros(120), np.full(120, 8.0)], -1)
    path = straight_road_scenario(tmp_path_factory.mktemp("p") / "s.xml", static_obstacles=[(80, 0)],
                                  dynamic_obstacles=[traj])
    return load_scenario(path)


def test_ground_truth_fixed_covariance(scenario):
    pred = GroundTruthPredictor().predict(scenario.obstacles, 10, 30, 0.1)
    assert pred.xy.shape == (2, 31, 2) and pred.cov.shape == (2, 31, 2, 2)
    dyn = int(np.flatnonzero(pred.ids == 101)[0])
    np.testing.assert_allclose(pred.xy[dyn, :, 0], 40 + 0.8 * np.arange(10, 41), atol=1e-9)
    np.testing.assert_allclose(pred.cov[dyn], 0.1 * np.eye(2)[None].repeat(31, 0))
    stat = int(np.flatnonzero(pred.ids == 100)[0])
    np.testing.assert_allclose(pred.cov[stat, 0], 0.02 * np.eye(2))
    assert pred.predictor == "ground-truth/fixed"


def test_growing_covariance_is_rotated_and_grows():
    model = CovarianceModel(kind="growing", sigma0=0.2, growth_lon=1.0, growth_lat=0.1)
    cov = model.covariances(np.full((1, 3), np.pi / 2), np.array([0.0, 1.0, 2.0]), np.array([False]))
    # heading north: longitudinal variance on y
    np.testing.assert_allclose(cov[0, 2], np.diag([0.4**2, 2.2**2]), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov[0]) > 0)


def test_constant_velocity_sees_only_the_current_state(scenario):
    pred = ConstantVelocityPredictor().predict(scenario.obstacles, 5, 30, 0.1)
    dyn = int(np.flatnonzero(pred.ids == 101)[0])
    np.testing.assert_allclose(pred.xy[dyn, :, 0], 40 + 0.8 * (5 + np.arange(31)), atol=1e-9)
    assert pred.cov[dyn, 30, 0, 0] > pred.cov[dyn, 0, 0, 0]
