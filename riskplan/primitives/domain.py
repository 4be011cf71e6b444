"""Training domain of MP-RBFN: bounds, reachable subsets and the sampling of boundary conditions.

A query is ``q = [x0, y0, theta0, v0, delta0, xf, yf, thetaf]`` (paper Sec. "Input and Output
Representation"); the planner queries it in the ego frame (rear axle at the origin, heading 0),
so ``x0 = y0 = theta0 = 0``. The goal is described by three derived features:

* ``s``: an estimate of the path length to the goal [m], the chord length stretched by the
  bending of a smooth curve, ``s = chord * (1 + (phi^2 + (thetaf - phi)^2) / 12)`` with the chord
  direction ``phi = atan2(yf, xf)`` (exact to second order for a circular arc);
* ``phi``: the direction of the goal seen from the start [rad];
* ``thetaf``: the goal heading [rad].

The domain is ``v0 in [v_min, v_max]``, ``|delta0| <= delta_reach(v0)`` (steering limit and
lateral acceleration ``v0^2 tan(delta0) / l_wb <= a_lat_max``), ``s`` between the distance of a
jerk-limited full brake and of a jerk-limited full acceleration over the horizon (with a margin),
``|phi| <= phi_max``, ``|thetaf| <= thetaf_max`` (the reference's +-1.6 rad) and a turning
radius of the circle through start (tangent to the start heading) and goal not below the
vehicle's minimum turning radius ``l_wb / tan(delta_max)``.

Boundary conditions are sampled at random from a mixture on this domain: end poses of random,
nearly feasible rollouts of the vehicle model (dense over the reachable set; share
``rollout_fraction``), "road" goals (a goal on a circular road arc through the ego pose, a lateral
offset up to +-``road_offset_max`` and a heading deviation up to +-``road_heading_dev_max`` from
the road tangent, as the planner samples them; sharp arcs at low speed cover intersections) and
"broad" goals (``phi`` and ``thetaf`` uniform); road and broad goals are kept only where their
Hermite baseline stays near the combined-acceleration limit (``proxy_max``), as most goals
beyond it are infeasible. Rejected draws are redrawn, so every sample is in the domain.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams


@dataclass(frozen=True)
class Domain:
    """Bounds of the boundary conditions MP-RBFN is trained on (and may be queried on).

    Attributes
    ----------
    horizon : float
        Planning horizon T [s] (paper Table "Parameter set": 3 s).
    dt : float
        Step of the trajectory [s] (paper: 0.1 s; 31 states).
    vehicle : VehicleParams
        Limits of the ego vehicle (BMW 320i, the drivability checker's values).
    thetaf_max : float
        Largest |goal heading| [rad] (MP-RBFN reference grid: +-1.6).
    phi_max : float
        Largest |direction of the goal from the start| [rad] (covers a right-angle turn, pi/4,
        with room to spare).
    s_margin : float
        Relative margin [-] added inside the brake / acceleration path-length limits (goals
        right at the physical limits mostly fail to solve).
    road_fraction : float
        Share of "road" goals in the sampling mixture [-].
    road_offset_max : float
        Largest lateral offset of a road goal from the road centre [m] (planner: ~+-8 m).
    road_heading_dev_max : float
        Largest heading deviation of a road goal from the road tangent [rad] (planner: ~0.5).
    road_lat_acc_factor : float
        Road arcs bend at most ``factor * a_lat_max`` at the mean speed ``s / T`` [-].
    rollout_fraction : float
        Share of goals drawn as the end pose of a random, nearly feasible rollout of the vehicle
        model (random jerk-limited acceleration and steering profiles within the limits) [-];
        these are almost always feasible, so the data set covers the reachable set densely.
    proxy_max : float
        Road and broad goals are kept only if the combined-acceleration value of their Hermite
        baseline (:func:`riskplan.primitives.polynomial.hermite_baseline`) stays below this
        (1 is the limit; the baseline is not optimal, so a margin keeps feasible goals) [-].
    tol : float
        Slack [-] used by :meth:`contains` (relative on ``s``, absolute [rad] / [m] elsewhere).
    end_steering_zero : bool
        Rollout goals steer back to ``delta = 0`` by the end (within the steering-rate bound), as the
        OCP's ``delta(T) = 0`` of the MP-RBFN reference requires; affects sampling only.
    """

    horizon: float = 3.0
    dt: float = 0.1
    vehicle: VehicleParams = field(default_factory=lambda: BMW_320I)
    thetaf_max: float = 1.6
    phi_max: float = 1.2
    s_margin: float = 0.02
    road_fraction: float = 0.7
    road_offset_max: float = 8.5
    road_heading_dev_max: float = 0.55
    road_lat_acc_factor: float = 1.5
    rollout_fraction: float = 0.8
    proxy_max: float = 1.0
    tol: float = 1e-3
    end_steering_zero: bool = True

    @property
    def n_steps(self) -> int:
        """Number of intervals N (30); trajectories have N + 1 states."""
        return int(round(self.horizon / self.dt))

    @property
    def r_min(self) -> float:
        """Minimum turning radius l_wb / tan(delta_max) [m]."""
        return self.vehicle.wheelbase / np.tan(self.vehicle.delta_max)

    def to_dict(self) -> dict:
        """Plain dictionary (stored with data sets and checkpoints)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Domain:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["vehicle"] = VehicleParams(**d["vehicle"])
        return cls(**d)

    # ------------------------------------------------------------------ limits
    def delta_reach(self, v0: np.ndarray) -> np.ndarray:
        """Largest |delta0| [rad] at speed ``v0`` [m/s] (...): steering and lateral acceleration."""
        p = self.vehicle
        v0 = np.asarray(v0, dtype=float)
        with np.errstate(divide="ignore"):
            lat = np.arctan(p.a_lat_max * p.wheelbase / np.maximum(v0 * v0, 1e-12))
        return np.minimum(p.delta_max, lat)

    def _profile_distance(self, v0: np.ndarray, accelerate: bool) -> np.ndarray:
        """Path length [m] of a jerk-limited full acceleration (or brake) over the horizon (...).

        Full acceleration (``a_max * min(1, v_s / v)``) or full braking (``-a_max``) from the
        start, ramped to zero at the jerk limit so that the last step has zero acceleration
        (``u(T) = 0``); velocities stay in ``[v_min, v_max]``.
        """
        p = self.vehicle
        v = np.asarray(v0, dtype=float).copy()
        h = 0.01
        n = int(round(self.horizon / h))
        t_ramp = p.a_max / p.jerk_max
        t_end = self.horizon - self.dt
        dist = np.zeros_like(v)
        for i in range(n):
            t = (i + 0.5) * h
            scale = np.clip((t_end - t) / t_ramp, 0.0, 1.0)
            if accelerate:
                a = scale * p.a_max * p.v_switch / np.maximum(v, p.v_switch)
            else:
                a = -scale * p.a_max * np.ones_like(v)
            v_new = np.clip(v + a * h, p.v_min, p.v_max)
            dist += 0.5 * (v + v_new) * h
            v = v_new
        return dist

    def s_limits(self, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Path-length range (s_lo, s_hi) [m] of goals from speed ``v0`` [m/s] (...), margins included.

        Interpolated in a table over ``[v_min, v_max]`` (step 0.005 m/s, error below 1e-4 m) that
        is computed once per domain.
        """
        grid, lo_t, hi_t = _s_limit_table(self)
        v = np.clip(np.asarray(v0, dtype=float), self.vehicle.v_min, self.vehicle.v_max)
        return np.interp(v, grid, lo_t), np.interp(v, grid, hi_t)

    def s_limits_exact(self, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`s_limits` computed directly (no table)."""
        lo = self._profile_distance(v0, accelerate=False)
        hi = self._profile_distance(v0, accelerate=True)
        span = hi - lo
        return lo + self.s_margin * span, hi - self.s_margin * span

    # ------------------------------------------------------------------ features
    @staticmethod
    def goal_features(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Goal features (s [m], phi [rad], thetaf [rad]) of queries ``q`` (..., 8) in the start frame."""
        q = np.asarray(q, dtype=float)
        x0, y0, th0 = q[..., 0], q[..., 1], q[..., 2]
        dx, dy = q[..., 5] - x0, q[..., 6] - y0
        c, s_ = np.cos(th0), np.sin(th0)
        xf, yf = c * dx + s_ * dy, -s_ * dx + c * dy
        thf = q[..., 7] - th0
        chord = np.hypot(xf, yf)
        phi = np.where(chord > 1e-9, np.arctan2(yf, xf), 0.0)
        s = chord * (1.0 + (phi**2 + (thf - phi) ** 2) / 12.0)
        return s, phi, thf

    def turning_radius(self, q: np.ndarray) -> np.ndarray:
        """Radius [m] of the circle through start and goal tangent to the start heading (...)."""
        q = np.asarray(q, dtype=float)
        s, phi, _ = self.goal_features(q)
        chord = s / (1.0 + (phi**2 + (q[..., 7] - q[..., 2] - phi) ** 2) / 12.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = chord / (2.0 * np.abs(np.sin(phi)))
        return np.where(np.abs(np.sin(phi)) > 1e-12, r, np.inf)

    def contains(self, q: np.ndarray) -> np.ndarray:
        """In-domain mask of queries ``q`` (N, 8) -> (N,) bool (NaN rows are outside)."""
        q = np.asarray(q, dtype=float)
        p = self.vehicle
        v0, d0 = q[..., 3], q[..., 4]
        s, phi, thf = self.goal_features(q)
        v0c = np.clip(np.nan_to_num(v0), p.v_min, p.v_max)
        lo, hi = self.s_limits(v0c)
        with np.errstate(invalid="ignore", divide="ignore"):
            chord = s / (1.0 + (phi**2 + (thf - phi) ** 2) / 12.0)
            sin_phi = np.abs(np.sin(phi))
            # turning radius of the circle through start and goal: chord / (2 |sin phi|)
            ok = (v0 >= p.v_min - self.tol) & (v0 <= p.v_max + self.tol)
            ok &= np.abs(d0) <= self.delta_reach(v0c) + self.tol
            ok &= (s >= lo * (1 - self.tol) - self.tol) & (s <= hi * (1 + self.tol) + self.tol)
            ok &= np.abs(phi) <= self.phi_max + self.tol
            ok &= np.abs(thf) <= self.thetaf_max + self.tol
            ok &= chord >= 2.0 * sin_phi * self.r_min * (1 - self.tol)
        return ok & np.isfinite(q).all(-1)

    # ------------------------------------------------------------------ sampling
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` in-domain queries (n, 8) in the ego frame (x0 = y0 = theta0 = 0).

        Parameters
        ----------
        n : number of queries
        rng : numpy random generator (the only source of randomness)

        Returns
        -------
        (n, 8) float64 queries [0, 0, 0, v0, delta0, xf, yf, thetaf]
        """
        n_roll = int(rng.binomial(n, self.rollout_fraction))
        parts = []
        for count, draw in ((n_roll, self._draw_rollout), (n - n_roll, self._draw)):
            out = np.empty((0, 8))
            while len(out) < count:
                m = max(64, 2 * (count - len(out)))
                out = np.concatenate([out, draw(m, rng)])
            parts.append(out[:count])
        q = np.concatenate(parts)
        return q[rng.permutation(n)]

    def _draw_rollout(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """End poses of random rollouts with jerk-, rate- and ellipse-limited controls (m', 8)."""
        from riskplan.vehicle.limits import available_acceleration, lateral_acceleration
        from riskplan.vehicle.model import rollout

        p = self.vehicle
        n, dt = self.n_steps, self.dt
        v0 = rng.uniform(p.v_min, p.v_max, m)
        d0 = rng.uniform(-1.0, 1.0, m) * self.delta_reach(v0)
        t = np.arange(n) * dt
        # acceleration: piecewise linear through random knots, then jerk-limited
        knots_t = np.linspace(0.0, self.horizon - dt, 4)
        a_knots = rng.uniform(-1.0, 1.0, (m, 4)) * p.a_max * rng.uniform(0.2, 1.0, (m, 1))
        a_cmd = np.stack([np.interp(t, knots_t, k) for k in a_knots])
        # steering: random targets at random knots, followed at a random rate <= v_delta_max
        d_knots = rng.uniform(-1.0, 1.0, (m, 4)) * p.delta_max * rng.uniform(0.1, 1.0, (m, 1))
        rate = p.v_delta_max * rng.uniform(0.3, 1.0, (m, 1))
        d_target = np.stack([np.interp(t, knots_t, k) for k in d_knots])
        v = v0.copy()
        d = d0.copy()
        a_prev = a_cmd[:, 0]
        ctl = np.zeros((m, n, 2))
        for k in range(n - 1):
            vd = np.clip((d_target[:, k] - d) / dt, -rate[:, 0], rate[:, 0])
            d_new = d + vd * dt
            # keep the lateral acceleration inside the reach at the current speed
            lim = self.delta_reach(v) * 0.97
            if self.end_steering_zero:  # stay where delta can still return to 0 by the last control
                lim = np.minimum(lim, 0.97 * p.v_delta_max * dt * (n - 2 - k))
            d_new = np.clip(d_new, -lim, lim)
            vd = (d_new - d) / dt
            a = np.clip(a_cmd[:, k], a_prev - p.jerk_max * dt, a_prev + p.jerk_max * dt)
            lat = np.minimum((lateral_acceleration(v, d, p) / p.a_lat_max) ** 2, 1.0)
            room = np.sqrt(np.maximum(1.0 - lat, 0.0)) * 0.98
            a = np.clip(a, -p.a_max * room, available_acceleration(v, p) * room)
            a = np.clip(a, (p.v_min - v) / dt, (p.v_max - v) / dt)
            ctl[:, k] = np.stack([a, vd], -1)
            v = v + a * dt
            d = d + vd * dt
            a_prev = a
        x0 = np.stack([np.zeros(m), np.zeros(m), v0, d0, np.zeros(m)], -1)
        states = rollout(x0, ctl, dt, p)
        end = states[:, -1]
        z = np.zeros(m)
        q = np.stack([z, z, z, v0, d0, end[:, 0], end[:, 1], end[:, 4]], -1)
        return q[self.contains(q)]

    def _draw(self, m: int, rng: np.random.Generator) -> np.ndarray:
        p = self.vehicle
        v0 = rng.uniform(p.v_min, p.v_max, m)
        dr = self.delta_reach(v0)
        d0 = rng.uniform(-1.0, 1.0, m) * dr
        lo, hi = self.s_limits(v0)
        s = rng.uniform(lo, hi)
        road = rng.uniform(size=m) < self.road_fraction
        # road goals: arc of curvature kappa through the ego pose, offset d, heading deviation
        v_mean = np.maximum(s / self.horizon, 1.0)
        th_road_max = np.minimum(self.thetaf_max,
                                 self.road_lat_acc_factor * p.a_lat_max * s / v_mean**2)
        th_road = rng.uniform(-1.0, 1.0, m) * th_road_max
        kappa = np.where(s > 1e-9, th_road / np.maximum(s, 1e-9), 0.0)
        small = np.abs(th_road) < 1e-9
        safe_k = np.where(small, 1.0, kappa)
        xc = np.where(small, s, np.sin(th_road) / safe_k)
        yc = np.where(small, 0.0, (1.0 - np.cos(th_road)) / safe_k)
        off = rng.uniform(-1.0, 1.0, m) * self.road_offset_max
        xr = xc - np.sin(th_road) * off
        yr = yc + np.cos(th_road) * off
        thr = th_road + rng.uniform(-1.0, 1.0, m) * self.road_heading_dev_max
        # broad goals: chord direction and heading uniform, chord from the path length
        phi_b = rng.uniform(-1.0, 1.0, m) * self.phi_max
        thb = rng.uniform(-1.0, 1.0, m) * self.thetaf_max
        chord = s / (1.0 + (phi_b**2 + (thb - phi_b) ** 2) / 12.0)
        xb, yb = chord * np.cos(phi_b), chord * np.sin(phi_b)
        xf = np.where(road, xr, xb)
        yf = np.where(road, yr, yb)
        thf = np.where(road, thr, thb)
        z = np.zeros(m)
        q = np.stack([z, z, z, v0, d0, xf, yf, thf], -1)
        q = q[self.contains(q)]
        return q[self.baseline_proxy(q) <= self.proxy_max]

    def baseline_proxy(self, q: np.ndarray) -> np.ndarray:
        """Peak combined-acceleration value (1 = at the limit) of the Hermite baseline (B,)."""
        from riskplan.primitives.polynomial import hermite_baseline
        from riskplan.vehicle.limits import combined_acceleration

        b = hermite_baseline(q, self.horizon, self.n_steps, self.vehicle)
        a = np.diff(b[..., 2], axis=1) / self.dt
        c = combined_acceleration(b[:, :-1, 2], b[:, :-1, 3], a, self.vehicle) + 1.0
        return c.max(1) if len(q) else np.zeros(0)


@lru_cache(maxsize=16)
def _s_limit_table(domain: Domain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = domain.vehicle
    n = int(round((p.v_max - p.v_min) / 0.005)) + 1
    grid = np.linspace(p.v_min, p.v_max, n)
    lo, hi = domain.s_limits_exact(grid)
    return grid, lo, hi


def mirror(q: np.ndarray, states: np.ndarray | None = None, controls: np.ndarray | None = None):
    """Mirror image about the x axis (negate y, theta, delta and their rates).

    Parameters
    ----------
    q : (..., 8) queries; states : (..., N + 1, 5) or None; controls : (..., N, 2) or None

    Returns
    -------
    tuple (q, states, controls) mirrored (None stays None)
    """
    q = np.array(q, dtype=float, copy=True)
    q[..., [1, 2, 4, 6, 7]] *= -1.0
    if states is not None:
        states = np.array(states, dtype=float, copy=True)
        states[..., [1, 3, 4]] *= -1.0
    if controls is not None:
        controls = np.array(controls, dtype=float, copy=True)
        controls[..., 1] *= -1.0
    return q, states, controls


DEFAULT_DOMAIN = Domain()
"""The training domain of the shipped model."""
