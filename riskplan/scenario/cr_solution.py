"""CommonRoad solutions: the driven trajectory as a CommonRoad solution file, the official
solution checker's verdict on it and the CommonRoad benchmark cost.

Conventions
-----------
The project's states are ``[x, y, v, delta, theta]`` with (x, y) the **rear axle** (the kinematic
single-track model's reference point). CommonRoad's KS solution states carry ``position`` at the
**vehicle centre** (the collision checks place the footprint there) with ``steering_angle``,
``velocity`` and ``orientation``; the feasibility checker shifts the position back by the BMW 320i's
``b`` (CoG to rear axle) itself. :func:`to_commonroad_states` and :func:`from_commonroad_states`
convert between the two with the same ``b`` the checker uses (``riskplan.vehicle.params``).

The official verdict is :func:`commonroad_dc.feasibility.solution_checker.valid_solution` (goal
reached, correct start state, no obstacle or road-boundary collision, feasible), the rule of the
CommonRoad benchmark site. Its road-boundary part triangulates the road with the ``triangle``
package (Shewchuk's Triangle, non-free: no commercial use without permission), an opt-in extra
(``./setup.sh --with-checker``); without it the verdict is ``None`` ("not checked") and the other
parts still run.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from riskplan.vehicle.params import BMW_320I, VehicleParams

COST_FUNCTIONS = ("WX1", "SM1", "SM2", "SM3", "JB1", "SA1", "MW1", "TR1")
DEFAULT_COST_FUNCTION = "WX1"


def triangle_available() -> bool:
    """Whether the optional ``triangle`` package (needed by the road-boundary part of the
    official checker) is installed."""
    import importlib.util

    return importlib.util.find_spec("triangle") is not None


def to_commonroad_states(states: np.ndarray, params: VehicleParams = BMW_320I, time_step0: int = 0) -> list:
    """Rear-axle states (K, 5) ``[x, y, v, delta, theta]`` -> list of K CommonRoad ``KSState``
    with the position at the vehicle centre (x + b cos theta, y + b sin theta) [m]."""
    from commonroad.scenario.state import KSState

    states = np.asarray(states, dtype=float).reshape(-1, 5)
    b = params.rear_axle_to_center
    out = []
    for k, s in enumerate(states):
        out.append(KSState(position=np.array([s[0] + b * math.cos(s[4]), s[1] + b * math.sin(s[4])]),
                           steering_angle=float(s[3]), velocity=float(s[2]), orientation=float(s[4]),
                           time_step=int(time_step0 + k)))
    return out


def from_commonroad_states(cr_states, params: VehicleParams = BMW_320I) -> np.ndarray:
    """CommonRoad states (centre position, velocity, orientation, optional steering angle) ->
    rear-axle states (K, 5) ``[x, y, v, delta, theta]``."""
    b = params.rear_axle_to_center
    rows = []
    for st in cr_states:
        th = float(st.orientation)
        rows.append([float(st.position[0]) - b * math.cos(th), float(st.position[1]) - b * math.sin(th),
                     float(st.velocity), float(getattr(st, "steering_angle", 0.0) or 0.0), th])
    return np.asarray(rows, dtype=float).reshape(-1, 5)


def build_solution(scenario_id, planning_problem_id: int, states: np.ndarray,
                   cost_function: str = DEFAULT_COST_FUNCTION,
                   params: VehicleParams = BMW_320I, time_step0: int = 0, computation_time: float | None = None):
    """A CommonRoad :class:`~commonroad.common.solution.Solution` of one planning problem: KS model,
    BMW 320i (vehicle type id 2), the given benchmark cost function, the driven states."""
    from commonroad.common.solution import (
        CostFunction,
        PlanningProblemSolution,
        Solution,
        VehicleModel,
        VehicleType,
    )
    from commonroad.scenario.trajectory import Trajectory

    if cost_function not in COST_FUNCTIONS:
        raise ValueError(f"unknown CommonRoad cost function {cost_function!r}; choose from {', '.join(COST_FUNCTIONS)}")
    traj = Trajectory(int(time_step0), to_commonroad_states(states, params, time_step0))
    pps = PlanningProblemSolution(planning_problem_id=int(planning_problem_id), vehicle_model=VehicleModel.KS,
                                  vehicle_type=VehicleType.BMW_320i, cost_function=CostFunction[cost_function],
                                  trajectory=traj)
    return Solution(scenario_id, [pps], computation_time=computation_time)


def write_solution(solution, directory: str) -> str:
    """Write ``solution`` as CommonRoad solution XML into ``directory`` (created); returns the path.

    The file name is CommonRoad's own (``solution_KS2:WX1:<scenario id>_2020a.xml``)."""
    from commonroad.common.solution import CommonRoadSolutionWriter

    os.makedirs(directory, exist_ok=True)
    writer = CommonRoadSolutionWriter(solution)
    name = f"solution_{solution.benchmark_id}.xml"
    writer.write_to_file(output_path=directory, filename=name, overwrite=True)
    return os.path.join(directory, name)


