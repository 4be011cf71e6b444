"""Candidate cost (paper eq. cost and Table "Partial cost terms"), vectorised over candidates."""

from __future__ import annotations

import numpy as np

from riskplan.planning.config import CostWeights
from riskplan.planning.cost_kernel import TERMS, terms_kernel
from riskplan.scenario.projection import prepare_road_frame, road_frame
from riskplan.vehicle.params import BMW_320I, VehicleParams


def prepare_cost_terms(road, weights: CostWeights = CostWeights()) -> None:
    """Build what :func:`cost_terms` builds at its first call on ``road`` (the projection's grids
    and safe cells, :func:`riskplan.scenario.projection.prepare_road_frame`): a planner calls it
    when it is given the scenario, so that its first cycle does not pay 30-50 ms for them."""
    prepare_road_frame(road, weights.road_margin)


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
    states = np.asarray(states, dtype=np.float64)
    # fused (riskplan.scenario.projection.road_frame): projection of every state and of its
    # footprint corners, reference profiles and lateral bounds in one compiled pass; then every
    # term in a second one (riskplan.planning.cost_kernel; the numpy form is in the tests)
    front = params.rear_axle_to_center + 0.5 * params.length
    rear = params.rear_axle_to_center - 0.5 * params.length
    half = 0.5 * params.width
    frame = road_frame(road, states[:, 1:], np.array([(front, half), (front, -half), (rear, half), (rear, -half)]),
                       w.road_margin, stacked=True)
    wv = np.array([w.velocity, w.velocity_terminal, w.acceleration, w.jerk, w.path, w.path_terminal,
                   w.orientation, w.orientation_terminal, w.road])
    out = np.empty((len(states), len(TERMS)))
    terms_kernel(np.ascontiguousarray(states), frame, float(dt), wv, float(params.a_max),
                 float(params.v_switch), float(params.jerk_max), out)
    terms = {k: out[:, i] for i, k in enumerate(TERMS[:-1])}
    terms["collision"] = w.collision * (100.0 * np.asarray(p_coll, dtype=float)) ** 2
    terms["total"] = (terms["velocity"] + terms["acceleration"] + terms["jerk"] + terms["path"]
                      + terms["orientation"] + terms["collision"] + terms["road"])
    # not costs: by how much and whether the candidates leave the road bounds
    terms["road_excess"] = out[:, -1]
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
