"""riskplan.warmup: after it, planning on other scenarios compiles nothing new (no compilation inside a
timed cycle), and the command's bad input is one line with exit code 2."""

from __future__ import annotations

import sys

import pytest
from numba.core.dispatcher import Dispatcher

from riskplan.cli import main
from riskplan.planning.registry import build_planner
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim.loop import SimConfig, simulate
from riskplan.warmup import warmup


def _signatures() -> dict[str, set[str]]:
    """Every numba dispatcher defined in a riskplan module -> its compiled (or cache-loaded) signatures."""
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("riskplan"):
            for key, obj in vars(mod).items():
                if isinstance(obj, Dispatcher) and obj.__module__ == name:
                    out[f"{name}.{key}"] = {str(s) for s in obj.signatures}
    return out


@pytest.fixture(scope="module")
def warmed():
    times = warmup()
    return times, _signatures()


def test_warmup_reaches_the_planners_kernels(warmed):
    times, sigs = warmed
    assert set(times) == {"hybrid", "mpc-only"} and all(t > 0 for t in times.values())
    for kernel in ("riskplan.risk.group_max.group_max_kernel", "riskplan.risk.kernel.pair_kernel",
                   "riskplan.planning.cost_kernel.terms_kernel", "riskplan.primitives.activations.activations_into",
                   "riskplan.scenario.projection._frame_kernel"):
        assert sigs.get(kernel), f"{kernel} not compiled by the warm-up"


@pytest.mark.parametrize("planner, scenario, predictor", [
    ("hybrid", "DEU_Muc-1_1_T-1.xml", "constant-velocity"),     # degraded cycles and fallbacks
    ("rbfn-only", "CHN_Qingdao-13_7_T-1.xml", "ground-truth"),
    ("mpc-only", "DEU_A9-1_1_T-1.xml", "constant-velocity"),
])
def test_no_new_compilation_after_warmup(warmed, smoke_files, planner, scenario, predictor):
    _, before = warmed
    path = next(f for f in smoke_files if f.name == scenario)
    res = simulate(load_scenario(path), build_planner(planner), build_predictor(predictor),
                   SimConfig(check_feasibility=False))
    assert len(res.plan_times) > 0
    after = _signatures()
    new = {k: v - before.get(k, set()) for k, v in after.items() if v - before.get(k, set())}
    assert not new, f"compiled after the warm-up: {new}"
    before.update(after)


def test_warmup_command_bad_planner_is_one_line_exit_2(capsys):
    assert main(["warmup", "--planners", "hybrid,nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]
