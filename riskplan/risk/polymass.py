"""Standard-normal mass of a convex polygon, closed form (triangle fan + Owen's T).

For a CCW convex polygon with vertices ``z_k`` in whitened coordinates (the relative position is
standard normal there), each edge ``a -> b`` with length ``l``, direction ``u = (b - a)/l``,
signed distance ``h_s = (a x b)/l`` of its line from the origin, ``h = |h_s|`` and end
coordinates ``t_a = a.u``, ``t_b = b.u`` spans a triangle with the origin whose signed mass is

    sgn(h_s) * ( [atan2(t_b, h) - atan2(t_a, h)] / (2 pi)  -  D ),   D = T(h, t_b/h) - T(h, t_a/h).

The angle terms sum to the winding number ``w`` of the polygon about the origin, so
``P = w - sum sgn(h_s) D``. ``w`` is taken from an exact test instead of summing angles:
``w = 1`` if every ``h_s > 0`` (origin strictly inside), ``w = 0`` if some ``h_s < 0`` (outside).
This is consistent for arbitrarily small ``|h_s|`` because ``D`` is continuous in ``h -> 0``.
Only when the origin lies exactly on an edge line of the boundary (some ``h_s == 0`` and none
negative: on an edge or a vertex, where ``w`` is 1/2 or the interior angle / 2 pi) is the
triangle fan summed explicitly, skipping the degenerate triangles. Zero-length edges are
skipped. A polygon without any edge of positive length (a point) has mass 0.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .owens_t import edge_term

_TWO_PI = 2.0 * math.pi


@nb.njit(cache=True, fastmath=False)
def polygon_mass(zx: np.ndarray, zy: np.ndarray, n: int, fast: bool, d2_cut: float) -> float:
    """Standard-normal mass of the CCW convex polygon ``(zx[:n], zy[:n])``, clipped to [0, 1].

    ``fast``, ``d2_cut``: Owen's T node table flag and edge cut (:func:`riskplan.risk.owens_t.edge_term`).
    """
    acc = 0.0
    min_hs = math.inf
    n_edges = 0
    for k in range(n):
        ax = zx[k]
        ay = zy[k]
        k1 = k + 1 if k + 1 < n else 0
        bx = zx[k1]
        by = zy[k1]
        dx = bx - ax
        dy = by - ay
        ll = math.sqrt(dx * dx + dy * dy)
        if ll == 0.0:
            continue
        n_edges += 1
        il = 1.0 / ll
        hs = (ax * by - ay * bx) * il
        ux = dx * il
        uy = dy * il
        ta = ax * ux + ay * uy
        tb = bx * ux + by * uy
        if hs < min_hs:
            min_hs = hs
        if hs > 0.0:
            acc += edge_term(hs, ta, tb, fast, d2_cut)
        elif hs < 0.0:
            acc -= edge_term(-hs, ta, tb, fast, d2_cut)
    if n_edges == 0:
        return 0.0
    if min_hs > 0.0:
        p = 1.0 - acc
    elif min_hs < 0.0:
        p = -acc
    else:
        p = _boundary_fan(zx, zy, n, fast, d2_cut)
    if p <= 0.0:
        return 0.0  # also turns -0.0 into 0.0
    if p > 1.0:
        return 1.0
    return p


@nb.njit(cache=True, fastmath=False)
def _boundary_fan(zx: np.ndarray, zy: np.ndarray, n: int, fast: bool, d2_cut: float) -> float:
    """Explicit triangle-fan sum, used when the origin lies exactly on the boundary."""
    p = 0.0
    for k in range(n):
        ax = zx[k]
        ay = zy[k]
        k1 = k + 1 if k + 1 < n else 0
        bx = zx[k1]
        by = zy[k1]
        dx = bx - ax
        dy = by - ay
        ll = math.sqrt(dx * dx + dy * dy)
        if ll == 0.0:
            continue
        hs = (ax * by - ay * bx) / ll
        if hs == 0.0:
            continue
        ux = dx / ll
        uy = dy / ll
        ta = ax * ux + ay * uy
        tb = bx * ux + by * uy
        h = abs(hs)
        tri = (math.atan2(tb, h) - math.atan2(ta, h)) / _TWO_PI - edge_term(h, ta, tb, fast, d2_cut)
        p += tri if hs > 0.0 else -tri
    return p
