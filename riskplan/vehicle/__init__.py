"""Vehicle parameters, the kinematic single-track model and its limits."""

from riskplan.vehicle.limits import LimitReport, check_limits, combined_acceleration
from riskplan.vehicle.model import dynamics, rk4_step, rollout
from riskplan.vehicle.params import BMW_320I, VehicleParams

__all__ = ["BMW_320I", "LimitReport", "VehicleParams", "check_limits", "combined_acceleration",
           "dynamics", "rk4_step", "rollout"]
