"""Fast exact nearest-vertex projection onto a reference path (numba), and uniform interpolation.

:meth:`riskplan.scenario.road.RoadModel.project` finds the path vertex nearest to each query
point (Euclidean) and linearises the path there. This module finds that vertex without a KD-tree:

* A uniform grid of cells (size ``g``) covers the path's bounding box, widened by ``margin``.
  Every cell whose centre ``c`` lies within ``margin`` of a vertex gets a *candidate list*: the
  vertices that can be the nearest one for some point of the cell. With ``D`` the distance from
  ``c`` to its nearest vertex and ``rho = g / sqrt(2)`` the cell's half diagonal, every point
  ``p`` of the cell has a vertex within ``D + rho``, and a vertex ``v`` can only be within that
  distance of some ``p`` if ``|c - v| <= D + 2 rho``. Of those, a vertex is dropped when one of its
  two path neighbours is strictly closer than it on the whole cell (all four corners on the
  neighbour's side of the bisector; the cell is convex). What is left is a superset of the
  vertices that are nearest somewhere in the cell, so the query is exact.
* A query takes its cell's list (typically 1-3 vertices, in increasing order) and keeps the
  closest, the lowest index on ties. Points in cells without a list (outside the grid or
  farther than ``margin`` from the path) are reported back and answered by the caller's KD-tree.

The per-point arithmetic after the search is the same as the numpy form of ``project``
(bit-identical results). :func:`road_frame` fuses, for the cost stage, the projection of every
state and of its footprint corners with the reference profiles and the lateral bounds read at the
projected arc lengths (``np.interp``'s formula, with the bracketing index from ``(s - s0) / ds``
corrected by comparisons).

numba note: the search is written out in each kernel rather than called as a helper function;
as a helper (even with ``inline="always"``) the same loop ran about three times slower.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _build(xy: np.ndarray, x0: float, y0: float, g: float, nx: int, ny: int, margin: float):
    """Candidate lists of the grid cells (CSR: ``start (nx * ny + 1,)``, ``items``)."""
    n = xy.shape[0]
    ncell = nx * ny
    dmin = np.full(ncell, np.inf)
    r = int(math.ceil(margin / g)) + 1
    m2 = margin * margin
    for v in range(n):
        vx = xy[v, 0]
        vy = xy[v, 1]
        cx0 = int(math.floor((vx - x0) / g))
        cy0 = int(math.floor((vy - y0) / g))
        for iy in range(max(cy0 - r, 0), min(cy0 + r + 1, ny)):
            cy = y0 + (iy + 0.5) * g
            for ix in range(max(cx0 - r, 0), min(cx0 + r + 1, nx)):
                cx = x0 + (ix + 0.5) * g
                d2 = (cx - vx) ** 2 + (cy - vy) ** 2
                if d2 <= m2:
                    k = iy * nx + ix
                    if d2 < dmin[k]:
                        dmin[k] = d2
    rho2 = g * math.sqrt(2.0)        # 2 rho
    half = 0.5 * g
    count = np.zeros(ncell + 1, dtype=np.int64)
    for sweep in range(2):
        if sweep == 1:
            for k in range(ncell):
                count[k + 1] += count[k]
            items = np.empty(count[ncell], dtype=np.int32)
            fill = count[:-1].copy()
        for v in range(n):
            vx = xy[v, 0]
            vy = xy[v, 1]
            cx0 = int(math.floor((vx - x0) / g))
            cy0 = int(math.floor((vy - y0) / g))
            for iy in range(max(cy0 - r, 0), min(cy0 + r + 1, ny)):
                cy = y0 + (iy + 0.5) * g
                for ix in range(max(cx0 - r, 0), min(cx0 + r + 1, nx)):
                    k = iy * nx + ix
                    dk = dmin[k]
                    if not dk < np.inf:
                        continue
                    cx = x0 + (ix + 0.5) * g
                    lim = (math.sqrt(dk) + rho2) * (1.0 + 1e-12) + 1e-9
                    if (cx - vx) ** 2 + (cy - vy) ** 2 > lim * lim:
                        continue
                    keep = True
                    for u in (v - 1, v + 1):
                        if u < 0 or u >= n or not keep:
                            continue
                        ux = xy[u, 0]
                        uy = xy[u, 1]
                        # p is strictly closer to u than to v  <=>  2 p.(v - u) < |v|^2 - |u|^2
                        ax = 2.0 * (vx - ux)
                        ay = 2.0 * (vy - uy)
                        rhs = (vx * vx + vy * vy) - (ux * ux + uy * uy)
                        dom = True
                        for sx in (-half, half):
                            for sy in (-half, half):
                                lhs = ax * (cx + sx) + ay * (cy + sy)
                                # a relative safety margin against rounding: only clear wins prune
                                if not lhs < rhs - 1e-9 * (abs(lhs) + abs(rhs) + 1.0):
                                    dom = False
                        if dom:
                            keep = False
                    if not keep:
                        continue
                    if sweep == 0:
                        count[k + 1] += 1
                    else:
                        items[fill[k]] = v
                        fill[k] += 1
    return count, items


@nb.njit(cache=True)
def nearest_vertices(pts: np.ndarray, x0: float, y0: float, inv_g: float, nx: int, ny: int,
                     start: np.ndarray, items: np.ndarray, xy: np.ndarray, idx: np.ndarray) -> int:
    """Nearest vertex of every point ``pts (P, 2)`` into ``idx (P,)`` (-1: not covered); returns
    the number of points not covered."""
    miss = 0
    for i in range(pts.shape[0]):
        px = pts[i, 0]
        py = pts[i, 1]
        fx = (px - x0) * inv_g
        fy = (py - y0) * inv_g
        best = -1
        if fx >= 0.0 and fy >= 0.0 and fx < nx and fy < ny:
            k = int(fy) * nx + int(fx)
            bd = np.inf
            for j in range(start[k], start[k + 1]):
                v = items[j]
                dx = px - xy[v, 0]
                dy = py - xy[v, 1]
                d2 = dx * dx + dy * dy
                if d2 < bd:
                    bd = d2
                    best = v
        idx[i] = best
        if best < 0:
            miss += 1
    return miss


@nb.njit(cache=True)
def linearise(pts: np.ndarray, idx: np.ndarray, xy: np.ndarray, cos_: np.ndarray, sin_: np.ndarray,
              s: np.ndarray, s_out: np.ndarray, d_out: np.ndarray) -> None:
    """``s``, ``d`` of every point from its nearest vertex (the numpy form of ``project``)."""
    s_lo = s[0]
    s_hi = s[s.shape[0] - 1]
    for i in range(pts.shape[0]):
        j = idx[i]
        rx = pts[i, 0] - xy[j, 0]
        ry = pts[i, 1] - xy[j, 1]
        c = cos_[j]
        sn = sin_[j]
        along = c * rx + sn * ry
        d_out[i] = -sn * rx + c * ry
        v = s[j] + along
        if v < s_lo:
            v = s_lo
        elif v > s_hi:
            v = s_hi
        s_out[i] = v


class GridIndex:
    """The grid of candidate lists of one path (see the module docstring).

    Parameters
    ----------
    xy : (N, 2) path vertices [m]
    margin : cells whose centre is farther than this from every vertex get no list [m]
    cell : grid cell size [m]; enlarged so that the grid has at most ``max_cells`` cells
    """

    def __init__(self, xy: np.ndarray, margin: float = 25.0, cell: float = 0.5,
                 max_cells: int = 4_000_000) -> None:
        self.xy = np.ascontiguousarray(xy, dtype=np.float64)
        lo = self.xy.min(0) - margin
        hi = self.xy.max(0) + margin
        w, h = hi - lo
        g = max(cell, math.sqrt(w * h / max_cells))
        self.g = float(g)
        self.x0, self.y0 = float(lo[0]), float(lo[1])
        self.nx = int(math.ceil(w / g)) + 1
        self.ny = int(math.ceil(h / g)) + 1
        self.margin = float(margin)
        self.start, self.items = _build(self.xy, self.x0, self.y0, self.g, self.nx, self.ny, self.margin)
        self.inv_g = 1.0 / self.g

    def nearest(self, pts: np.ndarray) -> tuple[np.ndarray, int]:
        """Nearest vertex index (P,) of points (P, 2) (-1 where not covered) and the miss count."""
        idx = np.empty(pts.shape[0], dtype=np.int64)
        miss = nearest_vertices(pts, self.x0, self.y0, self.inv_g, self.nx, self.ny, self.start,
                                self.items, self.xy, idx)
        return idx, miss


@nb.njit(cache=True)
def _frame_kernel(states: np.ndarray, cos_th: np.ndarray, sin_th: np.ndarray, corners: np.ndarray,
                  margin: float, x0: float, y0: float,
                  inv_g: float, nx: int, ny: int, start: np.ndarray, items: np.ndarray,
                  xy: np.ndarray, cos_: np.ndarray, sin_: np.ndarray, s: np.ndarray,
                  v_ref: np.ndarray, theta: np.ndarray, d_left: np.ndarray, d_right: np.ndarray,
                  out: np.ndarray, missed: np.ndarray) -> int:
    """One pass over the states (P, 5) (see :func:`road_frame`), with ``cos_th, sin_th`` (P,) of
    their headings (numpy's vectorised cos and sin: numba's scalar calls took a third of the
    kernel's time); ``out`` (5, P) receives s, d,
    v_ref(s), theta_ref(s) and the footprint's road excess. States with a point (centre or
    corner) outside the grid's lists are flagged in ``missed`` (P,) and left to the caller;
    returns their number."""
    n_s = s.shape[0]
    s_lo = s[0]
    s_hi = s[n_s - 1]
    inv_ds = (n_s - 1) / (s_hi - s_lo)
    nc = corners.shape[0]
    npt = nc + 1
    px = np.empty(npt)
    py = np.empty(npt)
    sv = np.empty(npt)
    dd = np.empty(npt)
    ra = np.empty(npt)
    rb = np.empty(npt)
    miss = 0
    for i in range(states.shape[0]):
        cx = states[i, 0]
        cy = states[i, 1]
        c = cos_th[i]
        sn = sin_th[i]
        px[0] = cx
        py[0] = cy
        for q in range(nc):
            lon = corners[q, 0]
            lat = corners[q, 1]
            px[q + 1] = cx + (lon * c - lat * sn)
            py[q + 1] = cy + (lon * sn + lat * c)
        ok = True
        for q in range(npt):
            # nearest vertex (as nearest_vertices), then the linearisation (as linearise)
            fx = (px[q] - x0) * inv_g
            fy = (py[q] - y0) * inv_g
            best = -1
            if fx >= 0.0 and fy >= 0.0 and fx < nx and fy < ny:
                k = int(fy) * nx + int(fx)
                bd = np.inf
                for jj in range(start[k], start[k + 1]):
                    v = items[jj]
                    dx = px[q] - xy[v, 0]
                    dy = py[q] - xy[v, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < bd:
                        bd = d2
                        best = v
            if best < 0:
                ok = False
                break
            rx = px[q] - xy[best, 0]
            ry = py[q] - xy[best, 1]
            cb = cos_[best]
            sb = sin_[best]
            dd[q] = -sb * rx + cb * ry
            val = s[best] + (cb * rx + sb * ry)
            if val < s_lo:
                val = s_lo
            elif val > s_hi:
                val = s_hi
            sv[q] = val
        if not ok:
            missed[i] = True
            miss += 1
            continue
        # np.interp of two profiles per point: (v_ref, theta) at the centre, (d_right, d_left)
        # at the corners; the bracket j is shared
        for q in range(npt):
            x = sv[q]
            if x <= s_lo:
                j = 0
                mode = 0
            elif x >= s_hi:
                j = n_s - 1
                mode = 0
            else:
                j = int((x - s_lo) * inv_ds)
                if j > n_s - 2:
                    j = n_s - 2
                while j > 0 and s[j] > x:
                    j -= 1
                while j < n_s - 2 and s[j + 1] <= x:
                    j += 1
                mode = 0 if s[j] == x else 1
            if q == 0:
                if mode == 0:
                    ra[q] = v_ref[j]
                    rb[q] = theta[j]
                else:
                    h = s[j + 1] - s[j]
                    u = x - s[j]
                    ra[q] = (v_ref[j + 1] - v_ref[j]) / h * u + v_ref[j]
                    rb[q] = (theta[j + 1] - theta[j]) / h * u + theta[j]
            else:
                if mode == 0:
                    ra[q] = d_right[j]
                    rb[q] = d_left[j]
                else:
                    h = s[j + 1] - s[j]
                    u = x - s[j]
                    ra[q] = (d_right[j + 1] - d_right[j]) / h * u + d_right[j]
                    rb[q] = (d_left[j + 1] - d_left[j]) / h * u + d_left[j]
        out[0, i] = sv[0]
        out[1, i] = dd[0]
        out[2, i] = ra[0]
        out[3, i] = rb[0]
        ex = 0.0
        for q in range(1, npt):
            lo = -ra[q] + margin
            hi = rb[q] - margin
            e = 0.0
            if lo - dd[q] > 0.0:
                e += lo - dd[q]
            if dd[q] - hi > 0.0:
                e += dd[q] - hi
            if e > ex:
                ex = e
        out[4, i] = ex
    return miss


def road_frame(road, states: np.ndarray, corners: np.ndarray, margin: float) -> dict[str, np.ndarray]:
    """Path coordinates, reference profiles and road excess of states, in one compiled pass.

    The fused form of ``road.project`` (centre and footprint corners), ``road.velocity_at``,
    ``road.heading_at`` and ``road.lateral_bounds`` as :func:`riskplan.planning.cost.cost_terms`
    and :func:`riskplan.planning.cost.road_excess` use them (same values up to rounding in the
    corner positions; the tests hold it to the numpy form).

    Parameters
    ----------
    road : RoadModel
    states : (..., 5) [x, y, v, delta, theta] (rear axle) [m, m, m/s, rad, rad]
    corners : (K, 2) footprint corners in the body frame (longitudinal, lateral) [m]
    margin : kept from the lateral road bounds on each side [m]

    Returns
    -------
    dict of (...) arrays: ``s`` [m], ``d`` [m] (rear axle), ``v_ref`` [m/s] and ``heading``
    [rad, unwrapped] at ``s``, ``excess`` [m] (largest distance by which a corner leaves the
    bounds, 0 inside)
    """
    st = np.ascontiguousarray(np.asarray(states, dtype=np.float64).reshape(-1, 5))
    out = np.empty((5, len(st)))
    missed = np.zeros(len(st), dtype=np.bool_)
    if hasattr(road, "grid_index") and len(road.s) > 1:
        g = road.grid_index()

        def f64(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(a, dtype=np.float64)

        miss = _frame_kernel(st, np.cos(st[:, 4]), np.sin(st[:, 4]), f64(corners), float(margin),
                             g.x0, g.y0, g.inv_g, g.nx, g.ny, g.start, g.items, g.xy, f64(road._cos),
                             f64(road._sin), f64(road.s), f64(road.v_ref), f64(road.theta),
                             f64(road.d_left), f64(road.d_right), out, missed)
    else:
        missed[:] = True
        miss = 1
    shape = np.shape(states)[:-1]
    if miss:
        # states with a point farther than the grid's margin from the path: the numpy form
        xy = st[missed, :2]
        c, sn = np.cos(st[missed, 4]), np.sin(st[missed, 4])
        s_, d_ = road.project(xy)
        out[0, missed], out[1, missed] = s_, d_
        out[2, missed], out[3, missed] = road.velocity_at(s_), road.heading_at(s_)
        cp = np.stack([xy + np.stack([lon * c - lat * sn, lon * sn + lat * c], -1) for lon, lat in corners])
        s_c, d_c = road.project(cp)
        lo, hi = road.lateral_bounds(s_c, margin=margin)
        out[4, missed] = (np.maximum(lo - d_c, 0.0) + np.maximum(d_c - hi, 0.0)).max(axis=0)
    names = ("s", "d", "v_ref", "heading", "excess")
    return {k: out[i].reshape(shape) for i, k in enumerate(names)}
