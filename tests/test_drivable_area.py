"""The judge's drivable-area containment: poses past a dead end or fully off the road are collisions,
which the checker's obb_rectangles boundary alone misses."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from riskplan.scenario import load_scenario
from riskplan.scenario.commonroad_io import DRIVABLE_TOLERANCE
from riskplan.vehicle.params import BMW_320I

P = BMW_320I


@pytest.fixture(scope="module")
def iv21(smoke_files):
    return load_scenario(next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml"))


def _oracle_on_road(net, center, heading, n=(13, 5)):
    """Independent oracle: every point of a grid over the footprint lies in some (grown) lanelet polygon."""
    c, s = math.cos(heading), math.sin(heading)
    polys = [shapely.make_valid(ll.polygon.shapely_object).buffer(DRIVABLE_TOLERANCE) for ll in net.lanelets]
    for a in np.linspace(-P.length / 2, P.length / 2, n[0]):
        for b in np.linspace(-P.width / 2, P.width / 2, n[1]):
            pt = shapely.Point(center[0] + c * a - s * b, center[1] + s * a + c * b)
            if not any(p.covers(pt) for p in polys):
                return False
    return True


def _dead_end_pose(sc, beyond=3.0):
    """Footprint centre ``beyond`` m past the end of a lanelet without successor, heading along it."""
    net = sc.judge.cr_scenario.lanelet_network
    for ll in net.lanelets:
        if ll.successor:
            continue
        cv = ll.center_vertices
        d = (cv[-1] - cv[-2]) / np.linalg.norm(cv[-1] - cv[-2])
        p = cv[-1] + beyond * d
        if not any(shapely.Point(p).buffer(0.5 * P.width).intersects(o.polygon.shapely_object) for o in net.lanelets):
            return p, float(math.atan2(d[1], d[0]))
    pytest.skip("no isolated dead end")


def test_a_pose_driven_past_a_dead_end_is_a_road_boundary_collision(iv21):
    center, heading = _dead_end_pose(iv21)
    rect = iv21.boundary.rect(center, heading)
    assert not iv21.boundary.shapes.collide(rect)  # the gap of obb_rectangles this closes
    assert not _oracle_on_road(iv21.judge.cr_scenario.lanelet_network, center, heading)
    assert iv21.judge.collision(center, heading, 0) == "road boundary (off the drivable area)"


def test_a_pose_fully_off_the_road_is_a_road_boundary_collision(iv21):
    xy = np.vstack([ll.polygon.vertices for ll in iv21.judge.cr_scenario.lanelet_network.lanelets])
    for center in (xy.max(0) + 40.0, xy.min(0) - 40.0, np.array([xy[:, 0].mean(), xy[:, 1].max() + 30.0])):
        assert not iv21.boundary.shapes.collide(iv21.boundary.rect(center, 0.3))
        assert iv21.judge.collision(center, 0.3, 0) == "road boundary (off the drivable area)"


def test_containment_agrees_with_a_point_grid_oracle(iv21):
    net = iv21.judge.cr_scenario.lanelet_network
    rng = np.random.default_rng(0)
    path = iv21.road.xy[:: max(len(iv21.road.xy) // 12, 1)]
    checked = {True: 0, False: 0}
    for p in path:
        for _ in range(4):
            center = p + rng.normal(0.0, 2.5, 2)
            heading = float(rng.uniform(-math.pi, math.pi))
            got = iv21.boundary.on_road(center, heading)
            assert got == _oracle_on_road(net, center, heading), (center, heading)
            checked[got] += 1
    assert checked[True] >= 5 and checked[False] >= 5  # both sides were exercised


def test_the_initial_pose_of_every_shipped_scenario_is_on_the_road(smoke_files):
    from riskplan.sim.judge import center_of

    for f in smoke_files:
        sc = load_scenario(f)
        st = sc.ego_initial
        assert sc.boundary.on_road(center_of(st, P.rear_axle_to_center), float(st[4])), f.name
