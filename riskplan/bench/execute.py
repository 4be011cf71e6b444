"""Run one job in a worker: load, build, simulate, measure; every failure becomes a row.

``run_job`` never raises for a bad scenario, a crashing planner or a job past its time limit: it
returns a row whose outcome says what happened (invalid / error / timeout) with the reason in
``detail``. It is a module-level function so that process pools and Ray can ship it by name.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
import time
import traceback
from contextlib import contextmanager
from datetime import UTC, datetime

from riskplan.bench.jobs import Job


class JobTimeout(BaseException):
    """Raised inside a job past its time limit (a BaseException: the simulator's planner guard,
    which turns a planner's Exception into outcome invalid, lets it through)."""


@contextmanager
def deadline(seconds: float):
    """Raise :class:`JobTimeout` in this thread after ``seconds`` (SIGALRM; no-op off the main thread or for 0).

    Native code that never returns to Python is only interrupted when it does.
    """
    if not seconds or seconds <= 0 or threading.current_thread() is not threading.main_thread():
        yield
        return

    def _alarm(signum, frame):
        raise JobTimeout()

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    last = tb[-1]
    return f" ({last.filename.split('/')[-1]}:{last.lineno})"


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


def base_row(job: Job) -> dict:
    """The identifying cells every row has, whatever happened."""
    from riskplan import __version__

    return {"scenario": job.scenario, "planner": job.planner, "predictor": job.predictor,
            "replan_every": int(job.replan_every), "config_hash": job.config_hash, "version": __version__,
            "scenario_file": job.scenario_path, "worker": f"{socket.gethostname()}:{os.getpid()}"}


def failure_row(job: Job, outcome: str, detail: str, wall_s: float = math.nan) -> dict:
    """A row for a job that produced no run (outcome invalid, error or timeout)."""
    row = base_row(job)
    row.update(outcome=outcome, detail=detail, steps=0, plan_calls=0, fallbacks=0, wall_s=wall_s,
               finished_at=datetime.now(UTC).isoformat(timespec="seconds"))
    return row


def _load(job: Job):
    """The scenario of ``job`` (a :class:`~riskplan.scenario.Scenario`), or the cells of a row that says why not."""
    from riskplan.config_io import load_settings_text
    from riskplan.scenario import ScenarioError, load_scenario

    settings = load_settings_text(job.settings)
    try:
        return load_scenario(job.scenario_path, config=settings.road_config())
    except ScenarioError as exc:
        return {"outcome": "invalid", "detail": f"scenario: {exc}"}
    except Exception as exc:  # a loader bug, not the file's fault
        return {"outcome": "error", "detail": f"scenario load raised {_reason(exc)}{_where(exc)}"}


def _simulate(job: Job, scenario) -> dict:
    """Build the planner and predictor of ``job``, drive ``scenario`` with them, measure the run."""
    from riskplan.config_io import load_settings_text
    from riskplan.metrics import run_metrics
    from riskplan.planning import build_planner
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate
    from riskplan.vehicle.params import BMW_320I

    settings = load_settings_text(job.settings)
    try:
        planner = settings.build_planner(job.planner) if job.settings else build_planner(job.planner)
    except Exception as exc:
        return {"outcome": "error", "detail": f"planner build raised {_reason(exc)}{_where(exc)}"}
    predictor = settings.build_predictor(job.predictor) if job.settings else build_predictor(job.predictor)
    config = SimConfig(**{**(settings.sim_config().__dict__ if job.settings else {}),
                          "horizon_steps": job.horizon_steps, "replan_every": job.replan_every,
                          "check_feasibility": job.check_feasibility})
    result = simulate(scenario, planner, predictor, config)
    m = run_metrics(result, scenario.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
    t = m["plan_time_ms"]
    official = {}
    if job.official or job.solution_dir:
        from riskplan.scenario.cr_solution import check_run

        try:
            chk = check_run(scenario, result.states, job.cost_function, job.solution_dir or None)
            official = {"cr_valid": chk.valid, "cr_detail": chk.detail, "cr_cost": chk.cost,
                        "cost_function": chk.cost_function}
        except Exception as exc:
            official = {"cr_valid": None, "cr_detail": f"checker raised {_reason(exc)}{_where(exc)}"}
    return {**official, "outcome": m["outcome"], "detail": m["detail"], "steps": m["steps"], "feasible": m["feasible"],
            "feasibility_detail": m["feasibility_detail"], "plan_ms_median": t["median"], "plan_ms_p95": t["p95"],
            "plan_ms_max": t["max"], "plan_calls": m["plan_calls"], "stage_ms": m["stage_ms"],
            "min_obstacle_distance": m["min_obstacle_distance"], "obstacle_cost": m["obstacle_cost"],
            "steering_rate": m["steering_rate"], "long_jerk": m["long_jerk"], "fallbacks": m["fallbacks"],
            "at_fault": m["at_fault"], "predict_ms_median": m["predict_time_ms"]["median"],
            "predict_prepare_s": m["predict_prepare_s"]}


def _timed(job: Job, work) -> tuple[dict, float]:
    """``work()`` under the job's time limit, every failure turned into cells; returns (cells, seconds)."""
    t0 = time.perf_counter()
    try:
        with deadline(job.timeout_s):
            cells = work()
    except JobTimeout:
        cells = {"outcome": "timeout", "detail": f"job exceeded its {job.timeout_s:g} s limit"}
    except Exception as exc:
        cells = {"outcome": "error", "detail": f"harness raised {_reason(exc)}{_where(exc)}"}
    return cells, time.perf_counter() - t0


def _row(job: Job, cells: dict, wall_s: float) -> dict:
    row = base_row(job)
    row.update({"steps": 0, "plan_calls": 0, "fallbacks": 0})
    row.update(cells)
    row["wall_s"] = wall_s
    row["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    return row


def _load_then_simulate(job: Job) -> dict:
    scenario = _load(job)
    return scenario if isinstance(scenario, dict) else _simulate(job, scenario)


def run_job(job: Job) -> dict:
    """Run ``job`` and return its results row (see :data:`riskplan.bench.table.COLUMNS`)."""
    cells, wall_s = _timed(job, lambda: _load_then_simulate(job))
    return _row(job, cells, wall_s)


def run_group(jobs: tuple[Job, ...]) -> list[dict]:
    """Run jobs of one scenario file (and one settings document) on one loaded scenario; one row each.

    The scenario is read once (its XML, route, road boundary and collision checker: a tenth to a
    quarter of a job's time when each planner read it) and shared by the planners: a run reads it and
    never changes it (the judge's only state is a memo of time slices). Each job keeps its own time
    limit, starting with its own planner; the load runs under the first job's limit, and its time is
    shared equally in the rows' ``wall_s``. A scenario that cannot be loaded gives every job the same
    invalid / error / timeout row.
    Rows come back in the order of ``jobs``.
    """
    if not jobs:
        return []
    first = jobs[0]
    if any(j.scenario_path != first.scenario_path or j.settings != first.settings for j in jobs):
        raise ValueError("a job group must share one scenario file and one settings document")
    loaded, load_s = _timed(first, lambda: _load(first))
    share = load_s / len(jobs)
    if isinstance(loaded, dict):  # the load failed: the same reason for every planner
        return [_row(j, dict(loaded), share) for j in jobs]
    rows = []
    for job in jobs:
        cells, wall_s = _timed(job, lambda job=job: _simulate(job, loaded))
        rows.append(_row(job, cells, wall_s + share))
    return rows
