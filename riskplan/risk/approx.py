"""Approximations for comparison: Mahalanobis-distance risk and 21-node Gauss-Legendre quadrature."""

from __future__ import annotations

import numpy as np

from .exact import collision_probability_polygon
from .kernel import JITTER_ABS, JITTER_REL, METHOD_GL21
from .validate import as_array, check_covariance, check_finite, check_size

__all__ = ["mahalanobis_distance", "mahalanobis_probability", "gauss_legendre_probability"]


def _rel_gaussian(ego_xy, ego_cov, obs_xy, obs_cov, validate):
    exy = as_array(ego_xy, "ego_xy", (2,))
    oxy = as_array(obs_xy, "obs_xy", (2,))
    ec = as_array(ego_cov, "ego_cov", (2, 2))
    oc = as_array(obs_cov, "obs_cov", (2, 2))
    if validate:
        check_finite(exy, "ego_xy")
        check_finite(oxy, "obs_xy")
        check_covariance(ec, "ego_cov")
        check_covariance(oc, "obs_cov")
    mu = oxy - exy
    s = ec + oc
    s11 = s[..., 0, 0]
    s22 = s[..., 1, 1]
    s12 = 0.5 * (s[..., 0, 1] + s[..., 1, 0])
    eps = JITTER_REL * (s11 + s22) + JITTER_ABS
    return mu, s11 + eps, s12, s22 + eps


def mahalanobis_distance(ego_xy: np.ndarray, ego_cov: np.ndarray, obs_xy: np.ndarray, obs_cov: np.ndarray,
                         *, validate: bool = True) -> np.ndarray:
    """Mahalanobis distance ``sqrt(mu^T S^-1 mu)`` between the two centres (dimensionless).

    ``mu = obs_xy - ego_xy`` (..., 2) [m], ``S = ego_cov + obs_cov`` (..., 2, 2) [m^2]. Frenetix's
    Python planner ranks candidates with ``w / d^2`` of this distance; it ignores the footprints.
    Returns the broadcast batch shape.
    """
    mu, s11, s12, s22 = _rel_gaussian(ego_xy, ego_cov, obs_xy, obs_cov, validate)
    det = s11 * s22 - s12 * s12
    q = (s22 * mu[..., 0] ** 2 - 2.0 * s12 * mu[..., 0] * mu[..., 1] + s11 * mu[..., 1] ** 2) / det
    return np.sqrt(np.maximum(q, 0.0))


def _rect_minkowski_area(ego_heading, ego_size, obs_heading, obs_size):
    le, we = ego_size[..., 0], ego_size[..., 1]
    lo, wo = obs_size[..., 0], obs_size[..., 1]
    phi = np.asarray(obs_heading, dtype=np.float64) - np.asarray(ego_heading, dtype=np.float64)
    c, s = np.abs(np.cos(phi)), np.abs(np.sin(phi))
    return le * we + lo * wo + le * (lo * s + wo * c) + we * (lo * c + wo * s)


def mahalanobis_probability(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, validate: bool = True,
) -> np.ndarray:
    """Mahalanobis (point-density) approximation of the collision probability of two rectangles.

    ``P ~= min(1, area(C) exp(-d^2 / 2) / (2 pi sqrt(det S)))`` with ``d`` the
    :func:`mahalanobis_distance` of the centres and ``C`` the Minkowski sum of the rectangles
    (area in closed form): the density at the relative mean times the area of the collision
    region. It is only good when the footprints are small against the standard deviations.
    Arguments as in :func:`riskplan.risk.collision_probability`; returns the broadcast batch shape.
    """
    es = as_array(ego_size, "ego_size", (2,))
    os_ = as_array(obs_size, "obs_size", (2,))
    if validate:
        check_size(es, "ego_size")
        check_size(os_, "obs_size")
        check_finite(np.asarray(ego_heading, dtype=np.float64), "ego_heading")
        check_finite(np.asarray(obs_heading, dtype=np.float64), "obs_heading")
    mu, s11, s12, s22 = _rel_gaussian(ego_xy, ego_cov, obs_xy, obs_cov, validate)
    det = s11 * s22 - s12 * s12
    q = (s22 * mu[..., 0] ** 2 - 2.0 * s12 * mu[..., 0] * mu[..., 1] + s11 * mu[..., 1] ** 2) / det
    area = _rect_minkowski_area(ego_heading, es, obs_heading, os_)
    return np.minimum(1.0, area * np.exp(-0.5 * q) / (2.0 * np.pi * np.sqrt(det)))


def gauss_legendre_probability(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, validate: bool = True, prune: bool = False, clip: bool = False,
) -> np.ndarray:
    """The published approach: whitening + 21-node Gauss-Legendre quadrature along each edge.

    Same arguments and batch rules as :func:`riskplan.risk.collision_probability` (same Minkowski
    sum and whitening, same fused loop); only the polygon mass differs (see
    :mod:`riskplan.risk.quadrature`). Unclipped by default, so values outside [0, 1] show.
    """
    from .exact import _size_polygons

    ep, op = _size_polygons(ego_size, obs_size, validate)
    p = collision_probability_polygon(ego_xy, ego_heading, ego_cov, ep, obs_xy, obs_heading, obs_cov, op,
                                      validate=validate, prune=prune, _method=METHOD_GL21)
    return np.clip(p, 0.0, 1.0) if clip else p
