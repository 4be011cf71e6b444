"""The risk-checked fallback: the safest manoeuvre that keeps clear of the road boundary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskplan.planning.fallback import FallbackConfig, choose_fallback, fallback_family, risk_checked_fallback
from riskplan.planning.risk_eval import trajectory_risk
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.vehicle import BMW_320I, check_limits


def test_choose_fallback_rules():
    opts = [(f"o{i}", None) for i in range(4)]
    # the lowest probability among those clear of the boundary; the touching one is never chosen
    assert choose_fallback(opts, np.array([0.5, 0.0, 0.2, 0.3]), np.array([-1, 5, -1, -1]))[0] == 2
    # ties (within tie_tol) go to the first in family order
    assert choose_fallback(opts, np.array([0.3, 0.1, 0.1 + 1e-6, 0.1]), np.full(4, -1))[0] == 1
    # every option touches: the latest contact, then the lowest probability
    idx, why = choose_fallback(opts, np.array([0.1, 0.9, 0.5, 0.2]), np.array([3, 12, 12, 7]))
    assert idx == 2 and "latest" in why
    # late contact (at least late_contact steps ahead) counts as clear: the planner replans first
    idx, why = choose_fallback(opts, np.array([0.1, 0.9, 0.5, 0.2]), np.array([3, 12, 12, 7]), late_contact=10)
    assert idx == 2 and "latest" not in why and "10 steps ahead" in why
    idx, _ = choose_fallback(opts, np.array([0.9, 0.05, 0.5, 0.2]), np.array([-1, 10, 12, 9]), late_contact=10)
    assert idx == 1                                   # contact at step 10 = late_contact: clear enough
    idx, _ = choose_fallback(opts, np.array([0.9, 0.05, 0.5, 0.2]), np.array([-1, 9, 12, 9]), late_contact=10)
    assert idx == 2                                   # step 9 is too early


def test_early_contact_counts_where_every_clear_option_is_risky():
    """A brake certain to hit a vehicle (P = 1, clear of the boundary) against a primitive that touches
    the boundary 15 steps ahead (P = 1e-3): with the early-contact rule the primitive wins; it does not
    where a clear option is acceptable, nor where the contact is earlier than ``early_contact``."""
    opts = [(f"o{i}", None) for i in range(3)]
    fc = np.array([-1, 15, 5])
    p = np.array([1.0, 1e-3, 0.0])
    assert choose_fallback(opts, p, fc, late_contact=23)[0] == 0                 # rule off: the clear one
    idx, why = choose_fallback(opts, p, fc, late_contact=23, early_contact=10, p_safe=0.01)
    assert idx == 1 and "10 steps ahead or later count" in why                   # step 5 is still too early
    p_ok = np.array([0.005, 1e-3, 0.0])                                          # clear and acceptable: kept
    assert choose_fallback(opts, p_ok, fc, late_contact=23, early_contact=10, p_safe=0.01)[0] == 0
    # every option touching early: the latest contact, as without the rule
    idx, why = choose_fallback(opts, p, np.array([3, 4, 5]), late_contact=23, early_contact=10, p_safe=0.01)
    assert idx == 2 and "latest" in why
    with pytest.raises(ValueError):
        FallbackConfig(primitive_rollout="raw")


def test_fallback_config_is_validated():
    with pytest.raises(ValueError):
        FallbackConfig(decels=())
    with pytest.raises(ValueError):
        FallbackConfig(lane_width=0.0)
    with pytest.raises(ValueError):
        FallbackConfig(accels=(-1.0,))
    with pytest.raises(ValueError):
        FallbackConfig(switch_margin=-0.1)


def test_the_family_keeps_going_along_the_path_too(tmp_path):
    """Besides braking, the family holds the speed and regains the reference velocity along the
    path (a car stopping in front of traffic that keeps its speed is not safe): holding keeps v,
    accelerating never exceeds the path's reference velocity, every option within the limits."""
    from synthetic import straight_road_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", ego_v=6.0))
    fam = dict(fallback_family(sc.ego_initial, sc.road, sc.dt, 30))
    hold, acc = fam["hold speed, keep position"], fam["accelerate 1.0 m/s^2, keep position"]
    np.testing.assert_allclose(hold.states[:, 2], 6.0, atol=1e-9)
    v_ref = sc.road.velocity_at(sc.road.project(acc.states[:, :2])[0])
    dv = np.diff(acc.states[:, 2])
    assert np.all(dv >= -1e-9) and np.all(dv <= 0.1 + 1e-9) and np.all(acc.states[:, 2] <= v_ref.max() + 1e-9)
    assert acc.states[-1, 2] > 6.0 + 2.0 or acc.states[-1, 2] >= v_ref.max() - 1e-6
    for name, t in fam.items():
        assert check_limits(t.states, t.controls).ok, name
    assert list(fam)[0].startswith("brake 8.0")           # braking first: the tie-break winner


