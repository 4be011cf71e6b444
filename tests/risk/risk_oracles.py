"""Independent reference implementations for the collision-probability tests.

None of these use Owen's T, the whitening or the Minkowski merge of ``riskplan.risk``:

* :func:`region` -- the collision region as the convex hull of all vertex differences
  (shapely), the Minkowski sum by definition.
* :func:`quad_polygon_mass` -- adaptive quadrature (``scipy.integrate.quad``) of the Gaussian
  density over a convex polygon, in the original (unwhitened) coordinates: the inner integral
  over y is the conditional normal's CDF difference, the outer integral over x is adaptive with
  break points at every vertex and around the mean.
* :func:`box_mass_diag` -- product of 1-D normal CDF differences for an axis-aligned box and a
  diagonal covariance (closed form with scipy.special.ndtr / erfc).

Also the random scenes several tests share: :func:`vehicle_cov` and :func:`flat_pairs`.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy import integrate, special


def world_vertices(polygon: np.ndarray, heading: float) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.asarray(polygon, dtype=float) @ np.array([[c, s], [-s, c]])


def region(ego_polygon: np.ndarray, ego_heading: float, obs_polygon: np.ndarray, obs_heading: float):
    """Collision region for ``r = p_o - p_e``: {R_e e - R_o o} as a shapely polygon (convex hull)."""
    a = world_vertices(ego_polygon, ego_heading)
    b = world_vertices(obs_polygon, obs_heading)
    pts = (a[:, None, :] - b[None, :, :]).reshape(-1, 2)
    return shapely.MultiPoint([tuple(p) for p in pts]).convex_hull


def _phi_diff(lo: float, hi: float) -> float:
    """Phi(hi) - Phi(lo) without cancellation in either tail."""
    if hi <= lo:
        return 0.0
    if lo >= 0.0:
        return 0.5 * (special.erfc(lo / np.sqrt(2)) - special.erfc(hi / np.sqrt(2)))
    if hi <= 0.0:
        return 0.5 * (special.erfc(-hi / np.sqrt(2)) - special.erfc(-lo / np.sqrt(2)))
    return 1.0 - 0.5 * special.erfc(hi / np.sqrt(2)) - 0.5 * special.erfc(-lo / np.sqrt(2))


def quad_polygon_mass(vertices: np.ndarray, mean: np.ndarray, cov: np.ndarray,
                      epsabs: float = 1e-15, epsrel: float = 1e-12) -> float:
    """Mass of N(mean, cov) over the convex polygon ``vertices`` (n, 2) by adaptive quadrature."""
    v = np.asarray(vertices, dtype=float) - np.asarray(mean, dtype=float)
    s11, s12, s22 = cov[0][0], 0.5 * (cov[0][1] + cov[1][0]), cov[1][1]
    sx = np.sqrt(s11)
    beta = s12 / s11
    sc = np.sqrt(max(s22 - s12 * s12 / s11, 0.0))
    n = len(v)
    edges = [(v[k], v[(k + 1) % n]) for k in range(n)]
    xs = v[:, 0]

    def ybounds(x: float) -> tuple[float, float]:
        ys = []
        for a, b in edges:
            x0, x1 = sorted((a[0], b[0]))
            if x0 <= x <= x1 and x1 > x0:
                t = (x - a[0]) / (b[0] - a[0])
                ys.append(a[1] + t * (b[1] - a[1]))
        return (min(ys), max(ys)) if ys else (0.0, 0.0)

    def f(x: float) -> float:
        lo, hi = ybounds(x)
        m = beta * x
        dens = np.exp(-0.5 * (x / sx) ** 2) / (sx * np.sqrt(2 * np.pi))
        if sc == 0.0:
            return dens * float(lo <= m <= hi)
        return dens * _phi_diff((lo - m) / sc, (hi - m) / sc)

    xmin, xmax = xs.min(), xs.max()
    pts = sorted(set(np.concatenate([xs, [k * sx for k in range(-8, 9)]]).tolist()))
    pts = [p for p in pts if xmin <= p <= xmax]
    total = 0.0
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        if b > a:
            val, _ = integrate.quad(f, a, b, epsabs=epsabs, epsrel=epsrel, limit=200)
            total += val
    return total


def box_mass_diag(lo: np.ndarray, hi: np.ndarray, mean: np.ndarray, var: np.ndarray) -> float:
    """Mass of N(mean, diag(var)) over the box [lo, hi] (closed form)."""
    sd = np.sqrt(np.asarray(var, dtype=float))
    out = 1.0
    for i in range(2):
        out *= _phi_diff((lo[i] - mean[i]) / sd[i], (hi[i] - mean[i]) / sd[i])
    return out


def vehicle_cov(rng: np.random.Generator, n: int, lo: float, hi: float, heading: np.ndarray) -> np.ndarray:
    """(n, 2, 2) position covariances [m^2]: sigma log-uniform in [lo, hi] m along the heading,
    0.4-1 times that across it."""
    s1 = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    s2 = s1 * rng.uniform(0.4, 1.0, n)
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty((n, 2, 2))
    out[:, 0, 0] = (s1 * c) ** 2 + (s2 * s) ** 2
    out[:, 1, 1] = (s1 * s) ** 2 + (s2 * c) ** 2
    out[:, 0, 1] = out[:, 1, 0] = (s1**2 - s2**2) * c * s
    return out


def flat_pairs(n: int, seed: int, lo: float = 0.5, hi: float = 1.5, dmax: float = 10.0,
               ego_size=(4.508, 1.61), obs_size=(4.5, 1.9)) -> tuple:
    """``collision_probability`` arguments of ``n`` flat pairs: both vehicles uncertain
    (:func:`vehicle_cov`), random headings, centres 0..dmax m apart in a random direction."""
    rng = np.random.default_rng(seed)
    ehd, ohd, ang = rng.uniform(-np.pi, np.pi, (3, n))
    d = rng.uniform(0.0, dmax, n)
    oxy = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    return (np.zeros((n, 2)), ehd, vehicle_cov(rng, n, lo, hi, ehd), np.array(ego_size), oxy, ohd,
            vehicle_cov(rng, n, lo, hi, ohd), np.array(obs_size))
