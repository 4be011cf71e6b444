"""Frenetix's default configuration (planning.yaml / cost.yaml of Frenetix-Motion-Planner 2024.4).

Every default below is the value /work/shared/design/frenetix.md gives for the planner the paper
compares against, unless its docstring says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class FrenetixCosts:
    """Cost weights of the C++ cost functions (frenetix.md "Costs").

    Attributes
    ----------
    lateral_jerk : CalculateLateralJerkCost weight (0.2)
    longitudinal_jerk : CalculateLongitudinalJerkCost weight (0.2)
    velocity_offset : CalculateVelocityOffsetCost weight (1.0); norm order 2, not limited to t_min
    distance_to_reference_path : CalculateDistanceToReferencePathCost weight (5.0)
    prediction : CalculateCollisionProbabilityFast weight (0.2)
    """

    lateral_jerk: float = 0.2
    longitudinal_jerk: float = 0.2
    velocity_offset: float = 1.0
    distance_to_reference_path: float = 5.0
    prediction: float = 0.2

    def __post_init__(self) -> None:
        for name in ("lateral_jerk", "longitudinal_jerk", "velocity_offset", "distance_to_reference_path",
                     "prediction"):
            if getattr(self, name) < 0:
                raise ValueError(f"FrenetixCosts.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class FrenetixConfig:
    """Sampling, horizon and replanning settings of Frenetix's default configuration.

    Attributes
    ----------
    dt : step [s] (0.1)
    horizon : planning horizon [s] (3.0, i.e. 30 steps)
    t_min : shortest sampled end time [s] (1.1)
    t_step : spacing of the sampled end times [s] (0.3: {1.1, 1.4, ..., 2.9} plus the horizon, 8 times)
    n_velocities : sampled end velocities besides the current one (9, plus the current: 10)
    n_offsets : sampled end lateral offsets besides the current one (9, plus the current: 10)
    d_min, d_max : range of the sampled end lateral offsets [m] (-3, 3)
    v_limit : upper cap of the sampled end velocity [m/s] (36, Frenetix's behaviour limit)
    decel_horizon_factor : lowest sampled end velocity is max(v_floor, v - factor a_max T) (1.0)
    accel_horizon_factor : highest sampled end velocity is min(v + a_max / factor T, v_limit, v_max) (6.0)
    v_floor : lowest sampled end velocity [m/s] (0.001)
    low_vel_mode_threshold : below this speed [m/s] the lateral polynomial is in arc length (Frenetix
        planning.yaml: 4.0; not stated in frenetix.md)
    replan_every : replanning period [steps] (3: Frenetix replays its stored plan in between)
    collision_chunk : ranked candidates collision-checked per vectorised batch (implementation detail)
    check_road_boundary : also check candidates against the map's road boundary (the drivability
        checker's shapes, as Frenetix's collision checker does), where the scenario provides it
    fallback_decel : deceleration of the braking fallback when no candidate is kinematically feasible
        [m/s^2] (project's braking_trajectory default)
    desired_velocity : target of the velocity-offset cost: "goal-timing" = Frenetix's velocity planner
        (cr_scenario_handler: distance along the path to the goal centre over the time left to the middle
        of the goal's time interval, clipped to the current velocity +- velocity_clip and to [0, 50];
        at or past the goal centre, or without a position goal, the mean goal velocity or the current
        one); "reference" = the road's reference velocity ``RoadModel.velocity_at`` (what our planners use)
    velocity_clip : clip of the goal-timing desired velocity around the current velocity [m/s] (5)
    collision_check_max_speed : only obstacles at most this fast now [m/s] are in the hard collision check of
        the ranked candidates; faster ones are left to the prediction cost (Frenetix's
        ``collision_check_prediction`` skips obstacles faster than 2 m/s); ``inf`` checks every obstacle
    costs : FrenetixCosts
    """

    dt: float = 0.1
    horizon: float = 3.0
    t_min: float = 1.1
    t_step: float = 0.3
    n_velocities: int = 9
    n_offsets: int = 9
    d_min: float = -3.0
    d_max: float = 3.0
    v_limit: float = 36.0
    decel_horizon_factor: float = 1.0
    accel_horizon_factor: float = 6.0
    v_floor: float = 0.001
    low_vel_mode_threshold: float = 4.0
    replan_every: int = 3
    collision_chunk: int = 32
    check_road_boundary: bool = True
    fallback_decel: float = 8.0
    desired_velocity: str = "goal-timing"
    velocity_clip: float = 5.0
    collision_check_max_speed: float = 2.0
    costs: FrenetixCosts = field(default_factory=FrenetixCosts)

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.horizon > 0 and 0 < self.t_min <= self.horizon and self.t_step > 0):
            raise ValueError("FrenetixConfig needs dt > 0, horizon > 0, 0 < t_min <= horizon and t_step > 0")
        if self.n_velocities < 1 or self.n_offsets < 1 or self.replan_every < 1 or self.collision_chunk < 1:
            raise ValueError("FrenetixConfig n_velocities, n_offsets, replan_every, collision_chunk must be >= 1")
        if self.desired_velocity not in ("goal-timing", "reference"):
            raise ValueError(f"FrenetixConfig.desired_velocity must be 'goal-timing' or 'reference', "
                             f"got {self.desired_velocity!r}")
        if not self.d_min <= self.d_max:
            raise ValueError(f"FrenetixConfig needs d_min <= d_max, got {self.d_min}, {self.d_max}")

    @property
    def n_steps(self) -> int:
        """Plan length [steps]."""
        return int(round(self.horizon / self.dt))

    def end_times(self) -> list[float]:
        """Sampled end times [s]: t_min, t_min + t_step, ... below the horizon, plus the horizon (8 by default)."""
        times = []
        t = self.t_min
        while t < self.horizon - 1e-9:
            times.append(round(t, 6))
            t += self.t_step
        times.append(self.horizon)
        return sorted(set(times))