def test_the_planners_own_trajectory_is_kept_unless_clearly_riskier(tmp_path):
    """risk_checked_fallback with ``first`` (the hybrid's degraded mode): the planner's trajectory
    wins unless a family option is safer by more than ``first_margin``."""
    sc, pred = _rear_end_scene(tmp_path)

    def risk(x):
        return trajectory_risk(x, pred, 0.1)[0]

    family = fallback_family(sc.ego_initial, sc.road, sc.dt, 30)
    p = risk(np.stack([t.states for _, t in family]))
    # the riskiest family member as "the planner's choice": a safer option replaces it ...
    worst = int(np.argmax(p))
    mine = ("selected", family[worst][1])
    out = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, lambda x: -1, first=mine,
                                first_margin=0.02)
    assert out.name != "selected" and out.p_coll == pytest.approx(p.min())
    # ... unless the margin covers the difference
    out = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, lambda x: -1, first=mine,
                                first_margin=float(p[worst] - p.min()) + 1e-3)
    assert out.name == "selected"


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
    def contact(x):
        return wall.first_collision(x[:, :2], x[:, 4])

    # by default an option meeting the wall only after the ego could stop (10 m/s / 8 m/s^2 = 1.25 s)
    # plus 1 s, i.e. at step 23 or later, counts as clear
    late = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, contact)
    assert late.clear or contact(late.trajectory.states) >= 23
    walled = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, contact,
                                   config=FallbackConfig(late_contact_s=-1.0))
    assert walled.clear and walled.trajectory.states[:, 1].max() <= 0.9
    assert "lane change left" not in walled.name and walled.n_touching > 0
    assert walled.p_coll > free.p_coll
    for choice in (free, walled):
        assert check_limits(choice.trajectory.states, choice.trajectory.controls).ok
        np.testing.assert_allclose(choice.trajectory.states[0], sc.ego_initial)


def test_the_batched_family_equals_the_one_option_rule(tmp_path):
    """Oracle: every option of the (vectorised) family equals a step-by-step rollout with the
    scalar pure-pursuit and longitudinal-room rules."""
    from synthetic import straight_road_scenario

    from riskplan.planning.tracking import longitudinal_room, pure_pursuit_steering_rate
    from riskplan.vehicle.model import rk4_step

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", ego_v=9.0))
    ego = sc.ego_initial.copy()
    ego[1], ego[4] = 0.6, 0.05
    road = sc.road
    cfg = FallbackConfig()
    fam = fallback_family(ego, road, sc.dt, 30, cfg)
    assert len(fam) >= 2 * (len(cfg.decels) + len(cfg.accels))
    for name, traj in fam:
        accel = -float(name.split()[1]) if name.startswith("brake") else (
            0.0 if name.startswith("hold") else float(name.split()[1]))
        s0, d0 = road.project(ego[None, :2])
        d = {"keep position": float(d0[0]), "to the reference path": 0.0,
             "lane change left": float(d0[0]) + cfg.lane_width,
             "lane change right": float(d0[0]) - cfg.lane_width}[name.split(", ")[1]]
        x = ego.copy()
        for k in range(30):
            s = float(road.project(x[None, :2])[0][0])
            vd = pure_pursuit_steering_rate(x, road, s, lateral_offset=d)
            room = BMW_320I.a_max * longitudinal_room(x)
            if accel < 0:
                a = -min(-accel, room, x[2] / sc.dt)
            else:
                a = min(accel, room, max(float(road.velocity_at(np.array([s]))[0]) - x[2], 0.0) / sc.dt)
            np.testing.assert_allclose(traj.controls[k], [a, vd], atol=1e-9, err_msg=name)
            x = rk4_step(x, np.array([a, vd]), sc.dt)
            x[2] = max(x[2], 0.0)
            np.testing.assert_allclose(traj.states[k + 1], x, atol=1e-9, err_msg=name)


def test_acceptable_options_ranked_by_cost():
    """choose_fallback with ``cost`` and ``p_accept``: among the clear options at or below the
    threshold the cheapest wins (not the first near-zero probability); without an acceptable clear
    option the lowest probability rule applies as before."""
    opts = [(f"o{i}", None) for i in range(4)]
    fc = np.array([-1, -1, 7, -1])
    p = np.array([0.0, 0.004, 0.0, 0.02])
    cost = np.array([50.0, 3.0, 1.0, 0.5])       # o2 is cheapest but touches the boundary, o3 too risky
    idx, why = choose_fallback(opts, p, fc, cost=cost, p_accept=0.01)
    assert idx == 1 and "lowest cost" in why
    assert choose_fallback(opts, p, fc)[0] == 0  # default: the lowest probability, family order
    idx, why = choose_fallback(opts, np.array([0.3, 0.2, 0.0, 0.5]), fc, cost=cost, p_accept=0.01)
    assert idx == 1 and "lowest collision probability" in why


def test_acceptable_by_cost_keeps_going_where_braking_is_not_needed(tmp_path):
    """On an empty straight road every family option is at P = 0: by default the strongest braking
    wins the tie; with ``acceptable_by_cost`` the option the planner's cost prefers (keeping the
    reference speed) is taken, and it is itself at P = 0 and clear of the boundary."""
    from synthetic import straight_road_scenario

    from riskplan.planning.config import CostWeights
    from riskplan.planning.cost import cost_terms

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", dynamic_obstacles=[]))
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)

    def risk(x):
        return trajectory_risk(x, pred, 0.1)[0]

    def cost(x, p_x):
        return cost_terms(x, sc.dt, sc.road, p_x, CostWeights())["total"]

    base = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, lambda x: -1)
    assert base.name.startswith("brake 8")
    cfg = FallbackConfig(acceptable_by_cost=True)
    out = risk_checked_fallback(sc.ego_initial, sc.road, sc.dt, 30, risk, lambda x: -1, config=cfg,
                                cost_fn=cost, p_accept=0.01)
    assert not out.name.startswith("brake") and out.p_coll == 0.0 and out.clear
    family = fallback_family(sc.ego_initial, sc.road, sc.dt, 30, cfg)
    costs = cost(np.stack([t.states for _, t in family]), np.zeros(len(family)))
    assert out.name == family[int(np.argmin(costs))][0]
