"""The hybrid risk-aware planner (paper Sec. "Methodology", Fig. "Overall planner architecture").

One cycle: risk-aware goal states -> one batched MP-RBFN query -> exact trajectory collision
probability -> cost ranking -> MPC refinement of the best candidate (acados + HPIPM), accepted
only if the solver succeeds and the refined trajectory passes the limit check; else the next
candidate, else a braking fallback. ``rbfn-only`` executes the selected primitive unrefined.
"""

from __future__ import annotations

import time

import numpy as np

from riskplan.planning.config import HybridConfig
from riskplan.planning.cost import cost_terms, road_excess
from riskplan.planning.fallback import braking_trajectory
from riskplan.planning.refine import build_refiner, controls_from_states
from riskplan.planning.registry import register
from riskplan.planning.risk_eval import footprint_centers, pose_risk, trajectory_risk
from riskplan.planning.sampling import sample_goals
from riskplan.planning.timing import GoalTiming, timed_road
from riskplan.types import Observation, PlanResult, Trajectory
from riskplan.vehicle.params import BMW_320I, VehicleParams


class HybridPlanner:
    """MP-RBFN candidates + exact risk + cost ranking (+ MPC refinement).

    Parameters
    ----------
    config : HybridConfig (``use_refinement=False`` is the ``rbfn-only`` variant)
    model : an MP-RBFN model (default: the checkpoint shipped in the package)
    refiner : a refinement backend (default: built from ``config.refine_backend``)
    """

    def __init__(self, config: HybridConfig = HybridConfig(), model=None, refiner=None,
                 params: VehicleParams = BMW_320I, name: str | None = None) -> None:
        self.config = config
        self.params = params
        self.name = name or ("hybrid" if config.use_refinement else "rbfn-only")
        if model is None:
            import os

            from riskplan.primitives import load_model

            # a checkpoint other than the shipped one: HybridConfig.model_path or $RISKPLAN_MODEL
            model = load_model(config.model_path or os.environ.get("RISKPLAN_MODEL") or None)
        self.model = model
        import torch

        if config.torch_threads > 0:  # one planner per process: no thread contention; 0 leaves torch alone
            torch.set_num_threads(config.torch_threads)
        self.refiner = refiner
        self._boundary = None  # the scenario's road boundary, set by reset()
        self._timing = None    # the goal's timing (config.goal_timing), set by reset()
        self.last_candidates = None  # the last cycle's sampled candidates and their collision probabilities
        if self.refiner is None and config.use_refinement:
            self.refiner = build_refiner(config.refine_backend, config.refine, params)

    def reset(self, scenario) -> None:
        self._road = scenario.road
        self._boundary = getattr(scenario, "boundary", None) if self.config.check_road_boundary else None
        self._timing = GoalTiming.from_scenario(scenario) if self.config.goal_timing else None

    def _first_contact(self, states: np.ndarray) -> int:
        """First step at which the ego box along ``states`` (T, 5) (rear axle) touches the map's
        road boundary, or -1 (also without a boundary)."""
        if self._boundary is None:
            return -1
        th = states[:, 4]
        return int(self._boundary.first_collision(footprint_centers(states[:, :2], th, self.params), th))

    def _fallback(self, obs: Observation, reason: str, timings: dict, counts: dict) -> PlanResult:
        traj = braking_trajectory(obs.ego, obs.road, obs.dt, self.config.sampling.n_steps, params=self.params)
        return PlanResult(traj, f"fallback: {reason}", True, timings, counts)

    def plan(self, obs: Observation) -> PlanResult:
        cfg, sc = self.config, self.config.sampling
        p = self.params
        ego = np.asarray(obs.ego, dtype=float)
        road = timed_road(obs.road, self._timing, ego[:2], obs.time_step * obs.dt)
        timings: dict[str, float] = {}
        counts: dict[str, int] = {}
        t0 = time.perf_counter()
        goals = sample_goals(ego, road, sc.dx, sc.dy, sc.dtheta, sc.n_theta_side, sc.horizon, p)
        counts["goals_sampled"] = len(goals)
        t1 = time.perf_counter()
        timings["sampling"] = t1 - t0
        p_goal = pose_risk(goals.xy, goals.theta, obs.predictions, sc.n_steps, sc.ego_sigma, p)
        keep = p_goal <= sc.p_coll_max
        counts["rejected_risk"] = int((~keep).sum())
        if not keep.any():
            keep = np.zeros(len(goals), bool)
            keep[np.argsort(p_goal, kind="stable")[: sc.keep_lowest]] = True
            counts["kept_lowest"] = int(keep.sum())
        goals = goals.subset(np.flatnonzero(keep))
        t2 = time.perf_counter()
        timings["goal_risk"] = t2 - t1
        q = np.empty((len(goals), 8))
        q[:, :5] = [ego[0], ego[1], ego[4], ego[2], ego[3]]
        q[:, 5:7] = goals.xy
        q[:, 7] = goals.theta
        # one batched query; goals outside the network's training domain are dropped, never used
        states, inside = self.model.predict(q, out_of_domain="ignore", return_mask=True)
        counts["rejected_domain"] = int((~inside).sum())
        states = states[inside]
        t3 = time.perf_counter()
        timings["inference"] = t3 - t2
        if states.shape[0] == 0:
            timings["total"] = time.perf_counter() - t0
            return self._fallback(obs, "no goal state inside the MP-RBFN training domain", timings, counts)
        states[:, 0] = ego  # the primitive starts exactly at the observed state
        counts["candidates"] = int(states.shape[0])
        p_traj, _ = trajectory_risk(states, obs.predictions, sc.ego_sigma, p)
        self.last_candidates = (states, p_traj)  # for rendering: (M, N + 1, 5) states, (M,) probabilities
        t4 = time.perf_counter()
        timings["risk"] = t4 - t3
        terms = cost_terms(states, obs.dt, road, p_traj, cfg.cost, p)
        order = np.argsort(terms["total"], kind="stable")
        counts["rejected_road"] = int(terms["off_road"].sum())
        t5 = time.perf_counter()
        timings["cost"] = t5 - t4
        # candidates in cost order whose primitive keeps clear of the map's road boundary (at most
        # boundary_checks of them are checked); if none does, those whose first contact is latest,
        # if it is at least boundary_min_contact steps ahead (replanning goes on before it); else
        # the braking fallback
        cands, touching = [], []
        for idx in order[: cfg.boundary_checks]:
            if len(cands) >= cfg.refine_attempts:
                break
            k = self._first_contact(states[idx])
            if k < 0:
                cands.append(idx)
            else:
                touching.append((k, idx))
        counts["rejected_boundary"] = len(touching)
        min_contact = -1
        if not cands:
            touching.sort(key=lambda t: -t[0])                  # stable: cost order among equal steps
            cands = [idx for k, idx in touching if k >= cfg.boundary_min_contact][: cfg.refine_attempts]
            min_contact = cfg.boundary_min_contact
        t6 = time.perf_counter()
        timings["boundary"] = t6 - t5
        if not cands:
            timings["total"] = time.perf_counter() - t0
            return self._fallback(obs, f"the {len(touching)} cheapest candidates touch the road boundary "
                                  f"within {cfg.boundary_min_contact} steps", timings, counts)
        late = "" if min_contact < 0 else ", touches the road boundary late: replanning before it"
        if not cfg.use_refinement:
            best = states[cands[0]]
            traj = Trajectory(best, controls_from_states(best, obs.dt), obs.dt)
            timings["total"] = time.perf_counter() - t0
            return PlanResult(traj, f"ok (P = {p_traj[cands[0]]:.2e}{late})", False, timings, counts)
        failures = 0
        status = ""
        for idx in cands:
            res = self.refiner.refine(ego, states[idx])
            if not res.success:
                failures += 1
                status = res.status
                continue
            # the refined trajectory must stay on the road where its primitive did
            if not terms["off_road"][idx] and road_excess(res.states[None], road, cfg.cost.road_margin, p).max() > 0.0:
                failures += 1
                status = "refined trajectory leaves the road"
                continue
            k = self._first_contact(res.states)
            if k >= 0 and (min_contact < 0 or k < min_contact):
                failures += 1
                counts["rejected_boundary"] += 1
                status = "refined trajectory touches the road boundary"
                continue
            timings["refinement"] = time.perf_counter() - t6
            timings["total"] = time.perf_counter() - t0
            counts["rejected_refinement"] = failures
            traj = Trajectory(res.states, res.controls, obs.dt)
            return PlanResult(traj, f"ok (P = {p_traj[idx]:.2e}, {res.status}{late})", False, timings, counts)
        timings["refinement"] = time.perf_counter() - t6
        counts["rejected_refinement"] = failures
        timings["total"] = time.perf_counter() - t0
        return self._fallback(obs, f"refinement failed for {failures} candidates ({status})", timings, counts)


def _hybrid():
    return HybridPlanner(HybridConfig())


def _rbfn_only():
    return HybridPlanner(HybridConfig(use_refinement=False))


def _hybrid_timed():
    return HybridPlanner(HybridConfig(goal_timing=True), name="hybrid-timed")


register("hybrid", _hybrid)
register("rbfn-only", _rbfn_only)
register("hybrid-timed", _hybrid_timed)
