"""Compile (or load from numba's cache) every kernel the planners use, before the first timed cycle.

riskplan's numerical kernels are numba functions compiled at their first call and cached on disk
(``cache=True``: ``__pycache__`` next to the module, or ``NUMBA_CACHE_DIR``). Without a cache the
first planning cycle of a process compiles them: on the 2-core benchmark machine 30-36 s inside
one cycle, and a path first met later (a degraded cycle) compiles there (15 s in one cycle of
BENCHMARKS.md, session 27). With the cache, a process's first cycle loads them in about 0.2 s.

:func:`warmup` drives the planners through the shipped scenario in closed loop (a normal run and,
for the hybrid family, one with every candidate above a vanishing threshold, so that the degraded
ranking and the fallback family run too). ``setup.sh`` calls it once (``riskplan warmup``), so a
user's first run finds the cache; the benchmark scripts call it before they time anything.
``tests/test_warmup.py`` checks that after it a run on other scenarios adds no compiled signature.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

SCENARIO = Path(__file__).resolve().parent / "data" / "DEU_IV21-3_1_T-1.xml"
"""The scenario the warm-up drives (shipped with the package)."""

DEFAULT_PLANNERS = ("hybrid", "mpc-only")
"""The planners whose kernels are warmed by default (every other numba user shares theirs)."""


def warmup(planners: tuple[str, ...] = DEFAULT_PLANNERS, predictor: str = "constant-velocity",
           scenario: Path = SCENARIO, progress=None) -> dict[str, float]:
    """Run each planner in closed loop on ``scenario`` so that every numba kernel it calls is compiled
    (first time) or loaded from the cache (later processes).

    Parameters
    ----------
    planners : registry names; a hybrid-family planner (a ``HybridPlanner``) also runs once with
        ``p_coll_max`` = 1e-12, which sends its cycles through the degraded ranking and the fallback
        family
    predictor : the predictor of the runs (its covariances reach the risk kernels)
    scenario : a CommonRoad XML file
    progress : optional callable taking one line of text, called before each run

    Returns
    -------
    dict: planner name -> wall time of its runs [s]
    """
    from riskplan.planning.hybrid import HybridPlanner
    from riskplan.planning.registry import build_planner
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim.loop import SimConfig, simulate

    sc = load_scenario(scenario)
    out = {}
    for name in planners:
        t0 = time.perf_counter()
        planner = build_planner(name)
        runs = [planner]
        if isinstance(planner, HybridPlanner):
            cfg = planner.config
            strict = dataclasses.replace(cfg, sampling=dataclasses.replace(cfg.sampling, p_coll_max=1e-12))
            runs.append(HybridPlanner(strict, model=planner.model, refiner=planner.refiner, name=planner.name))
        for i, p in enumerate(runs):
            if progress is not None:
                progress(f"warm-up: {name} on {sc.scenario_id}" + (" (every candidate above P_coll,max)" if i else ""))
            simulate(sc, p, build_predictor(predictor), SimConfig(check_feasibility=False))
        out[name] = time.perf_counter() - t0
    return out
