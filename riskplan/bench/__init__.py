"""Benchmark runner: one job per (scenario, planner), a resumable results table, local or Ray workers.

The only package (with :mod:`riskplan.report`) that composes everything below it; the only one
that imports ray (lazily, in :mod:`riskplan.bench.pool`).
"""

from riskplan.bench.jobs import Job, discover_scenarios, make_jobs
from riskplan.bench.runner import BenchConfig, BenchSummary, run_bench
from riskplan.bench.table import COLUMNS, ResultsTable, TableError

__all__ = ["COLUMNS", "BenchConfig", "BenchSummary", "Job", "ResultsTable", "TableError", "discover_scenarios",
           "make_jobs", "run_bench"]
