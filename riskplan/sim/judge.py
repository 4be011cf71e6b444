"""Outcome of a closed-loop run (paper Fig. "Aggregated success rate").

success    : the CommonRoad goal conditions hold inside the goal time interval, no collision before;
collision  : the ego box overlaps a true obstacle occupancy, or leaves the road (drivability
             checker road boundary), before success;
time_limit : the goal is not reached by 1.7 x the goal's latest time step (detail: reached
             early / reached late / not reached);
invalid    : the planner returned no executable trajectory or raised (detail: the reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riskplan.scenario.model import Scenario

OUTCOMES = ("success", "time_limit", "collision", "invalid")


def center_of(state: np.ndarray, rear_axle_to_center: float) -> np.ndarray:
    """Footprint centre (2,) [m] of a rear-axle state (5,)."""
    th = state[4]
    return np.array([state[0] + rear_axle_to_center * math.cos(th),
                     state[1] + rear_axle_to_center * math.sin(th)])


@dataclass
class GoalTracker:
    """Remembers whether the goal's non-time conditions held before or after its interval."""

    reached_early: bool = False
    reached_late: bool = False

    def time_limit_detail(self) -> str:
        if self.reached_late:
            return "reached late"
        if self.reached_early:
            return "reached early"
        return "not reached"


def judge_step(scenario: Scenario, state: np.ndarray, time_step: int, tracker: GoalTracker,
               rear_axle_to_center: float) -> tuple[str, str] | None:
    """Judge the ego at ``time_step``; (outcome, detail) when the run ends here, else None."""
    center = center_of(state, rear_axle_to_center)
    hit = scenario.judge.collision(center, float(state[4]), time_step)
    if hit is not None:
        return "collision", f"{hit} at step {time_step}"
    goal = scenario.goal
    if scenario.judge.goal_reached(center, float(state[2]), float(state[4]), time_step):
        return "success", f"goal reached at step {time_step}"
    if time_step < goal.time_min or time_step > goal.time_max:
        if scenario.judge.goal_reached(center, float(state[2]), float(state[4]), time_step, ignore_time=True):
            if time_step < goal.time_min:
                tracker.reached_early = True
            else:
                tracker.reached_late = True
    if time_step >= scenario.max_steps:
        return "time_limit", tracker.time_limit_detail()
    return None
