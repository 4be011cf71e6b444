"""Road model: reference path, curvilinear projection, lateral road bounds, reference velocity.

Pure numpy / scipy / shapely; built by :mod:`riskplan.scenario.commonroad_io` from the route
planner's reference path (smoothed by commonroad-clcs) and the union of the lanelet polygons.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from riskplan.geometry import wrap_angle

#: ``RoadModel.project`` calls with at least this many points use the grid index.
GRID_MIN_POINTS = 64


def resample_polyline(xy: np.ndarray, step: float) -> np.ndarray:
    """Resample a polyline (N, 2) [m] at a fixed arc-length ``step`` [m] (linear interpolation)."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    xy = xy[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    n = max(int(np.ceil(s[-1] / step)), 1)
    s_new = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(s_new, s, xy[:, 0]), np.interp(s_new, s, xy[:, 1])], -1)


@dataclass(frozen=True)
class RoadModel:
    """A reference path with its lateral road bounds and reference velocity.

    Attributes
    ----------
    s : (N,) arc length [m], uniform spacing
    xy : (N, 2) reference points [m]
    theta : (N,) tangent heading [rad], unwrapped
    kappa : (N,) curvature [1/m]
    d_left : (N,) distance from the path to the closest road boundary on the left [m] (>= 0)
    d_right : (N,) distance to the closest road boundary on the right [m] (>= 0)
    v_ref : (N,) reference velocity [m/s]
    s_goal : arc length of the goal (end of the route's goal region, or path end) [m]
    v_cap : (N,) the caps of the reference velocity alone (speed limits, curvature, vehicle)
        [m/s], without the scenario-wide base speed; None: ``v_ref``
    """

    s: np.ndarray
    xy: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    d_left: np.ndarray
    d_right: np.ndarray
    v_ref: np.ndarray
    s_goal: float
    v_cap: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.v_cap is None:
            object.__setattr__(self, "v_cap", self.v_ref)
        object.__setattr__(self, "_tree", cKDTree(self.xy))
        object.__setattr__(self, "_cos", np.cos(self.theta))
        object.__setattr__(self, "_sin", np.sin(self.theta))
        object.__setattr__(self, "_grid", None)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def spacing(self) -> float:
        return float(self.s[1] - self.s[0])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Curvilinear coordinates of global points.

        The nearest path vertex (Euclidean) of each point, then the path linearised there. Batches
        of :data:`GRID_MIN_POINTS` points or more find the vertex with an exact grid index
        (:mod:`riskplan.scenario.projection`, built at the first such call; about 10 ns per point),
        smaller ones and points farther than 25 m from the path with the KD-tree; both give the
        same vertex (:meth:`project_kdtree` is the reference form, kept for the tests).

        Parameters
        ----------
        points : (..., 2) [m]

        Returns
        -------
        s : (...) arc length of the closest path point [m] (clamped to the path)
        d : (...) signed lateral offset, positive to the left [m]
        """
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        if len(flat) < GRID_MIN_POINTS:
            return self.project_kdtree(points)
        from riskplan.scenario import projection as P

        flat = np.ascontiguousarray(flat)
        idx, miss = self.grid_index().nearest(flat)
        if miss:
            out = idx < 0
            idx[out] = self._tree.query(flat[out])[1]
        s_out = np.empty(len(flat))
        d = np.empty(len(flat))
        P.linearise(flat, idx, self.xy, self._cos, self._sin, self.s, s_out, d)
        return s_out.reshape(points.shape[:-1]), d.reshape(points.shape[:-1])

    def grid_index(self):
        """The exact nearest-vertex grid of the path (:class:`riskplan.scenario.projection.GridIndex`),
        built at the first call (a few ms for a few hundred metres of path)."""
        if self._grid is None:
            from riskplan.scenario.projection import GridIndex

            object.__setattr__(self, "_grid", GridIndex(self.xy))
        return self._grid

    def project_kdtree(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` with the nearest vertex from the KD-tree (the reference form)."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        _, idx = self._tree.query(flat)
        # local linearisation at the nearest vertex: exact on straight pieces; on a curve of
        # curvature k the error is O(k spacing^2), negligible at 0.5 m spacing
        rel = flat - self.xy[idx]
        c, s_ = self._cos[idx], self._sin[idx]
        along = c * rel[:, 0] + s_ * rel[:, 1]
        d = -s_ * rel[:, 0] + c * rel[:, 1]
        s_out = np.clip(self.s[idx] + along, self.s[0], self.s[-1])
        return s_out.reshape(points.shape[:-1]), d.reshape(points.shape[:-1])

    def interp(self, s: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Linear interpolation of per-point ``values`` (N,) at arc lengths ``s`` (...)."""
        return np.interp(s, self.s, values)

    def pose_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference point (..., 2) [m] and tangent heading (...) [rad] at arc length ``s`` (...)."""
        s = np.asarray(s, dtype=float)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        return np.stack([x, y], -1), wrap_angle(np.interp(s, self.s, self.theta))

    def to_global(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Global points (..., 2) [m] from curvilinear (s, d) (...), offsets along the normal."""
        xy, th = self.pose_at(s)
        d = np.asarray(d, dtype=float)
        return xy + d[..., None] * np.stack([-np.sin(th), np.cos(th)], -1)

    def lateral_bounds(self, s: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Closest drivable boundary to the right and left of the path at ``s`` (paper eq. y_min, y_max).

        Parameters
        ----------
        s : (...) arc length [m]
        margin : subtracted on each side, e.g. half the vehicle width [m]

        Returns
        -------
        d_min : (...) lowest admissible lateral offset (negative = right) [m]
        d_max : (...) highest admissible lateral offset [m]; d_min > d_max where no room is left
        """
        return (-self.interp(s, self.d_right) + margin, self.interp(s, self.d_left) - margin)

    def heading_at(self, s: np.ndarray) -> np.ndarray:
        """Unwrapped tangent heading (...) [rad] at arc length ``s``."""
        return np.interp(s, self.s, self.theta)

    def velocity_at(self, s: np.ndarray) -> np.ndarray:
        """Reference velocity (...) [m/s] at arc length ``s``."""
        return np.interp(s, self.s, self.v_ref)

    def velocity_cap_at(self, s: np.ndarray) -> np.ndarray:
        """Cap of the reference velocity (...) [m/s] at arc length ``s`` (see ``v_cap``)."""
        return np.interp(s, self.s, self.v_cap)


def lateral_clearance(xy: np.ndarray, theta: np.ndarray, drivable, max_dist: float = 30.0
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each path point along its normal to the first drivable-area boundary.

    Parameters
    ----------
    xy : (N, 2) path points [m]; theta : (N,) tangent headings [rad]
    drivable : shapely (Multi)Polygon of the drivable area
    max_dist : longest ray [m]

    Returns
    -------
    d_left, d_right : (N,) [m]; 0 where the point itself is off the drivable area
    """
    import shapely

    normal = np.stack([-np.sin(theta), np.cos(theta)], -1)
    shapely.prepare(drivable)
    out = []
    for sign in (1.0, -1.0):
        ends = xy + sign * max_dist * normal
        rays = shapely.linestrings(np.stack([xy, ends], 1))
        pieces = shapely.intersection(rays, drivable)
        dist = np.zeros(len(xy))
        for i, geom in enumerate(pieces):
            if geom.is_empty:
                continue
            parts = getattr(geom, "geoms", [geom])
            start = shapely.points(xy[i])
            for part in parts:
                if part.geom_type == "LineString" and part.distance(start) < 1e-6:
                    dist[i] = part.length
                    break
        out.append(dist)
    return out[0], out[1]
