"""Small real CommonRoad scenarios written by the tests themselves (commonroad-io writer).

A straight two-lane road (same direction) along +x: lane 1 centred on y = 0, lane 2 on y = 3.5,
each 3.5 m wide, from x = 0 to x = length. The ego starts in lane 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def straight_road_scenario(path: Path, *, length: float = 200.0, ego_x: float = 10.0, ego_v: float = 10.0,
                           goal_x: float = 150.0, goal_time: tuple[int, int] = (0, 80),
                           static_obstacles: list[tuple[float, float]] | None = None,
                           dynamic_obstacles: list[np.ndarray] | None = None,
                           goal_velocity: tuple[float, float] | None = None) -> Path:
    """Write the scenario to ``path`` and return it.

    Parameters
    ----------
    static_obstacles : centre positions (x, y) [m] of parked 4.5 x 1.8 m cars
    dynamic_obstacles : each an array (K, 4) of [x, y, heading, v] for steps 0..K-1
    """
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
    from commonroad.common.util import Interval
    from commonroad.geometry.shape import Rectangle
    from commonroad.planning.goal import GoalRegion
    from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.lanelet import Lanelet, LaneletType
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
    from commonroad.scenario.scenario import Scenario, ScenarioID
    from commonroad.scenario.state import CustomState, InitialState
    from commonroad.scenario.trajectory import Trajectory

    scenario = Scenario(0.1, ScenarioID(country_id="ZAM", map_name="Test", map_id=1, obstacle_behavior="T",
                                        prediction_id=1))
    xs = np.linspace(0.0, length, 41)

    def line(y):
        return np.stack([xs, np.full_like(xs, y)], -1)

    l1 = Lanelet(line(1.75), line(0.0), line(-1.75), 1, adjacent_left=2, adjacent_left_same_direction=True,
                 lanelet_type={LaneletType.URBAN})
    l2 = Lanelet(line(5.25), line(3.5), line(1.75), 2, adjacent_right=1, adjacent_right_same_direction=True,
                 lanelet_type={LaneletType.URBAN})
    scenario.add_objects([l1, l2])
    oid = 100
    for x, y in static_obstacles or []:
        scenario.add_objects(StaticObstacle(oid, ObstacleType.PARKED_VEHICLE, Rectangle(4.5, 1.8),
                                            InitialState(position=np.array([x, y]), orientation=0.0,
                                                         velocity=0.0, time_step=0)))
        oid += 1
    for traj in dynamic_obstacles or []:
        states = [CustomState(position=np.array(r[:2]), orientation=float(r[2]), velocity=float(r[3]),
                              time_step=k) for k, r in enumerate(traj)]
        init = InitialState(position=np.array(traj[0, :2]), orientation=float(traj[0, 2]),
                            velocity=float(traj[0, 3]), time_step=0, acceleration=0.0, yaw_rate=0.0,
                            slip_angle=0.0)
        shape = Rectangle(4.5, 1.8)
        scenario.add_objects(DynamicObstacle(oid, ObstacleType.CAR, shape, init,
                                             TrajectoryPrediction(Trajectory(1, states[1:]), shape)))
        oid += 1
    goal_state = {"position": Rectangle(10.0, 7.0, center=np.array([goal_x, 1.75])),
                  "time_step": Interval(*goal_time)}
    if goal_velocity is not None:
        goal_state["velocity"] = Interval(*goal_velocity)
    goal = GoalRegion([CustomState(**goal_state)])
    init = InitialState(position=np.array([ego_x, 0.0]), velocity=ego_v, orientation=0.0, yaw_rate=0.0,
                        slip_angle=0.0, time_step=0, acceleration=0.0)
    problem = PlanningProblem(1, init, goal)
    path = Path(path)
    CommonRoadFileWriter(scenario, PlanningProblemSet([problem]), author="riskplan tests",
                         affiliation="", source="synthetic", tags=set()).write_to_file(
        str(path), OverwriteExistingFile.ALWAYS)
    return path
