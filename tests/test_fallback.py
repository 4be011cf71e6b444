"""The risk-checked fallback: the safest manoeuvre that keeps clear of the road boundary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskplan.planning.fallback import FallbackConfig, choose_fallback, fallback_family, risk_checked_fallback
from riskplan.planning.risk_eval import trajectory_risk
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.vehicle import check_limits


def test_choose_fallback_rules():
    opts = [(f"o{i}", None) for i in range(4)]
    # the lowest probability among those clear of the boundary; the touching one is never chosen
    assert choose_fallback(opts, np.array([0.5, 0.0, 0.2, 0.3]), np.array([-1, 5, -1, -1]))[0] == 2
    # ties (within tie_tol) go to the first in family order
    assert choose_fallback(opts, np.array([0.3, 0.1, 0.1 + 1e-6, 0.1]), np.full(4, -1))[0] == 1
    # every option touches: the latest contact, then the lowest probability
    idx, why = choose_fallback(opts, np.array([0.1, 0.9, 0.5, 0.2]), np.array([3, 12, 12, 7]))
    assert idx == 2 and "latest" in why


def test_fallback_config_is_validated():
    with pytest.raises(ValueError):
        FallbackConfig(decels=())
    with pytest.raises(ValueError):
        FallbackConfig(lane_width=0.0)


class _LeftWall:
    """A road boundary double: a wall along y = 0.9 (the left lane is forbidden)."""

    def first_collision(self, center_xy, heading):
        hit = np.flatnonzero(center_xy[:, 1] > 0.9)
        return int(hit[0]) if hit.size else -1


def _rear_end_scene(tmp_path: Path):
    """A car closing in from behind at 18 m/s in the ego's lane: braking in the lane is hit (P ~ 1),
    changing to the left lane while braking gently is the least risky manoeuvre."""
    from synthetic import straight_road_scenario

    k = np.arange(120)
    dyn = np.stack([-8.0 + 1.8 * k, np.zeros(120), np.zeros(120), np.full(120, 18.0)], -1)
    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", dynamic_obstacles=[dyn]))
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)
    return sc, pred


def test_the_least_risky_fallback_is_chosen_unless_it_hits_the_road_boundary(tmp_path):
    sc, pred = _rear_end_scene(tmp_path)

    def risk(x):
        return trajectory_risk(x, pred, 0.1)[0]

    family = fallback_family(sc.ego_initial, sc.road, sc.dt, 30)
    names = [n for n, _ in family]
    assert any("lane change left" in n for n in names) and not any("lane change right" in n for n in names)
    p = risk(np.stack([t.states for _, t in family]))
    free = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, lambda x: -1)
    assert "lane change left" in free.name and free.p_coll == pytest.approx(p.min())
    assert free.p_coll < 0.9 and free.clear
    wall = _LeftWall()
    walled = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk,
                                   lambda x: wall.first_collision(x[:, :2], x[:, 4]))
    assert walled.clear and walled.trajectory.states[:, 1].max() <= 0.9
    assert "lane change left" not in walled.name and walled.n_touching > 0
    assert walled.p_coll > free.p_coll
    for choice in (free, walled):
        assert check_limits(choice.trajectory.states, choice.trajectory.controls).ok
        np.testing.assert_allclose(choice.trajectory.states[0], sc.ego_initial)
