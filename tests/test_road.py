"""Road model on a synthetic straight two-lane road, and on a shipped scenario."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from riskplan.scenario.road import RoadModel, lateral_clearance, resample_polyline


def _straight_road() -> RoadModel:
    xy = resample_polyline(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.5)
    n = len(xy)
    theta = np.zeros(n)
    road_poly = shapely.box(0.0, -1.75, 100.0, 5.25)  # two 3.5 m lanes, path in the right one
    d_left, d_right = lateral_clearance(xy, theta, road_poly)
    s = np.linspace(0, 100.0, n)
    return RoadModel(s, xy, theta, np.zeros(n), d_left, d_right, np.full(n, 10.0), 80.0)


def test_lateral_bounds_of_a_straight_two_lane_road():
    road = _straight_road()
    lo, hi = road.lateral_bounds(np.array([10.0, 50.0, 90.0]))
    np.testing.assert_allclose(lo, -1.75, atol=1e-9)
    np.testing.assert_allclose(hi, 5.25, atol=1e-9)
    lo, hi = road.lateral_bounds(50.0, margin=0.8)
    assert lo == pytest.approx(-0.95) and hi == pytest.approx(4.45)


def test_projection_round_trip():
    road = _straight_road()
    s, d = road.project(np.array([[12.3, 0.7], [40.0, -1.2], [99.0, 4.0]]))
    np.testing.assert_allclose(s, [12.3, 40.0, 99.0], atol=1e-9)
    np.testing.assert_allclose(d, [0.7, -1.2, 4.0], atol=1e-9)
    back = road.to_global(s, d)
    np.testing.assert_allclose(back, [[12.3, 0.7], [40.0, -1.2], [99.0, 4.0]], atol=1e-9)


def test_projection_on_a_circle_matches_polar_coordinates():
    radius = 30.0
    phi = np.linspace(0, np.pi, 2000)
    xy = np.stack([radius * np.cos(phi), radius * np.sin(phi)], -1)
    xy = resample_polyline(xy, 0.25)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    theta = np.unwrap(np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])))
    n = len(s)
    road = RoadModel(s, xy, theta, np.full(n, 1 / radius), np.ones(n), np.ones(n), np.ones(n), s[-1])
    ang = np.array([0.5, 1.0, 2.0])
    r = np.array([28.0, 31.0, 30.0])
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
    ps, pd = road.project(pts)
    # projecting an offset point onto chords shifts s by at most |d| / R * spacing / 2
    bound = np.abs(radius - r) / radius * road.spacing / 2 + 1e-3
    assert np.all(np.abs(ps - radius * ang) <= bound)
    np.testing.assert_allclose(pd, radius - r, atol=1e-3)  # left of a CCW path is inwards


def test_shipped_scenario_road_is_consistent(smoke_files):
    from riskplan.scenario import load_scenario

    sc = load_scenario(smoke_files[0])
    road = sc.road
    s0, d0 = road.project(sc.ego_initial[None, :2])
    assert abs(d0[0]) < 2.0
    lo, hi = road.lateral_bounds(s0[0] + np.arange(0, 30, 5.0))
    assert np.all(hi > 0) and np.all(lo < 0)
    assert np.all(road.v_ref >= 0) and np.all(road.v_ref <= 28)
    assert np.allclose(np.diff(road.s), road.spacing)
