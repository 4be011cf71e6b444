"""Pure functions of a finished run (never imports planners or the simulator's loop)."""

from riskplan.metrics.run_metrics import run_metrics, summarize_times

__all__ = ["run_metrics", "summarize_times"]
