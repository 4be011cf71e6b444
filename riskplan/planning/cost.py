"""Candidate cost (paper eq. cost and Table "Partial cost terms"), vectorised over candidates."""

from __future__ import annotations

import numpy as np

from riskplan.geometry import wrap_angle
from riskplan.planning.config import CostWeights
from riskplan.scenario.projection import road_frame
from riskplan.vehicle.limits import available_acceleration
from riskplan.vehicle.params import BMW_320I, VehicleParams


def cost_terms(states: np.ndarray, dt: float, road, p_coll: np.ndarray, weights: CostWeights = CostWeights(),
               params: VehicleParams = BMW_320I) -> dict[str, np.ndarray]:
    """Weighted partial costs of candidate trajectories.

    Parameters
    ----------
    states : (C, N + 1, 5) [x, y, v, delta, theta] (rear axle), global frame
    dt : step [s]
    road : RoadModel (reference path, heading and velocity profiles, lateral bounds)
    p_coll : (C,) trajectory collision probability P_c,zeta

    Returns
    -------
    dict of (C,) arrays: velocity, acceleration, jerk, path, orientation, collision, road
    (each already multiplied by its weight) and ``total``; besides, not in the total,
    ``road_excess`` (largest excess over the lateral road bounds [m]) and ``off_road`` (bool).
    Integrals are Riemann sums over the steps after the current one; terminal terms use the last state.
    """
    w = weights
    x = states[:, 1:]
    # fused (riskplan.scenario.projection.road_frame): projection of every state and of its
    # footprint corners, reference profiles and lateral bounds in one compiled pass
    front = params.rear_axle_to_center + 0.5 * params.length
    rear = params.rear_axle_to_center - 0.5 * params.length
    half = 0.5 * params.width
    frame = road_frame(road, x, np.array([(front, half), (front, -half), (rear, half), (rear, -half)]),
                       w.road_margin)
    d = frame["d"]
    v = x[..., 2]
    dv = v - frame["v_ref"]
    dth = wrap_angle(x[..., 4] - frame["heading"])
    acc = np.diff(states[..., 2], axis=-1) / dt  # (C, N)
    a_bar = np.where(acc < 0, params.a_max, available_acceleration(states[:, :-1, 2], params))
    jerk = np.diff(acc, axis=-1) / dt
    excess = frame["excess"]  # = road_excess(states, road, w.road_margin, params)
    terms = {
        "velocity": w.velocity * dt * np.sum(dv**2, -1) + w.velocity_terminal * dv[:, -1] ** 2,
        "acceleration": w.acceleration * dt * np.sum((acc / a_bar) ** 2, -1),
        "jerk": w.jerk * dt * np.sum((jerk / params.jerk_max) ** 2, -1),
        "path": w.path * dt * np.sum(d**2, -1) + w.path_terminal * d[:, -1] ** 2,
        "orientation": w.orientation * dt * np.sum(dth**2, -1) + w.orientation_terminal * dth[:, -1] ** 2,
        "collision": w.collision * (100.0 * np.asarray(p_coll)) ** 2,
        "road": w.road * dt * np.sum(excess**2, -1),
    }
    terms["total"] = sum(terms.values())
    # not costs: by how much and whether the candidates leave the road bounds
    terms["road_excess"] = np.max(excess, -1)
    terms["off_road"] = terms["road_excess"] > 0.0
    return terms


def road_excess(states: np.ndarray, road, margin: float = 0.1, params: VehicleParams = BMW_320I) -> np.ndarray:
    """Largest distance [m] by which a footprint corner leaves the road bounds, per step.

    The four corners are projected onto the path themselves (deriving them from the rear axle's
    path coordinates let the inner corners cut tight turns).

    Parameters
    ----------
    states : (C, N + 1, 5); the current state (index 0) is not checked
    margin : kept from the bounds [m]

    Returns
    -------
    (C, N) [m], 0 where every corner is inside
    """
    x = states[:, 1:]
    th = x[..., 4]
    c, sn = np.cos(th), np.sin(th)
    front = params.rear_axle_to_center + 0.5 * params.length
    rear = params.rear_axle_to_center - 0.5 * params.length
    half = 0.5 * params.width
    corners = np.stack([x[..., :2] + np.stack([lon * c - lat * sn, lon * sn + lat * c], -1)
                        for lon, lat in ((front, half), (front, -half), (rear, half), (rear, -half))])
    s_c, d_c = road.project(corners)  # (4, C, N)
    lo, hi = road.lateral_bounds(s_c, margin=margin)
    return (np.maximum(lo - d_c, 0.0) + np.maximum(d_c - hi, 0.0)).max(axis=0)
