"""Exact collision probability of two uncertain vehicles (closed form, fused numba kernel)."""

from __future__ import annotations

import math

import numpy as np

from . import loop_choice
from .footprint import rectangle_polygon
from .group_max import group_max_kernel
from .kernel import pair_kernel, pair_kernel_threads
from .owens_t import D2_CUT
from .prepare import pair_layout, prune_sigmas, side_table
from .validate import as_array, check_size

__all__ = ["collision_probability", "collision_probability_max", "collision_probability_polygon", "DEFAULT_PRUNE_TOL"]

#: Absolute error budget per pair: pairs whose rigorous upper bound is below it are set to 0
#: without evaluation, and the evaluation itself is accurate to a small fraction of it. 1e-12 is
#: 100x below the accuracy the tests demand of the closed form (1e-10) and ten orders of magnitude
#: below the planner's risk threshold (0.01, paper); ``prune_tol < 1e-13`` selects the precise
#: Owen's T rules (error ~1e-15 and below).
DEFAULT_PRUNE_TOL = 1e-12
#: Budgets at or above this use the fast Owen's T rules (:data:`riskplan.risk.owens_t.NODES_FAST`).
FAST_RULES_MIN_TOL = 1e-13


def error_budget(prune_tol: float) -> tuple[bool, float]:
    """Owen's T rules (``True``: fast) and edge cut ``d^2`` of a pair error budget ``prune_tol``.

    Fast rules (absolute error <= 1e-14 per Owen's T evaluation, at most 16 per pair) for budgets
    >= :data:`FAST_RULES_MIN_TOL`; edges whose term is bounded by ``exp(-d^2/2)/2 <= prune_tol/64``
    (``d`` the whitened distance of the edge segment) are skipped. Smaller budgets: the precise
    rules and the fixed cut 82 (terms < 1e-18).
    """
    if prune_tol >= FAST_RULES_MIN_TOL:
        return True, min(D2_CUT, 2.0 * math.log(32.0 / prune_tol))
    return False, D2_CUT


def _run(method: int, ego, obs, prune: bool, prune_tol: float, threads: int = 1) -> np.ndarray:
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads: expected a positive integer, got {threads!r}")
    shape, shp, est, ost = pair_layout(ego, obs)
    x = prune_sigmas(prune_tol)
    fast, d2_cut = error_budget(prune_tol)
    out = np.empty(int(np.prod(shape)))
    args = (method, shp, est, ost, ego.xy, ego.cov, ego.vx, ego.vy, ego.rad,
            obs.xy, obs.cov, obs.vx, obs.vy, obs.rad, bool(prune), x * x, fast, d2_cut, out)
    if threads == 1 or out.size < 4096:
        pair_kernel(*args)
    else:
        import numba

        n = min(int(threads), numba.config.NUMBA_NUM_THREADS)
        before = numba.get_num_threads()
        numba.set_num_threads(n)
        try:
            pair_kernel_threads(4 * n, *args)      # 4 chunks per thread balance uneven pruning
        finally:
            numba.set_num_threads(before)
    return out.reshape(shape)


def collision_probability_polygon(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_polygon: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_polygon: np.ndarray,
    *, validate: bool = True, prune: bool = True, prune_tol: float = DEFAULT_PRUNE_TOL,
    threads: int = 1, _method: int | None = None,
) -> np.ndarray:
    """Probability that two convex footprints with Gaussian reference positions overlap.

    The reference positions are independent, ``p_e ~ N(ego_xy, ego_cov)`` and
    ``p_o ~ N(obs_xy, obs_cov)``; headings are exact. With ``r = p_o - p_e ~ N(mu, S)``,
    ``mu = obs_xy - ego_xy``, ``S = ego_cov + obs_cov``, the result is ``P(r in C)`` for the
    collision region ``C = R(ego_heading) E (+) (-R(obs_heading) O)`` (see
    :mod:`riskplan.risk.minkowski`), evaluated in closed form with Owen's T function
    (:mod:`riskplan.risk.polymass`; the Owen's T quadratures of the whole batch are evaluated
    together, vectorised across pairs, :mod:`riskplan.risk.batched`, where the CPU has AVX-512;
    pair by pair elsewhere, where that is faster: :mod:`riskplan.risk.loop_choice`). Absolute error at most
    ``prune_tol`` (default 1e-12) for pruned pairs and a small fraction of it for evaluated ones
    (measured <= 1e-13; ~1e-15 with ``prune_tol < 1e-13``, which selects the precise Owen's T
    rules).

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
    prune_tol : the absolute error budget per pair (default 1e-12): the pruning threshold, and
        it sets the accuracy of the evaluation (:func:`error_budget`), also with ``prune=False``.
    threads : numba threads for the pair loop (default 1; capped at ``NUMBA_NUM_THREADS``). The
        result does not depend on it.

    The per-vehicle tables are built in a per-thread workspace that is kept for the next call (no
    page faults per call on large batches); :func:`riskplan.risk.release_workspace` frees it.
    Calls from several Python threads at once are safe.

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
    return _run(loop_choice.DEFAULT_METHOD if _method is None else _method, ego, obs, prune, prune_tol, threads)


def _size_polygons(ego_size: object, obs_size: object, validate: bool) -> tuple[np.ndarray, np.ndarray]:
    es = as_array(ego_size, "ego_size", (2,))
    os_ = as_array(obs_size, "obs_size", (2,))
    if validate:
        check_size(es, "ego_size")
        check_size(os_, "obs_size")
    return rectangle_polygon(es), rectangle_polygon(os_)


def _rectangle_tables(ego_xy, ego_heading, ego_cov, ego_size, obs_xy, obs_heading, obs_cov, obs_size,
                      validate: bool):
    """Both sides' tables for rectangles given by their sizes (convex and CCW by construction)."""
    ep, op = _size_polygons(ego_size, obs_size, validate)
    ego = side_table("ego", ego_xy, ego_heading, ego_cov, ep, "ego_size", validate, polygon_checked=True)
    obs = side_table("obs", obs_xy, obs_heading, obs_cov, op, "obs_size", validate, polygon_checked=True)
    return ego, obs


