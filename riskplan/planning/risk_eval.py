"""Collision probability of ego poses against Gaussian predictions (wraps :mod:`riskplan.risk`)."""

from __future__ import annotations

import numpy as np

from riskplan.sincos import sincos
from riskplan.types import Predictions
from riskplan.vehicle.params import BMW_320I, VehicleParams

_FAR = 1e7  # where an obstacle does not exist, put it far away: the pruning bound skips the pair

RISK_METHODS = ("exact", "mahalanobis", "gl21")
"""Collision-probability models: the exact closed form (:func:`riskplan.risk.collision_probability`),
the Mahalanobis point-density approximation and the published 21-node Gauss-Legendre quadrature
(:mod:`riskplan.risk.approx`)."""


def _probability_fn(method: str):
    if method == "exact":
        from riskplan.risk import collision_probability

        return collision_probability
    if method == "mahalanobis":
        from riskplan.risk.approx import mahalanobis_probability

        return mahalanobis_probability
    if method == "gl21":
        from riskplan.risk.approx import gauss_legendre_probability

        def gl21(*args, validate=False):
            return np.clip(gauss_legendre_probability(*args, validate=validate, prune=True), 0.0, 1.0)

        return gl21
    raise ValueError(f"unknown risk method {method!r}; choose from {', '.join(RISK_METHODS)}")


