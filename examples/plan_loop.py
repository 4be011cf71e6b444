"""Drive the hybrid planner from your own loop on CommonRoad objects in memory."""
import sys
from pathlib import Path

from commonroad.common.file_reader import CommonRoadFileReader

from riskplan.api import RiskPlanner, from_commonroad

default = Path(__file__).resolve().parents[1] / "riskplan" / "data" / "DEU_IV21-3_1_T-1.xml"
cr_scenario, problems = CommonRoadFileReader(str(sys.argv[1] if len(sys.argv) > 1 else default)).open()
problem = next(iter(problems.planning_problem_dict.values()))

planner = RiskPlanner("hybrid", torch_threads=1)   # model and acados solver: built once
scenario = planner.load(cr_scenario, problem)      # the planner's inputs, no file involved
state = from_commonroad(problem.initial_state)     # rear-axle [x, y, v, delta, theta]
driven = [problem.initial_state]
for k in range(scenario.max_steps):
    result = planner.plan(scenario, state, k)      # one planning cycle (3 s plan)
    state = result.trajectory.states[1]            # your own execution: here, the first step
    driven.append(planner.to_commonroad(result.trajectory.states[1:2], time_step0=k + 1)[0])
    verdict = planner.judge(scenario, state, k + 1)
    if verdict:
        break
print(f"{scenario.scenario_id}: {verdict or 'time limit'} after {len(driven) - 1} steps; "
      f"last CommonRoad state at x = {driven[-1].position[0]:.2f} m, v = {driven[-1].velocity:.2f} m/s")
