"""Vehicle parameters and limits (paper Table "Parameters and limits").

The ego vehicle is CommonRoad's BMW 320i (vehicle type id 2). Closed-loop runs are judged by the
CommonRoad drivability checker, which takes its BMW 320i from commonroad-vehicle-models
(``vehiclemodels/parameters/parameters_vehicle2.yaml``); :func:`bmw_320i_reference` reads that
file, so the dimensions below are the checker's own numbers, never hand-typed. Where the planner
uses a tighter limit on purpose, the table says why:

============================  =============  ===============  ========================================
quantity                      paper table    used here        source / why
============================  =============  ===============  ========================================
wheelbase l_wb                2.6 m          a + b 2.57891 m  checker's BMW 320i (KS model: l = a + b)
rear axle -> centre b         -              1.4227170936 m   checker's b (it shifts positions by b)
length, width                 -, 1.6 m       4.508, 1.61 m    checker's BMW 320i
switching velocity v_s        7.4 m/s        7.319 m/s        checker's BMW 320i; 7.4 would be looser
steering angle delta          [-1.0, 1.0]    [-0.910, 0.910]  TIGHTER than the checker's +-1.066: the
                                                              shipped MP-RBFN's OCP data set and
                                                              training domain were generated with
                                                              0.910 (CommonRoad vehicle 1's value,
                                                              not the BMW 320i's); a tighter bound
                                                              never makes a trajectory infeasible
steering rate v_delta         +-0.4 rad/s    +-0.4 rad/s      checker's BMW 320i
velocity v                    [0, 28] m/s    [0, 28] m/s      TIGHTER than the checker's
                                                              [-13.9, 50.8]: paper table, no reversing
long. acceleration            +-11.5 m/s^2   +-11.5 m/s^2     checker's BMW 320i
lat. acceleration             +-4.9 m/s^2    +-4.905 m/s^2    g / 2, as the MP-RBFN reference (the
                                                              checker's KS model has no such bound)
long. jerk                    -              10 m/s^3         MP-RBFN reference (checker: 1e4)
============================  =============  ===============  ========================================
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace


@lru_cache(maxsize=1)
def bmw_320i_reference() -> SimpleNamespace:
    """The BMW 320i as the drivability checker knows it: commonroad-vehicle-models' vehicle 2.

    Read with PyYAML from the installed package's ``parameters_vehicle2.yaml`` (the file
    ``vehiclemodels.parameters_vehicle2()`` and the checker's ``VehicleParameterMapping`` load),
    without importing omegaconf. Returns a namespace with ``a``, ``b``, ``l``, ``w`` [m],
    ``steering`` (``min``, ``max`` [rad], ``v_min``, ``v_max`` [rad/s]) and ``longitudinal``
    (``a_max`` [m/s^2], ``v_min``, ``v_max``, ``v_switch`` [m/s]).
    """
    import importlib.util
    from pathlib import Path

    import yaml

    spec = importlib.util.find_spec("vehiclemodels")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("commonroad-vehicle-models (vehiclemodels) is not installed")
    path = Path(next(iter(spec.submodule_search_locations))) / "parameters" / "parameters_vehicle2.yaml"
    data = yaml.safe_load(path.read_text())

    def ns(d):
        return SimpleNamespace(**{k: ns(v) if isinstance(v, dict) else v for k, v in d.items()})

    return ns(data)


def _ref(*names: str) -> float:
    obj = bmw_320i_reference()
    for n in names:
        obj = getattr(obj, n)
    return float(obj)


@dataclass(frozen=True)
class VehicleParams:
    """Kinematic single-track vehicle, reference point on the rear axle.

    Attributes
    ----------
    wheelbase : float
        l_wb [m]; the checker's BMW 320i a + b (paper table: 2.6).
    length, width : float
        Footprint rectangle [m]; BMW 320i (paper table: w = 1.6).
    rear_axle_to_center : float
        Distance from the rear axle (the model's reference point) forward to the footprint
        centre [m]; exactly the checker's BMW 320i b (CoG to rear axle), by which it converts.
    v_min, v_max : float
        Velocity bounds [m/s] (paper table).
    v_switch : float
        Switching velocity above which the available acceleration falls as v_s / v [m/s].
    a_max : float
        Maximum longitudinal acceleration and deceleration [m/s^2] (paper table).
    a_lat_max : float
        Maximum lateral acceleration [m/s^2] (paper table: 4.9).
    delta_max : float
        Steering angle bound |delta| [rad]; 0.910, tighter than the checker's 1.066 because the
        shipped MP-RBFN was trained on that domain (paper table: 1.0).
    v_delta_max : float
        Steering rate bound |v_delta| [rad/s] (paper table).
    jerk_max : float
        Longitudinal jerk bound [m/s^3] used by the optimal-control problems and the jerk cost
        normalisation (MP-RBFN reference: 10).
    """

    wheelbase: float = _ref("a") + _ref("b")
    length: float = _ref("l")
    width: float = _ref("w")
    rear_axle_to_center: float = _ref("b")
    v_min: float = 0.0
    v_max: float = 28.0
    v_switch: float = _ref("longitudinal", "v_switch")
    a_max: float = _ref("longitudinal", "a_max")
    a_lat_max: float = 4.905
    delta_max: float = 0.910
    v_delta_max: float = _ref("steering", "v_max")
    jerk_max: float = 10.0

    def __post_init__(self) -> None:
        for name in ("wheelbase", "length", "width", "v_switch", "a_max", "a_lat_max",
                     "delta_max", "v_delta_max", "jerk_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"VehicleParams.{name} must be positive, got {getattr(self, name)}")
        if not self.v_max > self.v_min >= 0.0:
            raise ValueError(f"VehicleParams needs v_max > v_min >= 0, got {self.v_min}, {self.v_max}")

    @property
    def size(self) -> tuple[float, float]:
        """Footprint (length, width) [m]."""
        return (self.length, self.width)


BMW_320I = VehicleParams()
"""The ego vehicle of every experiment: CommonRoad vehicle id 2."""
