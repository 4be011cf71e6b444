"""The hybrid risk-aware planner (paper Sec. "Methodology", Fig. "Overall planner architecture").

One cycle: risk-aware goal states -> one batched MP-RBFN query -> exact trajectory collision
probability -> cost ranking -> MPC refinement of the best candidate (acados + HPIPM), accepted
only if the solver succeeds and the refined trajectory passes the limit check; else the next
candidate, else the risk-checked fallback (:func:`riskplan.planning.fallback.risk_checked_fallback`).
Candidates whose trajectory collision probability exceeds P_coll,max, and those whose footprint
leaves the lateral road bounds (by more than the ego's footprint does now), are rejected before
ranking. Where no candidate is below P_coll,max (degraded mode) all are ranked by the discounted
collision probability (``degraded_rank``; "cost": the paper's cost, whose collision term then
dominates), and the selected trajectory is kept unless a fallback manoeuvre is safer by more than
``fallback.switch_margin``. The fallback family holds the candidates whose refinement failed and
the lowest-risk primitives too, each tracked by the vehicle model. ``rbfn-only`` executes the
selected primitive unrefined.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from riskplan.planning.config import HybridConfig, SamplingConfig
from riskplan.planning.cost import cost_terms, prepare_cost_terms, road_excess
from riskplan.planning.fallback import risk_checked_fallback
from riskplan.planning.refine import RefineConfig, build_refiner, controls_from_states
from riskplan.planning.registry import register
from riskplan.planning.risk_eval import (
    footprint_centers,
    pose_risk,
    trajectory_discounted_risk,
    trajectory_max_risk,
    trajectory_risk,
)
from riskplan.planning.sampling import footprint_on_road, sample_goals
from riskplan.planning.timing import GoalTiming, timed_road
from riskplan.planning.tracking import track_states
from riskplan.types import Observation, PlanResult, Trajectory
from riskplan.vehicle.limits import check_limits
from riskplan.vehicle.model import rk4_step, rollout
from riskplan.vehicle.params import BMW_320I, VehicleParams


def _coarsened(sc: SamplingConfig, dx: float, dy: float, n_ok: int) -> tuple[float, float]:
    """Grid densities [m] scaled up from ``dx, dy`` (where ``n_ok`` goals were below the threshold)
    so that about 1.1 min_goals would be, never coarser than the configured dx, dy."""
    g = np.sqrt(n_ok / (1.1 * sc.min_goals))
    return min(sc.dx, dx * g), min(sc.dy, dy * g)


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
        self._last = None      # (time step, states, controls) of the last refined plan
        self._grid = None      # (time step, dx, dy): where the next cycle's goal grid starts (warm_grid)
        self._risk_refiner = None  # built on first use (HybridConfig.risk_refine)
        if self.refiner is None and config.use_refinement:
            self.refiner = build_refiner(config.refine_backend, config.refine, params)

    def reset(self, scenario) -> None:
        self._road = scenario.road
        prepare_cost_terms(self._road, self.config.cost)   # not in the first cycle's cost stage
        self._boundary = getattr(scenario, "boundary", None) if self.config.check_road_boundary else None
        self._timing = GoalTiming.from_scenario(scenario) if self.config.goal_timing else None
        self._last = None
        self._grid = None

    def _first_contact(self, states: np.ndarray) -> int:
        """First step at which the ego box along ``states`` (T, 5) (rear axle) touches the map's
        road boundary, or -1 (also without a boundary)."""
        if self._boundary is None:
            return -1
        th = states[:, 4]
        return int(self._boundary.first_collision(footprint_centers(states[:, :2], th, self.params), th))

    def _ego_excess(self, ego: np.ndarray, road) -> float:
        """By how much [m] the ego's current footprint leaves the lateral road bounds (with the
        cost's margin), 0 inside."""
        e = road_excess(np.stack([ego, ego])[None], road, self.config.cost.road_margin, self.params)
        return float(e.max())

    def _fallback_contact(self, states: np.ndarray, road) -> int:
        """First step of a fallback option touching the road boundary; without the map's boundary,
        the first step a footprint corner leaves the lateral road bounds (-1: clear)."""
        if self._boundary is not None:
            return self._first_contact(states)
        hit = np.flatnonzero(road_excess(states[None], road, 0.0, self.params)[0] > 0.0)
        return int(hit[0]) + 1 if hit.size else -1

    def _fallback(self, obs: Observation, road, reason: str, timings: dict, counts: dict, t0: float,
                  states: np.ndarray | None = None, p_traj: np.ndarray | None = None,
                  total: np.ndarray | None = None, selected: Trajectory | None = None,
                  selected_status: str = "", feas: np.ndarray | None = None,
                  rank: np.ndarray | None = None, tried: list[int] | tuple[int, ...] = ()) -> PlanResult:
        """The risk-checked fallback: the family of braking manoeuvres plus the candidates whose
        refinement failed (``tried``) and the lowest-risk primitives (tracked by the vehicle model
        where the planner refines: :meth:`_fallback_primitives`), chosen by the exact collision
        probability among those clear of the road boundary.

        ``selected`` (degraded mode: no candidate below P_coll,max) is the planner's own choice;
        it is kept (not a fallback) unless a fallback option is safer by more than
        ``fallback.switch_margin``. ``rank`` (C,): the degraded mode's "discounted" measure of the
        candidates; where given, the options compete on that measure instead of P_c,zeta."""
        cfg, p = self.config, self.params
        tf = time.perf_counter()
        extra = self._fallback_primitives(states, p_traj if rank is None else rank, total, feas, obs.dt, tried)
        pred = obs.predictions

        def risk(x):  # the planner's own risk model (an ablation variant's approximation there too)
            p_x, p_x_steps = trajectory_risk(x, pred, cfg.sampling.ego_sigma, p, cfg.risk_method)
            return p_x if rank is None else self._discounted(p_x_steps, obs.dt)

        first = ("selected", selected) if selected is not None else None

        def cost(x, p_x):  # the candidates' cost (the paper's table) of the options
            return cost_terms(x, obs.dt, road, p_x, cfg.cost, p)["total"]

        choice = risk_checked_fallback(np.asarray(obs.ego, float), road, obs.dt, cfg.sampling.n_steps, risk,
                                       lambda x: self._fallback_contact(x, road), extra, cfg.fallback, p,
                                       first=first, first_margin=cfg.fallback.switch_margin,
                                       cost_fn=cost,
                                       p_accept=cfg.sampling.p_coll_max if cfg.use_threshold and rank is None else None,
                                       p_safe=cfg.sampling.p_coll_max)
        if rank is not None:
            reason += f" (options ranked by the collision probability discounted over {cfg.degraded_tau:g} s)"
        counts["fallback_options"] = choice.n_options
        counts["fallback_touching"] = choice.n_touching
        timings["fallback"] = time.perf_counter() - tf
        timings["total"] = time.perf_counter() - t0
        if selected is not None and choice.name == "selected":
            counts["fallback_primitive"] = 0
            sym = "P" if rank is None else "discounted P"
            return PlanResult(selected, f"degraded: {reason}; {selected_status} ({sym} = {choice.p_coll:.2e}, "
                              f"no fallback option safer by more than {cfg.fallback.switch_margin:g})", False,
                              timings, counts)
        counts["fallback_primitive"] = int(choice.name.startswith("primitive"))
        return PlanResult(choice.trajectory, f"fallback: {reason}; risk-checked: {choice.reason}", True,
                          timings, counts)

    def _discounted(self, p_steps: np.ndarray, dt: float) -> np.ndarray:
        """The discounted collision probability max_k P_k exp(-k dt / degraded_tau).

        Parameters
        ----------
        p_steps : (C, N) collision probability per step 1..N (max over obstacles)
        dt : step [s]

        Returns
        -------
        (C,) in [0, 1]
        """
        t = dt * np.arange(1, p_steps.shape[1] + 1)
        return (p_steps * np.exp(-t / self.config.degraded_tau)).max(axis=1)

    def _fallback_primitives(self, states: np.ndarray | None, p_traj: np.ndarray | None, total: np.ndarray | None,
                             feas: np.ndarray | None, dt: float,
                             tried: list[int] | tuple[int, ...] = ()) -> list[tuple[str, Trajectory]]:
        """The candidates whose refinement failed and the lowest-risk candidates as fallback
        options (at most ``fallback.primitives`` of the latter).

        Where the planner refines (``hybrid``), an option is a vehicle-model trajectory, kept if it
        is within the limits: with ``fallback.primitive_rollout = "tracked"`` the model tracking
        the primitive (:func:`riskplan.planning.tracking.track_states`, controls clipped to the
        limits), and the ``tried`` candidates (those the refinement failed on: they passed the
        checks before it) come first; with "open-loop" the model driven by the primitive's
        finite-difference controls (the network's states are an approximation, a few centimetres
        off the kinematics: executed raw, the drivability checker can find the transition
        infeasible), ``tried`` unused. ``rbfn-only`` executes the primitive itself, as it does
        its selections.

        Parameters
        ----------
        states : (C, N + 1, 5) candidates; p_traj : (C,) their collision probability;
        total : (C,) their cost (ties); feas : (C,) within the combined-acceleration filter
        dt : step [s]
        tried : indices into ``states`` of the candidates whose refinement failed
        """
        cfg, p = self.config, self.params
        fc = cfg.fallback
        extra: list[tuple[str, Trajectory]] = []
        if states is None or not len(states) or not fc.primitives:
            return extra
        # lowest probability first, the cheaper first among equal ones
        order = np.argsort(p_traj, kind="stable") if total is None else np.lexsort((total, p_traj))
        order = order[feas[order]] if feas is not None else order
        if not cfg.use_refinement:
            return [(f"primitive #{int(i)}", Trajectory(states[i], controls_from_states(states[i], dt), dt))
                    for i in order[: fc.primitives]]
        if fc.primitive_rollout == "tracked":
            first = [int(i) for i in tried]
            low = [int(i) for i in order[: 2 * fc.primitives] if int(i) not in first]
            idx = np.asarray(first + low, dtype=int)
            xs, us = track_states(states[idx], dt, p)
            ok = np.all(np.isfinite(xs), axis=(1, 2)) & check_limits(xs, us, p, tol=1e-6).ok
            n_low = 0
            for j, i in enumerate(idx):
                if not ok[j]:
                    continue
                if j >= len(first):
                    if n_low >= fc.primitives:
                        break
                    n_low += 1
                what = "refinement failed" if j < len(first) else "low risk"
                extra.append((f"primitive #{int(i)} (tracked, {what})", Trajectory(xs[j], us[j], dt)))
            return extra
        for idx in order[: 4 * fc.primitives]:
            if len(extra) >= fc.primitives:
                break
            u = controls_from_states(states[idx], dt)
            x = rollout(states[idx][0], u, dt, p)
            if not (np.all(np.isfinite(x)) and check_limits(x, u, p, tol=1e-6).ok):
                continue
            extra.append((f"primitive #{int(idx)}", Trajectory(x, u, dt)))
        return extra

    def _goals(self, ego: np.ndarray, road, pred, counts: dict, timings: dict, time_step: int = 0):
        """Goal states on the road grid whose footprint is on the road, densified until at least
        ``min_goals`` are below the threshold (or the rounds or densities are exhausted), and
        their risk. With ``warm_grid`` the grid starts at the density the previous cycle chose."""
        sc, p, cfg = self.config.sampling, self.params, self.config
        dx, dy = sc.dx, sc.dy
        warm_on = sc.warm_grid and sc.min_goals > 0
        warm = warm_on and self._grid is not None and 0 < time_step - self._grid[0] <= sc.warm_grid_steps
        if warm:
            dx, dy = self._grid[1], self._grid[2]
        t_risk = 0.0
        for rnd in range(sc.densify_rounds + 1):
            goals = sample_goals(ego, road, dx, dy, sc.dtheta, sc.n_theta_side, sc.horizon, p)
            n_grid = len(goals)
            on = footprint_on_road(goals, road, sc.footprint_margin, p)
            if on.any():  # a road narrower than the car: keep the grid, the candidates' check decides
                goals = goals.subset(np.flatnonzero(on))
            tr = time.perf_counter()
            p_goal = pose_risk(goals.xy, goals.theta, pred, sc.n_steps, sc.ego_sigma, p, cfg.risk_method)
            if cfg.threshold_on == "discounted":  # the goal is reached at the horizon's end
                p_goal = p_goal * np.exp(-sc.horizon / cfg.degraded_tau)
            t_risk += time.perf_counter() - tr
            n_ok = int((p_goal <= sc.p_coll_max).sum()) if cfg.use_threshold else len(goals)
            # a warm start far finer than this scene needs (an obstacle left, the road widened):
            # resampled coarser in the same cycle, so no cycle carries many times min_goals
            if warm and rnd == 0 and rnd < sc.densify_rounds and n_ok > 1.5 * sc.min_goals \
                    and (dx < sc.dx or dy < sc.dy):
                dx, dy = _coarsened(sc, dx, dy, n_ok)
                continue
            # no goal below the threshold: a finer grid would not give many (keep_lowest applies)
            if n_ok >= sc.min_goals or n_ok == 0 or rnd == sc.densify_rounds or (dx <= sc.min_dx and dy <= sc.min_dy):
                break
            f = min(3.0, 1.05 * np.sqrt(sc.min_goals / max(n_ok, 1)))
            dx, dy = max(sc.min_dx, dx / f), max(sc.min_dy, dy / f)
        if warm_on and n_ok > 0:
            # the next cycle starts here, or coarser in proportion where this gave too many
            self._grid = (time_step, *(_coarsened(sc, dx, dy, n_ok) if n_ok > 1.3 * sc.min_goals else (dx, dy)))
        counts["goals_sampled"] = n_grid
        counts["rejected_goal_road"] = n_grid - len(goals)
        counts["grid_rounds"] = rnd + 1
        counts["warm_grid"] = int(warm)
        timings["goal_risk"] = t_risk
        return goals, p_goal

    def plan(self, obs: Observation) -> PlanResult:
        """One planning cycle (see the module docstring); the plan is remembered for the next
        cycle's jerk term (the acceleration executed before the new plan starts)."""
        res = self._plan(obs)
        traj = res.trajectory
        self._last = (obs.time_step, traj.states, traj.controls)
        return res

    def _plan(self, obs: Observation) -> PlanResult:
        cfg, sc = self.config, self.config.sampling
        p = self.params
        ego = np.asarray(obs.ego, dtype=float)
        road = timed_road(obs.road, self._timing, ego[:2], obs.time_step * obs.dt)
        timings: dict[str, float] = {}
        counts: dict[str, int] = {}
        t0 = time.perf_counter()
        goals, p_goal = self._goals(ego, road, obs.predictions, counts, timings, obs.time_step)
        t2 = time.perf_counter()
        timings["sampling"] = t2 - t0 - timings["goal_risk"]  # grid and footprint check, every round
        q = np.empty((len(goals), 8))
        q[:, :5] = [ego[0], ego[1], ego[4], ego[2], ego[3]]
        q[:, 5:7] = goals.xy
        q[:, 7] = goals.theta
        # top_up (opt-in): goals outside the network's training domain are dropped before the
        # threshold, so that the lowest-risk goals kept are goals the network can take (dropping
        # them after kept no candidate at all in some low-speed cycles)
        # domain_first (opt-in): the same without the top-up
        first = sc.top_up or sc.domain_first
        dom = self.model.in_domain(q) if first and len(q) else np.ones(len(q), bool)
        counts["outside_domain"] = int((~dom).sum())
        dropped_outside = 0  # with no goal inside, all stay (the network's mask then drops them)
        if dom.any() and not dom.all():
            goals, p_goal, q = goals.subset(np.flatnonzero(dom)), p_goal[dom], q[dom]
            dropped_outside = counts["outside_domain"]
        keep = p_goal <= sc.p_coll_max if cfg.use_threshold else np.ones(len(goals), bool)
        counts["rejected_risk"] = int((~keep).sum())
        if (keep.sum() < sc.keep_lowest) if sc.top_up else not keep.any():
            # none below the threshold (paper; top_up: fewer than keep_lowest): the lowest-risk
            # others make them up to keep_lowest. Their trajectories face the same threshold; they matter
            # where the few goals below it give no executable candidate (then degraded mode ranks
            # them instead of the fallback taking over)
            n_below = int(keep.sum())
            order = np.argsort(np.where(keep, -1.0, p_goal), kind="stable")
            keep[order[: sc.keep_lowest]] = True
            counts["kept_lowest"] = int(keep.sum()) - n_below
            counts["rejected_risk"] = int((~keep).sum())
        goals, q = goals.subset(np.flatnonzero(keep)), q[keep]
        # one batched query; what is outside the domain, or whose output breaks the vehicle limits,
        # is dropped, never used
        states, inside = self.model.predict(q, out_of_domain="nan", return_mask=True)
        counts["rejected_domain"] = dropped_outside + int((~inside).sum())
        states = states[inside]
        t3 = time.perf_counter()
        timings["inference"] = t3 - t2
        prev = self._previous_plan(obs, states.shape[1]) if cfg.reuse_previous else None
        if states.shape[0] == 0 and (prev is None or not sc.domain_first):
            return self._fallback(obs, road, "no goal state inside the MP-RBFN training domain", timings,
                                  counts, t0)
        states[:, 0] = ego  # the primitive starts exactly at the observed state
        counts["previous_plan"] = int(prev is not None)
        if prev is not None:  # the last plan, shifted: one more candidate, checked like the others
            states = np.concatenate([states, prev[None]], axis=0)
        counts["candidates"] = int(states.shape[0])
        # P_c,zeta of every candidate, evaluating only the pairs that can hold each maximum; the
        # per-step values only where a discounted measure needs them (computed then, once)
        p_traj = trajectory_max_risk(states, obs.predictions, sc.ego_sigma, p, cfg.risk_method)

        @functools.cache
        def p_disc() -> np.ndarray:
            # the discounted measure in one weighted group maximum (not every step's maximum); its
            # time is a stage of its own ("discounted_risk"), not part of the stage that needs it
            t = time.perf_counter()
            r = trajectory_discounted_risk(states, obs.predictions, sc.ego_sigma, obs.dt, cfg.degraded_tau,
                                           p, cfg.risk_method)
            timings["discounted_risk"] = time.perf_counter() - t
            return r

        self.last_candidates = (states, p_traj)  # for rendering: (M, N + 1, 5) states, (M,) probabilities
        t4 = time.perf_counter()
        timings["risk"] = t4 - t3
        terms = cost_terms(states, obs.dt, road, p_traj, cfg.cost, p)
        # primitives far outside the acceleration ellipse cannot be executed, nor refined into
        # something close to them (the refined trajectory would carry a different risk): dropped
        # (unless every candidate is such)
        feas = check_limits(states, controls_from_states(states, obs.dt), p, tol=1e-6).max_combined \
            <= cfg.max_combined_excess
        counts["rejected_limits"] = int((~feas).sum()) if feas.any() else 0
        if not feas.any():
            feas[:] = True
        # the risk threshold on the trajectory collision probability (paper: candidates are ranked
        # "using a multi-objective cost and a risk threshold"), then the lateral road bounds
        ok = feas.copy()
        p_thr = p_disc() if cfg.threshold_on == "discounted" else p_traj
        if cfg.use_threshold:
            ok &= p_thr <= sc.p_coll_max
        counts["rejected_traj_risk"] = int((feas & ~ok).sum())
        # degraded mode: no candidate below the threshold. Every candidate is ranked by the cost,
        # whose collision term (w_coll (100 P)^2) then dominates, and the selected trajectory
        # competes with the fallback family (see _fallback); not an immediate braking manoeuvre
        degraded = ""
        if not ok.any():
            what = "" if cfg.threshold_on == "probability" else " (discounted)"
            degraded = (f"all {int(feas.sum())} candidates within the limits above P_coll,max = "
                        f"{sc.p_coll_max:g}{what} (lowest {p_thr[feas].min():.2e})")
            ok = feas.copy()
        counts["degraded"] = int(bool(degraded))
        # what ranks the candidates: the cost (paper); in degraded mode with degraded_rank
        # "discounted" the discounted collision probability first, the cost breaking ties
        rank = None
        if degraded and cfg.degraded_rank == "discounted":  # p_thr is that already under threshold_on="discounted"
            rank = p_thr if cfg.threshold_on == "discounted" else p_disc()
        # the lateral road bounds, relative to where the ego is: a candidate is off the road when
        # it leaves them by more than the ego's footprint already does now (a car starting close
        # to the edge of a narrow lane must not make every candidate "off the road")
        e0 = self._ego_excess(ego, road)
        if e0 > 0.0:  # within half the margin of that (the primitives are accurate to a few cm)
            e0 += 0.5 * cfg.cost.road_margin
        off = terms["road_excess"] > e0 + 1e-6
        terms["off_road"] = off
        counts["off_road"] = int(off.sum())
        if (ok & ~off).any():
            counts["rejected_road"] = int((ok & off).sum())
            ok &= ~off
        elif ok.any():  # every acceptable candidate leaves the bounds: rank the least-off-road ones
            ex = terms["road_excess"]
            rescued = ok & (ex <= ex[ok].min() + cfg.road_rescue)
            counts["rejected_road"] = int((ok & ~rescued).sum())
            counts["kept_least_off_road"] = int(rescued.sum())
            ok = rescued
        t5 = time.perf_counter()
        timings["cost"] = t5 - t4 - timings.get("discounted_risk", 0.0)
        acceptable = np.flatnonzero(ok)
        if rank is None:
            order = acceptable[np.argsort(terms["total"][acceptable], kind="stable")]
        else:
            order = acceptable[np.lexsort((terms["total"][acceptable], rank[acceptable]))]
        # candidates in cost order whose primitive keeps clear of the map's road boundary (at most
        # boundary_checks of them are checked); if none does, those whose first contact is latest,
        # if it is at least boundary_min_contact steps ahead (replanning goes on before it); else
        # the fallback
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
            pre = degraded + "; " if degraded else ""
            return self._fallback(obs, road, f"{pre}the {len(touching)} cheapest candidates touch the road boundary "
                                  f"within {cfg.boundary_min_contact} steps", timings, counts, t0, states, p_traj,
                                  terms["total"], feas=feas, rank=rank)
        late = "" if min_contact < 0 else ", touches the road boundary late: replanning before it"
        if not cfg.use_refinement:
            best = states[cands[0]]
            traj = Trajectory(best, controls_from_states(best, obs.dt), obs.dt)
            if degraded:
                return self._fallback(obs, road, degraded, timings, counts, t0, states, p_traj, terms["total"],
                                      selected=traj, selected_status=f"primitive #{int(cands[0])}{late}", feas=feas,
                                      rank=rank)
            timings["total"] = time.perf_counter() - t0
            return PlanResult(traj, f"ok (P = {p_traj[cands[0]]:.2e}{late})", False, timings, counts)
        status = ""
        # (measure, index, result, P) of the least risky refined trajectory: in degraded mode, or
        # (refined_competes) of those above P_coll,max outside it
        best = None
        discount = cfg.degraded_rank == "discounted"
        margin_ok = max(e0, 0.5 * cfg.cost.road_margin)

        def disc(steps: np.ndarray) -> float:  # the discounted probability of one trajectory's (N,) steps
            return float(self._discounted(steps[None], obs.dt)[0])

        def road_fail(r, idx: int) -> tuple[str, bool]:
            """Why a refined trajectory of candidate ``idx`` fails the road checks ("" if it does not),
            and whether it is the map's road boundary."""
            # it must stay on the road where its primitive did (within half the margin: the MPC
            # does not follow the primitive to the millimetre)
            if not off[idx] and road_excess(r.states[None], road, cfg.cost.road_margin, p).max() > margin_ok:
                return "refined trajectory leaves the road", False
            k = self._first_contact(r.states)
            if k >= 0 and (min_contact < 0 or k < min_contact):
                return "refined trajectory touches the road boundary", True
            return "", False

        failed: list[int] = []  # candidates whose refinement failed: tracked, they join the fallback family
        for idx in cands:
            res = self._refine(ego, states[idx], obs)
            if not res.success:
                failed.append(int(idx))
                status = res.status
                continue
            why, boundary = road_fail(res, idx)
            if why:
                failed.append(int(idx))
                status = why
                counts["rejected_boundary"] += int(boundary)
                continue
            # what is executed is the refined trajectory: its own collision probability decides
            # (the MPC may move away from a primitive that breaks the vehicle limits)
            p_ref, p_ref_steps = trajectory_risk(res.states[None], obs.predictions, sc.ego_sigma, p, cfg.risk_method)
            p_ref, p_ref_steps = float(p_ref[0]), p_ref_steps[0]
            if degraded:
                m_ref = p_ref if rank is None else disc(p_ref_steps)
                if cfg.risk_refine:  # the less risky of the plain and the risk-aware refinement
                    rr = self._risk_refined(ego, states[idx], res, obs, counts, lambda r, i=idx: road_fail(r, i)[0])
                    if rr is not None:
                        m2 = rr[1] if rank is None else disc(rr[2])
                        if m2 < m_ref:
                            res, p_ref, m_ref = rr[0], rr[1], m2
                            counts["risk_refined"] = counts.get("risk_refined", 0) + 1
                if best is None or m_ref < best[0]:
                    best = (m_ref, idx, res, p_ref)
                continue
            if cfg.threshold_on == "discounted":
                p_ref = disc(p_ref_steps)
            if cfg.use_threshold and p_ref > sc.p_coll_max and cfg.risk_refine:
                rr = self._risk_refined(ego, states[idx], res, obs, counts, lambda r, i=idx: road_fail(r, i)[0])
                if rr is not None:
                    p2 = rr[1] if cfg.threshold_on == "probability" else disc(rr[2])
                    if p2 < p_ref:
                        res, p_ref, p_ref_steps = rr[0], p2, rr[2]
                        if p2 <= sc.p_coll_max:
                            counts["risk_refined"] = counts.get("risk_refined", 0) + 1
            if cfg.use_threshold and p_ref > sc.p_coll_max:
                failed.append(int(idx))
                counts["rejected_refined_risk"] = counts.get("rejected_refined_risk", 0) + 1
                status = f"refined trajectory above P_coll,max (P = {p_ref:.2e})"
                if cfg.refined_competes:
                    m_ref = disc(p_ref_steps) if discount else p_ref
                    if best is None or m_ref < best[0]:
                        best = (m_ref, idx, res, p_ref)
                continue
            timings["refinement"] = time.perf_counter() - t6
            timings["total"] = time.perf_counter() - t0
            counts["rejected_refinement"] = len(failed)
            traj = Trajectory(res.states, res.controls, obs.dt)
            sym = "P" if cfg.threshold_on == "probability" else "discounted P"
            return PlanResult(traj, f"ok ({sym} = {p_ref:.2e}, {res.status}{late})", False, timings, counts)
        timings["refinement"] = time.perf_counter() - t6
        counts["rejected_refinement"] = len(failed)
        reason = f"{degraded + '; ' if degraded else ''}refinement failed for {len(failed)} candidates ({status})"
        if best is not None:  # the least risky refined trajectory competes with the fallback family
            _, idx, res, p_ref = best
            traj = Trajectory(res.states, res.controls, obs.dt)
            if degraded:
                reason, selected = degraded, f"refined #{int(idx)}, {res.status}{late}"
            else:  # refined_competes: every refined attempt failed only P_coll,max
                counts["degraded"] = 1
                counts["refined_competes"] = 1
                rank = p_disc() if discount else None
                selected = f"refined #{int(idx)} (P = {p_ref:.2e}), {res.status}{late}"
            return self._fallback(obs, road, reason, timings, counts, t0, states, p_traj, terms["total"],
                                  selected=traj, selected_status=selected, feas=feas, rank=rank, tried=failed)
        return self._fallback(obs, road, reason, timings, counts, t0, states, p_traj, terms["total"],
                              feas=feas, rank=rank, tried=failed)

    def _risk_refined(self, ego: np.ndarray, prim: np.ndarray, res, obs: Observation, counts: dict, road_fail):
        """The risk-aware refinement of primitive ``prim`` (N + 1, 5) from the plain refinement
        ``res`` (``HybridConfig.risk_refine``): (result, P_c,zeta, p_steps (N,)) when it converged
        within the limits and passes ``road_fail`` (the plain refinement's road checks), else None."""
        cfg = self.config
        if self._risk_refiner is None:
            from riskplan.planning.risk_refine import RiskAwareRefiner

            self._risk_refiner = RiskAwareRefiner(cfg.risk_refine_settings, cfg.refine, self.params)
        counts["risk_refine_tried"] = counts.get("risk_refine_tried", 0) + 1
        out, p2, steps = self._risk_refiner.refine(ego, prim, res, obs.predictions, cfg.sampling.ego_sigma,
                                                   a_prev=self._a_prev(obs), method=cfg.risk_method)
        if not out.success or road_fail(out):
            counts["risk_refine_failed"] = counts.get("risk_refine_failed", 0) + 1
            return None
        return out, p2, steps

    def _previous_plan(self, obs: Observation, n1: int) -> np.ndarray | None:
        """The last returned plan shifted to ``obs``'s time step and extended to ``n1`` states by
        holding the speed and the steering angle (controls 0), or None where it does not start
        at the observed state (it was not executed) or no longer covers the present."""
        if self._last is None:
            return None
        k0, states, _ = self._last
        shift = obs.time_step - k0
        if not 0 < shift < len(states) or np.max(np.abs(states[shift] - obs.ego)) > 1e-6:
            return None
        out = list(states[shift:])
        while len(out) < n1:
            out.append(rk4_step(out[-1], np.zeros(2), obs.dt, self.params))
        return np.array(out[:n1])

    def _a_prev(self, obs: Observation) -> float | None:
        """The acceleration [m/s^2] executed just before ``obs`` (the previous plan's control at
        that step), or None without a previous plan covering it."""
        if self._last is None:
            return None
        k0, _, controls = self._last
        shift = obs.time_step - k0
        return float(controls[shift - 1, 0]) if 0 < shift <= len(controls) else None

    def _refine(self, ego: np.ndarray, ref_states: np.ndarray, obs: Observation):
        """Refine one primitive; the jerk term starts from the acceleration executed before."""
        return self.refiner.refine(ego, ref_states, a_prev=self._a_prev(obs))


