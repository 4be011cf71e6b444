"""The fallback road boundary (for maps whose lanelet adjacency is cyclic) agrees with the
drivability checker's own obb_rectangles construction where that one works."""

from __future__ import annotations

import numpy as np

from riskplan.scenario.commonroad_io import _adjacency_loops, _contour_rectangles


def test_fallback_boundary_matches_the_checker(smoke_files):
    import commonroad_dc.pycrcc as pycrcc
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad_dc.boundary.boundary import create_road_boundary_obstacle

    sc, _ = CommonRoadFileReader(str(next(f for f in smoke_files if f.name.startswith("DEU_Muc-1")))).open()
    assert not _adjacency_loops(sc.lanelet_network)
    _, theirs = create_road_boundary_obstacle(sc, method="obb_rectangles")
    ours = _contour_rectangles(sc.lanelet_network)
    rng = np.random.default_rng(0)
    pts = np.array([v for ll in sc.lanelet_network.lanelets for v in ll.center_vertices])
    agree = total = 0
    for _ in range(400):
        c = pts[rng.integers(len(pts))] + rng.normal(scale=2.0, size=2)
        box = pycrcc.RectOBB(2.25, 0.8, float(rng.uniform(-np.pi, np.pi)), float(c[0]), float(c[1]))
        agree += theirs.collide(box) == ours.collide(box)
        total += 1
    assert agree / total > 0.97


def test_cyclic_adjacency_is_detected():
    class L:
        def __init__(self, i, r, l):
            self.lanelet_id, self.adj_right, self.adj_left = i, r, l
            self.adj_right_same_direction = self.adj_left_same_direction = True

    class Net:
        def __init__(self, ls):
            self.lanelets = ls
            self._d = {x.lanelet_id: x for x in ls}

        def find_lanelet_by_id(self, i):
            return self._d.get(i)

    assert _adjacency_loops(Net([L(1, 2, None), L(2, 1, None)]))
    assert not _adjacency_loops(Net([L(1, 2, None), L(2, None, 1)]))


def test_road_boundary_of_a_loaded_scenario_against_the_geometry(tmp_path):
    """Oracle: the synthetic road spans y in [-1.75, 5.25] (two 3.5 m lanes); the ego box (width
    1.61 m, heading 0) touches the boundary exactly when its side crosses an edge."""
    from synthetic import straight_road_scenario

    from riskplan.scenario import load_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml"))
    half = 0.5 * 1.61
    ys = np.array([0.0, 3.5, 5.25 - half - 0.05, 5.25 - half + 0.05, -1.75 + half + 0.05, -1.75 + half - 0.05])
    expect = [-1, -1, -1, 0, -1, 0]
    for y, e in zip(ys, expect, strict=True):
        xy = np.stack([np.linspace(60.0, 90.0, 31), np.full(31, y)], -1)
        assert sc.boundary.first_collision(xy, np.zeros(31)) == e, y
    # the index of the first touching pose, and the judge sees the same shapes
    xy = np.stack([np.linspace(60.0, 90.0, 31), np.linspace(0.0, 6.0, 31)], -1)
    k = sc.boundary.first_collision(xy, np.zeros(31))
    assert xy[k, 1] + half > 5.25 and xy[k - 1, 1] + half <= 5.25 + 0.05
    assert sc.judge.collision(xy[k], 0.0, 0) == "road boundary"
    assert sc.judge.collision(xy[k - 3], 0.0, 0) is None