@dataclass
class OfficialCheck:
    """What CommonRoad's own tools say about a driven trajectory.

    Attributes
    ----------
    valid : ``valid_solution``'s verdict; None when it could not run (``triangle`` missing)
    detail : the first failed check, or "valid", or why it was not checked
    checks : each part of the checker -> True (passed) / False (failed) / None (not run)
    cost : the CommonRoad benchmark cost of the trajectory (``cost_function``), NaN if it failed
    cost_function : the benchmark cost function id
    solution_file : path of the written solution file, or ""
    """

    valid: bool | None
    detail: str
    checks: dict[str, bool | None] = field(default_factory=dict)
    cost: float = math.nan
    cost_function: str = DEFAULT_COST_FUNCTION
    solution_file: str = ""

    @property
    def verdict(self) -> str:
        """"valid", "invalid" or "not checked"."""
        return "not checked" if self.valid is None else "valid" if self.valid else "invalid"


def _run_check(fn) -> tuple[bool, str]:
    """(passed, message) of one checker part; the checker signals failure by raising."""
    try:
        fn()
        return True, ""
    except Exception as exc:
        text = str(exc).strip().splitlines()
        cause = exc.__cause__
        if cause is not None and str(cause).strip():
            text = text + [str(cause).strip().splitlines()[0]]
        return False, f"{type(exc).__name__}: {' '.join(t.strip() for t in text if t.strip())}"


def official_check(cr_scenario, planning_problem_set, solution, cost_function: str | None = None) -> OfficialCheck:
    """Run CommonRoad's solution checker part by part, then ``valid_solution`` itself (when the
    ``triangle`` package is present), and the benchmark cost.

    Parameters
    ----------
    cr_scenario, planning_problem_set : the CommonRoad objects as read from the scenario file
    solution : a :class:`~commonroad.common.solution.Solution` (e.g. from :func:`build_solution`)
    """
    from commonroad_dc.feasibility import solution_checker as sc

    from riskplan.scenario.commonroad_io import _adjacency_loops

    pset, sol = planning_problem_set, solution
    # the checker's road-boundary construction (lane_sections) never returns on maps whose lanelet
    # adjacency is cyclic (e.g. ZAM_Tutorial-1_2_T-1): valid_solution cannot give a verdict there
    loops = _adjacency_loops(cr_scenario.lanelet_network)
    parts = {
        "start_state": lambda: sc.starts_at_correct_state(sol, pset),
        "goal_reached": lambda: sc.goal_reached(cr_scenario, pset, sol),
        "no_obstacle_collision": lambda: sc.obstacle_collision(cr_scenario, pset, sol),
        "feasible": lambda: _feasible_or_raise(sc, sol, cr_scenario.dt, pset),
    }
    have_triangle = triangle_available() and not loops
    if have_triangle:
        parts["no_boundary_collision"] = lambda: sc.boundary_collision(cr_scenario, pset, sol)
    checks: dict[str, bool | None] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        valid, detail = None, "not checked (the optional triangle package is missing: ./setup.sh --with-checker)"
        if loops:
            detail = ("not checked (cyclic lanelet adjacency: the checker's road-boundary construction "
                      "does not terminate on this map; the other parts were run)")
        if have_triangle:
            # valid_solution itself is the verdict; it raises at the first failed part, so the parts
            # are run one by one only when it does not pass, to name what failed
            ok, msg = _run_check(lambda: _valid_or_raise(sc, cr_scenario, pset, sol))
            valid, detail = ok, "valid" if ok else msg
            if ok:
                checks = dict.fromkeys(parts, True)
        if not checks:
            first_fail = ""
            for name, fn in parts.items():
                ok, msg = _run_check(fn)
                checks[name] = ok
                if not ok and not first_fail:
                    first_fail = f"{name}: {msg}"
            if not have_triangle:
                checks["no_boundary_collision"] = None
            elif first_fail:
                detail = first_fail
    cf = cost_function or sol.planning_problem_solutions[0].cost_function.name
    cost = benchmark_cost(cr_scenario, pset, sol)
    return OfficialCheck(valid, detail, checks, cost, cf)


