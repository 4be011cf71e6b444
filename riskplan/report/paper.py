"""The paper's own numbers (LaTeX source in /work/shared/paper), shown beside ours and labelled as such.

Planner keys are the paper's names; :data:`PLANNER_OF` maps our planner names onto them.
"""

from __future__ import annotations

OUTCOME_KEYS = ("success", "time_limit", "collision", "invalid")

PAPER_OUTCOMES: dict[str, dict[str, float]] = {
    "Hybrid": {"success": 52.19, "time_limit": 9.99, "collision": 23.79, "invalid": 14.03},
    "Frenetix": {"success": 51.63, "time_limit": 2.6, "collision": 32.51, "invalid": 13.26},
    "MP-RBFN-only": {"success": 52.4, "time_limit": 7.27, "collision": 35.46, "invalid": 4.85},
    "MPC-only": {"success": 25.71, "time_limit": 5.45, "collision": 68.83, "invalid": 0.0},
}
"""Fig. "Aggregated success rate across all scenarios" [% of scenarios]."""

PAPER_FEASIBILITY: dict[str, str] = {"Hybrid": "96 %", "Frenetix": "83 %", "MP-RBFN-only": "< 45 %"}
"""Feasibility rates in the text (drivability checker): hybrid 96 %, Frenetix 83 %, MP-RBFN-only
violates the limits in more than 55 % of the scenarios; none given for MPC-only."""

PAPER_FEASIBILITY_VALUE: dict[str, float] = {"Hybrid": 96.0, "Frenetix": 83.0}

# Fig. "costs": prepared box plots (lower whisker, lower quartile, median, upper quartile, upper whisker)
PAPER_COSTS: dict[str, dict[str, tuple[float, float, float, float, float]]] = {
    "obstacle_distance": {"Hybrid": (0.0, 0.001, 0.1, 0.4, 1.0), "Frenetix": (0.0, 0.01, 0.09, 0.37, 0.9),
                          "MP-RBFN-only": (0.0, 0.01, 0.1, 0.36, 0.88), "MPC-only": (0.0, 0.0, 0.1, 0.3, 0.76)},
    "steering_rate": {"Hybrid": (0.0, 0.04, 0.09, 0.17, 0.38), "Frenetix": (0.0, 0.02, 0.07, 0.2, 0.47),
                      "MP-RBFN-only": (0.0, 0.1, 0.25, 0.46, 1.0), "MPC-only": (0.0, 0.13, 0.24, 0.36, 0.67)},
    "long_jerk": {"Hybrid": (0.0, 0.002, 0.007, 0.02, 0.05), "Frenetix": (0.0, 0.0, 0.002, 0.003, 0.004),
                  "MP-RBFN-only": (0.0, 0.01, 0.03, 0.05, 0.1), "MPC-only": (0.0, 0.17, 0.32, 0.51, 1.0)},
}
"""Fig. "costs": normalised obstacle-distance, steering-rate and longitudinal-jerk costs per planner."""

PLANNER_OF: dict[str, str] = {"hybrid": "Hybrid", "frenetix": "Frenetix", "rbfn-only": "MP-RBFN-only",
                              "mpc-only": "MPC-only"}
"""Our planner names -> the paper's."""

FRENETIX_QUICK50 = {"success": 30, "time_limit": 3, "collision": 12, "invalid": 5}
"""The real Frenetix-Motion-Planner 2024.4 on quick-50 (frenetix.md; counts of 50)."""
