"""Monte Carlo reference: sample both poses, test the footprints for overlap exactly (SAT)."""

from __future__ import annotations

import numpy as np

from .validate import as_array, check_covariance, check_finite, check_polygon

__all__ = ["polygons_overlap", "monte_carlo_probability"]


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    e = np.roll(poly, -1, axis=-2) - poly
    return np.stack([-e[..., 1], e[..., 0]], -1)


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether convex polygons overlap (separating-axis theorem; touching counts as overlap).

    Parameters
    ----------
    a : (..., K_a, 2), b : (..., K_b, 2) world vertices [m], broadcastable batch shapes

    Returns
    -------
    bool ndarray, the broadcast batch shape.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    batch = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    a = np.broadcast_to(a, batch + a.shape[-2:])
    b = np.broadcast_to(b, batch + b.shape[-2:])
    axes = np.concatenate([_edge_normals(a), _edge_normals(b)], -2)  # (..., Ka + Kb, 2)
    pa = np.einsum("...nd,...kd->...nk", axes, a)
    pb = np.einsum("...nd,...kd->...nk", axes, b)
    sep = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~sep.any(-1)


def _sample(rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray, n: int) -> np.ndarray:
    w, v = np.linalg.eigh(cov)
    f = v * np.sqrt(np.maximum(w, 0.0))
    return mean + rng.standard_normal((n, 2)) @ f.T


def monte_carlo_probability(
    ego_xy: np.ndarray, ego_heading: float, ego_cov: np.ndarray, ego_polygon: np.ndarray,
    obs_xy: np.ndarray, obs_heading: float, obs_cov: np.ndarray, obs_polygon: np.ndarray,
    *, n_samples: int = 1_000_000, rng: np.random.Generator | int | None = None, chunk: int = 250_000,
) -> tuple[float, float]:
    """Monte Carlo estimate of the collision probability of one pair, and its standard error.

    Both reference positions are sampled independently (``p_e ~ N(ego_xy, ego_cov)``,
    ``p_o ~ N(obs_xy, obs_cov)``), the footprints placed in the world and tested for overlap with
    the separating-axis theorem -- no Minkowski sum involved, so it checks that construction.

    Parameters
    ----------
    ego_xy, obs_xy : (2,) [m]; ego_heading, obs_heading : float [rad]; ego_cov, obs_cov : (2, 2) [m^2]
    ego_polygon, obs_polygon : (K, 2) convex footprints in the body frame, relative to the
        reference point [m] (e.g. :func:`riskplan.risk.rectangle_polygon`)
    n_samples : number of samples; rng : generator or seed; chunk : samples per vectorised block

    Returns
    -------
    (p, stderr) : the hit fraction and ``sqrt(p (1 - p) / n_samples)``.
    """
    rng = np.random.default_rng(rng)
    exy = as_array(ego_xy, "ego_xy", (2,))
    oxy = as_array(obs_xy, "obs_xy", (2,))
    ec = as_array(ego_cov, "ego_cov", (2, 2))
    oc = as_array(obs_cov, "obs_cov", (2, 2))
    for a, nm in ((exy, "ego_xy"), (oxy, "obs_xy")):
        check_finite(a, nm)
    check_covariance(ec, "ego_cov")
    check_covariance(oc, "obs_cov")
    ep = check_polygon(as_array(ego_polygon, "ego_polygon", (2,)), "ego_polygon")
    op = check_polygon(as_array(obs_polygon, "obs_polygon", (2,)), "obs_polygon")

    def world(poly: np.ndarray, heading: float) -> np.ndarray:
        c, s = np.cos(heading), np.sin(heading)
        return poly @ np.array([[c, s], [-s, c]])

    ve = world(ep, float(ego_heading))
    vo = world(op, float(obs_heading))
    axes = np.concatenate([_edge_normals(ve), _edge_normals(vo)], 0)  # (A, 2), fixed: headings exact
    pe = axes @ ve.T  # (A, Ke) projections of the body-fixed vertices
    po = axes @ vo.T
    e_lo, e_hi = pe.min(1), pe.max(1)
    o_lo, o_hi = po.min(1), po.max(1)
    hits = 0
    done = 0
    while done < n_samples:
        m = min(chunk, n_samples - done)
        xe = _sample(rng, exy, ec, m) @ axes.T  # (m, A)
        xo = _sample(rng, oxy, oc, m) @ axes.T
        sep = ((xe + e_hi) < (xo + o_lo)) | ((xo + o_hi) < (xe + e_lo))
        hits += int(np.count_nonzero(~sep.any(1)))
        done += m
    p = hits / n_samples
    return p, float(np.sqrt(p * (1.0 - p) / n_samples))
