"""Fallback manoeuvres: what a planner returns when no candidate is acceptable.

:func:`braking_trajectory` brakes along the path (or a laterally shifted copy of it).
:func:`choose_fallback` picks, from a family of such manoeuvres (several braking profiles, keeping
the current lateral position, returning to the reference path or changing to a neighbouring
lane) plus any extra trajectories the planner offers (the lowest-risk network primitives), the
one with the lowest exact collision probability among those that keep clear of the road
boundary, and says which and why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskplan.planning.tracking import longitudinal_room_batch, pure_pursuit_steering_rate_batch
from riskplan.types import Trajectory
from riskplan.vehicle.model import rk4_step
from riskplan.vehicle.params import BMW_320I, VehicleParams


def braking_trajectory(ego: np.ndarray, road, dt: float, n_steps: int, decel: float = 8.0,
                       params: VehicleParams = BMW_320I, lateral_offset: float = 0.0) -> Trajectory:
    """Brake at ``decel`` [m/s^2] to standstill while pure pursuit keeps the reference path
    (shifted ``lateral_offset`` [m] to the left).

    Controls are clipped to the vehicle limits (steering rate, combined acceleration), so the
    result is executable by the model.
    """
    return along_path_trajectory(ego, road, dt, n_steps, -decel, params, lateral_offset)


def along_path_trajectory(ego: np.ndarray, road, dt: float, n_steps: int, accel: float,
                          params: VehicleParams = BMW_320I, lateral_offset: float = 0.0) -> Trajectory:
    """Follow the reference path (shifted ``lateral_offset`` [m] to the left) by pure pursuit with
    a constant longitudinal acceleration ``accel`` [m/s^2]: below 0 brake to standstill, 0 hold the
    speed, above 0 gain speed up to the path's reference velocity.

    Controls are clipped to the vehicle limits (steering rate, combined acceleration), so the
    result is executable by the model.
    """
    states, controls = along_path_batch(ego, road, dt, n_steps, np.array([accel]), np.array([lateral_offset]),
                                        params)
    return Trajectory(states[0], controls[0], dt)


def along_path_batch(ego: np.ndarray, road, dt: float, n_steps: int, accels: np.ndarray, offsets: np.ndarray,
                     params: VehicleParams = BMW_320I) -> tuple[np.ndarray, np.ndarray]:
    """:func:`along_path_trajectory` for K (acceleration, lateral offset) pairs at once.

    Returns
    -------
    states : (K, n_steps + 1, 5); controls : (K, n_steps, 2)
    """
    accels = np.asarray(accels, dtype=float)
    offsets = np.asarray(offsets, dtype=float)
    k = accels.shape[0]
    state = np.repeat(np.asarray(ego, dtype=float)[None], k, axis=0)
    states = np.empty((k, n_steps + 1, 5))
    controls = np.empty((k, n_steps, 2))
    states[:, 0] = state
    brake = accels < 0
    for i in range(n_steps):
        v = state[:, 2]
        s = road.project(state[:, :2])[0]
        v_delta = pure_pursuit_steering_rate_batch(state, road, s, params=params, lateral_offset=offsets)
        room = params.a_max * longitudinal_room_batch(state, params)
        v_ref = road.velocity_at(s)
        a = np.where(brake, -np.minimum(np.minimum(-accels, room), v / dt),
                     np.minimum(np.minimum(accels, room), np.maximum(v_ref - v, 0.0) / dt))
        u = np.stack([a, v_delta], -1)
        nxt = rk4_step(state, u, dt, params)
        nxt[:, 2] = np.maximum(nxt[:, 2], 0.0)
        states[:, i + 1] = nxt
        controls[:, i] = u
        state = nxt
    return states, controls


@dataclass(frozen=True)
class FallbackConfig:
    """The family of fallback manoeuvres (ours; the paper has no fallback).

    Attributes
    ----------
    decels : braking decelerations [m/s^2], strongest first (the first is the tie-break winner)
    accels : longitudinal accelerations [m/s^2] >= 0 of the options that keep going along the path
        (0 holds the speed, > 0 regains the reference velocity), after the braking ones: braking
        in front of traffic that keeps its speed, or inside a sharp turn, is not always safest
    lane_width : lateral shift of the lane-change options [m] (one lane to the left / right,
        offered where the road's lateral bounds leave room for the vehicle)
    primitives : lowest-risk network primitives offered besides the braking manoeuvres
    primitive_rollout : how the hybrid planner (which refines, so executes vehicle-model
        trajectories) turns a primitive into an option: "tracked" (ours, default), the vehicle
        model tracking the primitive with controls clipped to the limits
        (:func:`riskplan.planning.tracking.track_states`); or "open-loop", driven by the
        primitive's finite-difference controls and dropped where those break a limit (before
        2026-12-24: their steering rate broke the limit in most cycles, so the family had no
        primitive at all). Also the candidates whose refinement failed are offered (tracked),
        before the lowest-risk ones, with "tracked"
    tie_tol : options whose probability is within this of the lowest count as equally safe; the
        first of them in family order (braking, strongest first, then primitives) is taken
    late_contact_s : an option whose first contact with the road boundary is later than the time
        the strongest braking needs to stop from the current speed plus this margin [s] counts as
        clear (the planner replans long before it and can still stop); < 0 counts only options
        that never touch
    early_contact_s : where no option clear of the road boundary (as ``late_contact_s`` says)
        has a collision probability at or below the planner's P_coll,max, options whose first
        contact is at least this far ahead [s] count as clear too (ours; the planner's own rule
        for its candidates, ``boundary_min_contact``: it replans long before the contact; before
        2026-12-24 a braking manoeuvre certain to hit a vehicle won over a primitive touching the
        boundary 1.9 s ahead); < 0: off
    switch_margin : in the hybrid planner's degraded mode (no candidate below P_coll,max) a braking
        manoeuvre replaces the selected candidate only if its collision probability is lower by
        more than this (ours: a hard brake that is barely safer invites a rear-end collision with
        traffic the prediction expects to keep its speed)
    acceptable_by_cost : outside the degraded mode, where several options clear of the road
        boundary are at or below the planner's P_coll,max, the one with the lowest planner cost
        (the paper's table, its collision term included) wins instead of the lowest probability
        (ours, off by default: the paper ranks acceptable candidates by cost; with the lowest
        probability the strongest braking wins every tie near 0)
    """

    decels: tuple[float, ...] = (8.0, 5.0, 2.5)
    accels: tuple[float, ...] = (0.0, 1.0)
    lane_width: float = 3.5
    primitives: int = 5
    primitive_rollout: str = "tracked"
    tie_tol: float = 1e-4
    late_contact_s: float = 1.0
    early_contact_s: float = 1.0
    switch_margin: float = 0.02
    acceptable_by_cost: bool = False

    def __post_init__(self) -> None:
        if not self.decels or min(self.decels) < 0 or self.lane_width <= 0 or self.primitives < 0 \
                or self.tie_tol < 0 or min(self.accels, default=0.0) < 0 \
                or self.switch_margin < 0 or self.primitive_rollout not in ("tracked", "open-loop"):
            raise ValueError("FallbackConfig needs decels >= 0 (at least one), lane_width > 0, "
                             "primitives >= 0, tie_tol >= 0, accels >= 0, switch_margin >= 0, "
                             "primitive_rollout 'tracked' or 'open-loop'")


@dataclass
class FallbackChoice:
    """The chosen fallback and why.

    Attributes
    ----------
    trajectory : the chosen manoeuvre
    name : its name, e.g. "brake 8.0 m/s^2, keep position" or "primitive #3"
    p_coll : its exact trajectory collision probability
    clear : whether it keeps clear of the road boundary over the whole horizon
    n_options : manoeuvres considered; n_touching : of them, those touching the road boundary
    reason : one line (used in PlanResult.status)
    """

    trajectory: Trajectory
    name: str
    p_coll: float
    clear: bool
    n_options: int
    n_touching: int
    reason: str


def fallback_family(ego: np.ndarray, road, dt: float, n_steps: int, config: FallbackConfig = FallbackConfig(),
                    params: VehicleParams = BMW_320I) -> list[tuple[str, Trajectory]]:
    """Manoeuvres along the path: every deceleration of ``config`` (then every acceleration of
    ``config.accels``) while keeping the current lateral position, returning to the reference path
    (where that differs by > 0.3 m) and changing one lane left / right (where the road bounds at the
    ego leave room), in that order."""
    ego = np.asarray(ego, dtype=float)
    s0, d0 = road.project(ego[None, :2])
    s0, d0 = float(s0[0]), float(d0[0])
    lo, hi = road.lateral_bounds(np.array([s0, s0 + 15.0]), margin=0.5 * params.width)
    targets = [(d0, "keep position")]
    if abs(d0) > 0.3:
        targets.append((0.0, "to the reference path"))
    for sign, side in ((1.0, "left"), (-1.0, "right")):
        d = d0 + sign * config.lane_width
        if np.all(lo <= d) and np.all(d <= hi):
            targets.append((d, f"lane change {side}"))
    names, accels, offsets = [], [], []
    for decel in config.decels:
        for d, label in targets:
            names.append(f"brake {decel:.1f} m/s^2, {label}")
            accels.append(-decel)
            offsets.append(d)
    for acc in config.accels:
        name = "hold speed" if acc == 0 else f"accelerate {acc:.1f} m/s^2"
        for d, label in targets:
            names.append(f"{name}, {label}")
            accels.append(acc)
            offsets.append(d)
    states, controls = along_path_batch(ego, road, dt, n_steps, np.array(accels), np.array(offsets), params)
    return [(n, Trajectory(states[i], controls[i], dt)) for i, n in enumerate(names)]


def choose_fallback(options: list[tuple[str, Trajectory]], p_coll: np.ndarray, first_contact: np.ndarray,
                    tie_tol: float = 1e-4, late_contact: int = 0, cost: np.ndarray | None = None,
                    p_accept: float | None = None, early_contact: int = 0,
                    p_safe: float | None = None) -> tuple[int, str]:
    """Index of the safest option and why.

    Among the options clear of the road boundary (``first_contact < 0``, or at least
    ``late_contact`` > 0 steps ahead) the one with the lowest ``p_coll``; options within
    ``tie_tol`` of it are equally safe and the first in list order wins. Where every option
    touches the boundary earlier, the latest first contact wins (then the lowest probability).
    Given ``cost`` and ``p_accept``, the clear options with ``p_coll <= p_accept`` are ranked by
    ``cost`` instead (lowest wins), where there is at least one. Given ``early_contact`` > 0 and
    ``p_safe``, where no clear option has ``p_coll <= p_safe``, the options touching the boundary
    ``early_contact`` steps ahead or later count as clear too.

    Parameters
    ----------
    options : (name, trajectory) pairs
    p_coll : (K,) exact trajectory collision probabilities
    first_contact : (K,) first step touching the road boundary, -1 where clear
    cost : (K,) planner cost of the options; p_accept : the acceptable probability (P_coll,max)
    """
    p = np.asarray(p_coll, dtype=float)
    fc = np.asarray(first_contact)
    clear = (fc < 0) | ((fc >= late_contact) if late_contact > 0 else False)
    widened = ""
    if early_contact > 0 and p_safe is not None and not (clear & (p <= p_safe)).any():
        wide = clear | (fc >= early_contact)
        if wide.any() and (not clear.any() or p[wide].min() < p[clear].min() - tie_tol):
            clear = wide
            widened = (f"; none of those clear of it at or below P = {p_safe:g}: options touching it "
                       f"{early_contact} steps ahead or later count")
    if cost is not None and p_accept is not None:
        ok = clear & (p <= p_accept)
        if ok.any():
            c = np.where(ok, np.asarray(cost, dtype=float), np.inf)
            idx = int(np.argmin(c))
            return idx, (f"lowest cost of the {int(ok.sum())} options clear of the road boundary at or "
                         f"below P_coll,max = {p_accept:g}")
    if clear.any():
        p_min = p[clear].min()
        idx = int(np.flatnonzero(clear & (p <= p_min + tie_tol))[0])
        late = f" (or touching it {late_contact} steps ahead or later)" if late_contact > 0 else ""
        why = (f"lowest collision probability of the {int(clear.sum())} options clear of the road "
               f"boundary{late}{widened}")
    else:
        latest = fc.max()
        cand = np.flatnonzero(fc == latest)
        idx = int(cand[np.argmin(p[cand])])
        why = f"every option touches the road boundary; this one latest (step {int(latest)})"
    return idx, why


def risk_checked_fallback(ego: np.ndarray, road, dt: float, n_steps: int, risk_fn, contact_fn,
                          extra: list[tuple[str, Trajectory]] = (), config: FallbackConfig = FallbackConfig(),
                          params: VehicleParams = BMW_320I, first: tuple[str, Trajectory] | None = None,
                          first_margin: float = 0.0, cost_fn=None, p_accept: float | None = None,
                          p_safe: float | None = None) -> FallbackChoice:
    """Build the family, evaluate it and choose (see :func:`choose_fallback`).

    Parameters
    ----------
    risk_fn : (K, N + 1, 5) states -> (K,) exact trajectory collision probability
    contact_fn : (N + 1, 5) states -> first step touching the road boundary, or -1
    extra : further (name, trajectory) options, after the braking ones (e.g. network primitives)
    first : an option placed before the family (the planner's own selected trajectory in its
        degraded mode); it wins unless another option is safer by more than ``first_margin``
    cost_fn, p_accept : with ``config.acceptable_by_cost`` and no ``first``: (K, N + 1, 5) states
        and (K,) probabilities -> (K,) planner cost, and P_coll,max (see :func:`choose_fallback`)
    p_safe : P_coll,max of ``config.early_contact_s`` (None: that rule is off)
    """
    options = ([first] if first is not None else []) + fallback_family(ego, road, dt, n_steps, config, params) \
        + list(extra)
    states = np.stack([t.states for _, t in options])
    p = np.asarray(risk_fn(states), dtype=float)
    fc = np.array([contact_fn(t.states) for _, t in options])
    p_rank = p.copy()
    if first is not None:
        p_rank[0] -= first_margin  # the planner's own trajectory is kept unless clearly riskier
    late = 0
    if config.late_contact_s >= 0:
        late = int(np.ceil((float(ego[2]) / max(config.decels) + config.late_contact_s) / dt - 1e-9))
        late = late if late <= n_steps else 0
    cost = None
    if config.acceptable_by_cost and first is None and cost_fn is not None and p_accept is not None:
        cost = np.asarray(cost_fn(states, p), dtype=float)
    early = int(np.ceil(config.early_contact_s / dt - 1e-9)) if config.early_contact_s >= 0 else 0
    idx, why = choose_fallback(options, p_rank, fc, config.tie_tol, late, cost, p_accept,
                               early_contact=early, p_safe=p_safe)
    name, traj = options[idx]
    n_touch = int((fc >= 0).sum())
    reason = f"{name} (P = {p[idx]:.2e}; {why}; {len(options)} options, {n_touch} touch the boundary)"
    return FallbackChoice(traj, name, float(p[idx]), bool(fc[idx] < 0), len(options), n_touch, reason)
