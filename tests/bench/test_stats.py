"""Wilson intervals and exact McNemar tests against scipy and hand-computed cases; at-fault rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskplan.report.stats import exact_mcnemar, paired_tests, wilson_interval


def test_wilson_hand_computed():
    # 0 / 10: upper = z^2 / (n + z^2) = 3.8415 / 13.8415
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.841459 / 13.841459, rel=1e-6)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.236593, 0.763407), abs=1e-6)
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(10 / 13.841459, rel=1e-6)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def test_wilson_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    for k, n in ((3, 17), (40, 600), (599, 600), (1, 2)):
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_mcnemar_against_scipy_and_by_hand():
    stats = pytest.importorskip("scipy.stats")
    assert exact_mcnemar(0, 5) == pytest.approx(2 / 32)
    assert exact_mcnemar(1, 1) == 1.0 and exact_mcnemar(0, 0) == 1.0
    assert exact_mcnemar(0, 1) == 1.0
    for b, c in ((3, 12), (12, 3), (7, 8), (0, 40), (150, 210), (1, 30)):
        assert exact_mcnemar(b, c) == pytest.approx(stats.binomtest(min(b, c), b + c, 0.5).pvalue, rel=1e-9)


def test_paired_tests_use_common_scenarios():
    rows = []
    for s in range(10):
        rows.append({"label": "a", "scenario": f"s{s}", "outcome": "collision" if s < 6 else "success"})
        if s != 9:  # b did not run s9
            rows.append({"label": "b", "scenario": f"s{s}", "outcome": "collision" if s < 1 else "success"})
    (t,) = paired_tests(rows, lambda r: r["outcome"] == "collision")
    assert (t["a"], t["b"], t["n"], t["only_a"], t["only_b"]) == ("a", "b", 9, 5, 0)
    assert t["p"] == pytest.approx(2 / 32)
    assert t["a_rate"] == pytest.approx(6 / 9) and t["b_rate"] == pytest.approx(1 / 9)


# --- at-fault rule ----------------------------------------------------------------------------

L, W, REAR = 4.5, 1.8, 1.4


def _obstacles(center, heading, v, static=False, k=5):
    from riskplan.scenario.model import ObstacleSet

    xy = np.zeros((1, k + 1, 2))
    xy[0, k] = center
    valid = np.zeros((1, k + 1), bool)
    valid[0, k] = True
    return ObstacleSet(np.array([7]), np.array([[L, W]]), xy, np.full((1, k + 1), heading),
                       np.full((1, k + 1), v), valid, np.array([static]))


def _fault(ego_v, obs_center, obs_v, static=False, heading=0.0, detail="obstacle at step 5"):
    from riskplan.metrics.at_fault import collision_at_fault

    state = np.array([0.0, 0.0, ego_v, 0.0, heading])  # rear axle at the origin, centre at (1.4, 0) rotated
    obs = _obstacles(obs_center, heading, obs_v, static)
    return collision_at_fault(detail, state, 5, obs, (L, W), REAR)


def test_rear_end_while_stopped_or_slower_is_not_at_fault():
    behind = np.array([REAR - L + 0.3, 0.0])  # overlapping the ego's rear by 0.3 m
    assert _fault(0.0, behind, 8.0) is False  # stopped ego, hit from behind
    assert _fault(3.0, behind, 8.0) is False  # slower ego
    # the same rear-end, but the ego is faster than the car behind it (it reversed / braked into it): at fault
    assert _fault(9.0, behind, 8.0) is True
    # rotated scene: same verdicts
    th = 1.0
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    assert _fault(0.0, rot @ (behind - np.array([0.0, 0.0])), 8.0, heading=th) is False


def test_front_side_static_and_road_collisions_are_at_fault():
    ahead = np.array([REAR + L - 0.3, 0.0])
    assert _fault(8.0, ahead, 0.0) is True  # struck a car ahead
    assert _fault(0.0, ahead, 5.0) is True  # even when stopped: it is ahead
    side = np.array([REAR, W - 0.3])
    assert _fault(0.0, side, 8.0) is True  # side contact
    assert _fault(0.0, np.array([REAR - L + 0.3, 0.0]), 0.0, static=True) is True  # static obstacle behind
    assert _fault(0.0, np.array([100.0, 0.0]), 8.0, detail="road boundary at step 5") is True


def test_run_without_collision_has_no_flag():
    from types import SimpleNamespace

    from riskplan.metrics.at_fault import run_at_fault

    assert run_at_fault(SimpleNamespace(outcome="success"), None, (L, W), REAR) is None


def test_table_with_old_header_is_upgraded_before_appending(tmp_path):
    import csv

    from riskplan.bench.table import COLUMNS, ResultsTable

    old = [c for c in COLUMNS if c not in ("at_fault", "predict_ms_median", "predict_prepare_s")]
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(old)
        w.writerow(["s1" if c == "scenario" else "hybrid" if c == "planner" else "collision" if c == "outcome"
                    else "1" if c == "replan_every" else "" for c in old])
    table = ResultsTable(tmp_path)
    table.append({"scenario": "s2", "planner": "hybrid", "predictor": "wale-net", "replan_every": 1,
                  "outcome": "collision", "at_fault": False, "predict_ms_median": 1.5})
    rows = table.read(strict=True)
    assert [r["scenario"] for r in rows] == ["s1", "s2"]
    assert rows[0]["at_fault"] is None and rows[1]["at_fault"] is False and rows[1]["predict_ms_median"] == 1.5
