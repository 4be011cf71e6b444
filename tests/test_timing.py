"""Goal timing of the reference velocity."""

import math

import numpy as np

from riskplan.planning.timing import GoalTiming, TimedRoad, timed_road
from riskplan.scenario.road import RoadModel


def _road(cap: float = 12.0) -> RoadModel:
    n = 401
    s = np.linspace(0, 200, n)
    xy = np.stack([s, np.zeros(n)], -1)
    v_cap = np.full(n, cap)
    v_cap[300:] = 5.0                       # a slower stretch from s = 150 m
    return RoadModel(s, xy, np.zeros(n), np.zeros(n), np.full(n, 3.0), np.full(n, 3.0),
                     np.minimum(8.0, v_cap), 180.0, v_cap)


def test_base_velocity_aims_at_the_middle_of_the_interval():
    g = GoalTiming(t_mid=10.0, s_goal=180.0, velocity=None)
    assert math.isclose(g.base_velocity(80.0, 0.0), 10.0)        # 100 m in 10 s
    assert math.isclose(g.base_velocity(80.0, 5.0), 20.0)        # late: faster
    assert g.base_velocity(80.0, 9.5) == np.inf                  # under 1 s left: as fast as the caps allow
    assert g.base_velocity(180.0, 1.0) is None                   # at the goal centre: static reference
    gv = GoalTiming(t_mid=10.0, s_goal=180.0, velocity=(0.0, 6.0))
    assert gv.base_velocity(80.0, 0.0) == 6.0                    # the goal's velocity interval


def test_timed_road_keeps_the_caps_and_delegates():
    road = _road()
    tr = TimedRoad(road, 20.0)
    np.testing.assert_array_equal(tr.velocity_at(np.array([10.0, 100.0, 160.0])), [12.0, 12.0, 5.0])
    np.testing.assert_array_equal(TimedRoad(road, 3.0).velocity_at(np.array([10.0, 160.0])), [3.0, 3.0])
    assert tr.length == road.length and tr.s_goal == road.s_goal
    s, d = tr.project(np.array([[50.0, 1.0]]))
    assert math.isclose(float(s[0]), 50.0) and math.isclose(float(d[0]), 1.0)
    # the static model is unchanged and used where the timing does not apply
    np.testing.assert_array_equal(road.velocity_at(np.array([10.0, 160.0])), [8.0, 5.0])
    assert timed_road(road, None, np.array([0.0, 0.0]), 3.0) is road
    g = GoalTiming(t_mid=10.0, s_goal=180.0, velocity=None)
    assert timed_road(road, g, np.array([190.0, 0.0]), 3.0) is road
    assert timed_road(road, g, np.array([80.0, 0.0]), 0.0).v_base == 10.0


def test_road_model_cap_defaults_to_the_reference():
    n = 11
    s = np.linspace(0, 10, n)
    r = RoadModel(s, np.stack([s, 0 * s], -1), 0 * s, 0 * s, 1 + 0 * s, 1 + 0 * s, np.full(n, 7.0), 9.0)
    np.testing.assert_array_equal(r.velocity_cap_at(np.array([2.0])), [7.0])


def test_the_fused_road_frame_sees_the_timed_reference():
    """The cost's road frame (riskplan.scenario.projection.road_frame, which interpolates the
    road's ``v_ref`` array itself) must track the timed reference, not the static one: before
    this was fixed, ``hybrid-timed`` planned exactly as ``hybrid``."""
    from riskplan.scenario.projection import road_frame

    road = _road()
    rng = np.random.default_rng(3)
    n_c, n_t = 200, 30                          # >= GRID_MIN_POINTS: the fused (numba) path
    s0 = rng.uniform(5.0, 190.0, (n_c, 1)) + 0.5 * np.arange(n_t)
    states = np.stack([s0, rng.uniform(-1, 1, (n_c, n_t)), np.full((n_c, n_t), 8.0),
                       np.zeros((n_c, n_t)), np.zeros((n_c, n_t))], -1)
    corners = np.array([(3.68, 0.805), (3.68, -0.805), (-0.83, 0.805), (-0.83, -0.805)])
    for v_base in (3.0, 10.0, 20.0):
        tr = TimedRoad(road, v_base)
        got = road_frame(tr, states, corners, 0.1)
        np.testing.assert_allclose(got["v_ref"], tr.velocity_at(got["s"]), rtol=0, atol=1e-9)
        # oracle: min(v_base, cap) read off the closed-form profile (12 m/s, 5 m/s from 150 m on;
        # the cap ramps between the grid nodes at 149.5 and 150 m)
        s = got["s"]
        far = np.abs(s - 149.75) > 0.5
        want = np.minimum(v_base, np.where(s < 150.0, 12.0, 5.0))
        np.testing.assert_allclose(got["v_ref"][far], want[far], rtol=0, atol=1e-9)
    static = road_frame(road, states, corners, 0.1)["v_ref"]
    assert not np.allclose(static, road_frame(TimedRoad(road, 11.0), states, corners, 0.1)["v_ref"])
