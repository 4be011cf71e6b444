"""Exact collision probability of two uncertain vehicles (closed form, fused numba kernel)."""

from __future__ import annotations

import numpy as np

from .footprint import rectangle_polygon
from .kernel import METHOD_EXACT, pair_kernel
from .prepare import pair_layout, prune_sigmas, side_table
from .validate import as_array, check_size

__all__ = ["collision_probability", "collision_probability_polygon", "DEFAULT_PRUNE_TOL"]

#: Pairs whose rigorous upper bound is below this are set to 0 without evaluation.
DEFAULT_PRUNE_TOL = 1e-15


def _run(method: int, ego, obs, prune: bool, prune_tol: float) -> np.ndarray:
    shape, shp, est, ost = pair_layout(ego, obs)
    x = prune_sigmas(prune_tol) if prune else 0.0
    out = np.empty(int(np.prod(shape)))
    pair_kernel(method, shp, est, ost, ego.xy, ego.cov, ego.vx, ego.vy, ego.rad,
                obs.xy, obs.cov, obs.vx, obs.vy, obs.rad, bool(prune), x * x, out)
    return out.reshape(shape)


def collision_probability_polygon(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_polygon: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_polygon: np.ndarray,
    *, validate: bool = True, prune: bool = True, prune_tol: float = DEFAULT_PRUNE_TOL,
    _method: int = METHOD_EXACT,
) -> np.ndarray:
    """Probability that two convex footprints with Gaussian reference positions overlap.

    The reference positions are independent, ``p_e ~ N(ego_xy, ego_cov)`` and
    ``p_o ~ N(obs_xy, obs_cov)``; headings are exact. With ``r = p_o - p_e ~ N(mu, S)``,
    ``mu = obs_xy - ego_xy``, ``S = ego_cov + obs_cov``, the result is ``P(r in C)`` for the
    collision region ``C = R(ego_heading) E (+) (-R(obs_heading) O)`` (see
    :mod:`riskplan.risk.minkowski`), evaluated in closed form with Owen's T function
    (:mod:`riskplan.risk.polymass`); absolute error ~1e-15 or better.

    Parameters
    ----------
    ego_xy, obs_xy : (..., 2) reference-point positions [m]
    ego_heading, obs_heading : (...) headings [rad]
    ego_cov, obs_cov : (..., 2, 2) position covariances [m^2], symmetric positive semi-definite
    ego_polygon, obs_polygon : (..., K, 2) convex footprints in the body frame (x forward, y left),
        relative to the reference point [m]; ``K >= 3``, either orientation (made CCW).
        With ``validate=False`` they must already be convex and counter-clockwise.
    validate : check all inputs (finite, symmetric PSD covariances, convex polygons). The planner's
        hot path may pass ``False`` for arrays it built itself.
    prune : set pairs to 0 whose rigorous bound ``P <= Phi(-(|mu| - R) / sigma_mu) < prune_tol``,
        with ``R = R_E + R_O`` (largest vertex distances from the reference points; ``R`` bounds the
        circumradius of ``C`` about the origin) and ``sigma_mu^2 = u^T S u``, ``u = mu/|mu|``
        (``sigma_mu^2 <= lambda_max(S)``, so this is at least as tight as the ``lambda_max`` form).
    prune_tol : the pruning threshold (default 1e-15).

    Returns
    -------
    ndarray with the broadcast batch shape of all arguments, values in [0, 1].

    Raises
    ------
    ValueError
        naming the argument, for NaN/inf, non-symmetric or indefinite covariances, non-convex
        polygons, or shapes that do not broadcast.
    """
    ego = side_table("ego", ego_xy, ego_heading, ego_cov, ego_polygon, "ego_polygon", validate)
    obs = side_table("obs", obs_xy, obs_heading, obs_cov, obs_polygon, "obs_polygon", validate)
    return _run(_method, ego, obs, prune, prune_tol)


def _size_polygons(ego_size: object, obs_size: object, validate: bool) -> tuple[np.ndarray, np.ndarray]:
    es = as_array(ego_size, "ego_size", (2,))
    os_ = as_array(obs_size, "obs_size", (2,))
    if validate:
        check_size(es, "ego_size")
        check_size(os_, "obs_size")
    return rectangle_polygon(es), rectangle_polygon(os_)


def collision_probability(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, validate: bool = True, prune: bool = True, prune_tol: float = DEFAULT_PRUNE_TOL,
) -> np.ndarray:
    """Exact collision probability of two rectangles centred at uncertain positions.

    Parameters
    ----------
    ego_xy, obs_xy : (..., 2) centre positions [m]
    ego_heading, obs_heading : (...) headings [rad]
    ego_cov, obs_cov : (..., 2, 2) position covariances [m^2]
    ego_size, obs_size : (..., 2) length and width [m], ``>= 0``
    validate, prune, prune_tol : see :func:`collision_probability_polygon`

    Returns
    -------
    ndarray, the broadcast batch shape of all arguments, values in [0, 1]. Typical use:
    ego arrays shaped ``(C, T, 1, ...)`` and obstacle arrays ``(1, T, M, ...)`` give ``(C, T, M)``.
    """
    ep, op = _size_polygons(ego_size, obs_size, validate)
    # rectangles built from sizes are convex and CCW by construction
    ego = side_table("ego", ego_xy, ego_heading, ego_cov, ep, "ego_size", validate, polygon_checked=True)
    obs = side_table("obs", obs_xy, obs_heading, obs_cov, op, "obs_size", validate, polygon_checked=True)
    return _run(METHOD_EXACT, ego, obs, prune, prune_tol)
