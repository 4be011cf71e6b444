"""Scenarios: the CommonRoad adapter (the only place that imports commonroad), the road model
and the obstacle predictors."""

from riskplan.scenario.model import Goal, ObstacleSet, Scenario, ScenarioError
from riskplan.scenario.road import RoadModel

__all__ = ["Goal", "ObstacleSet", "RoadModel", "Scenario", "ScenarioError", "load_scenario"]


def load_scenario(path, *args, **kwargs) -> Scenario:
    """Load a CommonRoad XML file; see :func:`riskplan.scenario.commonroad_io.load_scenario`."""
    from riskplan.scenario.commonroad_io import load_scenario as _load

    return _load(path, *args, **kwargs)
