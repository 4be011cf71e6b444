"""Vehicle parameters and limits (paper Table "Parameters and limits").

The paper's table rounds the CommonRoad BMW 320i (vehicle id 2) values. Closed-loop runs are
judged by the CommonRoad drivability checker with the exact BMW 320i parameters, so the planner
uses those exact values wherever they are tighter than the paper's rounded ones:

============================  =============  ===============  ==================================
quantity                      paper table    used here        why
============================  =============  ===============  ==================================
wheelbase l_wb                2.6 m          2.5788 m         BMW 320i a + b (checker's model)
width w                       1.6 m          1.610 m          BMW 320i
switching velocity v_s        7.4 m/s        7.319 m/s        BMW 320i; 7.4 would be looser
steering angle delta          [-1.0, 1.0]    [-0.910, 0.910]  checker's steering limit; 1.0 looser
steering rate v_delta         +-0.4 rad/s    +-0.4 rad/s      same
velocity v                    [0, 28] m/s    [0, 28] m/s      same (checker allows up to 50.8)
long. acceleration            +-11.5 m/s^2   +-11.5 m/s^2     same
lat. acceleration             +-4.9 m/s^2    +-4.905 m/s^2    g / 2, as the MP-RBFN reference
============================  =============  ===============  ==================================
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleParams:
    """Kinematic single-track vehicle, reference point on the rear axle.

    Attributes
    ----------
    wheelbase : float
        l_wb [m]; BMW 320i a + b = 1.1561 + 1.4227 (paper table: 2.6).
    length, width : float
        Footprint rectangle [m]; BMW 320i (paper table: w = 1.6).
    rear_axle_to_center : float
        Distance from the rear axle (the model's reference point) forward to the footprint
        centre [m]; BMW 320i b (CoG to rear axle), as the drivability checker converts.
    v_min, v_max : float
        Velocity bounds [m/s] (paper table).
    v_switch : float
        Switching velocity above which the available acceleration falls as v_s / v [m/s].
    a_max : float
        Maximum longitudinal acceleration and deceleration [m/s^2] (paper table).
    a_lat_max : float
        Maximum lateral acceleration [m/s^2] (paper table: 4.9).
    delta_max : float
        Steering angle bound |delta| [rad]; the checker's 0.910 (paper table: 1.0).
    v_delta_max : float
        Steering rate bound |v_delta| [rad/s] (paper table).
    jerk_max : float
        Longitudinal jerk bound [m/s^3] used by the optimal-control problems and the jerk cost
        normalisation (MP-RBFN reference: 10).
    """

    wheelbase: float = 2.5788
    length: float = 4.508
    width: float = 1.610
    rear_axle_to_center: float = 1.4227
    v_min: float = 0.0
    v_max: float = 28.0
    v_switch: float = 7.319
    a_max: float = 11.5
    a_lat_max: float = 4.905
    delta_max: float = 0.910
    v_delta_max: float = 0.4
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
