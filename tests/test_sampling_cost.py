"""Goal sampling and the cost table against hand-computed values on a straight road."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from riskplan.planning.config import CostWeights
from riskplan.planning.cost import cost_terms
from riskplan.planning.sampling import footprint_on_road, longitudinal_bounds, sample_goals
from riskplan.scenario.road import RoadModel, lateral_clearance, resample_polyline
from riskplan.vehicle import BMW_320I

P = BMW_320I


def _road(v_ref: float = 10.0) -> RoadModel:
    xy = resample_polyline(np.array([[-50.0, 0.0], [300.0, 0.0]]), 0.5)
    n = len(xy)
    theta = np.zeros(n)
    d_left, d_right = lateral_clearance(xy, theta, shapely.box(-60, -1.75, 310, 5.25))
    return RoadModel(np.linspace(0, 350, n), xy, theta, np.zeros(n), d_left, d_right, np.full(n, v_ref), 300.0)


def test_longitudinal_bounds_closed_forms():
    d_b, d_a = longitudinal_bounds(5.0, 3.0, dt=1e-3)
    assert d_b == pytest.approx(5.0**2 / (2 * P.a_max), abs=1e-2)  # stops within the horizon
    t_s = (P.v_switch - 5.0) / P.a_max  # time to v_s at full acceleration
    d_to_vs = 5.0 * t_s + 0.5 * P.a_max * t_s**2
    # above v_s: v dv/dt = a_max v_s  ->  v(t)^2 = v_s^2 + 2 a_max v_s t
    tt = 3.0 - t_s
    v_end = np.sqrt(P.v_switch**2 + 2 * P.a_max * P.v_switch * tt)
    d_above = (v_end**3 - P.v_switch**3) / (3 * P.a_max * P.v_switch)
    assert d_a == pytest.approx(d_to_vs + d_above, rel=2e-3)
    assert longitudinal_bounds(0.0, 3.0)[0] == 0.0


def test_goal_grid_on_a_straight_two_lane_road():
    road = _road()
    ego = np.array([0.0, 0.0, 10.0, 0.0, 0.0])  # s = 50 on the path
    g = sample_goals(ego, road, dx=2.0, dy=2.0, dtheta=0.16, n_theta_side=2, horizon=3.0)
    d_b, d_a = longitudinal_bounds(10.0, 3.0)
    stations = np.unique(np.round(g.s - 50.0, 6))
    np.testing.assert_allclose(np.diff(stations), 2.0)
    assert stations[0] >= d_b - 1e-9 and stations[-1] <= d_a + 1e-9
    # lateral grid through d = 0 inside [-1.75 + w/2, 5.25 - w/2]: d in {0, 2, 4}
    np.testing.assert_allclose(np.unique(np.round(g.d, 9)), [0.0, 2.0, 4.0])
    np.testing.assert_allclose(np.unique(np.round(g.theta, 9)), [-0.32, -0.16, 0.0, 0.16, 0.32])
    assert len(g) == len(stations) * 3 * 5
    np.testing.assert_allclose(g.xy[:, 1], g.d)


def test_cost_terms_zero_for_perfect_tracking_and_closed_form_offsets():
    road = _road(10.0)
    dt = 0.1
    t = np.arange(31) * dt
    base = np.zeros((31, 5))
    base[:, 0] = 10.0 * t
    base[:, 2] = 10.0
    offset = base.copy()
    offset[:, 1] = 1.0
    accel = base.copy()
    accel[:, 2] = 10.0 + 1.0 * t
    accel[:, 0] = 10.0 * t + 0.5 * t**2
    states = np.stack([base, offset, accel])
    terms = cost_terms(states, dt, road, np.array([0.0, 0.0, 0.02]))
    w = CostWeights()
    assert terms["total"][0] == pytest.approx(0.0, abs=1e-9)
    assert terms["path"][1] == pytest.approx(w.path * dt * 30 * 1.0 + w.path_terminal * 1.0)
    assert terms["total"][1] == pytest.approx(terms["path"][1])
    dv = t[1:]
    assert terms["velocity"][2] == pytest.approx(w.velocity * dt * np.sum(dv**2) + w.velocity_terminal * 3.0**2)
    a_bar = P.a_max * P.v_switch / np.maximum(accel[:-1, 2], P.v_switch)
    assert terms["acceleration"][2] == pytest.approx(w.acceleration * dt * np.sum((1.0 / a_bar) ** 2))
    assert terms["jerk"][2] == pytest.approx(0.0, abs=1e-9)
    assert terms["collision"][2] == pytest.approx(w.collision * (100 * 0.02) ** 2)
    assert not terms["off_road"].any()


def test_leaving_the_road_is_flagged_and_costed_on_the_papers_scale():
    road = _road()
    states = np.zeros((1, 31, 5))
    states[0, :, 0] = np.linspace(0, 30, 31)
    states[0, :, 1] = np.linspace(0, -3.0, 31)  # drifts across the right edge (-1.75)
    states[0, :, 2] = 10.0
    terms = cost_terms(states, 0.1, road, np.zeros(1))
    # the right corners (rear axle y - 0.9 m, heading ~ -0.1 rad) leave -1.75 + 0.1 m margin
    y_corner = states[0, 1:, 1] - P.width / 2 * np.cos(np.arctan2(-3.0, 30.0))
    expect = np.max(np.maximum(-1.65 - y_corner, 0.0))
    assert terms["off_road"][0] and terms["road_excess"][0] == pytest.approx(expect, abs=0.15)
    assert terms["road"][0] == 0.0 and terms["total"][0] < 1e3       # default: a rejection, not a cost
    w = CostWeights(road=10.0)
    costed = cost_terms(states, 0.1, road, np.zeros(1), w)
    assert 0.0 < costed["road"][0] < 10.0 * 3.0 * expect**2 + 1e-9


def test_footprint_filter_drops_goals_whose_corners_leave_the_road():
    road = _road()
    ego = np.array([10.0, 0.0, 10.0, 0.0, 0.0])
    g = sample_goals(ego, road, dx=2.0, dy=2.0, dtheta=0.16, n_theta_side=2, horizon=3.0)
    on = footprint_on_road(g, road, margin=0.1)
    # oracle: the corners of each goal's footprint, by hand, against the road edges -1.75 / 5.25
    th = g.theta - road.heading_at(g.s)
    front, rear, half = P.rear_axle_to_center + P.length / 2, P.rear_axle_to_center - P.length / 2, P.width / 2
    ys = [g.d + lon * np.sin(th) + lat * np.cos(th) for lon in (front, rear) for lat in (half, -half)]
    inside = np.all([(y >= -1.75 + 0.1 - 1e-6) & (y <= 5.25 - 0.1 + 1e-6) for y in ys], axis=0)
    assert on.sum() < len(g) and np.array_equal(on, inside)
