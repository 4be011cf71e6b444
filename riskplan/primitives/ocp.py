"""Minimum-jerk optimal control problem (paper eq. of Sec. "Network Training") with casadi.

Transcription: direct multiple shooting on ``N = T / dt`` intervals with the package's RK4
step (:func:`riskplan.vehicle.model.casadi_rk4_step`, the same scheme as the numpy
:func:`~riskplan.vehicle.model.rollout` that re-checks every solution), controls
``u_k = [a_k, v_delta_k]`` held over each interval. To keep the problem stage-wise (fatrop's
structure), the OCP state is the vehicle state augmented with the previous acceleration,
``[x, y, v, delta, theta, a_prev]`` with ``a_prev_{k+1} = a_k``; ``a_prev_0`` is free (the
initial acceleration is free, as in the MP-RBFN reference).

Cost (paper: ``int w1 a_dot^2 + w2 (d/dt (theta_dot v))^2 dt``), with finite differences over
one step: ``sum_k dt [w1 ((a_k - a_prev_k) / dt)^2 + w2 ((a_lat(x_{k+1}) - a_lat(x_k)) / dt)^2]``
where ``a_lat = v^2 tan(delta) / l_wb``.

Constraints: velocity, steering, acceleration and steering-rate bounds, the longitudinal jerk
bound ``|a_k - a_prev_k| <= jerk_max dt`` (k >= 1), the combined-acceleration ellipse at every
node (the C1 form of :func:`riskplan.vehicle.limits.casadi_combined_acceleration`), the start
state, the goal pose ``(x, y, theta)(T)``, ``delta(T) = 0`` and ``u(T) = 0`` (the last control is
zero, so the final acceleration is zero), as in the MP-RBFN reference. The terminal velocity is
free. The lateral weight is the reference's ``j_lat^2 / 0.16``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from riskplan.vehicle.limits import check_limits
from riskplan.vehicle.model import rollout
from riskplan.vehicle.params import BMW_320I, VehicleParams

STATUS_OK = 0
"""Status code of a converged solve that passed the re-check."""
STATUS_SOLVER_FAILED = 1
"""The solver did not report success."""
STATUS_RECHECK_FAILED = 2
"""The solver reported success but the re-simulated solution violates a limit or the goal."""
STATUS_EXCEPTION = 3
"""The solver raised (e.g. NaN in an evaluation)."""
STATUS_NAMES = {STATUS_OK: "ok", STATUS_SOLVER_FAILED: "solver_failed",
                STATUS_RECHECK_FAILED: "recheck_failed", STATUS_EXCEPTION: "exception"}


@dataclass(frozen=True)
class OCPConfig:
    """Configuration of the minimum-jerk OCP.

    Attributes
    ----------
    horizon, dt : float
        Horizon T [s] and step [s] (paper Table "Parameter set": 3 s, 0.1 s).
    w_long : float
        w1, weight of the squared longitudinal jerk [s^6/m^2]: 1 / 10, the MP-RBFN reference's
        ``j_long^2 / 10`` (10 m/s^3 is its jerk bound).
    w_lat : float
        w2, weight of the squared lateral jerk [s^6/m^2]: 1 / 0.4^2, the MP-RBFN reference's
        ``((1 / 0.4) j_lat)^2 = j_lat^2 / 0.16`` (it weights each control by one over its bound,
        0.4 rad/s the steering-rate bound, the square outside the weight).
    terminal_steering_zero : bool
        Fix the final steering angle ``delta(T) = 0`` as the reference does (with ``u(T) = 0``, the
        final acceleration is 0 too). False leaves ``delta(T)`` free (the project's first OCP).
    vehicle : VehicleParams
        Vehicle limits (BMW 320i).
    max_iter : int
        Iteration limit of the solver.
    tol : float
        Solver tolerance.
    goal_tol : float
        Largest terminal pose error [m, rad] of the re-simulated solution accepted.
    track_tol : float
        Largest difference [m, m/s, rad] between the solver's states and the numpy re-simulation.
    limit_tol : float
        Tolerance of :func:`riskplan.vehicle.limits.check_limits` in the re-check.
    """

    horizon: float = 3.0
    dt: float = 0.1
    w_long: float = 1.0 / 10.0
    w_lat: float = 1.0 / 0.4**2
    terminal_steering_zero: bool = True
    vehicle: VehicleParams = field(default_factory=lambda: BMW_320I)
    max_iter: int = 60
    tol: float = 1e-8
    goal_tol: float = 1e-4
    track_tol: float = 1e-5
    limit_tol: float = 1e-5

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))


@dataclass(frozen=True)
class OCPSolution:
    """Result of :func:`solve_min_jerk`.

    Attributes
    ----------
    states : ndarray (N + 1, 5)
        [x, y, v, delta, theta] at t = 0, dt, ..., T (the network's output layout), in the frame
        of the query; re-simulated with the numpy model from the optimal controls.
    controls : ndarray (N, 2)
        [a, v_delta] held over each interval [m/s^2, rad/s].
    status : int
        :data:`STATUS_OK` or a failure code (see :data:`STATUS_NAMES`).
    solver : str
        "fatrop" or "ipopt".
    cost : float
        Optimal cost.
    iterations : int
        Solver iterations.
    """

    states: np.ndarray
    controls: np.ndarray
    status: int
    solver: str
    cost: float
    iterations: int

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK


def _lat_acc(x, wheelbase):
    import casadi as ca

    return x[2] * x[2] * ca.tan(x[3]) / wheelbase


@lru_cache(maxsize=1)
def _jit_dir() -> str:
    """A private temporary folder for casadi's JIT sources and objects, removed when the process
    ends (by default casadi writes them into the working directory and, with the solver alive until
    the process ends, leaves them there)."""
    from riskplan.runtime import private_tmpdir

    return private_tmpdir("riskplan-jit-")


@lru_cache(maxsize=8)
def _build(cfg: OCPConfig, solver: str, jit: bool = False):
    """Build the casadi nlpsol for ``solver`` (cached per process). Returns (solver, meta).

    ``jit``: compile the NLP's functions to machine code (casadi's JIT through the system C
    compiler, about 10 s once per process) instead of evaluating them in casadi's virtual machine;
    the same arithmetic, 1.6x fewer seconds per fatrop solve (BENCHMARKS.md)."""
    import casadi as ca

    from riskplan.vehicle.limits import casadi_combined_acceleration
    from riskplan.vehicle.model import casadi_rk4_step

    p = cfg.vehicle
    n, dt = cfg.n_steps, cfg.dt
    nx, nu = 6, 2
    par = ca.SX.sym("p", 5)  # v0, delta0, xf, yf, thetaf (start pose at the origin, heading 0)
    X = [ca.SX.sym(f"x{k}", nx) for k in range(n + 1)]
    U = [ca.SX.sym(f"u{k}", nu) for k in range(n)]
    xs, u = ca.SX.sym("xs", nx), ca.SX.sym("us", nu)
    nxt = casadi_rk4_step(xs[:5], u, dt, p)
    F = ca.Function("F", [xs, u], [ca.vertcat(nxt, u[0])])
    if cfg.vehicle is not None:  # expand F into SX (already SX)
        pass
    w, lbw, ubw, g, lbg, ubg, eq = [], [], [], [], [], [], []
    big = 1e3
    x_lb = [-big, -big, p.v_min, -p.delta_max, -big, -p.a_max]
    x_ub = [big, big, p.v_max, p.delta_max, big, p.a_max]
    u_lb = [-p.a_max, -p.v_delta_max]
    u_ub = [p.a_max, p.v_delta_max]
    cost = 0
    for k in range(n + 1):
        w.append(X[k])
        lbw += x_lb
        ubw += x_ub
        if k == n:
            break
        w.append(U[k])
        lbw += u_lb
        ubw += u_ub
        xn = F(X[k], U[k])
        # gap-closing constraint first in each stage (fatrop structure detection)
        g.append(X[k + 1] - xn)
        lbg += [0.0] * nx
        ubg += [0.0] * nx
        eq += [True] * nx
        if k == 0:
            g.append(X[0][:5] - ca.vertcat(0, 0, par[0], par[1], 0))
            lbg += [0.0] * 5
            ubg += [0.0] * 5
            eq += [True] * 5
        else:
            g.append(U[k][0] - X[k][5])
            lbg.append(-p.jerk_max * dt)
            ubg.append(p.jerk_max * dt)
            eq.append(False)
        g.append(casadi_combined_acceleration(X[k][2], X[k][3], U[k][0], p))
        lbg.append(-ca.inf)
        ubg.append(0.0)
        eq.append(False)
        if k == n - 1:
            g.append(U[k])
            lbg += [0.0, 0.0]
            ubg += [0.0, 0.0]
            eq += [True, True]
        jl = (U[k][0] - X[k][5]) / dt
        jt = (_lat_acc(xn, p.wheelbase) - _lat_acc(X[k], p.wheelbase)) / dt
        cost += dt * (cfg.w_long * jl**2 + cfg.w_lat * jt**2)
    terminal = [X[n][0] - par[2], X[n][1] - par[3], X[n][4] - par[4]]
    if cfg.terminal_steering_zero:
        terminal.append(X[n][3])
    g.append(ca.vertcat(*terminal))
    lbg += [0.0] * len(terminal)
    ubg += [0.0] * len(terminal)
    eq += [True] * len(terminal)
    nlp = {"x": ca.vertcat(*w), "p": par, "f": cost, "g": ca.vertcat(*g)}
    if solver == "fatrop":
        opts = {"expand": True, "structure_detection": "auto", "equality": eq, "print_time": False,
                "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol}}
    elif solver == "ipopt":
        opts = {"expand": True, "print_time": False,
                "ipopt": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol, "sb": "yes"}}
    else:
        raise ValueError(f"unknown solver {solver!r} (fatrop or ipopt)")
    if jit:
        import os

        # casadi writes the generated source into the working directory and the objects where
        # told; both go to a private folder that the process removes at exit (casadi's own
        # clean-up is off: it would run after that and warn)
        opts.update(jit=True, compiler="shell", jit_name="jit_min_jerk", jit_cleanup=False,
                    jit_options={"flags": ["-O1"], "verbose": False, "directory": _jit_dir(), "cleanup": False})
        cwd = os.getcwd()
        os.chdir(_jit_dir())
        try:
            S = ca.nlpsol("min_jerk", solver, nlp, opts)
        finally:
            os.chdir(cwd)
    else:
        S = ca.nlpsol("min_jerk", solver, nlp, opts)
    meta = dict(lbw=np.array(lbw), ubw=np.array(ubw), lbg=np.array(lbg), ubg=np.array(ubg),
                nx=nx, nu=nu, n=n)
    return S, meta


def initial_guess(v0: float, delta0: float, xf: float, yf: float, thf: float, cfg: OCPConfig):
    """Analytic warm start: a cubic Hermite path to the goal, a linear velocity profile.

    Returns
    -------
    states (N + 1, 5) [x, y, v, delta, theta] and controls (N, 2); only a guess (not feasible).
    """
    from riskplan.primitives.polynomial import hermite_guess

    return hermite_guess(np.array([0, 0, 0, v0, delta0, xf, yf, thf], dtype=float), cfg.horizon,
                         cfg.n_steps, cfg.vehicle)


def _to_local(q: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    x0, y0, th0 = q[0], q[1], q[2]
    c, s = np.cos(th0), np.sin(th0)
    dx, dy = q[5] - x0, q[6] - y0
    return np.array([q[3], q[4], c * dx + s * dy, -s * dx + c * dy, q[7] - th0]), x0, y0, th0


def _to_global(states: np.ndarray, x0: float, y0: float, th0: float) -> np.ndarray:
    out = states.copy()
    c, s = np.cos(th0), np.sin(th0)
    out[:, 0] = x0 + c * states[:, 0] - s * states[:, 1]
    out[:, 1] = y0 + s * states[:, 0] + c * states[:, 1]
    out[:, 4] = states[:, 4] + th0
    return out


def recheck(par: np.ndarray, states_solver: np.ndarray, controls: np.ndarray, cfg: OCPConfig):
    """Re-simulate the controls with the numpy model and check goal, tracking and limits.

    Vectorised over a leading batch dimension (one numpy rollout for all).

    Parameters
    ----------
    par : (..., 5) [v0, delta0, xf, yf, thetaf] in the start frame
    states_solver : (..., N + 1, 5) the solver's states
    controls : (..., N, 2)

    Returns
    -------
    (ok: bool ndarray (...), states (..., N + 1, 5) re-simulated)
    """
    par = np.asarray(par, dtype=float)
    z = np.zeros(par.shape[:-1])
    x0 = np.stack([z, z, par[..., 0], par[..., 1], z], -1)
    with np.errstate(invalid="ignore", over="ignore"):
        sim = rollout(x0, controls, cfg.dt, cfg.vehicle)
        goal_err = np.abs(sim[..., -1, :][..., [0, 1, 4]] - par[..., 2:5]).max(-1)
        if cfg.terminal_steering_zero:
            goal_err = np.maximum(goal_err, np.abs(sim[..., -1, 3]))
        track_err = np.abs(sim - states_solver).max((-1, -2))
        lim = check_limits(sim, controls, cfg.vehicle, tol=cfg.limit_tol)
        jerk = np.abs(np.diff(controls[..., 0], axis=-1)).max(-1)
        last = np.abs(controls[..., -1, :]).max(-1)
        ok = (np.isfinite(sim).all((-1, -2)) & (goal_err <= cfg.goal_tol) & (track_err <= cfg.track_tol)
              & lim.ok & (jerk <= cfg.vehicle.jerk_max * cfg.dt + cfg.limit_tol) & (last <= cfg.limit_tol))
    return ok, sim


def solve_min_jerk(q: np.ndarray, solver: str = "fatrop", cfg: OCPConfig | None = None,
                   warm_start: tuple[np.ndarray, np.ndarray] | None = None,
                   check: bool = True, jit: bool = False) -> OCPSolution:
    """Solve the minimum-jerk OCP for one boundary condition.

    Parameters
    ----------
    q : (8,) [x0, y0, theta0, v0, delta0, xf, yf, thetaf] [m, m, rad, m/s, rad, m, m, rad]
    solver : "fatrop" (fast) or "ipopt" (fallback and cross-check)
    cfg : OCP configuration (default :class:`OCPConfig`)
    warm_start : optional (states (N + 1, 5), controls (N, 2)) in the start frame
    check : re-simulate and re-check here; False returns the solver's own states with
        ``STATUS_OK`` for any solver success (the data set generator re-checks whole shards in
        one batched rollout with :func:`recheck` instead)
    jit : evaluate the NLP with machine code compiled at the first call of the process (see
        :func:`_build`)

    Returns
    -------
    OCPSolution with states (N + 1, 5) [x, y, v, delta, theta] and controls (N, 2) in the frame
    of ``q``; ``status == STATUS_OK`` only if the solver succeeded and the re-simulated solution
    reaches the goal and satisfies every limit.
    """
    cfg = cfg or OCPConfig()
    q = np.asarray(q, dtype=float)
    if q.shape != (8,) or not np.isfinite(q).all():
        raise ValueError(f"q must be a finite (8,) array, got shape {q.shape}")
    par, x0, y0, th0 = _to_local(q)
    S, meta = _build(cfg, solver, bool(jit))
    n = meta["n"]
    if warm_start is None:
        st, ctl = initial_guess(*par, cfg)
    else:
        st, ctl = warm_start
    st = st.copy()
    st[:, 2] = np.clip(st[:, 2], cfg.vehicle.v_min, cfg.vehicle.v_max)
    st[:, 3] = np.clip(st[:, 3], -cfg.vehicle.delta_max, cfg.vehicle.delta_max)
    ctl = np.clip(ctl, meta["lbw"][6:8], meta["ubw"][6:8])
    a_prev = np.concatenate([[ctl[0, 0]], ctl[:, 0]])
    xg = np.concatenate([st, a_prev[:, None]], 1)
    w0 = np.concatenate([np.concatenate([xg[k], ctl[k]]) for k in range(n)] + [xg[n]])
    nan_states = np.full((n + 1, 5), np.nan)
    try:
        res = S(x0=w0, p=par, lbx=meta["lbw"], ubx=meta["ubw"], lbg=meta["lbg"], ubg=meta["ubg"])
        stats = S.stats()
    except RuntimeError:
        return OCPSolution(nan_states, np.full((n, 2), np.nan), STATUS_EXCEPTION, solver, np.nan, 0)
    wopt = np.asarray(res["x"]).ravel()
    stride = meta["nx"] + meta["nu"]
    xs = np.stack([wopt[k * stride: k * stride + 5] for k in range(n + 1)])
    us = np.stack([wopt[k * stride + 6: k * stride + 8] for k in range(n)])
    iters = int(stats.get("iter_count", -1))
    cost = float(res["f"])
    if not stats.get("success", False):
        return OCPSolution(_to_global(xs, x0, y0, th0), us, STATUS_SOLVER_FAILED, solver, cost, iters)
    if not check:
        return OCPSolution(_to_global(xs, x0, y0, th0), us, STATUS_OK, solver, cost, iters)
    ok, sim = recheck(par, xs, us, cfg)
    status = STATUS_OK if bool(ok) else STATUS_RECHECK_FAILED
    return OCPSolution(_to_global(sim, x0, y0, th0), us, status, solver, cost, iters)