def _hybrid():
    return HybridPlanner(HybridConfig())


def _rbfn_only():
    return HybridPlanner(HybridConfig(use_refinement=False))


def _hybrid_timed():
    return HybridPlanner(HybridConfig(goal_timing=True), name="hybrid-timed")


def _hybrid_mahalanobis():
    return HybridPlanner(HybridConfig(risk_method="mahalanobis"), name="hybrid-mahalanobis")


def _hybrid_gl21():
    return HybridPlanner(HybridConfig(risk_method="gl21"), name="hybrid-gl21")


def _hybrid_topup():
    return HybridPlanner(HybridConfig(sampling=SamplingConfig(top_up=True)), name="hybrid-topup")


def _hybrid_domain_first():
    return HybridPlanner(HybridConfig(sampling=SamplingConfig(domain_first=True)), name="hybrid-domain-first")


def _hybrid_no_threshold():
    return HybridPlanner(HybridConfig(use_threshold=False), name="hybrid-no-threshold")


def _hybrid_risk_refine():
    return HybridPlanner(HybridConfig(risk_refine=True), name="hybrid-risk-refine")


def _hybrid_fallback_cost():
    from riskplan.planning.fallback import FallbackConfig

    return HybridPlanner(HybridConfig(fallback=FallbackConfig(acceptable_by_cost=True)), name="hybrid-fallback-cost")