def footprint_centers(xy: np.ndarray, theta: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Footprint centres (..., 2) [m] of rear-axle poses (..., 2), (...)."""
    c, sn = sincos(theta)
    return xy + params.rear_axle_to_center * np.stack([c, sn], -1)


def pose_risk(xy: np.ndarray, theta: np.ndarray, pred: Predictions, step: int, ego_sigma: float,
              params: VehicleParams = BMW_320I, method: str = "exact") -> np.ndarray:
    """Max over obstacles of the collision probability of rear-axle poses at prediction ``step``.

    Parameters
    ----------
    xy : (G, 2), theta : (G,) rear-axle poses
    method : one of :data:`RISK_METHODS`

    Returns
    -------
    (G,) probabilities
    """
    g = xy.shape[0]
    if pred.n_obstacles == 0 or g == 0:
        return np.zeros(g)
    step = min(step, pred.n_steps - 1)
    obs_xy = np.where(pred.valid[:, step, None], pred.xy[:, step], _FAR)
    c = footprint_centers(xy, theta, params)
    cov = pred.cov[:, step]
    # the exact kernel gives 0 for every pair of a far obstacle: those are left out
    near = ~far_obstacles(c[:, None], obs_xy[:, None], cov[:, None], pred.size, ego_sigma, params) \
        if method == "exact" else np.ones(len(cov), bool)
    if not near.any():
        return np.zeros(g)
    args = (c[:, None], theta[:, None], (ego_sigma**2) * np.eye(2), np.array(params.size),
            obs_xy[near][None], pred.heading[None, near, step], cov[near][None], pred.size[near][None])
    if method == "exact":  # only the pairs that can hold the maximum are evaluated
        from riskplan.risk import collision_probability_max

        return collision_probability_max(*args, n_reduce=1, validate=False)
    return _probability_fn(method)(*args, validate=False).max(axis=1)


def far_obstacles(centers: np.ndarray, obs_xy: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
                  ego_sigma: float, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Which obstacles every pair of the batch prunes: (M,) bool.

    An obstacle is far when, at every step, the bounding box of the ego footprint centres of that
    step is so far from the obstacle's mean that the pair kernel's radius bound drops the pair of
    every candidate: ``dist - r_e - r_o >= x sqrt(lambda_max(S_e) + lambda_max(S_o))`` (``x`` the
    pruning threshold of the default error budget in standard deviations, with a margin), which
    implies the kernel's ``|mu| - r_e - r_o >= x sqrt(u^T S u)`` pair by pair. Those pairs give
    exactly 0 in :func:`riskplan.risk.collision_probability` and are not evaluated by
    :func:`riskplan.risk.collision_probability_max`, so leaving the obstacle out changes no result
    and saves the walk over its pairs (most of the batch on maps with many vehicles).

    Parameters
    ----------
    centers : (C, K, 2) ego footprint centres [m]
    obs_xy : (M, K, 2) obstacle means [m] (far away where the obstacle does not exist)
    obs_cov : (M, K, 2, 2) [m^2]; obs_size : (M, 2) length, width [m]
    ego_sigma : ego position standard deviation [m]
    """
    from riskplan.risk.exact import DEFAULT_PRUNE_TOL
    from riskplan.risk.prepare import prune_sigmas

    lo = centers.min(axis=0)  # (K, 2)
    hi = centers.max(axis=0)
    gx = np.maximum(np.maximum(lo[None, :, 0] - obs_xy[..., 0], obs_xy[..., 0] - hi[None, :, 0]), 0.0)
    gy = np.maximum(np.maximum(lo[None, :, 1] - obs_xy[..., 1], obs_xy[..., 1] - hi[None, :, 1]), 0.0)
    dist = np.hypot(gx, gy)  # (M, K) lower bound of |mu| over the candidates
    r_e = 0.5 * float(np.hypot(*params.size))
    r_o = 0.5 * np.hypot(obs_size[:, 0], obs_size[:, 1])
    a, b, c = obs_cov[..., 0, 0], obs_cov[..., 0, 1], obs_cov[..., 1, 1]
    lam_o = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    sigma = np.sqrt((ego_sigma**2 + lam_o) * (1.0 + 1e-9) + 1e-18)
    gap = dist - (r_e + r_o[:, None]) * (1.0 + 1e-9) - 1e-6
    x = 1.001 * prune_sigmas(DEFAULT_PRUNE_TOL)
    return np.all(gap >= x * sigma, axis=1)


def _trajectory_args(states: np.ndarray, pred: Predictions, ego_sigma: float, params: VehicleParams,
                     cull: bool = True):
    """Broadcast arguments (C, K - 1, M') of the pair probabilities of ``states`` (C, N + 1, 5),
    K = min(N + 1, prediction steps), over the M' obstacles that are not far
    (:func:`far_obstacles`; M' may be 0; ``cull=False``: all M)."""
    k = min(states.shape[1], pred.n_steps)
    x = states[:, 1:k]
    centers = footprint_centers(x[..., :2], x[..., 4], params)
    obs_xy = np.where(pred.valid[:, 1:k, None], pred.xy[:, 1:k], _FAR)  # (M, K-1, 2)
    cov = pred.cov[:, 1:k]
    near = ~far_obstacles(centers, obs_xy, cov, pred.size, ego_sigma, params) if cull else np.ones(len(cov), bool)
    return (centers[:, :, None], x[:, :, None, 4], (ego_sigma**2) * np.eye(2), np.array(params.size),
            np.swapaxes(obs_xy[near], 0, 1)[None], pred.heading[near, 1:k].T[None],
            np.swapaxes(cov[near], 0, 1)[None], pred.size[near][None, None])


def _hold_last_step(p_steps: np.ndarray, n1: int) -> np.ndarray:
    """Per-step values (C, K - 1) extended to (C, N) by holding the last one (predictions shorter
    than the trajectory's N + 1 = ``n1`` states)."""
    k1 = p_steps.shape[1] + 1
    if k1 < n1:
        p_steps = np.concatenate([p_steps, np.repeat(p_steps[:, -1:], n1 - k1, axis=1)], axis=1)
    return p_steps


def trajectory_max_risk(states: np.ndarray, pred: Predictions, ego_sigma: float,
                        params: VehicleParams = BMW_320I, method: str = "exact") -> np.ndarray:
    """P_c,zeta (C,) of :func:`trajectory_risk` without the per-step values.

    With ``method="exact"`` only the pairs whose rigorous upper bound exceeds the largest
    probability found so far are evaluated (:func:`riskplan.risk.collision_probability_max`);
    the result equals ``trajectory_risk(...)[0]`` within the pair error budget (1e-12).
    """
    if method != "exact" or pred.n_obstacles == 0 or states.shape[0] == 0 or min(states.shape[1], pred.n_steps) < 2:
        return trajectory_risk(states, pred, ego_sigma, params, method)[0]
    from riskplan.risk import collision_probability_max

    return collision_probability_max(*_trajectory_args(states, pred, ego_sigma, params), n_reduce=2,
                                     validate=False)


def trajectory_step_risk(states: np.ndarray, pred: Predictions, ego_sigma: float,
                         params: VehicleParams = BMW_320I, method: str = "exact") -> np.ndarray:
    """The per-step values ``p_steps`` (C, N) of :func:`trajectory_risk` (max over obstacles).

    With ``method="exact"`` each (candidate, step) maximum over the obstacles evaluates only the
    pairs whose rigorous upper bound exceeds the largest probability found so far
    (:func:`riskplan.risk.collision_probability_max` on the obstacle axis); equal to
    ``trajectory_risk(...)[1]`` within the pair error budget (1e-12).
    """
    c, n1 = states.shape[:2]
    if method != "exact" or pred.n_obstacles == 0 or c == 0 or min(n1, pred.n_steps) < 2:
        return trajectory_risk(states, pred, ego_sigma, params, method)[1]
    from riskplan.risk import collision_probability_max

    p_steps = collision_probability_max(*_trajectory_args(states, pred, ego_sigma, params), n_reduce=1,
                                        validate=False)
    return _hold_last_step(p_steps, n1)


def trajectory_discounted_risk(states: np.ndarray, pred: Predictions, ego_sigma: float, dt: float, tau: float,
                               params: VehicleParams = BMW_320I, method: str = "exact") -> np.ndarray:
    """The discounted trajectory risk ``max_k P_k exp(-k dt / tau)`` (C,), ``P_k`` the per-step
    values of :func:`trajectory_step_risk` (steps k = 1..N).

    With ``method="exact"`` one weighted group maximum over each candidate's steps and obstacles
    (:func:`riskplan.risk.collision_probability_max` with ``row_weights``): only the pairs whose
    weighted bound exceeds the largest weighted probability found so far are evaluated, as for
    :func:`trajectory_max_risk`, instead of every step's maximum. Equal to the per-step form
    within the pair error budget (1e-12); the steps that :func:`trajectory_step_risk` holds at
    the last predicted value (predictions shorter than the trajectory) carry smaller weights and
    never hold the maximum.

    Parameters
    ----------
    dt : step [s]; tau : discount time constant [s] (``HybridConfig.degraded_tau``)
    """
    c, n1 = states.shape[:2]
    w = np.exp(-(dt * np.arange(1, n1)) / tau)  # (N,) the weights of steps 1..N
    if method != "exact" or pred.n_obstacles == 0 or c == 0 or min(n1, pred.n_steps) < 2:
        p_steps = trajectory_step_risk(states, pred, ego_sigma, params, method)
        return (p_steps * w).max(axis=1) if p_steps.size else np.zeros(c)
    from riskplan.risk import collision_probability_max

    k = min(n1, pred.n_steps)
    return collision_probability_max(*_trajectory_args(states, pred, ego_sigma, params), n_reduce=2,
                                     validate=False, row_weights=w[: k - 1])


def trajectory_risk(states: np.ndarray, pred: Predictions, ego_sigma: float,
                    params: VehicleParams = BMW_320I, method: str = "exact") -> tuple[np.ndarray, np.ndarray]:
    """Trajectory collision probability P_c,zeta = max over steps and obstacles.

    Parameters
    ----------
    states : (C, N + 1, 5) candidate states; step k is matched with prediction step k
    method : one of :data:`RISK_METHODS`

    Returns
    -------
    p_traj : (C,) max over steps 1..N and obstacles
    p_steps : (C, N) max over obstacles per step
    """
    collision_probability = _probability_fn(method)
    c, n1 = states.shape[:2]
    if pred.n_obstacles == 0:
        return np.zeros(c), np.zeros((c, n1 - 1))
    k = min(n1, pred.n_steps)
    # the exact kernel gives 0 for every pair of a far obstacle: those are left out (the
    # approximations are evaluated on every obstacle)
    args = _trajectory_args(states, pred, ego_sigma, params, cull=method == "exact")
    if args[4].shape[2] == 0:
        p_steps = np.zeros((c, k - 1))
    else:
        p_steps = collision_probability(*args, validate=False).max(axis=-1)
    p_steps = _hold_last_step(p_steps, n1)
    return p_steps.max(axis=1), p_steps


def risk_linearisation(states: np.ndarray, pred: Predictions, ego_sigma: float, params: VehicleParams = BMW_320I,
                       step: float = 0.05, method: str = "exact") -> tuple[np.ndarray, float]:
    """Per-step collision probability of one trajectory and its gradient in the position.

    Central finite differences of :func:`trajectory_risk`'s per-step maximum over obstacles (the
    closed form has no derivative that acados could use), for the convexified risk terms of the
    risk-aware OCPs (``mpc-only`` and the hybrid's risk-aware refinement).

    Parameters
    ----------
    states : (N + 1, 5) [x, y, v, delta, theta] (rear axle)
    step : finite-difference step [m]

    Returns
    -------
    lin : (N + 1, 3) [P_k, dP_k/dx, dP_k/dy] [-, 1/m, 1/m]; row 0 (the present) is 0
    p_max : P_c,zeta of ``states`` (max over steps 1..N)
    """
    stack = [states]
    for dx, dy in ((step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)):
        moved = states.copy()
        moved[:, 0] += dx
        moved[:, 1] += dy
        stack.append(moved)
    p_max, p_steps = trajectory_risk(np.stack(stack), pred, ego_sigma, params, method)
    p0 = np.concatenate([[0.0], p_steps[0]])
    gx = np.concatenate([[0.0], (p_steps[1] - p_steps[2]) / (2 * step)])
    gy = np.concatenate([[0.0], (p_steps[3] - p_steps[4]) / (2 * step)])
    return np.stack([p0, gx, gy], -1), float(p_max[0])
