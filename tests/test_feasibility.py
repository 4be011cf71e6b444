"""The driven-trajectory feasibility verdict: the recorded-input fast path against the checker's own
full reconstruction (commonroad_dc ``trajectory_feasibility``, the oracle) on real runs."""

from __future__ import annotations

import commonroad_dc.feasibility.feasibility_checker as fc
import numpy as np
import pytest

from riskplan.planning import build_planner
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def run(smoke_files):
    sc = load_scenario(smoke_files[0])
    res = simulate(sc, build_planner("follow"), build_predictor("ground-truth"), SimConfig(check_feasibility=False))
    assert len(res.states) > 10
    return sc, res


def _count_reconstructions(monkeypatch) -> list[int]:
    calls = [0]
    real = fc.state_transition_feasibility

    def counting(*args, **kwargs):
        calls[0] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(fc, "state_transition_feasibility", counting)
    return calls


def test_recorded_inputs_give_the_checkers_verdict_without_reconstruction(run, monkeypatch):
    sc, res = run
    full = sc.judge.feasible(res.states, res.dt)  # every transition reconstructed by SLSQP
    calls = _count_reconstructions(monkeypatch)
    fast = sc.judge.feasible(res.states, res.dt, res.controls)
    assert fast == full == (True, "feasible")
    assert calls[0] == 0  # every transition explained by its recorded input


def test_wrong_inputs_fall_back_to_the_reconstruction(run, monkeypatch):
    sc, res = run
    calls = _count_reconstructions(monkeypatch)
    wrong = res.controls.copy()
    # 8 m/s^2 more moves the simulated next state by 4 cm (over the checker's 2 cm) or leaves the
    # input bounds: the recorded input explains no transition (the checker's criteria ignore the
    # velocity itself, so a small error in a would still pass, as it does for the reconstruction)
    wrong[:, 0] += 8.0
    assert sc.judge.feasible(res.states, res.dt, wrong) == (True, "feasible")
    assert calls[0] == len(res.states) - 1


def test_a_teleport_is_infeasible_at_the_same_step_both_ways(run):
    sc, res = run
    states = res.states.copy()
    k = len(states) // 2
    states[k:, 1] += 0.5  # a 0.5 m sideways jump between states k - 1 and k
    full = sc.judge.feasible(states, res.dt)
    fast = sc.judge.feasible(states, res.dt, res.controls)
    assert full == fast == (False, f"infeasible transition at step {k - 1}")


def test_inputs_outside_the_checkers_bounds_are_not_accepted(run, monkeypatch):
    sc, res = run
    # a steering rate far above the BMW 320i's limit reproduces nothing the checker allows:
    # the fast path must not accept it, whatever the states
    controls = res.controls.copy()
    controls[:, 1] = 50.0
    calls = _count_reconstructions(monkeypatch)
    assert sc.judge.feasible(res.states, res.dt, controls) == (True, "feasible")
    assert calls[0] == len(res.states) - 1
    assert np.isfinite(res.controls).all()
