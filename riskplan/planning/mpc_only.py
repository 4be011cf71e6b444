"""The ``mpc-only`` variant (paper Sec. "Experiments"): optimisation without maneuver exploration.

The refinement OCP is extended with the collision-risk cost from the exact probability and the
road-boundary barrier ``C = log(1 + exp(alpha (d_min - d)))^2`` (d_min = 0.5 m), and initialised
from the previous cycle's plan shifted by the executed steps (the first cycle: the reference path
at the current speed). Terminal weights are the table's (acados scales only stage costs by dt);
only converged SQP solves count; the plan is checked against the map's road boundary as the
hybrid's, and the fallback is the risk-checked one. acados cannot differentiate the closed-form
probability, so the risk enters as a sequence of convex models (sequential convex programming):
at each outer iteration the exact trajectory probability per step and its finite-difference
gradient with respect to the position are evaluated at the current iterate, and the residual
``sqrt(w_coll) * 100 * P`` is linearised in the stage parameters of an acados SQP with HPIPM.
The road barrier and path tracking use a per-stage linearisation of the reference path
(reference point, tangent, lateral bounds) as parameters.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass

import numpy as np

from riskplan.planning.acados_support import StageIO, quiet_c_stdout
from riskplan.planning.cost import cost_terms, prepare_cost_terms
from riskplan.planning.fallback import braking_trajectory, risk_checked_fallback
from riskplan.planning.refine import ELLIPSE_MAX, _combined_expr, _finish, apply_sqp_options, apply_vehicle_constraints
from riskplan.planning.registry import register
from riskplan.planning.risk_eval import risk_linearisation, trajectory_risk
from riskplan.types import Observation, PlanResult, Trajectory
from riskplan.vehicle.params import BMW_320I, VehicleParams

N_PARAM = 11  # px, py, th_ref, v_ref, b_left, b_right, r0, jx, jy, x_lin, y_lin


@dataclass(frozen=True)
class MpcOnlyConfig:
    """Weights of the mpc-only OCP (paper Table "Partial cost terms" where it has them).

    Attributes
    ----------
    horizon_steps, dt : N intervals of dt [s] (3 s, 0.1 s)
    w_path, w_velocity, w_orientation : tracking weights (paper w_d = 1, w_v = 1, w_theta = 1)
    terminal_factor : terminal weights = factor x stage weights (paper: 4 for v and d)
    r_diag : control weights [a, v_delta]
    w_coll : weight of (100 P)^2 (paper w_coll = 10)
    w_boundary : weight of the road barrier
    alpha : barrier steepness [1/m]; d_min : barrier margin [m] (paper: 0.5 m)
    outer_iterations : convexification rounds (risk re-evaluated exactly each round)
    sqp_iterations : acados SQP iterations per round
    fd_step : finite-difference step of the risk gradient [m]
    ego_sigma : ego position standard deviation in the risk [m]
    slack_weight : L1/L2 weight of the combined-acceleration slack
    warm_start : start from the previous plan shifted by the executed steps (where it starts
        within ``warm_start_tol`` [m] of the observed position), else from the reference path
    check_road_boundary, boundary_min_contact : the hybrid planner's road-boundary check: iterates
        touching the map's road boundary are dropped (those touching it ``boundary_min_contact`` or
        more steps ahead are used when none keeps clear), else the risk-checked fallback
    """

    horizon_steps: int = 30
    dt: float = 0.1
    w_path: float = 1.0
    w_velocity: float = 1.0
    w_orientation: float = 1.0
    terminal_factor: float = 4.0
    r_diag: tuple[float, float] = (0.1, 10.0)
    w_coll: float = 10.0
    w_boundary: float = 10.0
    alpha: float = 5.0
    d_min: float = 0.5
    outer_iterations: int = 3
    sqp_iterations: int = 20
    fd_step: float = 0.05
    ego_sigma: float = 0.1
    slack_weight: float = 1e7
    warm_start: bool = True
    warm_start_tol: float = 0.5
    check_road_boundary: bool = True
    boundary_min_contact: int = 10


class MpcOnlyPlanner:
    """Pure optimisation-based planner (acados SQP + HPIPM with exact-risk convexification)."""

    name = "mpc-only"

    def __init__(self, config: MpcOnlyConfig = MpcOnlyConfig(), params: VehicleParams = BMW_320I) -> None:
        import casadi as ca

        from riskplan.planning.acados_support import build_ocp_solver, template
        from riskplan.vehicle.model import casadi_dynamics

        self.config, self.params = config, params
        at = template()
        n = config.horizon_steps
        x = ca.SX.sym("x", 5)
        u = ca.SX.sym("u", 2)
        p = ca.SX.sym("p", N_PARAM)
        px, py, th, vr, bl, br, r0, jx, jy, xl, yl = (p[i] for i in range(N_PARAM))
        e_d = -ca.sin(th) * (x[0] - px) + ca.cos(th) * (x[1] - py)
        half = 0.5 * params.width
        dist_l = bl - e_d - half
        dist_r = br + e_d - half
        barrier_l = ca.log(1 + ca.exp(config.alpha * (config.d_min - dist_l)))
        barrier_r = ca.log(1 + ca.exp(config.alpha * (config.d_min - dist_r)))
        risk = r0 + jx * (x[0] - xl) + jy * (x[1] - yl)
        common = [e_d, x[2] - vr, x[4] - th, risk, barrier_l, barrier_r]
        model = at.AcadosModel()
        model.x, model.u, model.p = x, u, p
        model.f_expl_expr = casadi_dynamics(x, u, params)
        model.con_h_expr = _combined_expr(x, u, params)
        model.cost_y_expr = ca.vertcat(*common, u)
        model.cost_y_expr_e = ca.vertcat(*common)
        model.name = "riskplan_mpc_only"
        ocp = at.AcadosOcp()
        ocp.model = model
        ocp.dims.N = n
        ocp.parameter_values = np.zeros(N_PARAM)
        wc = config.w_coll * 100.0**2
        stage = [config.w_path, config.w_velocity, config.w_orientation, wc, config.w_boundary, config.w_boundary]
        ocp.cost.cost_type = "NONLINEAR_LS"
        ocp.cost.cost_type_e = "NONLINEAR_LS"
        ocp.cost.W = np.diag(stage + list(config.r_diag))
        term = np.array(stage)
        term[:3] *= config.terminal_factor
        ocp.cost.W_e = np.diag(term)  # as the table: acados scales only the stage costs by dt
        ocp.cost.yref = np.zeros(8)
        ocp.cost.yref_e = np.zeros(6)
        apply_vehicle_constraints(ocp, params, config.slack_weight)
        apply_sqp_options(ocp.solver_options, n, config.dt, config.sqp_iterations)  # see RefineConfig.hessian
        with contextlib.redirect_stdout(io.StringIO()):
            self._solver = build_ocp_solver(ocp, repr((config, params, ELLIPSE_MAX, "mpc-only-v3")))
        self._io = StageIO(self._solver)
        self._boundary = None
        self._last = None  # (time step, states, controls) of the last plan, for the warm start

    def reset(self, scenario) -> None:
        prepare_cost_terms(scenario.road)   # the weights of the cost_terms call below
        self._boundary = getattr(scenario, "boundary", None) if self.config.check_road_boundary else None
        self._last = None

    def _first_contact(self, states: np.ndarray) -> int:
        """First step at which the ego box along ``states`` touches the map's road boundary, or -1
        (the same check as the hybrid planner's)."""
        if self._boundary is None:
            return -1
        from riskplan.planning.risk_eval import footprint_centers

        th = states[:, 4]
        return int(self._boundary.first_collision(footprint_centers(states[:, :2], th, self.params), th))

    def _initial_guess(self, obs: Observation, ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan shifted by the steps executed since (its last control held), where it
        starts within ``warm_start_tol`` of the observed state; else the reference path at the
        current speed (pure-pursuit rollout, no braking)."""
        from riskplan.vehicle.model import rollout

        cfg = self.config
        n = cfg.horizon_steps
        if cfg.warm_start and self._last is not None:
            k0, st, u = self._last
            shift = obs.time_step - k0
            if 0 < shift < n and np.linalg.norm(st[shift, :2] - ego[:2]) <= cfg.warm_start_tol:
                controls = np.concatenate([u[shift:], np.repeat(u[-1:], shift, axis=0)])
                return rollout(ego, controls, obs.dt, self.params), controls
        guess = braking_trajectory(ego, obs.road, obs.dt, n, decel=0.0, params=self.params)
        return guess.states, guess.controls

    def _stage_params(self, states: np.ndarray, road) -> np.ndarray:
        s, _ = road.project(states[:, :2])
        ref, _ = road.pose_at(s)
        th = states[0, 4] + np.angle(np.exp(1j * (road.heading_at(s) - states[0, 4])))
        lo, hi = road.lateral_bounds(s)
        out = np.zeros((len(states), N_PARAM))
        out[:, 0:2] = ref
        out[:, 2] = th
        out[:, 3] = road.velocity_at(s)
        out[:, 4] = hi
        out[:, 5] = -lo
        return out

    def _risk_params(self, states: np.ndarray, pred) -> tuple[np.ndarray, float]:
        return risk_linearisation(states, pred, self.config.ego_sigma, self.params, self.config.fd_step)

    def plan(self, obs: Observation) -> PlanResult:
        cfg, s = self.config, self._solver
        n = cfg.horizon_steps
        ego = np.asarray(obs.ego, dtype=float)
        t0 = time.perf_counter()
        states, controls = self._initial_guess(obs, ego)
        s.set(0, "lbx", ego)
        s.set(0, "ubx", ego)
        solve_time = 0.0
        risk_time = 0.0
        iterates = []
        for _ in range(cfg.outer_iterations):
            tr = time.perf_counter()
            risk, _ = self._risk_params(states, obs.predictions)
            risk_time += time.perf_counter() - tr
            par = self._stage_params(states, obs.road)
            par[:, 6] = risk[:, 0]
            par[:, 7:9] = risk[:, 1:3]
            par[:, 9:11] = states[:, :2]
            io_ = self._io
            io_.set_params(np.ascontiguousarray(par, dtype=float))
            io_.set_rows(b"x", np.ascontiguousarray(states, dtype=float))
            io_.set_rows(b"u", np.ascontiguousarray(controls[:n], dtype=float))
            tq = time.perf_counter()
            with quiet_c_stdout():
                status = s.solve()
            solve_time += time.perf_counter() - tq
            controls = np.empty((n, 2))
            io_.get_rows(b"u", controls)
            # only a converged SQP counts (an iteration-limit exit, status 2, does not)
            res = _finish(ego, controls, obs.dt, self.params, status == 0, f"acados status {status}", 0.0, 0)
            states = res.states
            if res.success:
                iterates.append(res)
        timings = {"risk": risk_time, "refinement": solve_time}
        counts = {"candidates": len(iterates)}
        contact = [self._first_contact(r.states) for r in iterates]
        clear = [r for r, k in zip(iterates, contact, strict=True) if k < 0]
        late = [r for r, k in zip(iterates, contact, strict=True) if k >= cfg.boundary_min_contact]
        counts["rejected_boundary"] = len(iterates) - len(clear)
        why = res.status if not iterates else "every iterate touches the road boundary"
        iterates = clear or late
        if not iterates:
            self._last = None
            return self._fallback(obs, ego, f"{why}", timings, counts, t0)
        # without a trust region the convexified risk can oscillate between iterates: return the
        # iterate with the lowest true cost (exact risk, the paper's cost table)
        cand = np.stack([r.states for r in iterates])
        tr = time.perf_counter()
        p_traj, _ = trajectory_risk(cand, obs.predictions, cfg.ego_sigma, self.params)
        risk_time += time.perf_counter() - tr
        total = cost_terms(cand, obs.dt, obs.road, p_traj)["total"]
        best = int(np.argmin(total))
        timings["risk"] = risk_time
        timings["total"] = time.perf_counter() - t0
        chosen = iterates[best]
        self._last = (obs.time_step, chosen.states, chosen.controls)
        return PlanResult(Trajectory(chosen.states, chosen.controls, obs.dt), f"ok (P = {p_traj[best]:.2e})",
                          False, timings, counts)


    def _fallback(self, obs: Observation, ego: np.ndarray, reason: str, timings: dict, counts: dict,
                  t0: float) -> PlanResult:
        """The risk-checked braking family of :func:`riskplan.planning.fallback.risk_checked_fallback`."""
        cfg, pred = self.config, obs.predictions

        def risk(x):
            return trajectory_risk(x, pred, cfg.ego_sigma, self.params)[0]

        choice = risk_checked_fallback(ego, obs.road, obs.dt, cfg.horizon_steps, risk, self._first_contact,
                                       params=self.params)
        counts["fallback_options"] = choice.n_options
        counts["fallback_touching"] = choice.n_touching
        timings["total"] = time.perf_counter() - t0
        return PlanResult(choice.trajectory, f"fallback: {reason}; risk-checked: {choice.reason}", True,
                          timings, counts)


register("mpc-only", lambda: MpcOnlyPlanner())
