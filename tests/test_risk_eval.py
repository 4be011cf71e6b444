"""The planner's risk wrappers: leaving out far obstacles changes no result."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.planning.risk_eval import (
    _trajectory_args,
    far_obstacles,
    footprint_centers,
    pose_risk,
    trajectory_max_risk,
    trajectory_risk,
    trajectory_step_risk,
)
from riskplan.risk import collision_probability, collision_probability_max
from riskplan.types import Predictions
from riskplan.vehicle.params import BMW_320I


def _scene(rng, n_obs: int, spread: float, n_c: int = 40, n1: int = 31):
    """Candidates fanning out from the origin and obstacles at ``spread`` [m] scale, some of them
    close to the pruning distance, with growing covariances."""
    t = np.arange(n1) * 0.1
    v = rng.uniform(5.0, 15.0, n_c)
    yaw = rng.uniform(-0.2, 0.2, n_c)
    states = np.zeros((n_c, n1, 5))
    states[..., 0] = v[:, None] * t * np.cos(yaw)[:, None]
    states[..., 1] = v[:, None] * t * np.sin(yaw)[:, None]
    states[..., 2] = v[:, None]
    states[..., 4] = yaw[:, None]
    start = rng.uniform([-spread, -spread], [spread, spread], (n_obs, 2))
    vel = rng.uniform(-10.0, 10.0, (n_obs, 2))
    start[:3] = rng.uniform([5.0, -3.0], [20.0, 3.0], (3, 2))  # three obstacles close to the candidates
    vel[:3] = rng.uniform([3.0, -1.0], [10.0, 1.0], (3, 2))
    xy = start[:, None] + vel[:, None] * t[None, :, None]
    sig = rng.uniform(0.05, 0.3, (n_obs, 1)) * (1.0 + 10.0 * t[None])
    cov = np.zeros((n_obs, n1, 2, 2))
    cov[..., 0, 0] = sig**2
    cov[..., 1, 1] = (0.5 * sig) ** 2
    cov[..., 0, 1] = cov[..., 1, 0] = 0.3 * sig * 0.5 * sig
    valid = rng.random((n_obs, n1)) > 0.1
    pred = Predictions(ids=np.arange(n_obs), xy=xy, heading=np.arctan2(vel[:, 1], vel[:, 0])[:, None].repeat(n1, 1),
                       cov=cov, size=np.tile([4.5, 1.8], (n_obs, 1)), valid=valid)
    return states, pred


@pytest.mark.parametrize("seed", range(4))
def test_far_obstacles_change_no_result(seed):
    """Every probability with the far obstacles left out is bit for bit the one over all of them
    (all pairs, the group maximum over steps and obstacles and over obstacles only), and on a
    batch with obstacles at many distances some are far and some are not."""
    rng = np.random.default_rng(seed)
    states, pred = _scene(rng, 30, 120.0)
    culled = _trajectory_args(states, pred, 0.1, BMW_320I)
    every = _trajectory_args(states, pred, 0.1, BMW_320I, cull=False)
    m_near, m_all = culled[4].shape[2], every[4].shape[2]
    assert 0 < m_near < m_all == 30
    for n_reduce in (1, 2):
        np.testing.assert_array_equal(collision_probability_max(*culled, n_reduce=n_reduce, validate=False),
                                      collision_probability_max(*every, n_reduce=n_reduce, validate=False))
    p_all = collision_probability(*every, validate=False)
    assert p_all.max() > 1e-3  # some obstacles are close
    np.testing.assert_array_equal(collision_probability(*culled, validate=False).max(-1), p_all.max(-1))
    # the dropped obstacles' pairs are all exactly 0 in the pair kernel
    far = far_obstacles(footprint_centers(states[:, 1:, :2], states[:, 1:, 4]),
                        np.where(pred.valid[:, 1:, None], pred.xy[:, 1:], 1e7), pred.cov[:, 1:], pred.size, 0.1)
    assert far.sum() == m_all - m_near
    assert np.all(p_all[..., far] == 0.0)


def test_wrappers_agree_with_and_without_far_obstacles():
    """trajectory_risk, trajectory_max_risk, trajectory_step_risk and pose_risk on a batch whose
    obstacles are all far give zeros; with one close obstacle added, the values of that obstacle."""
    rng = np.random.default_rng(9)
    states, pred = _scene(rng, 5, 40.0)
    far = Predictions(ids=pred.ids, xy=pred.xy + 500.0, heading=pred.heading, cov=pred.cov, size=pred.size,
                      valid=pred.valid)
    assert np.all(trajectory_risk(states, far, 0.1)[1] == 0.0)
    assert np.all(trajectory_max_risk(states, far, 0.1) == 0.0)
    assert np.all(trajectory_step_risk(states, far, 0.1) == 0.0)
    assert np.all(pose_risk(states[:, -1, :2], states[:, -1, 4], far, 30, 0.1) == 0.0)
    close = Predictions(ids=np.arange(6), xy=np.concatenate([far.xy, states[:1, :, :2] + [6.0, 0.5]]),
                        heading=np.concatenate([far.heading, states[:1, :, 4]]),
                        cov=np.concatenate([far.cov, np.broadcast_to(0.5 * np.eye(2), (1, 31, 2, 2))]),
                        size=np.tile([4.5, 1.8], (6, 1)), valid=np.ones((6, 31), bool))
    only = Predictions(ids=np.arange(1), xy=close.xy[-1:], heading=close.heading[-1:], cov=close.cov[-1:],
                       size=close.size[-1:], valid=close.valid[-1:])
    ref_max, ref_steps = trajectory_risk(states, only, 0.1)
    assert ref_max.max() > 0.01
    np.testing.assert_array_equal(trajectory_risk(states, close, 0.1)[1], ref_steps)
    np.testing.assert_array_equal(trajectory_max_risk(states, close, 0.1), trajectory_max_risk(states, only, 0.1))
    np.testing.assert_allclose(trajectory_step_risk(states, close, 0.1), ref_steps, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pose_risk(states[:, 5, :2], states[:, 5, 4], close, 5, 0.1),
                                  pose_risk(states[:, 5, :2], states[:, 5, 4], only, 5, 0.1))
