"""Plain data shared by every layer: struct-of-arrays, SI units, batch dimensions first.

Nothing here imports a heavy library. Arrays are float64 unless stated otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

STATE_DIM = 5  # [x, y, v, delta, theta]: rear-axle position [m], v [m/s], delta [rad], theta [rad]
CONTROL_DIM = 2  # [a, v_delta]: [m/s^2], [rad/s]


def check_array(name: str, value: Any, shape_tail: tuple[int, ...] = (), finite: bool = True) -> np.ndarray:
    """Coerce ``value`` to float64 and check its trailing shape and finiteness.

    Raises
    ------
    ValueError naming ``name``, its shape and what was expected.
    """
    arr = np.asarray(value, dtype=float)
    if shape_tail and (arr.ndim < len(shape_tail) or arr.shape[arr.ndim - len(shape_tail):] != shape_tail):
        raise ValueError(f"{name} must have shape (..., {', '.join(map(str, shape_tail))}), got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


@dataclass(frozen=True)
class Trajectory:
    """A batch of trajectories with states at ``t0 + k dt``.

    Attributes
    ----------
    states : (..., N + 1, 5) [x, y, v, delta, theta]
    controls : (..., N, 2) [a, v_delta]; control k acts from state k to state k + 1
    dt : float, step [s]
    """

    states: np.ndarray
    controls: np.ndarray
    dt: float

    def __post_init__(self) -> None:
        states = check_array("states", self.states, (STATE_DIM,))
        controls = check_array("controls", self.controls, (CONTROL_DIM,))
        if states.ndim < 2 or controls.shape[:-2] != states.shape[:-2] or \
                controls.shape[-2] != states.shape[-2] - 1:
            raise ValueError(f"controls {controls.shape} do not match states {states.shape}: "
                             "need (..., N, 2) for states (..., N + 1, 5)")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "controls", controls)

    @property
    def x(self) -> np.ndarray:
        return self.states[..., 0]

    @property
    def y(self) -> np.ndarray:
        return self.states[..., 1]

    @property
    def v(self) -> np.ndarray:
        return self.states[..., 2]

    @property
    def delta(self) -> np.ndarray:
        return self.states[..., 3]

    @property
    def theta(self) -> np.ndarray:
        return self.states[..., 4]

    @property
    def a(self) -> np.ndarray:
        return self.controls[..., 0]

    @property
    def v_delta(self) -> np.ndarray:
        return self.controls[..., 1]

    @property
    def xy(self) -> np.ndarray:
        """(..., N + 1, 2) rear-axle positions [m]."""
        return self.states[..., :2]

    @property
    def n_steps(self) -> int:
        return self.states.shape[-2] - 1


@dataclass(frozen=True)
class Predictions:
    """Gaussian predictions of the obstacles for the planning horizon.

    Step k is at time ``(time_step + k) dt``; k = 0 is the current step.

    Attributes
    ----------
    ids : (M,) int obstacle ids
    xy : (M, K, 2) mean centre positions [m]
    heading : (M, K) mean headings [rad]
    cov : (M, K, 2, 2) position covariances [m^2]
    size : (M, 2) footprint length, width [m]
    valid : (M, K) bool, False where the obstacle does not exist at that step
    predictor : name of the predictor that made them (recorded with every result)
    """

    ids: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    cov: np.ndarray
    size: np.ndarray
    valid: np.ndarray
    predictor: str = ""

    @property
    def n_obstacles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.xy.shape[1])

    @staticmethod
    def empty(n_steps: int, predictor: str = "") -> Predictions:
        return Predictions(np.zeros(0, int), np.zeros((0, n_steps, 2)), np.zeros((0, n_steps)),
                           np.zeros((0, n_steps, 2, 2)), np.zeros((0, 2)), np.zeros((0, n_steps), bool),
                           predictor)


@dataclass(frozen=True)
class Observation:
    """What a planner sees in one cycle.

    Attributes
    ----------
    time_step : int, current step index of the scenario
    ego : (5,) current ego state [x, y, v, delta, theta] (rear axle)
    predictions : Gaussian predictions of the obstacles from the current step on
    road : the scenario's road model (reference path, bounds, reference velocity)
    dt : step [s]
    """

    time_step: int
    ego: np.ndarray
    predictions: Predictions
    road: Any
    dt: float


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns.

    Attributes
    ----------
    trajectory : Trajectory with states (N + 1, 5) starting at the observed ego state
    status : "ok", or a short reason (e.g. "fallback: no candidate below the risk threshold")
    fallback : True when the trajectory is the planner's safe fallback
    timings : seconds per stage (planner-specific keys, e.g. sampling, inference, risk, cost, refinement)
    counts : candidate / rejection counts (planner-specific keys)
    """

    trajectory: Trajectory
    status: str = "ok"
    fallback: bool = False
    timings: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)


class Planner(Protocol):
    """The contract of every planner (ours, its variants and the baselines).

    ``reset`` is called once per scenario before the first ``plan``; ``plan`` is called every
    replanning cycle and must return an executable trajectory (its safest fallback when nothing
    qualifies, saying so in ``status``). The simulator times the ``plan`` call itself.
    """

    name: str

    def reset(self, scenario: Any) -> None: ...

    def plan(self, observation: Observation) -> PlanResult: ...
