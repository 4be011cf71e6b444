"""Closed-loop simulation and the judge of a run."""

from riskplan.sim.judge import OUTCOMES
from riskplan.sim.loop import RunResult, SimConfig, simulate

__all__ = ["OUTCOMES", "RunResult", "SimConfig", "simulate"]
