"""Minkowski merge against the convex hull of all vertex differences (shapely)."""

import numpy as np
import pytest
import shapely
from risk_oracles import region, world_vertices

from riskplan.risk import minkowski_collision_region, rectangle_polygon


def _random_convex(rng, k):
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = rng.uniform(0.5, 3.0)
    pts = np.stack([rad * np.cos(ang), 0.6 * rad * np.sin(ang)], -1) + rng.normal(0, 1, 2)
    hull = shapely.MultiPoint([tuple(p) for p in pts]).convex_hull
    return np.array(hull.exterior.coords)[:-1][::-1]  # shapely hull is CW -> make CCW


def _check(ep, eh, op, oh):
    c = minkowski_collision_region(world_vertices(ep, eh), world_vertices(op, oh))
    ref = region(ep, eh, op, oh)
    poly = shapely.Polygon(c)
    assert poly.is_valid
    area2 = np.sum(c[:, 0] * np.roll(c[:, 1], -1) - c[:, 1] * np.roll(c[:, 0], -1))
    assert area2 >= -1e-12  # counter-clockwise
    assert abs(poly.area - ref.area) <= 1e-9 * max(ref.area, 1.0)
    assert poly.symmetric_difference(ref).area <= 1e-9 * max(ref.area, 1.0)


def test_random_polygons():
    rng = np.random.default_rng(7)
    for _ in range(200):
        ep = _random_convex(rng, rng.integers(3, 9))
        op = _random_convex(rng, rng.integers(3, 9))
        _check(ep, rng.uniform(-np.pi, np.pi), op, rng.uniform(-np.pi, np.pi))


@pytest.mark.parametrize("eh,oh", [(0.0, 0.0), (0.0, np.pi / 2), (0.3, 0.3), (0.3, 0.3 + np.pi), (1e-17, 0.0),
                                   (np.pi / 4, -np.pi / 4)])
def test_rectangles_parallel_and_rotated(eh, oh):
    _check(rectangle_polygon([4.5, 1.8], [1.4, 0.0]), eh, rectangle_polygon([3.0, 2.0]), oh)


def test_rear_axle_sign():
    # ego referenced at its rear axle: it extends forward (+x) from its reference point; a point
    # obstacle collides iff p_o - p_e lies in the ego footprint itself (not in its mirror image)
    ep = rectangle_polygon([4.0, 2.0], [2.0, 0.0])  # x in [0, 4]
    op = rectangle_polygon([1e-9, 1e-9])
    c = minkowski_collision_region(world_vertices(ep, 0.0), world_vertices(op, 0.0))
    assert c[:, 0].min() > -1e-8 and c[:, 0].max() > 3.9


def test_degenerate_rectangle_zero_width():
    ep = rectangle_polygon([4.0, 0.0])
    op = rectangle_polygon([2.0, 1.0])
    c = minkowski_collision_region(world_vertices(ep, 0.4), world_vertices(op, 1.1))
    ref = region(ep, 0.4, op, 1.1)
    assert abs(shapely.Polygon(c).area - ref.area) <= 1e-9