def _feasible_or_raise(sc, sol, dt, pset) -> None:
    res = sc.solution_feasible(sol, dt, pset)
    bad = [pid for pid, r in res.items() if not r[0]]
    if bad:
        raise ValueError(f"trajectory infeasible for planning problem {bad[0]}")


def _valid_or_raise(sc, cr_scenario, pset, sol) -> None:
    ok, _ = sc.valid_solution(cr_scenario, pset, sol)
    if not ok:
        raise ValueError("valid_solution returned False")


def benchmark_cost(cr_scenario, planning_problem_set, solution) -> float:
    """Total CommonRoad benchmark cost (commonroad_dc.costs) of a one-problem solution, NaN when the
    evaluator cannot compute it (e.g. no lanelet route matches the trajectory)."""
    from commonroad_dc.costs.evaluation import CostFunctionEvaluator

    pps = solution.planning_problem_solutions[0]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ev = CostFunctionEvaluator(pps.cost_function, pps.vehicle_type)
            pp = planning_problem_set.planning_problem_dict[pps.planning_problem_id]
            res = ev.evaluate_pp_solution(cr_scenario, pp, pps.trajectory)
        return float(res.total_costs)
    except Exception:
        return math.nan


def read_original(path: str):
    """(cr_scenario, planning_problem_set) read afresh from a CommonRoad file (the judge's copy may
    have had ego copies removed; the official check sees the file as published)."""
    from commonroad.common.file_reader import CommonRoadFileReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return CommonRoadFileReader(str(path)).open()


def check_run(scenario, states: np.ndarray, cost_function: str = DEFAULT_COST_FUNCTION,
              solution_dir: str | None = None, params: VehicleParams = BMW_320I,
              computation_time: float | None = None) -> OfficialCheck:
    """Official verdict, benchmark cost and (optionally) solution file of a driven trajectory.

    Parameters
    ----------
    scenario : the project's :class:`~riskplan.scenario.model.Scenario` (from ``load_scenario``)
    states : (K + 1, 5) driven rear-axle states from the planning problem's initial time step
    solution_dir : folder to write the CommonRoad solution file into, or None
    """
    judge = scenario.judge
    path = getattr(scenario, "path", "") or ""
    if path and os.path.isfile(path):
        cr_scenario, pset = read_original(path)
    else:
        cr_scenario = getattr(judge, "original_scenario", None) or judge.cr_scenario
        pset = judge.planning_problem_set
    pp = pset.planning_problem_dict[judge.planning_problem_id]
    sol = build_solution(cr_scenario.scenario_id, pp.planning_problem_id, states, cost_function, params,
                         int(pp.initial_state.time_step), computation_time)
    check = official_check(cr_scenario, pset, sol, cost_function)
    if solution_dir:
        check.solution_file = write_solution(sol, solution_dir)
    return check
