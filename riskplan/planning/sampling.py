"""Risk-aware goal states along the road (paper Sec. "Risk-aware Goal State Selection")."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from riskplan.geometry import wrap_angle
from riskplan.vehicle.params import BMW_320I, VehicleParams


@lru_cache(maxsize=256)
def longitudinal_bounds(v0: float, horizon: float, params: VehicleParams = BMW_320I, dt: float = 0.01
                        ) -> tuple[float, float]:
    """Distances [m] covered in ``horizon`` [s] by full braking (to standstill) and by full
    acceleration (a_max min(1, v_s / v), capped at v_max), from speed ``v0`` [m/s].

    Trapezoidal integration at ``dt`` [s] in plain floats (the same arithmetic as
    :func:`riskplan.vehicle.limits.available_acceleration` element by element; called three times
    per planning cycle with the same speed (densification rounds): cached).
    """
    n = int(round(horizon / dt))
    a_max, v_s, v_max = float(params.a_max), float(params.v_switch), float(params.v_max)
    a_vs = a_max * v_s
    v_b = v_a = float(v0)
    d_b = d_a = 0.0
    for _ in range(n):
        if v_b > 0.0:
            nb = max(v_b - a_max * dt, 0.0)
            d_b += 0.5 * (v_b + nb) * dt
            v_b = nb
        na = min(v_a + a_vs / max(v_a, v_s) * dt, v_max)
        d_a += 0.5 * (v_a + na) * dt
        v_a = na
    return d_b, d_a


@dataclass
class GoalSet:
    """Sampled goal states (rear-axle poses) in the global frame.

    Attributes
    ----------
    xy : (G, 2) [m]; theta : (G,) [rad]; s, d : (G,) path coordinates [m]
    """

    xy: np.ndarray
    theta: np.ndarray
    s: np.ndarray
    d: np.ndarray

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def subset(self, idx: np.ndarray) -> GoalSet:
        return GoalSet(self.xy[idx], self.theta[idx], self.s[idx], self.d[idx])


def sample_goals(ego: np.ndarray, road, dx: float, dy: float, dtheta: float, n_theta_side: int,
                 horizon: float, params: VehicleParams = BMW_320I) -> GoalSet:
    """Goal poses on the road grid reachable within the horizon.

    Longitudinal samples every ``dx`` between the braking and the full-acceleration distance;
    at each, lateral samples every ``dy`` (a grid through the reference path, d = 0) inside the
    road bounds shrunk by half the vehicle width (paper eq. y_max(x_i), y_min(x_i)); headings
    around the path tangent every ``dtheta``.

    Parameters
    ----------
    ego : (5,) [x, y, v, delta, theta] rear axle
    road : RoadModel
    """
    s0 = float(road.project(ego[None, :2])[0][0])
    d_brake, d_acc = longitudinal_bounds(float(ego[2]), horizon, params)
    x_lo = dx * np.ceil(d_brake / dx)
    xs = np.arange(x_lo, d_acc + 1e-9, dx)
    if xs.size == 0:
        xs = np.array([d_brake])
    s = s0 + xs
    s = s[s <= road.length - 1.0]
    if s.size == 0:
        s = np.array([min(s0 + d_brake, road.length - 1.0)])
    lo, hi = road.lateral_bounds(s, margin=0.5 * params.width)
    k_max = int(np.ceil(max(np.max(np.abs(lo)), np.max(np.abs(hi)), dy) / dy)) + 1
    grid = dy * np.arange(-k_max, k_max + 1)
    ss, dd = np.meshgrid(s, grid, indexing="ij")
    ok = (dd >= lo[:, None] - 1e-9) & (dd <= hi[:, None] + 1e-9)
    # a station whose road is narrower than the grid still gets its centre sample
    narrow = ~ok.any(axis=1)
    ss_list, dd_list = [ss[ok]], [dd[ok]]
    if narrow.any():
        mid = np.clip(0.0, lo[narrow], np.maximum(lo[narrow], hi[narrow]))
        ss_list.append(s[narrow])
        dd_list.append(mid)
    s_g = np.concatenate(ss_list)
    d_g = np.concatenate(dd_list)
    offsets = dtheta * np.arange(-n_theta_side, n_theta_side + 1)
    s_g = np.repeat(s_g, len(offsets))
    d_g = np.repeat(d_g, len(offsets))
    th_path = road.heading_at(s_g)
    theta = th_path + np.tile(offsets, len(s_g) // len(offsets))
    xy = road.to_global(s_g, d_g)
    # keep the goal heading continuous with the ego heading (the network's theta_f is relative)
    theta = ego[4] + wrap_angle(theta - ego[4])
    return GoalSet(xy, theta, s_g, d_g)


def footprint_corners(xy: np.ndarray, theta: np.ndarray, params: VehicleParams = BMW_320I) -> np.ndarray:
    """The four footprint corners (4, ..., 2) [m] of rear-axle poses ``xy`` (..., 2), ``theta`` (...)."""
    c, sn = np.cos(theta), np.sin(theta)
    front = params.rear_axle_to_center + 0.5 * params.length
    rear = params.rear_axle_to_center - 0.5 * params.length
    half = 0.5 * params.width
    return np.stack([xy + np.stack([lon * c - lat * sn, lon * sn + lat * c], -1)
                     for lon, lat in ((front, half), (front, -half), (rear, half), (rear, -half))])


def footprint_on_road(goals: GoalSet, road, margin: float, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Whether each goal's whole footprint lies inside the road's lateral bounds less ``margin``.

    The goal grid bounds only the rear axle (paper eq. y_min, y_max shrunk by half the width); a
    goal near the bound whose heading points outwards has its front corners off the road, and so
    has every primitive ending there. The corners are projected onto the path themselves.

    Returns
    -------
    (G,) bool
    """
    if len(goals) == 0:
        return np.zeros(0, bool)
    s_c, d_c = road.project(footprint_corners(goals.xy, goals.theta, params))  # (4, G)
    lo, hi = road.lateral_bounds(s_c, margin=margin)
    return np.all((d_c >= lo) & (d_c <= hi), axis=0)
