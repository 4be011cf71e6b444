"""Trajectory refinement by optimal control (paper eq. mpc-ocp).

Track a reference trajectory (the selected motion primitive) with the kinematic single-track
model and its limits:

    min  sum_k dt [(x_k - zeta_k)' Q (x_k - zeta_k) + u_k' R u_k + w_j ((a_k - a_{k-1}) / dt)^2]
         + (x_N - zeta_N)' Q_N (x_N - zeta_N)
    s.t. x_{k+1} = RK4(x_k, u_k, dt),  bounds on v, delta, a, v_delta,
         combined-acceleration ellipse (softened with slacks), x_0 = zeta_0.

The jerk term (ours; the paper's refinement is meant to smooth the executed trajectory) couples
neighbouring stages: a_{-1} is the acceleration executed before the plan starts (the previous
cycle's first control, default the reference's first), so the penalty also smooths the jumps
between planning cycles. In acados the previous acceleration is a sixth state with discrete
dynamics ``a_prev+ = a`` (the model step is the same RK4 written as a discrete map).

The terminal state is tied softly (weight Q_N) to the primitive's rather than fixed, so the
problem stays feasible when the primitive's end is not exactly reachable; the paper's
``u(T) = 0`` is imposed softly by a larger control weight on the last stage.

Two backends with the same formulation:
* :class:`AcadosRefiner`: acados SQP with HPIPM (partial condensing), RK4 as a discrete map (one
  step per interval, the same scheme as :func:`riskplan.vehicle.model.rk4_step`), generated once
  and cached;
* :class:`CasadiRefiner`: casadi ``nlpsol`` with IPOPT (or fatrop), used when acados is not
  available and as the test oracle.

The executed trajectory is always re-simulated with the numpy model from the solver's controls,
so states and controls are consistent to round-off, and it is accepted only when it passes
:func:`riskplan.vehicle.limits.check_limits`.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass, field

import numpy as np

from riskplan.planning.acados_support import quiet_c_stdout
from riskplan.vehicle.limits import check_limits
from riskplan.vehicle.model import rollout
from riskplan.vehicle.params import BMW_320I, VehicleParams


@dataclass(frozen=True)
class RefineConfig:
    """Weights and solver settings of the refinement OCP (the paper gives no values for Q, R).

    Attributes
    ----------
    horizon_steps, dt : N intervals of dt [s] (paper Table "Parameter set": T = 3 s, 0.1 s)
    q_diag : state tracking weights for [x, y, v, delta, theta]
    r_diag : control weights for [a, v_delta]
    terminal_factor : Q_N = terminal_factor * Q (soft terminal tie)
    last_control_factor : R on the last stage = factor * R (soft u(T) = 0)
    jerk_weight : w_j on the squared longitudinal jerk (a_k - a_{k-1}) / dt [s^6/m^2 per s]
    slack_weight : L1 and L2 weight of the combined-acceleration slack
    max_iter : SQP iterations
    tol : SQP stationarity / residual tolerance
    globalization : "FIXED_STEP" (full SQP steps; with the exact Hessian they converged where
        acados' MERIT_BACKTRACKING stalled on tiny steps)
    levenberg_marquardt : Hessian regularisation of the SQP
    hessian : "EXACT" (with the constraint's curvature, projected to positive definite) or
        "GAUSS_NEWTON"; Gauss-Newton ignores the curvature of the active acceleration ellipse
        and cycled on aggressive primitives from standstill
    nlp_solver : "SQP" (iterate to ``tol``) or "SQP_RTI" (one SQP step from the primitive, the
        real-time iteration; the result is re-simulated and limit-checked either way)
    rti_first : SQP only: stop after the first SQP step (the real-time iteration from the
        primitive) when its re-simulated trajectory is within the vehicle limits, and iterate on to
        ``tol`` from there otherwise (ours; off by default). On 400 domain samples the first step was
        within the limits for 69 %, 2.5 mm (median) from the converged solution (p95 3 cm).
    qp_cond_n : stages of the partially condensed QP that HPIPM solves (ours: 5; acados' default
        is the horizon, no condensing): the same QPs, solved in less time (on 300 primitives the
        refined trajectories equal those without condensing to 1e-14 m, median; max 1.7 mm)
    hpipm_mode : HPIPM's interior-point preset (ours: "SPEED"; acados' default "BALANCE"; "ROBUST"
        and "SPEED_ABS" are accepted too, SPEED_ABS failed every refinement here). With both
        settings the refinement of 400 primitives took a median of 1.21-1.28 against 3.29-3.45 ms
        (p95 4.7-5.3 against 22-26 ms) and succeeded for 97.2 against 96.2 %; its trajectories
        moved by about 1e-5 m (median) from the BALANCE solutions (BENCHMARKS.md, session 22)
    """

    horizon_steps: int = 30
    dt: float = 0.1
    q_diag: tuple[float, float, float, float, float] = (10.0, 10.0, 1.0, 1.0, 10.0)
    r_diag: tuple[float, float] = (0.1, 10.0)
    terminal_factor: float = 5.0
    last_control_factor: float = 10.0
    jerk_weight: float = 0.1
    slack_weight: float = 1e4
    max_iter: int = 30
    tol: float = 1e-4
    globalization: str = "FIXED_STEP"
    hessian: str = "EXACT"
    levenberg_marquardt: float = 0.0
    nlp_solver: str = "SQP"
    rti_first: bool = False
    qp_cond_n: int = 5
    hpipm_mode: str = "SPEED"


@dataclass
class RefineResult:
    """A refined trajectory.

    Attributes
    ----------
    states : (N + 1, 5) re-simulated states; controls : (N, 2)
    success : solver converged and the limits hold
    status : solver status text
    solve_time : seconds in the solver
    iterations : SQP / interior-point iterations
    """

    states: np.ndarray
    controls: np.ndarray
    success: bool
    status: str
    solve_time: float
    iterations: int = 0
    info: dict = field(default_factory=dict)


ELLIPSE_MAX = 0.998
"""Upper bound of the softened acceleration ellipse in the OCPs: a little inside 1 so that the
small slack an L1 penalty still allows never exceeds the exact limit checked afterwards."""


def acados_status_text(status: int) -> str:
    """acados' SQP return status in words."""
    return {0: "success", 1: "failure", 2: "max iterations", 3: "minimum step", 4: "QP failure"}.get(
        status, f"status {status}")


def controls_from_states(states: np.ndarray, dt: float) -> np.ndarray:
    """Finite-difference controls (..., N, 2) [a, v_delta] of a state sequence (..., N + 1, 5)."""
    return np.stack([np.diff(states[..., 2], axis=-1), np.diff(states[..., 3], axis=-1)], -1) / dt


def _finish(x0: np.ndarray, controls: np.ndarray, dt: float, params: VehicleParams, solver_ok: bool,
            status: str, solve_time: float, iterations: int) -> RefineResult:
    controls = np.asarray(controls, dtype=float)
    states = rollout(x0, controls, dt, params)
    limits = check_limits(states, controls, params, tol=1e-6)
    ok = bool(solver_ok and np.all(np.isfinite(states)) and limits.ok)
    if solver_ok and not limits.ok:
        status = f"{status}; limits violated (max combined {float(limits.max_combined):.2e})"
    return RefineResult(states, controls, ok, status, solve_time, iterations)


def _combined_expr(x, u, params: VehicleParams):
    """lon^2 + lat^2 of the combined-acceleration ellipse (<= 1 is feasible), casadi; the smooth
    (conservative) form of the switching velocity."""
    from riskplan.vehicle.limits import casadi_combined_acceleration_smooth

    return casadi_combined_acceleration_smooth(x[2], x[3], u[0], params) + 1.0


def apply_vehicle_constraints(ocp, params: VehicleParams, slack_weight: float, terminal_bounds: bool = False) -> None:
    """The vehicle's bounds (v, delta, a, v_delta), x0 and the softened acceleration ellipse of an
    acados OCP whose model has ``con_h_expr = _combined_expr``; shared by every acados OCP here."""
    c = ocp.constraints
    c.x0 = np.zeros(5)
    c.idxbx = np.array([2, 3])
    c.lbx = np.array([params.v_min, -params.delta_max])
    c.ubx = np.array([params.v_max, params.delta_max])
    if terminal_bounds:
        c.idxbx_e = np.array([2, 3])
        c.lbx_e = c.lbx
        c.ubx_e = c.ubx
    c.idxbu = np.array([0, 1])
    c.lbu = np.array([-params.a_max, -params.v_delta_max])
    c.ubu = np.array([params.a_max, params.v_delta_max])
    # lower bound -1 (never active): a bound at the ellipse's minimum 0 made HPIPM return NaN
    c.lh = np.array([-1.0])
    c.uh = np.array([ELLIPSE_MAX])
    c.idxsh = np.array([0])
    ocp.cost.zl = ocp.cost.zu = np.array([slack_weight])
    ocp.cost.Zl = ocp.cost.Zu = np.array([slack_weight])


def apply_sqp_options(opts, n: int, dt: float, max_iter: int, hessian: str = "EXACT",
                      globalization: str = "FIXED_STEP", levenberg_marquardt: float = 0.0,
                      tol: float | None = None, nlp_solver: str = "SQP", qp_cond_n: int | None = None,
                      hpipm_mode: str | None = None) -> None:
    """SQP with HPIPM (partial condensing) and ERK RK4, one step per interval (the numpy scheme).

    ``qp_cond_n`` / ``hpipm_mode``: condensed horizon and HPIPM preset (None: acados' defaults)."""
    opts.tf = n * dt
    opts.integrator_type = "ERK"
    opts.sim_method_num_stages = 4
    opts.sim_method_num_steps = 1
    opts.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    if qp_cond_n is not None:
        if not 1 <= int(qp_cond_n) <= n:
            raise ValueError(f"qp_cond_n must lie in [1, {n}], got {qp_cond_n}")
        opts.qp_solver_cond_N = int(qp_cond_n)
    if hpipm_mode is not None:
        if hpipm_mode not in ("BALANCE", "SPEED", "ROBUST", "SPEED_ABS"):
            raise ValueError(f"hpipm_mode must be BALANCE, SPEED, ROBUST or SPEED_ABS, got {hpipm_mode!r}")
        opts.hpipm_mode = hpipm_mode
    opts.hessian_approx = hessian
    if hessian == "EXACT":
        opts.regularize_method = "PROJECT"
    if nlp_solver not in ("SQP", "SQP_RTI"):
        raise ValueError(f"nlp_solver must be SQP or SQP_RTI, got {nlp_solver!r}")
    opts.nlp_solver_type = nlp_solver
    opts.nlp_solver_max_iter = max_iter
    if tol is not None:
        opts.nlp_solver_tol_stat = opts.nlp_solver_tol_eq = tol
        opts.nlp_solver_tol_ineq = opts.nlp_solver_tol_comp = tol
    opts.print_level = 0
    opts.globalization = globalization
    opts.levenberg_marquardt = levenberg_marquardt


class AcadosRefiner:
    """acados SQP + HPIPM backend (generated once per configuration and cached on disk)."""

    name = "acados"

    def __init__(self, config: RefineConfig = RefineConfig(), params: VehicleParams = BMW_320I) -> None:
        import casadi as ca

        from riskplan.planning.acados_support import build_ocp_solver, template

        self.config, self.params = config, params
        at = template()
        n = config.horizon_steps
        model = at.AcadosModel()
        x = ca.SX.sym("x", 6)  # [x, y, v, delta, theta, a_prev]
        u = ca.SX.sym("u", 2)
        from riskplan.vehicle.model import casadi_rk4_step

        model.x, model.u = x, u
        model.disc_dyn_expr = ca.vertcat(casadi_rk4_step(x[:5], u, config.dt, params), u[0])
        model.con_h_expr = _combined_expr(x, u, params)
        model.name = "riskplan_refine"
        ocp = at.AcadosOcp()
        ocp.model = model
        ocp.dims.N = n
        q = np.diag(config.q_diag)
        r = np.diag(config.r_diag)
        ocp.cost.cost_type = "LINEAR_LS"
        ocp.cost.cost_type_e = "LINEAR_LS"
        vx = np.zeros((8, 6))
        vx[:5, :5] = np.eye(5)
        vx[7, 5] = -1.0
        vu = np.zeros((8, 2))
        vu[5:7] = np.eye(2)
        vu[7, 0] = 1.0
        ocp.cost.Vx, ocp.cost.Vu = vx, vu  # y = [x, u, a - a_prev]
        ocp.cost.Vx_e = np.hstack([np.eye(5), np.zeros((5, 1))])
        w = np.zeros((8, 8))
        w[:5, :5] = q
        w[5:7, 5:7] = r
        w[7, 7] = config.jerk_weight / config.dt**2
        ocp.cost.W = w
        ocp.cost.W_e = config.terminal_factor * q
        ocp.cost.yref = np.zeros(8)
        ocp.cost.yref_e = np.zeros(5)
        apply_vehicle_constraints(ocp, params, config.slack_weight, terminal_bounds=True)
        ocp.constraints.x0 = np.zeros(6)
        apply_sqp_options(ocp.solver_options, n, config.dt, config.max_iter, config.hessian,
                          config.globalization, config.levenberg_marquardt, config.tol, config.nlp_solver,
                          config.qp_cond_n, config.hpipm_mode)
        ocp.solver_options.integrator_type = "DISCRETE"
        key = repr((config, params, ELLIPSE_MAX, "v2-jerk"))
        with contextlib.redirect_stdout(io.StringIO()):
            self._solver = build_ocp_solver(ocp, key)
        from riskplan.planning.acados_support import StageIO

        self._io = StageIO(self._solver)
        w_last = ocp.cost.W.copy()
        w_last[5:7, 5:7] *= config.last_control_factor
        self._solver.cost_set(n - 1, "W", w_last)

    def refine(self, x0: np.ndarray, ref_states: np.ndarray, ref_controls: np.ndarray | None = None,
               a_prev: float | None = None) -> RefineResult:
        """Track ``ref_states`` (N + 1, 5) from ``x0`` (5,); warm start from the reference.

        ``a_prev`` [m/s^2] is the acceleration executed before ``x0`` (jerk of the first step);
        None: the reference's first acceleration (no jerk penalty on the first step)."""
        cfg, s = self.config, self._solver
        n = cfg.horizon_steps
        ref_states = np.asarray(ref_states, dtype=float)
        if ref_controls is None:
            ref_controls = controls_from_states(ref_states, cfg.dt)
        ref_controls = np.clip(ref_controls, [-self.params.a_max, -self.params.v_delta_max],
                               [self.params.a_max, self.params.v_delta_max])
        x0 = np.ascontiguousarray(x0, dtype=float)
        a_prev = float(ref_controls[0, 0] if a_prev is None else a_prev)
        io_ = self._io
        s.reset()  # multipliers of the previous (different) problem are a poor start for this one
        io_.set_bounds_x0(np.append(x0, a_prev))
        yref = np.zeros((n, 8))
        yref[:, :5] = ref_states[:n]
        xs = np.empty((n + 1, 6))
        xs[:, :5] = ref_states
        xs[0, :5] = x0
        xs[0, 5] = a_prev
        xs[1:, 5] = ref_controls[:, 0]
        ref_controls = np.ascontiguousarray(ref_controls)
        io_.set_rows(b"yref", yref)
        io_.set_rows(b"x", xs)
        io_.set_rows(b"u", ref_controls)
        io_.set_yref(n, np.ascontiguousarray(ref_states[n]))
        if cfg.rti_first and cfg.nlp_solver == "SQP":
            # the real-time iteration: one SQP step; kept if its trajectory is within the limits
            t0 = time.perf_counter()
            io_.set_max_iter(1)
            with quiet_c_stdout():
                status = s.solve()
            io_.set_max_iter(cfg.max_iter)
            elapsed = time.perf_counter() - t0
            if status in (0, 2):  # success or the iteration limit of 1: the QP step was taken
                res = _finish(x0, io_.get_u_all(n, 2), cfg.dt, self.params, True, "acados first SQP step",
                              elapsed, 1)
                if res.success:
                    return res
            # iterate on from the first step's iterate
            t0 = time.perf_counter()
            with quiet_c_stdout():
                status = s.solve()
            elapsed += time.perf_counter() - t0
            iters = 1 + int(s.get_stats("sqp_iter"))
            return _finish(x0, io_.get_u_all(n, 2), cfg.dt, self.params, status == 0,
                           f"acados {acados_status_text(status)} after the first step", elapsed, iters)
        t0 = time.perf_counter()
        with quiet_c_stdout():
            status = s.solve()
        elapsed = time.perf_counter() - t0
        controls = io_.get_u_all(n, 2)
        iters = int(s.get_stats("sqp_iter"))
        text = acados_status_text(status)
        return _finish(x0, controls, cfg.dt, self.params, status == 0, f"acados {text}", elapsed, iters)


class CasadiRefiner:
    """The same OCP with casadi ``nlpsol`` (IPOPT by default, or fatrop); the test oracle."""

    def __init__(self, config: RefineConfig = RefineConfig(), params: VehicleParams = BMW_320I,
                 solver: str = "ipopt") -> None:
        import casadi as ca

        from riskplan.vehicle.model import casadi_rk4_step

        self.config, self.params, self.name = config, params, f"casadi-{solver}"
        n, dt = config.horizon_steps, config.dt
        q = np.diag(config.q_diag)
        r = np.diag(config.r_diag)
        # states carry the previous acceleration (as in acados): a stagewise structure for fatrop
        xs = [ca.MX.sym(f"x{k}", 6) for k in range(n + 1)]
        us = [ca.MX.sym(f"u{k}", 2) for k in range(n)]
        ss = [ca.MX.sym(f"s{k}", 1) for k in range(n)]
        ref = ca.MX.sym("ref", 5, n + 1)
        x0 = ca.MX.sym("x0", 5)
        a_prev = ca.MX.sym("a_prev", 1)
        w, g, lbg, ubg, eq = [], [], [], [], []
        lbw, ubw = [], []
        cost = 0
        big = 1e20
        p = params
        for k in range(n + 1):
            w.append(xs[k])
            lo = [-big, -big, p.v_min, -p.delta_max, -big, -big]
            hi = [big, big, p.v_max, p.delta_max, big, big]
            lbw += lo
            ubw += hi
            e = xs[k][:5] - ref[:, k]
            if k == 0:
                g.append(xs[0] - ca.vertcat(x0, a_prev))
                lbg += [0.0] * 6
                ubg += [0.0] * 6
                eq += [True] * 6
            if k < n:
                w += [us[k], ss[k]]
                lbw += [-p.a_max, -p.v_delta_max, 0.0]
                ubw += [p.a_max, p.v_delta_max, big]
                rk = r * (config.last_control_factor if k == n - 1 else 1.0)
                # acados scales stage costs (slacks included) by the step: an integral over time
                cost += dt * (ca.mtimes([e.T, q, e]) + ca.mtimes([us[k].T, rk, us[k]]))
                jerk = (us[k][0] - xs[k][5]) / dt
                cost += dt * config.jerk_weight * jerk**2
                cost += dt * config.slack_weight * (ss[k] + 0.5 * ss[k] ** 2)
                g.append(xs[k + 1] - ca.vertcat(casadi_rk4_step(xs[k][:5], us[k], dt, p), us[k][0]))
                lbg += [0.0] * 6
                ubg += [0.0] * 6
                eq += [True] * 6
                g.append(_combined_expr(xs[k], us[k], p) - ss[k])
                lbg.append(-1.0)
                ubg.append(ELLIPSE_MAX)
                eq.append(False)
            else:
                cost += config.terminal_factor * ca.mtimes([e.T, q, e])
        nlp = {"x": ca.vertcat(*w), "f": cost, "g": ca.vertcat(*g), "p": ca.vertcat(ca.vec(ref), x0, a_prev)}
        opts = {"print_time": False}
        if solver == "ipopt":
            opts["ipopt"] = {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500}
        else:
            opts.update({"structure_detection": "auto", "equality": eq, "fatrop": {"print_level": 0},
                         "expand": True})
        self._solver = ca.nlpsol("refine", solver, nlp, opts)
        self._bounds = dict(lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        self._n = n

    def refine(self, x0: np.ndarray, ref_states: np.ndarray, ref_controls: np.ndarray | None = None,
               a_prev: float | None = None) -> RefineResult:
        """As :meth:`AcadosRefiner.refine`."""
        cfg = self.config
        n = self._n
        ref_states = np.asarray(ref_states, dtype=float)
        if ref_controls is None:
            ref_controls = controls_from_states(ref_states, cfg.dt)
        ref_controls = np.clip(ref_controls, [-self.params.a_max, -self.params.v_delta_max],
                               [self.params.a_max, self.params.v_delta_max])
        a_prev = float(ref_controls[0, 0] if a_prev is None else a_prev)
        guess = []
        for k in range(n + 1):
            guess += list(ref_states[k] if k else x0) + [ref_controls[k - 1, 0] if k else a_prev]
            if k < n:
                guess += list(ref_controls[k]) + [0.0]
        pvec = np.concatenate([ref_states.T.reshape(-1, order="F"), x0, [a_prev]])
        t0 = time.perf_counter()
        sol = self._solver(x0=guess, p=pvec, **self._bounds)
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        wopt = np.asarray(sol["x"]).ravel()
        stride = 9
        controls = np.array([wopt[k * stride + 6: k * stride + 8] for k in range(n)])
        return _finish(np.asarray(x0, float), controls, cfg.dt, self.params, bool(stats["success"]),
                       f"{self.name} {stats['return_status']}", elapsed, int(stats.get("iter_count", 0)))


def build_refiner(backend: str = "acados", config: RefineConfig = RefineConfig(),
                  params: VehicleParams = BMW_320I):
    """``acados`` (falls back to casadi/IPOPT with a warning when acados cannot be built), ``ipopt``
    or ``fatrop``."""
    if backend == "acados":
        try:
            return AcadosRefiner(config, params)
        except Exception as exc:  # no compiler, broken wheel: keep planning with the twin
            import warnings

            warnings.warn(f"acados refiner unavailable ({type(exc).__name__}: {exc}); using casadi/IPOPT",
                          stacklevel=2)
            return CasadiRefiner(config, params, "ipopt")
    if backend in ("ipopt", "fatrop"):
        return CasadiRefiner(config, params, backend)
    raise ValueError(f"unknown refinement backend {backend!r}; choose acados, ipopt or fatrop")
