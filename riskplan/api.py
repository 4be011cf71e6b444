"""Library API: drive a riskplan planner from your own loop on CommonRoad objects in memory.

Example (see ``examples/plan_loop.py``)::

    from riskplan.api import RiskPlanner
    planner = RiskPlanner("hybrid")                      # model + acados solver: once
    problem = planner.load(cr_scenario, planning_problem) # no file needed
    state, k = problem.initial_state, 0
    result = planner.plan(problem, state, k)              # one planning cycle
    cr_states = planner.to_commonroad(result.trajectory.states, time_step0=k)

Conventions: the planner's states are ``[x, y, v, delta, theta]`` with (x, y) at the **rear
axle**; CommonRoad states carry the position at the **vehicle centre**. :meth:`RiskPlanner.to_commonroad`
and :func:`from_commonroad` convert with the checker's BMW 320i ``b`` (CoG to rear axle).

Heavy set-up (loading the MP-RBFN model, generating and compiling the acados solver) happens in
the constructor, once; :meth:`RiskPlanner.load` then builds the light per-scenario inputs (road
model, obstacles, judge) and :meth:`RiskPlanner.plan` reuses the same planner across scenarios.
Torch's process-wide thread count is changed only when ``torch_threads`` is given.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from riskplan.scenario.model import Scenario
from riskplan.types import Observation, PlanResult
from riskplan.vehicle.params import BMW_320I, VehicleParams

__all__ = ["RiskPlanner", "from_commonroad", "to_commonroad"]


def to_commonroad(states: np.ndarray, time_step0: int = 0, params: VehicleParams = BMW_320I) -> list:
    """Planner states (K, 5) (rear axle) -> K CommonRoad ``KSState`` (centre position, steering
    angle, velocity, orientation, time steps from ``time_step0``)."""
    from riskplan.scenario.cr_solution import to_commonroad_states

    return to_commonroad_states(states, params, time_step0)


def from_commonroad(cr_states, params: VehicleParams = BMW_320I) -> np.ndarray:
    """CommonRoad states (centre position) -> planner states (K, 5) (rear axle); a single state
    gives shape (5,)."""
    from riskplan.scenario.cr_solution import from_commonroad_states

    single = not isinstance(cr_states, list | tuple)
    out = from_commonroad_states([cr_states] if single else cr_states, params)
    return out[0] if single else out


class RiskPlanner:
    """A planner built once, usable on many scenarios.

    Parameters
    ----------
    planner : planner name (``riskplan.planning.registry.planner_names()``: hybrid, rbfn-only, mpc-only,
        frenetix, follow and the hybrid variants)
    predictor : obstacle predictor name (``riskplan.scenario.prediction.PREDICTORS``: ground-truth,
        ground-truth-growing, constant-velocity, wale-net)
    settings : a :class:`riskplan.config_io.Settings` (e.g. from ``load_settings("my.yaml")``), or
        None for the defaults
    torch_threads : if given, ``torch.set_num_threads(torch_threads)`` (process-wide) for the
        network's inference; None leaves torch's setting alone
    horizon_steps : prediction horizon handed to the planner [steps] (30 = 3 s at 0.1 s)
    """

    def __init__(self, planner: str = "hybrid", predictor: str = "ground-truth", settings=None,
                 torch_threads: int | None = None, horizon_steps: int = 30) -> None:
        from riskplan.config_io import Settings

        self.settings = settings or Settings()
        self.name = planner
        cfg = self.settings.planner_config(planner)
        if hasattr(cfg, "torch_threads"):
            cfg = dataclasses.replace(cfg, torch_threads=int(torch_threads or 0))
        from riskplan.config_io import _planner_table

        self.planner = _planner_table()[planner][1](cfg)
        self.predictor = self.settings.build_predictor(predictor)
        self.horizon_steps = int(horizon_steps)
        self._current: Scenario | None = None

    def load(self, scenario, planning_problem=None) -> Scenario:
        """The planner's inputs for one scenario: a CommonRoad ``Scenario`` object with its
        ``PlanningProblem`` (or ``PlanningProblemSet``), or a path to a CommonRoad XML file.

        Raises ``riskplan.scenario.ScenarioError`` (one line) for an unusable scenario.
        """
        from riskplan.scenario.commonroad_io import load_scenario

        sc = load_scenario(scenario, config=self.settings.road_config(), planning_problem=planning_problem)
        self.planner.reset(sc)
        self._current = sc
        return sc

    def observe(self, scenario: Scenario, state: np.ndarray, time_step: int) -> Observation:
        """The observation at ``time_step`` for the ego ``state`` (5,) (rear axle)."""
        preds = self.predictor.predict(scenario.obstacles, int(time_step), self.horizon_steps, scenario.dt)
        return Observation(int(time_step), np.asarray(state, dtype=float).copy(), preds, scenario.road, scenario.dt)

    def plan(self, scenario: Scenario, state: np.ndarray, time_step: int) -> PlanResult:
        """One planning cycle from the ego ``state`` (5,) [x, y, v, delta, theta] (rear axle) at
        ``time_step``; returns the plan (``result.trajectory.states`` (N + 1, 5), controls (N, 2))."""
        if scenario is not self._current:
            self.planner.reset(scenario)
            self._current = scenario
        return self.planner.plan(self.observe(scenario, state, time_step))

    def judge(self, scenario: Scenario, state: np.ndarray, time_step: int) -> str | None:
        """'collision: ...' / 'success: ...' when the ego ``state`` at ``time_step`` ends the run, else None."""
        from riskplan.sim.judge import GoalTracker, judge_step

        verdict = judge_step(scenario, np.asarray(state, float), int(time_step), GoalTracker(),
                             BMW_320I.rear_axle_to_center)
        return None if verdict is None else f"{verdict[0]}: {verdict[1]}"

    @staticmethod
    def to_commonroad(states: np.ndarray, time_step0: int = 0) -> list:
        """See :func:`to_commonroad`."""
        return to_commonroad(states, time_step0)
