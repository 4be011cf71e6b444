"""Trajectory-level risk from per-step collision probabilities."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .exact import DEFAULT_PRUNE_TOL, collision_probability

__all__ = ["aggregate_steps", "trajectory_collision_probability"]

Method = Literal["max", "union"]


def aggregate_steps(p: np.ndarray, axis: int | tuple[int, ...] = -1, method: Method = "max") -> np.ndarray:
    """Aggregate per-step probabilities along ``axis``.

    Parameters
    ----------
    p : (...) per-step probabilities in [0, 1]
    axis : axis (or axes) to aggregate over, e.g. the time axis
    method : ``"max"`` -- the paper's ``P_c,zeta = max_tau P_c^tau``; ``"union"`` --
        ``1 - prod(1 - p)``, the probability of at least one collision if steps were independent
        (computed as ``-expm1(sum(log1p(-p)))`` for accuracy at small ``p``).

    Returns
    -------
    ndarray, ``p``'s shape without ``axis``.
    """
    p = np.asarray(p, dtype=np.float64)
    if method == "max":
        return np.max(p, axis=axis)
    if method == "union":
        with np.errstate(divide="ignore"):
            return -np.expm1(np.sum(np.log1p(-np.clip(p, 0.0, 1.0)), axis=axis))
    raise ValueError(f"method: expected 'max' or 'union', got {method!r}")


def trajectory_collision_probability(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, time_axis: int = 1, method: Method = "max", validate: bool = True, prune: bool = True,
    prune_tol: float = DEFAULT_PRUNE_TOL,
) -> np.ndarray:
    """Per-step exact probabilities (:func:`collision_probability`) aggregated over ``time_axis``.

    With ego arrays shaped ``(C, T, 1, ...)`` and obstacle arrays ``(1, T, M, ...)`` the per-step
    result is ``(C, T, M)`` and the default ``time_axis=1`` returns ``(C, M)``: the risk of each
    candidate with respect to each obstacle. Apply :func:`aggregate_steps` again over the
    obstacle axis for one number per candidate.
    """
    p = collision_probability(ego_xy, ego_heading, ego_cov, ego_size, obs_xy, obs_heading, obs_cov,
                              obs_size, validate=validate, prune=prune, prune_tol=prune_tol)
    return aggregate_steps(p, axis=time_axis, method=method)
