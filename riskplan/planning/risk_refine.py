"""Risk-aware refinement: the refinement OCP plus the exact collision risk (ours, opt-in).

The paper's refinement (:mod:`riskplan.planning.refine`) tracks the selected primitive without
collision terms ("exploration has already restricted the candidate space to safe regions"). In
closed loop the refined trajectory can leave that safe region: where the primitive breaks the
vehicle limits the MPC cuts it, and on dev-600 under constant-velocity predictions refined
trajectories of primitives below P_coll,max came out above it (e.g. 0.10), which sent the planner
to its fallback. This second stage is used only then: starting from the plain refinement's
solution, it solves the same tracking problem with the risk residual of ``mpc-only`` added,

    min  sum_k dt [(x_k - zeta_k)' Q (x_k - zeta_k) + u_k' R u_k + w_j ((a_k - a_{k-1}) / dt)^2
                   + w_coll (100 P_k(x_k))^2] + (x_N - zeta_N)' Q_N (x_N - zeta_N) + dt w_coll (100 P_N)^2,

where P_k is the exact per-step collision probability, linearised in the position at the current
iterate (finite differences, :func:`riskplan.planning.risk_eval.risk_linearisation`) and
re-evaluated exactly after each of ``outer_iterations`` rounds (sequential convex programming, as
``mpc-only``). The iterate with the lowest exact P_c,zeta is returned; the caller applies its own
checks (P_coll,max, the road) to it.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass

import numpy as np

from riskplan.planning.acados_support import quiet_c_stdout
from riskplan.planning.refine import (
    ELLIPSE_MAX,
    RefineConfig,
    RefineResult,
    _combined_expr,
    _finish,
    acados_status_text,
    apply_sqp_options,
    apply_vehicle_constraints,
)
from riskplan.planning.risk_eval import risk_linearisation, trajectory_risk
from riskplan.vehicle.params import BMW_320I, VehicleParams

N_PARAM = 5  # r0, jx, jy, x_lin, y_lin


@dataclass(frozen=True)
class RiskRefineConfig:
    """The risk-aware refinement (ours; the tracking weights and solver settings are the
    refinement's :class:`RefineConfig`).

    Attributes
    ----------
    w_coll : weight of (100 P_k)^2 per stage (paper Table "Partial cost terms": w_coll = 10, the
        same residual as ``mpc-only``)
    outer_iterations : convexification rounds (risk re-evaluated exactly after each)
    fd_step : finite-difference step of the risk gradient [m] (as ``mpc-only``)
    """

    w_coll: float = 10.0
    outer_iterations: int = 3
    fd_step: float = 0.05

    def __post_init__(self) -> None:
        if self.outer_iterations < 1 or not self.w_coll >= 0 or not self.fd_step > 0:
            raise ValueError("RiskRefineConfig needs outer_iterations >= 1, w_coll >= 0 and fd_step > 0")


class RiskAwareRefiner:
    """acados SQP + HPIPM: the refinement OCP with the convexified exact collision risk."""

    name = "acados-risk"

    def __init__(self, config: RiskRefineConfig = RiskRefineConfig(), refine: RefineConfig = RefineConfig(),
                 params: VehicleParams = BMW_320I) -> None:
        import casadi as ca

        from riskplan.planning.acados_support import StageIO, build_ocp_solver, template
        from riskplan.vehicle.model import casadi_rk4_step

        self.config, self.refine_config, self.params = config, refine, params
        rc = refine
        at = template()
        n = rc.horizon_steps
        x = ca.SX.sym("x", 6)  # [x, y, v, delta, theta, a_prev]
        u = ca.SX.sym("u", 2)
        p = ca.SX.sym("p", N_PARAM)
        risk = p[0] + p[1] * (x[0] - p[3]) + p[2] * (x[1] - p[4])
        model = at.AcadosModel()
        model.x, model.u, model.p = x, u, p
        model.disc_dyn_expr = ca.vertcat(casadi_rk4_step(x[:5], u, rc.dt, params), u[0])
        model.con_h_expr = _combined_expr(x, u, params)
        model.cost_y_expr = ca.vertcat(x[:5], u, u[0] - x[5], risk)
        model.cost_y_expr_e = ca.vertcat(x[:5], risk)
        model.name = "riskplan_risk_refine"
        ocp = at.AcadosOcp()
        ocp.model = model
        ocp.dims.N = n
        ocp.parameter_values = np.zeros(N_PARAM)
        q = np.diag(rc.q_diag)
        wc = config.w_coll * 100.0**2
        w = np.zeros((9, 9))
        w[:5, :5] = q
        w[5:7, 5:7] = np.diag(rc.r_diag)
        w[7, 7] = rc.jerk_weight / rc.dt**2
        w[8, 8] = wc
        we = np.zeros((6, 6))
        we[:5, :5] = rc.terminal_factor * q
        we[5, 5] = wc * rc.dt  # one stage's worth (acados scales only the stage costs by dt)
        ocp.cost.cost_type = "NONLINEAR_LS"
        ocp.cost.cost_type_e = "NONLINEAR_LS"
        ocp.cost.W, ocp.cost.W_e = w, we
        ocp.cost.yref = np.zeros(9)
        ocp.cost.yref_e = np.zeros(6)
        apply_vehicle_constraints(ocp, params, rc.slack_weight, terminal_bounds=True)
        ocp.constraints.x0 = np.zeros(6)
        apply_sqp_options(ocp.solver_options, n, rc.dt, rc.max_iter, rc.hessian, rc.globalization,
                          rc.levenberg_marquardt, rc.tol)
        ocp.solver_options.integrator_type = "DISCRETE"
        with contextlib.redirect_stdout(io.StringIO()):
            self._solver = build_ocp_solver(ocp, repr((config, refine, params, ELLIPSE_MAX, "risk-refine-v1")))
        self._io = StageIO(self._solver)
        w_last = w.copy()
        w_last[5:7, 5:7] *= rc.last_control_factor
        self._solver.cost_set(n - 1, "W", w_last)

    def refine(self, x0: np.ndarray, ref_states: np.ndarray, start: RefineResult, pred, ego_sigma: float,
               a_prev: float | None = None, method: str = "exact") -> tuple[RefineResult, float, np.ndarray]:
        """Lower the collision risk of a refined trajectory while tracking its primitive.

        Parameters
        ----------
        x0 : (5,) current state
        ref_states : (N + 1, 5) the primitive (tracking reference)
        start : the plain refinement of ``ref_states`` (first iterate; its states and controls)
        pred : Predictions the risk is evaluated against
        ego_sigma : ego position standard deviation [m] of the risk
        a_prev : acceleration executed before ``x0`` [m/s^2] (None: the start's first)
        method : collision-probability model (:data:`riskplan.planning.risk_eval.RISK_METHODS`)

        Returns
        -------
        (result, P_c,zeta, p_steps (N,)) of the converged iterate with the lowest exact P_c,zeta;
        ``result.success`` False (and P = inf) when no round converged within the limits.
        ``result.info`` holds ``rounds`` and ``p_start`` (the start's P_c,zeta).
        """
        cfg, rc, s, io_ = self.config, self.refine_config, self._solver, self._io
        n = rc.horizon_steps
        ref_states = np.asarray(ref_states, dtype=float)
        x0 = np.ascontiguousarray(x0, dtype=float)
        states, controls = np.asarray(start.states, float), np.asarray(start.controls, float)
        a_prev = float(controls[0, 0] if a_prev is None else a_prev)
        s.reset()
        io_.set_bounds_x0(np.append(x0, a_prev))
        yref = np.zeros((n, 9))
        yref[:, :5] = ref_states[:n]
        yref_e = np.zeros(6)
        yref_e[:5] = ref_states[n]
        io_.set_rows(b"yref", yref)
        io_.set_yref(n, yref_e)
        best, best_p, best_steps = None, np.inf, np.zeros(n)
        p_start = None
        elapsed, iters, status_text, rounds = 0.0, 0, "not solved", 0
        for _ in range(cfg.outer_iterations):
            lin, p_cur = risk_linearisation(states, pred, ego_sigma, self.params, cfg.fd_step, method)
            if p_start is None:
                p_start = p_cur
            par = np.zeros((n + 1, N_PARAM))
            par[:, :3] = lin
            par[:, 3:5] = states[:, :2]
            xs = np.empty((n + 1, 6))
            xs[:, :5] = states
            xs[0, 5] = a_prev
            xs[1:, 5] = controls[:, 0]
            for k in range(n + 1):
                s.set(k, "p", par[k])
            io_.set_rows(b"x", xs)
            io_.set_rows(b"u", np.ascontiguousarray(controls))
            t0 = time.perf_counter()
            with quiet_c_stdout():
                status = s.solve()
            elapsed += time.perf_counter() - t0
            iters += int(s.get_stats("sqp_iter"))
            rounds += 1
            status_text = acados_status_text(status)
            res = _finish(x0, io_.get_u_all(n, 2), rc.dt, self.params, status == 0,
                          f"acados risk-aware {status_text}", elapsed, iters)
            if not res.success:
                break
            p_res, p_steps = trajectory_risk(res.states[None], pred, ego_sigma, self.params, method)
            if float(p_res[0]) < best_p:
                best, best_p, best_steps = res, float(p_res[0]), p_steps[0]
            states, controls = res.states, res.controls
        if best is None:
            out = RefineResult(states, controls, False, f"acados risk-aware {status_text}", elapsed, iters)
        else:
            out = best
            out.solve_time, out.iterations = elapsed, iters
        out.info = {"rounds": rounds, "p_start": p_start}
        return out, best_p, best_steps
