"""The project's own scenario: plain arrays plus the judge hooks the adapter provides."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from riskplan.scenario.road import RoadModel


class ScenarioError(ValueError):
    """A scenario file that cannot be used (missing, malformed, unsupported, no route)."""


@dataclass(frozen=True)
class ObstacleSet:
    """True obstacle motion over the scenario's time steps 0..K-1 (struct of arrays).

    Attributes
    ----------
    ids : (M,) int
    size : (M, 2) footprint length, width [m] (bounding rectangle for other shapes)
    xy : (M, K, 2) centre positions [m]
    heading : (M, K) [rad]
    velocity : (M, K) [m/s]
    valid : (M, K) bool, False before the obstacle appears or after its trajectory ends
    static : (M,) bool
    kinds : (M,) CommonRoad obstacle type names (``car``, ``pedestrian``, ...), or None where the
        builder does not know them (every obstacle is then treated as a vehicle)
    """

    ids: np.ndarray
    size: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    valid: np.ndarray
    static: np.ndarray
    kinds: tuple[str, ...] | None = None

    @property
    def n_obstacles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.xy.shape[1])


@dataclass(frozen=True)
class Goal:
    """The planning problem's goal, with the times in steps.

    Attributes
    ----------
    time_min, time_max : goal time interval [steps] (over all goal states)
    center : (2,) centre of the goal position region [m], or None when no position is given
    velocity : (lo, hi) [m/s] or None
    orientation : (lo, hi) [rad] or None
    """

    time_min: int
    time_max: int
    center: np.ndarray | None
    velocity: tuple[float, float] | None
    orientation: tuple[float, float] | None


class JudgeHooks(Protocol):
    """Checks that need the original scenario (provided by the CommonRoad adapter)."""

    def collision(self, center_xy: np.ndarray, heading: float, time_step: int) -> str | None:
        """'obstacle <id>' or 'road boundary' if the ego box collides at ``time_step``, else None."""
        ...

    def goal_reached(self, center_xy: np.ndarray, velocity: float, heading: float, time_step: int,
                     ignore_time: bool = False) -> bool: ...

    def feasible(self, states: np.ndarray, dt: float) -> tuple[bool, str]:
        """Drivability-checker feasibility of a driven trajectory (K, 5) (rear axle)."""
        ...


class RoadBoundaryHooks(Protocol):
    """The map's road boundary (provided by the CommonRoad adapter; the judge uses the same shapes)."""

    def first_collision(self, center_xy: np.ndarray, heading: np.ndarray) -> int:
        """Index of the first pose whose ego box (centre (N, 2) [m], heading (N,) [rad]) touches
        the road boundary, or -1."""
        ...


@dataclass(frozen=True)
class Scenario:
    """Everything a closed-loop run needs.

    Attributes
    ----------
    scenario_id : str
    path : source file
    dt : step [s]
    ego_initial : (5,) initial ego state [x, y, v, delta, theta] (rear axle)
    goal : Goal
    road : RoadModel along the planned route
    obstacles : ObstacleSet
    judge : JudgeHooks
    max_steps : run length before the time limit (1.7 x the goal's latest step)
    notes : what the adapter changed or noticed while loading (e.g. removed ego copies)
    boundary : the road boundary as the drivability checker builds it (planners may check their
        trajectories against it; None where a scenario is built without one)
    origin : (2,) [m] what the loader subtracted from every coordinate of a scenario far from the
        origin (global position = position + origin); zeros otherwise
    """

    scenario_id: str
    path: str
    dt: float
    ego_initial: np.ndarray
    goal: Goal
    road: RoadModel
    obstacles: ObstacleSet
    judge: JudgeHooks
    max_steps: int
    notes: tuple[str, ...] = ()
    boundary: RoadBoundaryHooks | None = None
    origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
