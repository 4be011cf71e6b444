"""Planners (ours, its variants, the baselines), goal sampling, cost terms and refinement."""

from riskplan.planning.registry import build_planner, planner_names

__all__ = ["build_planner", "planner_names"]
