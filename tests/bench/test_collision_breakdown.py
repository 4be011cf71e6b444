"""The per-collision breakdown's classification rules (benchmarks/collision_breakdown.py)."""

import importlib.util
import math
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "collision_breakdown.py"
_spec = importlib.util.spec_from_file_location("collision_breakdown", _PATH)
bd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bd)


@pytest.mark.parametrize("status, mode, option", [
    ("ok (P = 1.2e-03, acados success)", "ok", ""),
    ("degraded: all 846 candidates above P_coll,max = 0.01 (lowest 9.99e-01); refined #171, acados success "
     "(P = 1.00e+00, no fallback option safer by more than 0.02)", "degraded", ""),
    ("fallback: refinement failed for 3 candidates (x); risk-checked: brake 4.0 m/s^2, keep position "
     "(P = 2.0e-02, clear of the road boundary)", "fallback", "brake 4.0 m/s^2"),
    ("fallback: no candidate; risk-checked: primitive #17 (P = 3.1e-01)", "fallback", "primitive #"),
])
def test_mode_and_option_are_read_from_the_status(status, mode, option):
    assert bd.mode_of(status) == (mode, option)


def test_reported_probability_is_the_executed_plans_last_one():
    assert bd.p_of("degraded: ... (lowest 9.99e-01); refined #1, acados success (P = 1.00e+00, ...)") == 1.0
    assert math.isnan(bd.p_of("fallback: planner failed"))


@pytest.mark.parametrize("args, stage", [
    ((0, "obstacle at step 0", True, "ok", 0.0, 0.0), "initial state"),
    ((12, "road boundary at step 12", True, "fallback", 0.5, math.nan), "road boundary (fallback, 1 s before)"),
    ((12, "obstacle at step 12", False, "ok", 1e-4, 5.0), "hit from behind (ok, 1 s before)"),
    ((12, "obstacle at step 12", True, "degraded", 0.3, 0.5), "no safe option (degraded, 1 s before)"),
    ((12, "obstacle at step 12", True, "ok", 1e-3, 3.0), "prediction error (ok, 1 s before)"),
    ((12, "obstacle at step 12", True, "ok", 1e-3, 1.0), "risk accepted (ok, 1 s before)"),
    ((12, "obstacle at step 12", True, "ok", math.nan, 1.0), "no safe option (ok, 1 s before)"),
])
def test_stage_rules(args, stage):
    assert bd.stage_of(*args, p_max=0.01) == stage


def test_missing_results_file_is_one_error_line_and_exit_2(tmp_path, capsys):
    assert bd.main([str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
