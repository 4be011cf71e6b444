"""The Frenetix baseline (planner name ``frenetix``): the ``frenetix`` 0.4.0 C++ core behind our contract.

One planning cycle, as Frenetix's default configuration does it (see
:mod:`riskplan.planning.frenetix_config` and /work/shared/design/frenetix.md):

1. the curvilinear initial state from the Cartesian ego state (C++ ``ComputeInitialState``, in
   Frenetix's own ``CoordinateSystemWrapper`` built on the road's reference path ``RoadModel.xy``);
2. 800 quintic (lateral) / quartic (longitudinal) candidates: 8 end times x 10 end velocities x
   10 end lateral offsets (C++ ``generate_trajectories``);
3. the C++ kinematic checks (yaw rate, acceleration, curvature, curvature rate) and costs
   (lateral / longitudinal jerk, velocity offset, distance to the reference path and the
   ``CalculateCollisionProbabilityFast`` prediction cost, fed with our predictions' means and
   covariances), ranked by cost;
4. the kinematically feasible candidates in cost order are collision-checked against the
   predicted mean occupancies (oriented boxes of the predicted centres and headings, separating-axis
   test) of the obstacles no faster than 2 m/s now (as Frenetix's ``collision_check_prediction``,
   which leaves moving obstacles to the prediction cost) and the road boundary (the four corners of
   the ego box against the lateral road bounds ``RoadModel.lateral_bounds``, then, as Frenetix's
   collision checker holds the drivability checker's road-boundary obstacle, the ego box against
   that boundary where the scenario provides it); the first clean one is taken;
5. with none, Frenetix's stopping selection: the feasible candidate with the lowest end velocity,
   then the shortest end time, then the end offset closest to the current one; with no feasible
   candidate at all, the project's braking fallback.

Frenetix's positions are those of the rear axle (its planner shifts them by the rear-axle-to-centre
distance only to build collision objects), which is our state's reference point too; its curvature
gives the steering angle ``delta = atan(kappa l_wb)``; controls are finite differences of the
states. State 0 of every plan is the observed ego state exactly.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from riskplan.geometry import rectangle_vertices, wrap_angle
from riskplan.planning.fallback import braking_trajectory
from riskplan.planning.frenetix_config import FrenetixConfig
from riskplan.planning.registry import register
from riskplan.types import Observation, PlanResult, Predictions, Trajectory
from riskplan.vehicle.params import BMW_320I, VehicleParams

_FAR = 1.0e6  # where an obstacle stands at steps it does not exist (far beyond the C++ distance cut-off)


def sampling_matrix(config: FrenetixConfig, params: VehicleParams, x0_lon: np.ndarray, x0_lat: np.ndarray,
                    v: float) -> np.ndarray:
    """Frenetix's sampling matrix: one row per candidate.

    Parameters
    ----------
    x0_lon : (3,) s [m], s_dot [m/s], s_ddot [m/s^2] of the initial state
    x0_lat : (3,) d [m], d_dot, d_ddot of the initial state (time or arc-length derivatives)
    v : current velocity [m/s]

    Returns
    -------
    (n, 13) columns t0, t1, s0, ss0, sss0, ss1, sss1, d0, dd0, ddd0, d1, dd1, ddd1 (800 rows by default)
    """
    horizon = config.horizon
    v_lo = max(config.v_floor, v - config.decel_horizon_factor * params.a_max * horizon)
    v_hi = min(v + params.a_max / config.accel_horizon_factor * horizon, config.v_limit, params.v_max)
    v_hi = max(v_hi, v_lo)
    t1 = np.array(config.end_times())
    ss1 = np.unique(np.r_[np.linspace(v_lo, v_hi, config.n_velocities), x0_lon[1]])
    d1 = np.unique(np.r_[np.linspace(config.d_min, config.d_max, config.n_offsets), x0_lat[0]])
    grid = np.stack(np.meshgrid(t1, ss1, d1, indexing="ij"), -1).reshape(-1, 3)
    n = grid.shape[0]
    out = np.zeros((n, 13))
    out[:, 1] = grid[:, 0]
    out[:, 2:5] = x0_lon
    out[:, 5] = grid[:, 1]
    out[:, 7:10] = x0_lat
    out[:, 10] = grid[:, 2]
    return out


def boxes_overlap(center_a: np.ndarray, heading_a: np.ndarray, size_a: np.ndarray,
                  center_b: np.ndarray, heading_b: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """Separating-axis test of pairs of oriented rectangles.

    Parameters
    ----------
    center_a, center_b : (..., 2) centres [m]
    heading_a, heading_b : (...) [rad]
    size_a, size_b : (..., 2) length, width [m]

    Returns
    -------
    (...) bool, True where the rectangles overlap (touching counts)
    """
    d = center_b - center_a
    ax = np.stack([np.cos(heading_a), np.sin(heading_a)], -1)
    ay = np.stack([-np.sin(heading_a), np.cos(heading_a)], -1)
    bx = np.stack([np.cos(heading_b), np.sin(heading_b)], -1)
    by = np.stack([-np.sin(heading_b), np.cos(heading_b)], -1)
    ha, wa = 0.5 * size_a[..., 0], 0.5 * size_a[..., 1]
    hb, wb = 0.5 * size_b[..., 0], 0.5 * size_b[..., 1]

    def dot(u, w):
        return np.abs(np.sum(u * w, -1))

    separated = np.zeros(d.shape[:-1], bool)
    for axis in (ax, ay, bx, by):
        ra = ha * dot(ax, axis) + wa * dot(ay, axis)
        rb = hb * dot(bx, axis) + wb * dot(by, axis)
        separated |= dot(d, axis) > ra + rb
    return ~separated


@dataclass
class _Candidate:
    """A ranked C++ candidate turned into arrays (rear axle, global frame)."""

    sample: object
    xy: np.ndarray  # (N + 1, 2)
    theta: np.ndarray  # (N + 1,)
    v: np.ndarray  # (N + 1,)
    kappa: np.ndarray  # (N + 1,)


class FrenetixPlanner:
    """Frenetix's sampling planner on the ``frenetix`` C++ core (planner name ``frenetix``).

    Attributes
    ----------
    replan_every : Frenetix's replanning period [steps] (3); ``riskplan bench`` uses it unless told otherwise
    """

    name = "frenetix"

    def __init__(self, config: FrenetixConfig | None = None, params: VehicleParams = BMW_320I) -> None:
        self.config = config or FrenetixConfig()
        self.params = params
        self.replan_every = self.config.replan_every
        self._road = None
        self._boundary = None  # the scenario's road boundary, set by reset()
        self._cosys = None
        self._handler = None
        self._last: tuple[int, np.ndarray] | None = None  # (time step, planned accelerations) of the last plan

    # -- setup -------------------------------------------------------------------------------------
    def reset(self, scenario) -> None:
        import frenetix
        import frenetix.trajectory_functions.cost_functions as cf
        import frenetix.trajectory_functions.feasability_functions as ff

        if abs(float(scenario.dt) - self.config.dt) > 1e-9:  # Frenetix samples in the scenario's own step
            self.config = dataclasses.replace(self.config, dt=float(scenario.dt))
        self._road = scenario.road
        self._boundary = getattr(scenario, "boundary", None) if self.config.check_road_boundary else None
        self._cosys = frenetix.CoordinateSystemWrapper(np.ascontiguousarray(scenario.road.xy, dtype=np.float64))
        p, w = self.params, self.config.costs
        handler = frenetix.TrajectoryHandler(dt=self.config.dt)
        handler.add_feasability_function(ff.CheckYawRateConstraint(
            deltaMax=p.delta_max, wheelbase=p.wheelbase, wholeTrajectory=False))
        handler.add_feasability_function(ff.CheckAccelerationConstraint(
            switchingVelocity=p.v_switch, maxAcceleration=p.a_max, wholeTrajectory=False))
        handler.add_feasability_function(ff.CheckCurvatureConstraint(
            deltaMax=p.delta_max, wheelbase=p.wheelbase, wholeTrajectory=False))
        handler.add_feasability_function(ff.CheckCurvatureRateConstraint(
            wheelbase=p.wheelbase, velocityDeltaMax=p.v_delta_max, wholeTrajectory=False))
        for name, cls in (("lateral_jerk", cf.CalculateLateralJerkCost),
                          ("longitudinal_jerk", cf.CalculateLongitudinalJerkCost),
                          ("distance_to_reference_path", cf.CalculateDistanceToReferencePathCost)):
            if getattr(w, name) > 0:
                handler.add_cost_function(cls(name, getattr(w, name)))
        self._handler = handler
        self._last = None
        goal = scenario.goal
        self._goal_s = float(scenario.road.project(np.asarray(goal.center, float)[None])[0][0]) \
            if goal.center is not None else None
        self._goal_mid_step = 0.5 * (goal.time_min + goal.time_max)
        self._goal_v = None if goal.velocity is None else \
            0.5 * (max(goal.velocity[0], 0.01) + max(goal.velocity[1], 0.01))

    # -- one cycle ---------------------------------------------------------------------------------
    def _initial_acceleration(self, time_step: int) -> float:
        """The acceleration the replayed plan has at ``time_step`` (0 at the first cycle) [m/s^2]."""
        if self._last is None:
            return 0.0
        k0, acc = self._last
        i = time_step - k0
        return float(acc[i]) if 0 <= i < len(acc) else 0.0

    def desired_velocity(self, obs: Observation, s_ego: float) -> float:
        """Target of the velocity-offset cost [m/s] (see FrenetixConfig.desired_velocity)."""
        v = float(obs.ego[2])
        if self.config.desired_velocity == "reference":
            return float(obs.road.velocity_at(s_ego))

        def clip(target: float) -> float:
            return float(np.clip(target, max(v - self.config.velocity_clip, 0.0),
                                 min(v + self.config.velocity_clip, 50.0)))

        if self._goal_s is None or s_ego >= self._goal_s:
            return clip(self._goal_v) if self._goal_v is not None else v
        remaining = round((self._goal_mid_step - obs.time_step) * obs.dt, 3)
        if remaining > 0:
            return clip((self._goal_s - s_ego) / remaining)
        return clip(self._goal_v) if self._goal_v is not None else v

    def _predictions_for_cpp(self, pred: Predictions) -> dict:
        """The predictions as Frenetix's ``PredictedObject`` s: per obstacle and step the mean position (far
        away where the obstacle does not exist), the heading as a quaternion and the 2-D covariance in a 6x6.

        The arrays are built for all obstacles and steps at once (the sines in ``math``, as before, so the
        values are bit for bit those of a per-element build); only the C++ objects are made one by one.
        """
        import frenetix

        m, n = pred.n_obstacles, pred.n_steps
        if m == 0:
            return {}
        pos = np.zeros((m, n, 3))
        far = np.stack([_FAR + 100.0 * np.arange(m), np.full(m, _FAR)], -1)  # (M, 2)
        pos[..., :2] = np.where(pred.valid[:, :n, None], pred.xy[:, :n], far[:, None, :])
        half = (0.5 * pred.heading[:, :n].astype(float)).ravel().tolist()
        quat = np.zeros((m, n, 4))
        quat[..., 2] = np.array([math.sin(h) for h in half]).reshape(m, n)
        quat[..., 3] = np.array([math.cos(h) for h in half]).reshape(m, n)
        cov = np.zeros((m, n, 6, 6))
        cov[..., :2, :2] = pred.cov[:, :n]
        pose = frenetix.PoseWithCovariance
        out = {}
        for j in range(m):
            path = [pose(pos[j, k], quat[j, k], cov[j, k]) for k in range(n)]
            oid = int(pred.ids[j])
            out[oid] = frenetix.PredictedObject(oid, path, float(pred.size[j, 0]), float(pred.size[j, 1]))
        return out

    def _candidate(self, sample, ego_theta: float) -> _Candidate | None:
        """One ranked sample as a :class:`_Candidate` (None: too short or not finite); see :meth:`_candidates`."""
        got = self._candidates([sample], ego_theta)
        return got[0] if got else None

    def _candidates(self, samples: list, ego_theta: float) -> list[_Candidate]:
        """The ranked samples as candidates (rear axle, global frame), in order: those shorter than the
        horizon or not finite are left out; headings unwrapped and shifted to start next to the ego's
        ``ego_theta`` [rad]. The arrays of all samples are checked and unwrapped at once."""
        n = self.config.n_steps + 1
        kept, rows = [], []
        for sample in samples:
            c = sample.cartesian
            arrays = (c.x, c.y, c.theta, c.v, c.kappa)
            if min(len(q) for q in arrays) < n:
                continue
            kept.append(sample)
            rows.append([np.asarray(q, float)[:n] for q in arrays])
        if not rows:
            return []
        a = np.array(rows, dtype=float)  # (C, 5, N + 1): x, y, theta, v, kappa
        finite = np.isfinite(a).all(axis=(1, 2))
        theta = np.unwrap(a[:, 2], axis=-1)
        theta = theta + (ego_theta + wrap_angle(theta[:, 0] - ego_theta) - theta[:, 0])[:, None]
        xy = np.ascontiguousarray(a[:, :2].transpose(0, 2, 1))  # (C, N + 1, 2)
        return [_Candidate(kept[i], xy[i], theta[i], a[i, 3], a[i, 4]) for i in np.flatnonzero(finite)]

    def _checked_obstacles(self, pred: Predictions) -> np.ndarray:
        """(M,) True for the obstacles in the hard collision check: speed now (from the first two predicted
        mean positions) at most ``collision_check_max_speed``."""
        limit = self.config.collision_check_max_speed
        if pred.n_obstacles == 0 or not math.isfinite(limit):
            return np.ones(pred.n_obstacles, bool)
        if pred.n_steps < 2:
            return np.ones(pred.n_obstacles, bool)
        speed = np.linalg.norm(pred.xy[:, 1] - pred.xy[:, 0], axis=-1) / self.config.dt
        speed = np.where(pred.valid[:, 0] & pred.valid[:, 1], speed, 0.0)
        return speed <= limit

    def _collision_free(self, cands: list[_Candidate], pred: Predictions, ego: np.ndarray) -> np.ndarray:
        """(C,) True where a candidate neither overlaps a predicted mean occupancy nor leaves the road."""
        p, road = self.params, self._road
        xy = np.stack([c.xy for c in cands])  # (C, N + 1, 2)
        th = np.stack([c.theta for c in cands])
        center = xy + p.rear_axle_to_center * np.stack([np.cos(th), np.sin(th)], -1)
        n_c, n_k = th.shape
        ok = np.ones(n_c, bool)
        # road: every corner inside the lateral bounds, tolerating what the ego already violates now
        corners = rectangle_vertices(center, th, np.broadcast_to(np.array(p.size), (n_c, n_k, 2)))
        s, d = road.project(corners)
        lo, hi = road.lateral_bounds(s)
        excess = np.maximum(lo - d, d - hi)  # (C, N + 1, 4), > 0 outside
        ego_center = ego[:2] + p.rear_axle_to_center * np.array([math.cos(ego[4]), math.sin(ego[4])])
        e_corners = rectangle_vertices(ego_center, ego[4], np.array(p.size))
        s0, d0 = road.project(e_corners)
        lo0, hi0 = road.lateral_bounds(s0)
        tol = max(0.0, float(np.max(np.maximum(lo0 - d0, d0 - hi0)))) + 1e-6
        ok &= ~(excess > tol).any(axis=(1, 2))
        # obstacles: predicted mean boxes, step by step, of those slow enough for Frenetix's hard check
        checked = self._checked_obstacles(pred)
        if checked.any():
            k = min(n_k, pred.n_steps)
            o_xy, o_th = pred.xy[checked, :k], pred.heading[checked, :k]  # (M', k)
            o_valid, o_size = pred.valid[checked, :k], pred.size[checked]
            reach = 0.5 * (math.hypot(*p.size) + np.hypot(o_size[:, 0], o_size[:, 1]))  # (M',)
            dist = np.linalg.norm(center[:, None, :k] - o_xy[None], axis=-1)  # (C, M, k)
            near = (dist <= reach[None, :, None]) & o_valid[None]
            ci, mi, ki = np.nonzero(near)
            if ci.size:
                hit = boxes_overlap(center[ci, ki], th[ci, ki], np.broadcast_to(np.array(p.size), (ci.size, 2)),
                                    o_xy[mi, ki], o_th[mi, ki], o_size[mi])
                ok[np.unique(ci[hit])] = False
        # the map's road boundary, in order, until the first candidate that keeps clear of it
        if self._boundary is not None:
            for i in np.flatnonzero(ok):
                if self._boundary.first_collision(center[i], th[i]) < 0:
                    break
                ok[i] = False
        return ok

    def _to_trajectory(self, cand: _Candidate, ego: np.ndarray, dt: float) -> Trajectory:
        states = np.empty((cand.v.shape[0], 5))
        states[:, 0:2] = cand.xy
        states[:, 2] = np.maximum(cand.v, 0.0)
        states[:, 3] = np.arctan(cand.kappa * self.params.wheelbase)
        states[:, 4] = cand.theta
        states[0] = ego
        controls = np.diff(states[:, [2, 3]], axis=0) / dt
        return Trajectory(states, controls, dt)

    def plan(self, obs: Observation) -> PlanResult:
        import frenetix
        import frenetix.trajectory_functions as tf
        import frenetix.trajectory_functions.cost_functions as cf

        if self._handler is None:
            raise RuntimeError("FrenetixPlanner.plan called before reset")
        cfg, p, w = self.config, self.params, self.config.costs
        timings: dict[str, float] = {}
        t_start, cpu_start = time.perf_counter(), time.process_time()
        ego = np.asarray(obs.ego, float).copy()
        x, y, v, delta, theta = (float(e) for e in ego)
        low_vel = v < cfg.low_vel_mode_threshold
        acc0 = self._initial_acceleration(obs.time_step)

        init = frenetix.TrajectorySample(x0=x, y0=y, orientation0=theta, acceleration0=acc0, velocity0=v)
        tf.ComputeInitialState(coordinateSystem=self._cosys, wheelBase=p.wheelbase, steeringAngle=delta,
                               lowVelocityMode=low_vel).evaluate_trajectory(init)
        cl = init.curvilinear
        x0_lon = np.array([float(np.ravel(cl.s)[0]), float(np.ravel(cl.s_dot)[0]), float(np.ravel(cl.s_ddot)[0])])
        x0_lat = np.array([float(np.ravel(cl.d)[0]), float(np.ravel(cl.d_dot)[0]), float(np.ravel(cl.d_ddot)[0])])
        matrix = sampling_matrix(cfg, p, x0_lon, x0_lat, v)
        s_ego = float(obs.road.project(ego[None, :2])[0][0])
        v_des = self.desired_velocity(obs, s_ego)

        handler = self._handler
        handler.add_function(tf.FillCoordinates(lowVelocityMode=low_vel, initialOrientation=theta,
                                                coordinateSystem=self._cosys, horizon=cfg.horizon))
        if w.velocity_offset > 0:
            handler.add_cost_function(cf.CalculateVelocityOffsetCost(
                "velocity_offset", w.velocity_offset, v_des, cfg.dt, cfg.t_min, False, 2))
        pred = obs.predictions
        if w.prediction > 0:
            handler.add_cost_function(cf.CalculateCollisionProbabilityFast(
                "prediction", w.prediction, self._predictions_for_cpp(pred), p.length, p.width,
                p.rear_axle_to_center))
        timings["setup"] = time.perf_counter() - t_start

        t0 = time.perf_counter()
        handler.reset_Trajectories()
        handler.generate_trajectories(matrix, low_vel)
        handler.evaluate_all_current_functions(True)
        ranked = list(handler.get_sorted_trajectories())
        timings["sample_evaluate"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        feasible = [s for s in ranked if s.feasible]
        chosen, rejected, status, is_fallback = None, 0, "ok", False
        for i in range(0, len(feasible), cfg.collision_chunk):
            cands = self._candidates(feasible[i:i + cfg.collision_chunk], theta)
            if not cands:
                continue
            ok = self._collision_free(cands, pred, ego)
            if ok.any():
                first = int(np.argmax(ok))
                rejected += first + (len(feasible[i:i + cfg.collision_chunk]) - len(cands))
                chosen = cands[first]
                break
            rejected += len(cands)
        timings["collision_check"] = time.perf_counter() - t0

        if chosen is None and feasible:
            chosen = self._stopping_candidate(feasible, x0_lat[0], theta)
            status, is_fallback = "fallback: no collision-free feasible candidate, stopping candidate", True
        if chosen is not None:
            traj = self._to_trajectory(chosen, ego, obs.dt)
        else:
            traj = braking_trajectory(ego, obs.road, obs.dt, cfg.n_steps, cfg.fallback_decel, p)
            status, is_fallback = "fallback: no feasible candidate, braking", True
        # the acceleration the replayed plan drives with (the core leaves CartesianSample.a at 0 in places)
        self._last = (obs.time_step, traj.controls[:, 0].copy())
        timings["total"] = time.perf_counter() - t_start
        timings["cpu_total"] = time.process_time() - cpu_start  # this process's CPU time: robust to a busy machine
        counts = {"candidates": len(ranked), "feasible": len(feasible), "collision_rejected": rejected}
        return PlanResult(traj, status, is_fallback, timings, counts)

    def _stopping_candidate(self, feasible: list, d0: float, ego_theta: float) -> _Candidate | None:
        """Frenetix's stopping selection: lowest end velocity, then shortest end time, then end offset closest to d0."""
        def key(sample):
            par = np.asarray(sample.sampling_parameters, float)
            return (round(par[5], 9), round(par[1], 9), abs(par[10] - d0))

        for sample in sorted(feasible, key=key):
            cand = self._candidate(sample, ego_theta)
            if cand is not None:
                return cand
        return None


def _factory() -> FrenetixPlanner:
    return FrenetixPlanner()


register("frenetix", _factory)
