"""Fill the prediction cache of a learned predictor for many scenarios, ahead of a bench.

A bench computes a scenario's WaleNet predictions once, in the first of its jobs to reach it, and
every planner replays them from the cache (see :mod:`riskplan.scenario.wale_net`). Computing them
beforehand with :func:`precompute` (``riskplan predict``) takes the prediction pass out of the
bench, lets it run where the compute is (local processes or a Ray cluster, the same pool as the
bench), and makes a killed pass resumable: every scenario's file is written atomically, and a
scenario whose file is there is loaded (for its cache key) but not computed again. The files are keyed by the
scenario file's content and the predictor's settings, so they can be copied between machines.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class PredictTask:
    """One scenario to predict.

    Attributes
    ----------
    path : the scenario file; predictor : predictor name (one with a per-scenario cache);
    cache_dir : the cache folder (None: the predictor's default); torch_threads : threads per task
    """

    path: str
    predictor: str = "wale-net"
    cache_dir: str | None = None
    torch_threads: int = 1


@dataclass(frozen=True)
class PredictResult:
    """What one task did.

    Attributes
    ----------
    scenario : file name; status : "computed", "cached" or "failed: <reason>"
    pairs : predicted (obstacle, step) pairs; seconds : time spent computing (0 when cached)
    """

    scenario: str
    status: str
    pairs: int = 0
    seconds: float = 0.0


def build_cached_predictor(task: PredictTask):
    """The task's predictor; ValueError for one without a per-scenario cache (nothing to precompute)."""
    if task.predictor != "wale-net":
        raise ValueError(f"predictor {task.predictor!r} has nothing to precompute (only wale-net is cached)")
    from riskplan.scenario.wale_net import WaleNetConfig, WaleNetPredictor

    return WaleNetPredictor(WaleNetConfig(cache_dir=task.cache_dir, torch_threads=task.torch_threads))


def precompute(task: PredictTask) -> PredictResult:
    """Compute (or find) the cached predictions of one scenario; never raises for a bad scenario."""
    from riskplan.scenario import ScenarioError, load_scenario

    name = Path(task.path).name
    predictor = build_cached_predictor(task)
    try:
        scenario = load_scenario(task.path)  # as the bench loads it: the same obstacles, the same cache key
    except ScenarioError as exc:
        return PredictResult(name, f"failed: {exc}")
    t0 = time.perf_counter()
    try:
        table = predictor.prepare(scenario)
    except Exception as exc:  # a predictor failure on one file must not end the pass
        return PredictResult(name, f"failed: {type(exc).__name__}: {exc}")
    seconds = 0.0 if table.from_cache else time.perf_counter() - t0
    return PredictResult(name, "cached" if table.from_cache else "computed", int(len(table.step)), seconds)
