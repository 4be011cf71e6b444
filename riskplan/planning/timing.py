"""Goal timing: a reference velocity that is re-aimed every cycle at the goal's time interval.

The road's reference velocity (:mod:`riskplan.scenario.commonroad_io`) is fixed when the scenario
is loaded: the distance to the goal over the time to the middle of the goal's time interval,
capped by speed limits and curvature. An ego held up by traffic then arrives late, and one that
was faster than planned arrives early. With goal timing the planner recomputes that base speed
each cycle from where the ego is and what time it is (as Frenetix's velocity planner does),
keeping the same caps; the cost's velocity terms then track it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GoalTiming:
    """What the timed reference needs from the scenario's goal.

    Attributes
    ----------
    t_mid : middle of the goal's time interval [s]
    s_goal : arc length of the goal's centre along the road [m]
    velocity : the goal's velocity interval (lo, hi) [m/s] or None
    """

    t_mid: float
    s_goal: float
    velocity: tuple[float, float] | None

    @classmethod
    def from_scenario(cls, scenario) -> GoalTiming | None:
        """The timing of ``scenario``'s goal, or None (no position goal: nothing to aim at)."""
        goal = scenario.goal
        if goal.center is None:
            return None
        return cls(0.5 * (goal.time_min + goal.time_max) * float(scenario.dt), float(scenario.road.s_goal),
                   goal.velocity)

    def base_velocity(self, s_ego: float, t_now: float, min_time_left: float = 1.0) -> float | None:
        """Speed that covers the rest of the way to the goal's centre by ``t_mid`` [m/s].

        Returns None at or past the goal's centre (the static reference applies there); ``inf``
        when less than ``min_time_left`` [s] is left (as fast as the caps allow). Clipped to the
        goal's velocity interval where it has one.
        """
        rest = self.s_goal - s_ego
        if rest <= 0.0:
            return None
        left = self.t_mid - t_now
        v = np.inf if left < min_time_left else rest / left
        if self.velocity is not None:
            v = float(np.clip(v, self.velocity[0], self.velocity[1]))
        return v


class TimedRoad:
    """A road model whose reference velocity is ``min(v_base, caps(s))`` for a given base speed;
    everything else is the wrapped :class:`riskplan.scenario.road.RoadModel`'s."""

    def __init__(self, road, v_base: float) -> None:
        self._road = road
        self.v_base = float(v_base)
        # the timed profile on the road's grid: consumers that read the array (the fused road frame
        # of riskplan.scenario.projection interpolates ``road.v_ref`` itself) see the timed reference
        # too, not the wrapped road's static one
        self.v_ref = np.minimum(self.v_base, road.v_cap)

    def __getattr__(self, name: str):
        return getattr(self._road, name)

    def velocity_at(self, s: np.ndarray) -> np.ndarray:
        """Reference velocity (...) [m/s] at arc length ``s``."""
        return np.interp(s, self._road.s, self.v_ref)


def timed_road(road, timing: GoalTiming | None, ego_xy: np.ndarray, t_now: float):
    """``road`` with its reference velocity re-aimed at the goal (or ``road`` itself where the
    timing does not apply: no position goal, at or past the goal's centre)."""
    if timing is None:
        return road
    s_ego = float(road.project(np.asarray(ego_xy, dtype=float)[None])[0][0])
    v = timing.base_velocity(s_ego, t_now)
    return road if v is None else TimedRoad(road, v)
