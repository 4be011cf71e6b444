"""Every shipped smoke scenario runs end to end with the reference follower."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.metrics import run_metrics
from riskplan.planning import build_planner
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim import OUTCOMES, simulate
from riskplan.vehicle import BMW_320I


@pytest.mark.parametrize("index", range(12))
def test_follower_runs_every_smoke_scenario(smoke_files, index):
    sc = load_scenario(smoke_files[index])
    res = simulate(sc, build_planner("follow"), build_predictor("ground-truth"))
    assert res.outcome in OUTCOMES and res.outcome != "invalid", res.detail
    # its plans are model rollouts with clipped controls: the checker must find them feasible
    assert res.feasible is True, res.feasibility_detail
    m = run_metrics(res, sc.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
    assert m["steps"] == res.steps and np.isfinite(m["steering_rate"])