def collision_probability(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, validate: bool = True, prune: bool = True, prune_tol: float = DEFAULT_PRUNE_TOL, threads: int = 1,
) -> np.ndarray:
    """Exact collision probability of two rectangles centred at uncertain positions.

    Parameters
    ----------
    ego_xy, obs_xy : (..., 2) centre positions [m]
    ego_heading, obs_heading : (...) headings [rad]
    ego_cov, obs_cov : (..., 2, 2) position covariances [m^2]
    ego_size, obs_size : (..., 2) length and width [m], ``>= 0``
    validate, prune, prune_tol, threads : see :func:`collision_probability_polygon`

    Returns
    -------
    ndarray, the broadcast batch shape of all arguments, values in [0, 1]. Typical use:
    ego arrays shaped ``(C, T, 1, ...)`` and obstacle arrays ``(1, T, M, ...)`` give ``(C, T, M)``.
    """
    ego, obs = _rectangle_tables(ego_xy, ego_heading, ego_cov, ego_size, obs_xy, obs_heading, obs_cov, obs_size,
                                 validate)
    return _run(loop_choice.DEFAULT_METHOD, ego, obs, prune, prune_tol, threads)


def collision_probability_max(
    ego_xy: np.ndarray, ego_heading: np.ndarray, ego_cov: np.ndarray, ego_size: np.ndarray,
    obs_xy: np.ndarray, obs_heading: np.ndarray, obs_cov: np.ndarray, obs_size: np.ndarray,
    *, n_reduce: int, validate: bool = True, prune_tol: float = DEFAULT_PRUNE_TOL,
    return_evaluated: bool = False, row_weights: np.ndarray | None = None,
):
    """The largest exact collision probability over the trailing ``n_reduce`` batch axes.

    Equal, within ``prune_tol``, to ``collision_probability(...)`` followed by ``max`` over those
    axes, but only the pairs whose rigorous upper bound exceeds the largest probability found so
    far are evaluated (:mod:`riskplan.risk.group_max`): for ``P_c,zeta`` of many candidates (axes
    steps and obstacles) typically a quarter of them.

    Parameters
    ----------
    ego_xy ... obs_size : as :func:`collision_probability` (rectangles centred at the positions)
    n_reduce : how many trailing axes of the broadcast batch shape are reduced (>= 1)
    validate, prune_tol : as :func:`collision_probability`
    return_evaluated : also return the number of pairs evaluated
    row_weights : optional weights in [0, 1], one per entry of the reduced axes but the last
        (shape ``batch_shape[-n_reduce:-1]``, e.g. (T,) for ``n_reduce=2`` over (steps, obstacles)):
        the result is then the largest *weighted* probability, ``max w P`` (a discounted
        trajectory risk), with the same pruning and within ``prune_tol``

    Returns
    -------
    ndarray of the broadcast batch shape without its last ``n_reduce`` axes, values in [0, 1]
    (and the evaluated pair count if ``return_evaluated``). A group without pairs gives 0.
    """
    ego, obs = _rectangle_tables(ego_xy, ego_heading, ego_cov, ego_size, obs_xy, obs_heading, obs_cov, obs_size,
                                 validate)
    shape, shp, est, ost = pair_layout(ego, obs)
    if isinstance(n_reduce, bool) or not isinstance(n_reduce, (int, np.integer)) or not 1 <= n_reduce <= len(shape):
        raise ValueError(f"n_reduce: expected an integer in [1, {len(shape)}] (the batch has {len(shape)} axes), "
                         f"got {n_reduce!r}")
    kept = tuple(shape[: len(shape) - n_reduce])
    n_group = int(np.prod(shape[len(shape) - n_reduce:]))
    rows = tuple(shape[len(shape) - n_reduce: -1])
    if row_weights is None:
        row_w = np.ones(max(int(np.prod(rows)), 1))
    else:
        row_w = np.asarray(row_weights, dtype=np.float64)
        if row_w.shape != rows or not np.all((row_w >= 0.0) & (row_w <= 1.0)):
            raise ValueError(f"row_weights: expected shape {rows} with values in [0, 1], got shape "
                             f"{row_w.shape}")
        row_w = np.ascontiguousarray(row_w.ravel()) if row_w.size else np.ones(1)
    out = np.zeros(int(np.prod(kept)))
    evaluated = np.zeros(1, dtype=np.int64)
    if n_group and out.size:
        x = prune_sigmas(prune_tol)
        fast, d2_cut = error_budget(prune_tol)
        group_max_kernel(n_group, shp, est, ost, ego.xy, ego.cov, ego.vx, ego.vy, ego.rad, obs.xy, obs.cov,
                         obs.vx, obs.vy, obs.rad, x, fast, d2_cut, row_w, row_weights is not None, out,
                         evaluated)
    out = out.reshape(kept)
    return (out, int(evaluated[0])) if return_evaluated else out
