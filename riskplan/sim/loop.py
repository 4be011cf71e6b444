"""Closed loop: observe -> plan -> advance -> judge.

Execution model: the ego moves to the planned state one step ahead (perfect tracking, as
CommonRoad solutions and Frenetix do), so a planner whose states are dynamically inconsistent
shows up in the feasibility check of the driven trajectory.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from riskplan.scenario.model import Scenario
from riskplan.sim.judge import GoalTracker, judge_step
from riskplan.types import Observation, Planner, PlanResult
from riskplan.vehicle.params import BMW_320I, VehicleParams


@dataclass(frozen=True)
class SimConfig:
    """Closed-loop settings.

    Attributes
    ----------
    horizon_steps : prediction steps handed to the planner (paper Table "Parameter set": T = 3 s
        at dt = 0.1 s)
    replan_every : plan every this many steps, replaying the stored plan in between (1 = every
        step; Frenetix's default is 3)
    check_feasibility : run the drivability checker's feasibility check on the driven trajectory
    start_tolerance : largest allowed gap between the observed state and a plan's first state
    """

    horizon_steps: int = 30
    replan_every: int = 1
    check_feasibility: bool = True
    start_tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.horizon_steps < 1 or self.replan_every < 1:
            bad = "replan_every (--replan-every)" if self.replan_every < 1 else "horizon_steps"
            value = self.replan_every if self.replan_every < 1 else self.horizon_steps
            raise ValueError(f"{bad} must be >= 1 step, got {value}")


@dataclass
class RunResult:
    """Everything a run produced (struct of arrays over the driven steps).

    Attributes
    ----------
    scenario, planner, predictor : names
    outcome : one of riskplan.sim.judge.OUTCOMES; detail : why
    states : (K + 1, 5) driven states; controls : (K, 2) driven controls
    plan_times : (C,) seconds per planning call
    stage_times : per-stage seconds, each (C,)
    statuses : status string per planning call
    fallbacks : number of calls that returned the planner's fallback
    feasible : drivability-checker verdict on the driven trajectory (None if not checked)
    feasibility_detail : the checker's reason
    plans : (C, N + 1, 5) the planned states of each call (for rendering), time step of each in plan_steps
    predict_times : (C,) seconds per predictor call (not part of plan_times)
    prepare_s : seconds the predictor's per-scenario preparation took (e.g. WaleNet: computing or
        loading the scenario's cached predictions)
    """

    scenario: str
    planner: str
    predictor: str
    outcome: str
    detail: str
    states: np.ndarray
    controls: np.ndarray
    dt: float
    plan_times: np.ndarray
    stage_times: dict[str, np.ndarray] = field(default_factory=dict)
    counts: dict[str, np.ndarray] = field(default_factory=dict)
    statuses: list[str] = field(default_factory=list)
    fallbacks: int = 0
    feasible: bool | None = None
    feasibility_detail: str = ""
    plans: np.ndarray | None = None
    plan_steps: np.ndarray | None = None
    notes: tuple[str, ...] = ()
    predict_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    prepare_s: float = 0.0

    @property
    def steps(self) -> int:
        return int(self.states.shape[0] - 1)


def _check_plan(result: PlanResult, state: np.ndarray, dt: float, tol: float) -> str | None:
    """Reason the plan cannot be executed, or None."""
    if not isinstance(result, PlanResult):
        return f"planner returned {type(result).__name__}, not a PlanResult"
    traj = result.trajectory
    if traj.states.ndim != 2 or traj.n_steps < 1:
        return f"planned states have shape {traj.states.shape}, need (N + 1, 5) with N >= 1"
    if abs(traj.dt - dt) > 1e-9:
        return f"planned dt {traj.dt} differs from the scenario's {dt}"
    if np.max(np.abs(traj.states[0] - state)) > tol:
        return "the plan does not start at the observed ego state"
    return None


def simulate(scenario: Scenario, planner: Planner, predictor, config: SimConfig = SimConfig(),
             params: VehicleParams = BMW_320I, progress=None) -> RunResult:
    """Run ``planner`` in closed loop on ``scenario`` and judge it.

    A planner or predictor exception, a non-finite prediction or an unexecutable plan ends the run
    with outcome ``invalid``; it never propagates. A predictor with a ``prepare(scenario)`` method
    (WaleNet) gets it called once before the loop; predictor time is recorded apart from planning
    time. ``progress`` (optional) is called with the time step after every step.
    """
    dt = scenario.dt
    state = scenario.ego_initial.copy()
    states, controls = [state], []
    plan_times: list[float] = []
    stage: dict[str, list[float]] = {}
    counts: dict[str, list[int]] = {}
    statuses: list[str] = []
    plans, plan_steps = [], []
    fallbacks = 0
    tracker = GoalTracker()
    plan: PlanResult | None = None
    plan_k = 0
    outcome, detail = "time_limit", "not reached"
    predict_times: list[float] = []
    prepare_s = 0.0
    pname = getattr(predictor, "name", type(predictor).__name__)

    def finish(outcome, detail):
        res = _finish(scenario, planner, predictor, outcome, detail, states, controls, dt, plan_times, stage,
                      counts, statuses, fallbacks, plans, plan_steps, config)
        res.predict_times, res.prepare_s = np.asarray(predict_times), prepare_s
        return res

    if hasattr(predictor, "prepare"):
        t0 = time.perf_counter()
        try:
            predictor.prepare(scenario)
        except Exception as exc:
            return finish("invalid", f"predictor {pname} prepare raised {type(exc).__name__}: {exc}")
        prepare_s = time.perf_counter() - t0
    try:
        planner.reset(scenario)
    except Exception as exc:
        return finish("invalid", f"planner reset raised {type(exc).__name__}: {exc}")
    for k in range(scenario.max_steps + 1):
        verdict = judge_step(scenario, state, k, tracker, params.rear_axle_to_center)
        if verdict is not None:
            outcome, detail = verdict
            break
        i = k - plan_k
        if plan is None or i >= config.replan_every or i >= plan.trajectory.n_steps:
            t0 = time.perf_counter()
            try:
                pred = predictor.predict(scenario.obstacles, k, config.horizon_steps, dt)
            except Exception as exc:
                outcome, detail = "invalid", f"predictor {pname} raised {type(exc).__name__}: {exc} at step {k}"
                break
            predict_times.append(time.perf_counter() - t0)
            if not (np.isfinite(pred.xy).all() and np.isfinite(pred.cov).all() and np.isfinite(pred.heading).all()):
                bad = pred.ids[~(np.isfinite(pred.xy).all(axis=(1, 2)) & np.isfinite(pred.cov).all(axis=(1, 2, 3)))]
                outcome, detail = "invalid", (f"predictor {pname} returned a non-finite prediction at step {k} "
                                              f"(obstacles {', '.join(map(str, bad.tolist())) or '?'})")
                break
            obs = Observation(k, state.copy(), pred, scenario.road, dt)
            t0 = time.perf_counter()
            try:
                result = planner.plan(obs)
            except Exception as exc:
                tb = traceback.extract_tb(exc.__traceback__)[-1]
                outcome = "invalid"
                detail = f"planner raised {type(exc).__name__}: {exc} ({tb.filename.split('/')[-1]}:{tb.lineno})"
                break
            plan_times.append(time.perf_counter() - t0)
            reason = _check_plan(result, state, dt, config.start_tolerance)
            if reason is not None:
                outcome, detail = "invalid", reason
                break
            plan, plan_k, i = result, k, 0
            statuses.append(result.status)
            fallbacks += int(result.fallback)
            for key, val in result.timings.items():
                stage.setdefault(key, []).append(val)
            for key, val in result.counts.items():
                counts.setdefault(key, []).append(val)
            plans.append(result.trajectory.states)
            plan_steps.append(k)
        nxt = plan.trajectory.states[i + 1]
        if not np.all(np.isfinite(nxt)):
            outcome, detail = "invalid", f"non-finite planned state at step {k + 1}"
            break
        controls.append(plan.trajectory.controls[i])
        state = nxt.copy()
        states.append(state)
        if progress is not None:
            progress(k)
    return finish(outcome, detail)


def _finish(scenario, planner, predictor, outcome, detail, states, controls, dt, plan_times, stage, counts,
            statuses, fallbacks, plans, plan_steps, config) -> RunResult:
    states_arr = np.asarray(states, dtype=float).reshape(-1, 5)
    controls_arr = np.asarray(controls, dtype=float).reshape(-1, 2)
    feasible, fdetail = None, "not checked"
    if config.check_feasibility and outcome != "invalid":
        feasible, fdetail = scenario.judge.feasible(states_arr, dt, controls_arr)
    n = max((len(p) for p in plans), default=0)
    plans_arr = None
    if plans:
        plans_arr = np.full((len(plans), n, 5), np.nan)
        for j, p in enumerate(plans):
            plans_arr[j, : len(p)] = p
    return RunResult(
        scenario=scenario.scenario_id, planner=getattr(planner, "name", type(planner).__name__),
        predictor=getattr(predictor, "name", type(predictor).__name__), outcome=outcome, detail=detail,
        states=states_arr, controls=controls_arr, dt=dt, plan_times=np.asarray(plan_times),
        stage_times={k: np.asarray(v) for k, v in stage.items()},
        counts={k: np.asarray(v) for k, v in counts.items()}, statuses=statuses, fallbacks=fallbacks,
        feasible=feasible, feasibility_detail=fdetail, plans=plans_arr,
        plan_steps=np.asarray(plan_steps, dtype=int), notes=scenario.notes)
