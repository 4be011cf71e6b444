"""At-fault split of collisions (after nuPlan's at-fault collision metric).

Rule: a collision is **not at fault** when the ego was hit from behind by a replayed (dynamic)
obstacle while it was stopped (speed below ``stopped_speed``) or slower than that obstacle;
every other collision is **at fault**: striking something ahead or at the side, any static
obstacle, or leaving the road (road boundary).

"From behind": the obstacle's centre, in the ego's frame (x forward, origin the ego's footprint
centre), lies in the rear cone ``x < 0`` and ``|y| <= rear_cone * |x|`` (default 1: within 45 deg of
straight behind). Replayed obstacles do not react to the ego, so a rear-end collision with a
stopped or slower ego is the replayed driver's, not the planner's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riskplan.geometry import rectangle_vertices


@dataclass(frozen=True)
class AtFaultRule:
    """Settings of :func:`collision_at_fault`.

    Attributes
    ----------
    stopped_speed : below this ego speed the ego counts as stopped [m/s]
    rear_cone : half-width of the rear cone as |y| / |x| (1 = 45 deg)
    """

    stopped_speed: float = 0.1
    rear_cone: float = 1.0


def colliding_obstacles(center: np.ndarray, heading: float, ego_size, obstacles, k: int) -> np.ndarray:
    """Indices of the obstacles whose box overlaps the ego box at step ``k`` (nearest one if none overlaps).

    Parameters
    ----------
    center : (2,) ego footprint centre [m]; heading : [rad]; ego_size : (length, width) [m]
    obstacles : ObstacleSet (true motion); k : time step

    Returns
    -------
    (H,) int indices into ``obstacles`` (empty when no obstacle exists at ``k``)
    """
    import shapely

    if k >= obstacles.n_steps:
        return np.zeros(0, int)
    valid = np.flatnonzero(obstacles.valid[:, k])
    if valid.size == 0:
        return valid
    ego = shapely.polygons(rectangle_vertices(center[None], np.array([heading]), np.asarray(ego_size)[None]))[0]
    boxes = shapely.polygons(rectangle_vertices(obstacles.xy[valid, k], obstacles.heading[valid, k],
                                                obstacles.size[valid]))
    dist = shapely.distance(ego, boxes)
    hit = valid[dist <= 1e-6]
    return hit if hit.size else valid[[int(np.argmin(dist))]]


def collision_at_fault(detail: str, state: np.ndarray, time_step: int, obstacles, ego_size,
                       rear_axle_to_center: float, rule: AtFaultRule = AtFaultRule()) -> bool:
    """Whether the ego is at fault for the collision that ended a run.

    Parameters
    ----------
    detail : the judge's detail ("road boundary at step k" or "obstacle at step k")
    state : (5,) ego rear-axle state [x, y, v, delta, theta] at the collision step
    time_step : the collision step
    obstacles : the scenario's ObstacleSet (true motion)
    ego_size : (length, width) [m]
    rear_axle_to_center : [m]

    Returns
    -------
    True (at fault) or False (hit from behind while stopped or slower)
    """
    if detail.startswith("road boundary"):
        return True
    th = float(state[4])
    c, s = math.cos(th), math.sin(th)
    center = np.array([state[0] + rear_axle_to_center * c, state[1] + rear_axle_to_center * s])
    v_ego = float(state[2])
    idx = colliding_obstacles(center, th, ego_size, obstacles, time_step)
    if idx.size == 0:
        return True
    for i in idx:
        if obstacles.static[i]:
            return True
        d = obstacles.xy[i, time_step] - center
        x, y = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        behind = x < 0 and abs(y) <= rule.rear_cone * abs(x)
        slower = v_ego < rule.stopped_speed or v_ego <= float(obstacles.velocity[i, time_step])
        if not (behind and slower):
            return True
    return False


def run_at_fault(result, obstacles, ego_size, rear_axle_to_center: float, rule: AtFaultRule = AtFaultRule()):
    """At-fault flag of a run: None unless its outcome is a collision (see :func:`collision_at_fault`)."""
    if result.outcome != "collision":
        return None
    k = result.steps
    return collision_at_fault(result.detail, result.states[k], k, obstacles, ego_size, rear_axle_to_center, rule)
