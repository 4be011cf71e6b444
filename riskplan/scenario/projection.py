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
corrected by comparisons). Inside it, points beyond the fine grid take a coarse grid (4 m cells,
150 m margin, exact by the same construction) and beyond that a search over every vertex, so no
point goes back to numpy; and a footprint corner that falls in a *safe* cell (every point of the
cell inside the lateral bounds, whichever of the cell's candidates is nearest:
:func:`_safe_cells`) contributes road excess 0 without being projected.

numba note: the search is written out in each kernel rather than called as a helper function;
as a helper (even with ``inline="always"``) the same loop ran about three times slower.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from riskplan.sincos import sincos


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


@nb.njit(cache=True)
def _safe_cells(start: np.ndarray, items: np.ndarray, xy: np.ndarray, cos_: np.ndarray, sin_: np.ndarray,
                s: np.ndarray, d_left: np.ndarray, d_right: np.ndarray, margin: float, x0: float, y0: float,
                g: float, nx: int, tol: float) -> np.ndarray:
    """Cells in which every point is inside the lateral bounds whichever candidate is its nearest vertex.

    For each candidate ``v`` of a cell, ``d`` and the unclamped ``s`` of the linearisation at ``v``
    are linear in the point, so their ranges over the (convex) cell are those of its four corners;
    the bounds' profiles are piecewise linear in ``s``, so their least values over that ``s`` range
    are at most the least node value of the bracketing nodes. The cell is safe when, for every
    candidate, ``d`` stays more than ``tol`` inside ``[-d_right + margin, d_left - margin]`` there:
    a point of a safe cell has road excess exactly 0 (``tol`` covers the rounding of the kernel's
    own arithmetic). Returns (cells,) bool."""
    ncell = start.shape[0] - 1
    n_s = s.shape[0]
    s_lo = s[0]
    s_hi = s[n_s - 1]
    safe = np.zeros(ncell, dtype=np.bool_)
    for k in range(ncell):
        if start[k] == start[k + 1]:
            continue
        iy = k // nx
        ix = k - iy * nx
        bx = x0 + ix * g
        by = y0 + iy * g
        ok = True
        for jj in range(start[k], start[k + 1]):
            v = items[jj]
            c = cos_[v]
            sn = sin_[v]
            dmin = np.inf
            dmax = -np.inf
            smin = np.inf
            smax = -np.inf
            for sx in (0.0, g):
                for sy in (0.0, g):
                    rx = bx + sx - xy[v, 0]
                    ry = by + sy - xy[v, 1]
                    d = -sn * rx + c * ry
                    a = s[v] + (c * rx + sn * ry)
                    dmin = min(dmin, d)
                    dmax = max(dmax, d)
                    smin = min(smin, a)
                    smax = max(smax, a)
            smin = min(max(smin, s_lo), s_hi)
            smax = min(max(smax, s_lo), s_hi)
            j0 = 0
            while j0 < n_s - 1 and s[j0 + 1] <= smin:
                j0 += 1
            j1 = j0
            while j1 < n_s - 1 and s[j1] < smax:
                j1 += 1
            dl = np.inf
            dr = np.inf
            for j in range(j0, j1 + 1):
                dl = min(dl, d_left[j])
                dr = min(dr, d_right[j])
            if not (dmin - (-dr + margin) > tol and (dl - margin) - dmax > tol):
                ok = False
                break
        safe[k] = ok
    return safe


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
        self._coarse: GridIndex | None = None
        self._safe: dict[float, tuple] = {}

    def coarse(self) -> GridIndex:
        """A second, coarser grid (4 m cells, 150 m margin) for points beyond this one's margin
        (built at the first call; the fused kernel searches every vertex only beyond it)."""
        if self._coarse is None:
            self._coarse = GridIndex(self.xy, margin=max(150.0, self.margin), cell=max(4.0, self.g))
        return self._coarse

    def safe_cells(self, road, margin: float) -> np.ndarray:
        """(cells,) bool: cells whose points are inside ``road``'s lateral bounds less ``margin``
        by more than 1e-6 m (see :func:`_safe_cells`), cached per bound profile and margin."""
        key = float(margin)
        hit = self._safe.get(key)
        if hit is None or hit[0] is not road.d_left or hit[1] is not road.d_right:
            def f64(a: np.ndarray) -> np.ndarray:
                return np.ascontiguousarray(a, dtype=np.float64)

            safe = _safe_cells(self.start, self.items, self.xy, f64(road._cos), f64(road._sin), f64(road.s),
                               f64(road.d_left), f64(road.d_right), float(margin), self.x0, self.y0, self.g,
                               self.nx, 1e-6)
            self._safe[key] = road.d_left, road.d_right, safe
        return self._safe[key][2]

    def nearest(self, pts: np.ndarray) -> tuple[np.ndarray, int]:
        """Nearest vertex index (P,) of points (P, 2) (-1 where not covered) and the miss count."""
        idx = np.empty(pts.shape[0], dtype=np.int64)
        miss = nearest_vertices(pts, self.x0, self.y0, self.inv_g, self.nx, self.ny, self.start,
                                self.items, self.xy, idx)
        return idx, miss


