"""Every shipped smoke scenario with the hybrid planner: no crash, and a feasible driven
trajectory (drivability checker) whenever the outcome is not invalid."""

from __future__ import annotations

import pytest

from riskplan.planning import build_planner
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim import simulate


@pytest.fixture(scope="module")
def hybrid():
    return build_planner("hybrid")


@pytest.mark.parametrize("index", range(12))
def test_hybrid_on_every_smoke_scenario(smoke_files, hybrid, index):
    sc = load_scenario(smoke_files[index])
    res = simulate(sc, hybrid, build_predictor("ground-truth"))
    assert res.outcome != "invalid", res.detail
    assert res.feasible is True, res.feasibility_detail
