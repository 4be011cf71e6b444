"""Collision region of two convex footprints: C = R(th_e) E  (+)  (-R(th_o) O).

With ``r = p_o - p_e`` the relative position of the two reference points, the footprints
``p_e + R_e E`` and ``p_o + R_o O`` overlap iff ``p_o + R_o o = p_e + R_e e`` for some ``e, o``,
i.e. iff ``r = R_e e - R_o o``, i.e. ``r in C = R_e E (+) (-R_o O)``. (Equivalently
``-r = p_e - p_o in R_o O (+) (-R_e E)``.) For centrally symmetric footprints (rectangles about
their centre) the sign does not matter; for a footprint referenced away from its centre it does.

The merge is the classic edge merge of two convex polygons by polar angle, done with cross
products: both polygons are started at their lowest (then leftmost) vertex, so that their edge
angles run through ``[0, 2 pi)`` in increasing order, and each step takes the edge that turns
less. Zero-length edges are stepped over on their own polygon.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["minkowski_collision_region"]


@nb.njit(cache=True, fastmath=False, inline="always")
def _lowest(px: np.ndarray, py: np.ndarray, r: int, sign: float) -> int:
    """Index of the lowest-then-leftmost vertex of ``sign * (px[r], py[r])`` (the first, if several)."""
    k = px.shape[1]
    best = 0
    by = sign * py[r, 0]
    bx = sign * px[r, 0]
    for i in range(1, k):
        y = sign * py[r, i]
        x = sign * px[r, i]
        if y < by or (y == by and x < bx):
            best = i
            by = y
            bx = x
    return best


@nb.njit(cache=True, fastmath=False, inline="always")
def merge_rows(ax: np.ndarray, ay: np.ndarray, ra: int, bx: np.ndarray, by: np.ndarray, rb: int,
               cx: np.ndarray, cy: np.ndarray) -> int:
    """Write the vertices of ``A (+) (-B)`` (CCW) into ``cx, cy``; return their number.

    ``A`` is row ``ra`` of the vertex tables ``ax, ay`` (``(n_a, K_a)``), ``B`` row ``rb`` of
    ``bx, by``; both convex and CCW. ``cx, cy`` need room for ``K_a + K_b`` vertices. Duplicate
    vertices (from zero-length or parallel edges) may appear in the output; they give zero-length
    edges. The rows are read in place (no array views: in the kernels' pair loops a view per pair
    cost more than the merge itself).
    """
    ka = ax.shape[1]
    kb = bx.shape[1]
    ia = _lowest(ax, ay, ra, 1.0)
    ib = _lowest(bx, by, rb, -1.0)  # lowest vertex of -B
    i = 0
    j = 0
    n = 0
    eax = 0.0
    eay = 0.0
    ebx = 0.0
    eby = 0.0
    while i < ka or j < kb:
        # cyclic indices without integer modulo (slow in the hot loop)
        pa = ia + i
        if pa >= ka:
            pa -= ka
        pb = ib + j
        if pb >= kb:
            pb -= kb
        cx[n] = ax[ra, pa] - bx[rb, pb]
        cy[n] = ay[ra, pa] - by[rb, pb]
        n += 1
        if i < ka:
            qa = pa + 1 if pa + 1 < ka else 0
            eax = ax[ra, qa] - ax[ra, pa]
            eay = ay[ra, qa] - ay[ra, pa]
            if eax == 0.0 and eay == 0.0:
                i += 1
                continue
        if j < kb:
            qb = pb + 1 if pb + 1 < kb else 0
            ebx = bx[rb, pb] - bx[rb, qb]  # edge of -B
            eby = by[rb, pb] - by[rb, qb]
            if ebx == 0.0 and eby == 0.0:
                j += 1
                continue
        if i >= ka:
            j += 1
        elif j >= kb:
            i += 1
        else:
            cr = eax * eby - eay * ebx
            if cr > 0.0:
                i += 1
            elif cr < 0.0:
                j += 1
            else:
                i += 1
                j += 1
    return n


@nb.njit(cache=True, fastmath=False)
def merge_into(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
               cx: np.ndarray, cy: np.ndarray) -> int:
    """:func:`merge_rows` of two single polygons ``ax, ay`` (K_a vertices) and ``bx, by`` (K_b)."""
    return merge_rows(ax.reshape((1, ax.shape[0])), ay.reshape((1, ay.shape[0])), 0,
                      bx.reshape((1, bx.shape[0])), by.reshape((1, by.shape[0])), 0, cx, cy)


def minkowski_collision_region(ego_vertices: np.ndarray, obs_vertices: np.ndarray) -> np.ndarray:
    """Vertices of ``C = A (+) (-B)`` for one pair of convex CCW polygons (numpy in, numpy out).

    Parameters
    ----------
    ego_vertices : (K_a, 2) ego footprint in world orientation, relative to its reference point [m]
    obs_vertices : (K_b, 2) obstacle footprint likewise [m]

    Returns
    -------
    (n, 2) CCW vertices of C [m], ``n <= K_a + K_b`` (may contain repeated vertices).
    """
    a = np.asarray(ego_vertices, dtype=np.float64)
    b = np.asarray(obs_vertices, dtype=np.float64)
    cx = np.empty(a.shape[0] + b.shape[0])
    cy = np.empty_like(cx)
    n = merge_into(np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
                   np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]), cx, cy)
    return np.stack([cx[:n], cy[:n]], -1)