@nb.njit(cache=True, error_model="numpy")
def _frame_kernel(states: np.ndarray, cos_th: np.ndarray, sin_th: np.ndarray, corners: np.ndarray,
                  margin: float, x0: float, y0: float,
                  inv_g: float, nx: int, ny: int, start: np.ndarray, items: np.ndarray, safe: np.ndarray,
                  cx0: float, cy0: float, inv_gc: float, nxc: int, nyc: int, startc: np.ndarray,
                  itemsc: np.ndarray,
                  xy: np.ndarray, cos_: np.ndarray, sin_: np.ndarray, s: np.ndarray,
                  v_ref: np.ndarray, theta: np.ndarray, d_left: np.ndarray, d_right: np.ndarray,
                  slope: np.ndarray, out: np.ndarray) -> int:
    """One pass over the states (P, 5) (see :func:`road_frame`), with ``cos_th, sin_th`` (P,) of
    their headings (:func:`riskplan.sincos.sincos`, vectorised: numba's scalar calls took a third
    of the kernel's time); ``out`` (5, P) receives s, d, v_ref(s), theta_ref(s) and the footprint's road
    excess; ``slope`` (4, N - 1) holds np.interp's segment slopes of v_ref, theta, d_right and
    d_left. The nearest vertex of a point comes from the fine grid's lists, else from the coarse
    grid's (``cx0 ... itemsc``), else from a search over every vertex (all exact). A corner in a
    ``safe`` cell of the fine grid is inside the bounds (excess 0) and is not projected. Returns
    the number of points that needed the search over every vertex."""
    n_s = s.shape[0]
    n_v = xy.shape[0]
    s_lo = s[0]
    s_hi = s[n_s - 1]
    inv_ds = (n_s - 1) / (s_hi - s_lo)
    nc = corners.shape[0]
    brute = 0
    for i in range(states.shape[0]):
        cx = states[i, 0]
        cy = states[i, 1]
        c = cos_th[i]
        sn = sin_th[i]
        ex = 0.0
        for q in range(-1, nc):
            if q < 0:
                px = cx
                py = cy
            else:
                px = cx + (corners[q, 0] * c - corners[q, 1] * sn)
                py = cy + (corners[q, 0] * sn + corners[q, 1] * c)
            # the three searches are written out (not helpers): inlined helpers ran slower here
            best = -1
            fx = (px - x0) * inv_g
            fy = (py - y0) * inv_g
            if fx >= 0.0 and fy >= 0.0 and fx < nx and fy < ny:
                k = int(fy) * nx + int(fx)
                if q >= 0 and safe[k]:
                    continue
                bd = np.inf
                for jj in range(start[k], start[k + 1]):
                    v = items[jj]
                    dx = px - xy[v, 0]
                    dy = py - xy[v, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < bd:
                        bd = d2
                        best = v
            if best < 0:
                fx = (px - cx0) * inv_gc
                fy = (py - cy0) * inv_gc
                if fx >= 0.0 and fy >= 0.0 and fx < nxc and fy < nyc:
                    k = int(fy) * nxc + int(fx)
                    bd = np.inf
                    for jj in range(startc[k], startc[k + 1]):
                        v = itemsc[jj]
                        dx = px - xy[v, 0]
                        dy = py - xy[v, 1]
                        d2 = dx * dx + dy * dy
                        if d2 < bd:
                            bd = d2
                            best = v
            if best < 0:
                brute += 1
                bd = np.inf
                for v in range(n_v):
                    dx = px - xy[v, 0]
                    dy = py - xy[v, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < bd:
                        bd = d2
                        best = v
            # the linearisation at the nearest vertex (as linearise)
            rx = px - xy[best, 0]
            ry = py - xy[best, 1]
            cb = cos_[best]
            sb = sin_[best]
            d = -sb * rx + cb * ry
            x = s[best] + (cb * rx + sb * ry)
            if x < s_lo:
                x = s_lo
            elif x > s_hi:
                x = s_hi
            # np.interp of two profiles: (v_ref, theta) at the centre, (d_right, d_left) at the
            # corners, with np.interp's slopes (precomputed) and bracket (guessed from the uniform
            # spacing, then corrected)
            if x <= s_lo:
                j = 0
                inner = False
            elif x >= s_hi:
                j = n_s - 1
                inner = False
            else:
                j = int((x - s_lo) * inv_ds)
                if j > n_s - 2:
                    j = n_s - 2
                while j > 0 and s[j] > x:
                    j -= 1
                while j < n_s - 2 and s[j + 1] <= x:
                    j += 1
                inner = s[j] != x
            u = x - s[j]
            if q < 0:
                out[0, i] = x
                out[1, i] = d
                if inner:
                    out[2, i] = slope[0, j] * u + v_ref[j]
                    out[3, i] = slope[1, j] * u + theta[j]
                else:
                    out[2, i] = v_ref[j]
                    out[3, i] = theta[j]
            else:
                if inner:
                    lo = -(slope[2, j] * u + d_right[j]) + margin
                    hi = (slope[3, j] * u + d_left[j]) - margin
                else:
                    lo = -d_right[j] + margin
                    hi = d_left[j] - margin
                e = 0.0
                if lo - d > 0.0:
                    e += lo - d
                if d - hi > 0.0:
                    e += d - hi
                if e > ex:
                    ex = e
        out[4, i] = ex
    return brute


def prepare_road_frame(road, margin: float) -> None:
    """Build what :func:`road_frame` builds at its first call on ``road`` with this ``margin``:
    the grid index, its coarse grid and the safe cells (tens of ms, once per road), so that a
    planner's first cycle does not pay for them. Nothing for a road model without a grid index."""
    if hasattr(road, "grid_index") and len(road.s) > 1:
        g = road.grid_index()
        g.coarse()
        g.safe_cells(road, float(margin))


def road_frame(road, states: np.ndarray, corners: np.ndarray, margin: float,
               stacked: bool = False) -> dict[str, np.ndarray] | np.ndarray:
    """Path coordinates, reference profiles and road excess of states, in one compiled pass.

    The fused form of ``road.project`` (centre and footprint corners), ``road.velocity_at``,
    ``road.heading_at`` and ``road.lateral_bounds`` as :func:`riskplan.planning.cost.cost_terms`
    and :func:`riskplan.planning.cost.road_excess` use them (same values up to rounding in the
    corner positions; the tests hold it to the numpy form with the KD-tree). About 2 ms for
    24,000 states on one core (800 candidates x 30 steps); the first call on a road builds its
    coarse grid and safe cells (tens of ms, once).

    Parameters
    ----------
    road : RoadModel
    states : (..., 5) [x, y, v, delta, theta] (rear axle) [m, m, m/s, rad, rad]
    corners : (K, 2) footprint corners in the body frame (longitudinal, lateral) [m]
    margin : kept from the lateral road bounds on each side [m]
    stacked : return the (5, P) array of the five rows (P states, in C order) instead of the dict

    Returns
    -------
    dict of (...) arrays: ``s`` [m], ``d`` [m] (rear axle), ``v_ref`` [m/s] and ``heading``
    [rad, unwrapped] at ``s``, ``excess`` [m] (largest distance by which a corner leaves the
    bounds, 0 inside)
    """
    st = np.ascontiguousarray(np.asarray(states, dtype=np.float64).reshape(-1, 5))
    out = np.empty((5, len(st)))
    shape = np.shape(states)[:-1]
    names = ("s", "d", "v_ref", "heading", "excess")
    if hasattr(road, "grid_index") and len(road.s) > 1:
        g = road.grid_index()
        gc = g.coarse()

        def f64(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(a, dtype=np.float64)

        s = f64(road.s)
        prof = np.stack([road.v_ref, road.theta, road.d_left, road.d_right]).astype(np.float64)
        slope = np.diff(prof, axis=1) / np.diff(s)  # np.interp's (fp[j+1] - fp[j]) / (xp[j+1] - xp[j])
        slope = slope[[0, 1, 3, 2]]
        cos_th, sin_th = sincos(st[:, 4])
        _frame_kernel(st, cos_th, sin_th, f64(corners), float(margin),
                      g.x0, g.y0, g.inv_g, g.nx, g.ny, g.start, g.items, g.safe_cells(road, margin),
                      gc.x0, gc.y0, gc.inv_g, gc.nx, gc.ny, gc.start, gc.items,
                      g.xy, f64(road._cos), f64(road._sin), s, prof[0], prof[1], prof[2], prof[3], slope, out)
        return out if stacked else {k: out[i].reshape(shape) for i, k in enumerate(names)}
    # a road model without the grid index: the numpy form
    xy = st[:, :2]
    c, sn = np.cos(st[:, 4]), np.sin(st[:, 4])
    s_, d_ = road.project(xy)
    out[0], out[1] = s_, d_
    out[2], out[3] = road.velocity_at(s_), road.heading_at(s_)
    cp = np.stack([xy + np.stack([lon * c - lat * sn, lon * sn + lat * c], -1) for lon, lat in corners])
    s_c, d_c = road.project(cp)
    lo, hi = road.lateral_bounds(s_c, margin=margin)
    out[4] = (np.maximum(lo - d_c, 0.0) + np.maximum(d_c - hi, 0.0)).max(axis=0)
    return out if stacked else {k: out[i].reshape(shape) for i, k in enumerate(names)}
