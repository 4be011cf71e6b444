"""Per-run metrics: planning-time summary, obstacle distance, steering rate, longitudinal jerk.

The comfort/safety measures are those of the paper's Fig. "costs": obstacle distance, steering
rate and longitudinal jerk of the driven trajectory (the report normalises them across runs).
"""

from __future__ import annotations

import numpy as np

from riskplan.geometry import rectangle_vertices


def summarize_times(seconds: np.ndarray) -> dict[str, float]:
    """Median, p95 and max of per-call times, in milliseconds (NaN when there are none)."""
    seconds = np.asarray(seconds, dtype=float)
    if seconds.size == 0:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
    ms = 1e3 * seconds
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)), "max": float(ms.max())}


def min_obstacle_distances(states: np.ndarray, obstacles, ego_size: tuple[float, float],
                           rear_axle_to_center: float) -> np.ndarray:
    """Distance between the ego box and the closest valid obstacle box at each driven step.

    Parameters
    ----------
    states : (K + 1, 5) driven states (rear axle)
    obstacles : ObstacleSet with true footprints over the scenario's steps

    Returns
    -------
    (K + 1,) [m]; inf where no obstacle exists
    """
    import shapely

    n = states.shape[0]
    out = np.full(n, np.inf)
    if obstacles.n_obstacles == 0:
        return out
    th = states[:, 4]
    center = states[:, :2] + rear_axle_to_center * np.stack([np.cos(th), np.sin(th)], -1)
    ego = shapely.polygons(rectangle_vertices(center, th, np.broadcast_to(ego_size, (n, 2))))
    k_max = min(n, obstacles.n_steps)
    for k in range(k_max):
        valid = obstacles.valid[:, k]
        if not valid.any():
            continue
        boxes = shapely.polygons(rectangle_vertices(obstacles.xy[valid, k], obstacles.heading[valid, k],
                                                    obstacles.size[valid]))
        out[k] = float(shapely.distance(ego[k], boxes).min())
    return out


def run_metrics(result, obstacles, ego_size: tuple[float, float], rear_axle_to_center: float) -> dict:
    """Flat dictionary of the per-run figures a results table holds.

    Parameters
    ----------
    result : riskplan.sim.RunResult
    obstacles : the scenario's ObstacleSet

    Returns
    -------
    dict with scenario, planner, predictor, outcome, detail, steps, feasible, plan_time_ms
    (median, p95, max), stage medians [ms], min_obstacle_distance [m], obstacle_cost,
    steering_rate [rad/s] (mean |v_delta|), long_jerk [m/s^3] (mean |da/dt|), fallbacks,
    at_fault (collisions: see :mod:`riskplan.metrics.at_fault`; None otherwise), predict_time_ms
    (median, p95, max of the predictor calls, apart from plan_time_ms), predict_prepare_s.
    """
    from riskplan.metrics.at_fault import run_at_fault

    states, dt = result.states, result.dt
    dist = min_obstacle_distances(states, obstacles, ego_size, rear_axle_to_center)
    finite = dist[np.isfinite(dist)]
    v = states[:, 2]
    delta = states[:, 3]
    acc = np.diff(v) / dt
    jerk = np.diff(acc) / dt
    steer_rate = np.diff(delta) / dt
    out = {
        "scenario": result.scenario,
        "planner": result.planner,
        "predictor": result.predictor,
        "outcome": result.outcome,
        "detail": result.detail,
        "steps": result.steps,
        "feasible": result.feasible,
        "feasibility_detail": result.feasibility_detail,
        "plan_time_ms": summarize_times(result.plan_times),
        "stage_ms": {k: float(1e3 * np.median(v)) for k, v in result.stage_times.items() if len(v)},
        "min_obstacle_distance": float(finite.min()) if finite.size else float("inf"),
        # mean inverse squared clearance (clearance floored at 0.1 m): large when driving close
        "obstacle_cost": float(np.mean(1.0 / np.maximum(finite, 0.1) ** 2)) if finite.size else 0.0,
        "steering_rate": float(np.mean(np.abs(steer_rate))) if steer_rate.size else 0.0,
        "long_jerk": float(np.mean(np.abs(jerk))) if jerk.size else 0.0,
        "fallbacks": int(result.fallbacks),
        "plan_calls": int(len(result.plan_times)),
        "at_fault": run_at_fault(result, obstacles, ego_size, rear_axle_to_center),
        "predict_time_ms": summarize_times(getattr(result, "predict_times", np.zeros(0))),
        "predict_prepare_s": float(getattr(result, "prepare_s", 0.0)),
    }
    return out