def _hybrid_rti():
    return HybridPlanner(HybridConfig(refine=RefineConfig(rti_first=True)), name="hybrid-rti")


#: Goal states wanted per cycle by ``hybrid-dense`` (ours): 1400 against the default 1000 (on 25
#: scenarios of quick-50 under constant velocity a median of 1143 against 855 candidates per cycle).
DENSE_MIN_GOALS = 1400


def _hybrid_dense():
    return HybridPlanner(HybridConfig(sampling=SamplingConfig(min_goals=DENSE_MIN_GOALS)), name="hybrid-dense")


def _hybrid_refined_competes():
    return HybridPlanner(HybridConfig(refined_competes=True), name="hybrid-refined-competes")


register("hybrid", _hybrid)
register("rbfn-only", _rbfn_only)
register("hybrid-timed", _hybrid_timed)
# ablations: identical to ``hybrid`` except the one thing named
register("hybrid-mahalanobis", _hybrid_mahalanobis)
register("hybrid-gl21", _hybrid_gl21)
register("hybrid-no-threshold", _hybrid_no_threshold)
register("hybrid-refined-competes", _hybrid_refined_competes)
register("hybrid-risk-refine", _hybrid_risk_refine)
register("hybrid-domain-first", _hybrid_domain_first)  # opt-in (SamplingConfig.domain_first), to be measured
register("hybrid-topup", _hybrid_topup)  # opt-in goal top-up (SamplingConfig.top_up), to be measured
register("hybrid-rti", _hybrid_rti)  # opt-in: the first SQP step kept where within the limits (RefineConfig.rti_first)
register("hybrid-fallback-cost", _hybrid_fallback_cost)  # opt-in: acceptable fallback options ranked by cost
register("hybrid-dense", _hybrid_dense)  # opt-in: more goal states per cycle (min_goals 1400)
