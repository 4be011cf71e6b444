"""Property tests (hypothesis): bounds, invariances, swap symmetry, S -> 0 limit, monotonicity."""

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from risk_oracles import region

from riskplan.risk import collision_probability, collision_probability_polygon, rectangle_polygon

fl = st.floats
SET = settings(max_examples=60, deadline=None, derandomize=True)


@st.composite
def scenes(draw):
    def cov():
        sx = draw(fl(0.01, 3.0))
        sy = draw(fl(0.01, 3.0))
        rho = draw(fl(-0.99, 0.99))
        return np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])

    return dict(
        ego_xy=np.array([draw(fl(-8, 8)), draw(fl(-8, 8))]),
        ego_heading=draw(fl(-np.pi, np.pi)),
        ego_cov=cov(),
        ego_size=np.array([draw(fl(0.5, 6.0)), draw(fl(0.5, 3.0))]),
        obs_xy=np.array([draw(fl(-8, 8)), draw(fl(-8, 8))]),
        obs_heading=draw(fl(-np.pi, np.pi)),
        obs_cov=cov(),
        obs_size=np.array([draw(fl(0.5, 6.0)), draw(fl(0.5, 3.0))]),
    )


def _p(s):
    return float(collision_probability(**s))


@SET
@given(scenes())
def test_bounds(s):
    p = _p(s)
    assert 0.0 <= p <= 1.0


@SET
@given(scenes(), fl(-np.pi, np.pi), fl(-50, 50), fl(-50, 50))
def test_common_rotation_and_translation(s, th, dx, dy):
    c, si = np.cos(th), np.sin(th)
    r = np.array([[c, -si], [si, c]])
    t = dict(s)
    t["ego_xy"] = r @ s["ego_xy"] + [dx, dy]
    t["obs_xy"] = r @ s["obs_xy"] + [dx, dy]
    t["ego_heading"] = s["ego_heading"] + th
    t["obs_heading"] = s["obs_heading"] + th
    t["ego_cov"] = r @ s["ego_cov"] @ r.T
    t["obs_cov"] = r @ s["obs_cov"] @ r.T
    assert abs(_p(s) - _p(t)) <= 1e-11


@SET
@given(scenes())
def test_swap_symmetry(s):
    t = {}
    for k in ("xy", "heading", "cov", "size"):
        t["ego_" + k], t["obs_" + k] = s["obs_" + k], s["ego_" + k]
    assert abs(_p(s) - _p(t)) <= 1e-12


@SET
@given(scenes())
def test_swap_symmetry_off_centre_polygons(s):
    ep = rectangle_polygon(s["ego_size"], [0.4 * s["ego_size"][0], 0.0])
    op = rectangle_polygon(s["obs_size"], [0.3 * s["obs_size"][0], 0.1])
    a = collision_probability_polygon(s["ego_xy"], s["ego_heading"], s["ego_cov"], ep,
                                      s["obs_xy"], s["obs_heading"], s["obs_cov"], op)
    b = collision_probability_polygon(s["obs_xy"], s["obs_heading"], s["obs_cov"], op,
                                      s["ego_xy"], s["ego_heading"], s["ego_cov"], ep)
    assert abs(a - b) <= 1e-12


@SET
@given(scenes())
def test_zero_covariance_gives_the_overlap_indicator(s):
    ep = rectangle_polygon(s["ego_size"], [0.4 * s["ego_size"][0], 0.0])
    op = rectangle_polygon(s["obs_size"])
    reg = region(ep, s["ego_heading"], op, s["obs_heading"])
    mu = s["obs_xy"] - s["ego_xy"]
    d = reg.exterior.distance(shapely.Point(mu))
    if d < 1e-6:
        return
    inside = reg.contains(shapely.Point(mu))
    for scale in (0.0, 1e-16):
        p = collision_probability_polygon(s["ego_xy"], s["ego_heading"], scale * s["ego_cov"], ep,
                                          s["obs_xy"], s["obs_heading"], scale * s["obs_cov"], op)
        assert p == float(inside)


@SET
@given(scenes(), fl(1.0, 1.5), fl(1.0, 1.5))
def test_monotone_in_size(s, fl_, fw):
    t = dict(s)
    t["ego_size"] = s["ego_size"] * [fl_, fw]
    t["obs_size"] = s["obs_size"] * [fw, fl_]
    assert _p(t) >= _p(s) - 1e-13
