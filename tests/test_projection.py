"""The grid projection and the fused cost frame against their references (KD-tree, numpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskplan.scenario.road import GRID_MIN_POINTS, RoadModel, resample_polyline

DEV = Path("/work/dev")
CORNERS = np.array([(3.68, 0.805), (3.68, -0.805), (-0.83, 0.805), (-0.83, -0.805)])


def _road_from(xy: np.ndarray, step: float = 0.5, bounds: tuple[float, float] = (3.0, 4.0)) -> RoadModel:
    xy = resample_polyline(xy, step)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    th = np.unwrap(np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])))
    n = len(s)
    rng = np.random.default_rng(n)
    return RoadModel(s, xy, th, np.zeros(n), bounds[0] + rng.uniform(0, 1, n), bounds[1] + rng.uniform(0, 1, n),
                     rng.uniform(5, 15, n), s[-1])


def _synthetic_roads() -> dict[str, RoadModel]:
    t = np.linspace(0, 1, 400)
    return {
        "straight": _road_from(np.array([[0.0, 0.0], [120.0, 30.0]])),
        "circle": _road_from(np.stack([30 * np.cos(3 * np.pi * t), 30 * np.sin(3 * np.pi * t)], -1)),
        # hairpin: the two legs 6 m apart, so distant path pieces compete for the same cells
        "hairpin": _road_from(np.concatenate([np.stack([100 * t, 0 * t], -1),
                                              np.stack([100 + 3 * np.sin(np.pi * t), 3 - 3 * np.cos(np.pi * t)], -1),
                                              np.stack([100 - 100 * t, 6 + 0 * t], -1)])),
        "zigzag": _road_from(np.array([[0, 0], [10, 8], [20, 0], [30, 8], [40, 0.0]]), step=0.25),
    }


def _points(road: RoadModel, rng, n: int = 20000) -> np.ndarray:
    near = road.xy[rng.integers(0, len(road.s), n)] + rng.normal(0.0, 4.0, (n, 2))
    lo, hi = road.xy.min(0) - 40.0, road.xy.max(0) + 40.0
    far = rng.uniform(lo, hi, (n // 4, 2))           # some beyond the grid's margin (KD-tree)
    # points on the grid lines and on the path's vertices themselves
    g = road.grid_index()
    grid = np.stack([g.x0 + g.g * rng.integers(0, g.nx, 500), g.y0 + g.g * rng.integers(0, g.ny, 500)], -1)
    return np.concatenate([near, far, grid, road.xy])


@pytest.mark.parametrize("name", ["straight", "circle", "hairpin", "zigzag"])
def test_grid_projection_equals_kdtree_synthetic(name):
    road = _synthetic_roads()[name]
    pts = _points(road, np.random.default_rng(1))
    s, d = road.project(pts)
    s_ref, d_ref = road.project_kdtree(pts)
    assert np.array_equal(s, s_ref) and np.array_equal(d, d_ref)
    # shapes (..., 2) and the small-batch path
    s2, d2 = road.project(pts[:300].reshape(3, 100, 2))
    assert s2.shape == (3, 100) and np.array_equal(s2.ravel(), s_ref[:300])
    s3, _ = road.project(pts[: GRID_MIN_POINTS - 1])
    assert np.array_equal(s3, s_ref[: GRID_MIN_POINTS - 1])


def test_grid_candidate_lists_are_supersets_of_the_nearest():
    """Brute force over every vertex, for points spread over a few cells of the hairpin."""
    road = _synthetic_roads()["hairpin"]
    rng = np.random.default_rng(2)
    pts = np.stack([rng.uniform(95, 106, 4000), rng.uniform(-4, 10, 4000)], -1)
    idx, miss = road.grid_index().nearest(pts)
    assert miss == 0
    d2 = ((pts[:, None, :] - road.xy[None]) ** 2).sum(-1)
    assert np.array_equal(d2[np.arange(len(pts)), idx], d2.min(1))


def _real_roads(files) -> list[RoadModel]:
    from riskplan.scenario import load_scenario

    return [load_scenario(str(f)).road for f in files]


ROOT = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def real_roads():
    return _real_roads([ROOT / "DEU_IV21-3_1_T-1.xml"])


def _check_projection(roads, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for road in roads:
        pts = _points(road, rng)
        s, d = road.project(pts)
        s_ref, d_ref = road.project_kdtree(pts)
        assert np.array_equal(s, s_ref) and np.array_equal(d, d_ref)


def test_grid_projection_equals_kdtree_real_map(real_roads):
    _check_projection(real_roads, 3)


@pytest.mark.slow
def test_grid_projection_equals_kdtree_all_shipped_and_dev_maps():
    files = sorted(ROOT.glob("*.xml"))
    if DEV.is_dir():
        files += sorted(DEV.glob("*.xml"))[::150]
    _check_projection(_real_roads(files), 6)


def _numpy_frame(road: RoadModel, states: np.ndarray, margin: float, corners=CORNERS) -> dict[str, np.ndarray]:
    """The numpy form that riskplan.planning.cost used before the fused frame (KD-tree)."""
    s, d = road.project_kdtree(states[..., :2])
    th = states[..., 4]
    c, sn = np.cos(th), np.sin(th)
    cp = np.stack([states[..., :2] + np.stack([lon * c - lat * sn, lon * sn + lat * c], -1) for lon, lat in corners])
    s_c, d_c = road.project_kdtree(cp)
    lo, hi = road.lateral_bounds(s_c, margin=margin)
    excess = (np.maximum(lo - d_c, 0.0) + np.maximum(d_c - hi, 0.0)).max(axis=0)
    return dict(s=s, d=d, v_ref=road.velocity_at(s), heading=road.heading_at(s), excess=excess)


def _states(road: RoadModel, rng, c: int = 300, n: int = 30) -> np.ndarray:
    i0 = rng.integers(0, len(road.s), c)
    v = rng.uniform(0, 20, c)
    k = rng.uniform(-0.05, 0.05, c)
    th0 = road.theta[i0] + rng.normal(0, 0.3, c)
    t = np.arange(1, n + 1) * 0.1
    hd = th0[:, None] + k[:, None] * v[:, None] * t
    x = road.xy[i0, 0][:, None] + np.cumsum(v[:, None] * 0.1 * np.cos(hd), 1) + rng.normal(0, 2, (c, 1))
    y = road.xy[i0, 1][:, None] + np.cumsum(v[:, None] * 0.1 * np.sin(hd), 1) + rng.normal(0, 2, (c, 1))
    return np.stack([x, y, np.broadcast_to(v[:, None], x.shape), 0 * x, hd], -1)


def test_road_frame_matches_the_numpy_form(real_roads):
    from riskplan.scenario.projection import road_frame

    rng = np.random.default_rng(4)
    roads = list(_synthetic_roads().values()) + real_roads
    for road in roads:
        st = _states(road, rng)
        got = road_frame(road, st, CORNERS, 0.1)
        ref = _numpy_frame(road, st, 0.1)
        for k in ref:
            assert got[k].shape == st.shape[:-1]
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-9, err_msg=k)
        # states far off the path take the numpy fallback for just those rows
        st[:5, :, :2] += 500.0
        got = road_frame(road, st, CORNERS, 0.1)
        ref = _numpy_frame(road, st, 0.1)
        for k in ref:
            np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-9, err_msg=k)


def test_cost_terms_use_the_frame(real_roads):
    """cost_terms with the fused frame: path and velocity terms and the off-road flag as from the
    numpy form (KD-tree projection, np.interp, road_excess)."""
    from riskplan.planning.config import CostWeights
    from riskplan.planning.cost import cost_terms, road_excess

    road, w, dt = real_roads[0], CostWeights(), 0.1
    st = _states(road, np.random.default_rng(5), c=50)
    st = np.concatenate([st[:, :1], st], 1)  # (C, N + 1, 5)
    terms = cost_terms(st, dt, road, np.zeros(len(st)), w)
    s, d = road.project_kdtree(st[:, 1:, :2])
    dv = st[:, 1:, 2] - road.velocity_at(s)
    np.testing.assert_allclose(terms["path"], w.path * dt * np.sum(d**2, -1) + w.path_terminal * d[:, -1] ** 2,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(terms["velocity"], w.velocity * dt * np.sum(dv**2, -1)
                               + w.velocity_terminal * dv[:, -1] ** 2, rtol=1e-12, atol=1e-12)
    assert np.array_equal(terms["off_road"], road_excess(st, road, w.road_margin).max(-1) > 0.0)


def _numpy_cost_terms(states, dt, road, p_coll, w, params):
    """The numpy form of cost_terms (before the fused terms kernel): the oracle of the kernel."""
    from riskplan.geometry import wrap_angle
    from riskplan.vehicle.limits import available_acceleration

    x = states[:, 1:]
    s, d = road.project_kdtree(x[..., :2])
    dv = x[..., 2] - road.velocity_at(s)
    dth = wrap_angle(x[..., 4] - road.heading_at(s))
    acc = np.diff(states[..., 2], axis=-1) / dt
    a_bar = np.where(acc < 0, params.a_max, available_acceleration(states[:, :-1, 2], params))
    jerk = np.diff(acc, axis=-1) / dt
    front = params.rear_axle_to_center + 0.5 * params.length
    rear = params.rear_axle_to_center - 0.5 * params.length
    half = 0.5 * params.width
    corners = ((front, half), (front, -half), (rear, half), (rear, -half))
    excess = _numpy_frame(road, x, w.road_margin, corners)["excess"]
    terms = {
        "velocity": w.velocity * dt * np.sum(dv**2, -1) + w.velocity_terminal * dv[:, -1] ** 2,
        "acceleration": w.acceleration * dt * np.sum((acc / a_bar) ** 2, -1),
        "jerk": w.jerk * dt * np.sum((jerk / params.jerk_max) ** 2, -1),
        "path": w.path * dt * np.sum(d**2, -1) + w.path_terminal * d[:, -1] ** 2,
        "orientation": w.orientation * dt * np.sum(dth**2, -1) + w.orientation_terminal * dth[:, -1] ** 2,
        "collision": w.collision * (100.0 * np.asarray(p_coll)) ** 2,
        "road": w.road * dt * np.sum(excess**2, -1),
    }
    terms["total"] = sum(terms.values())
    terms["road_excess"] = np.max(excess, -1)
    return terms


def test_fused_cost_terms_equal_the_numpy_form(real_roads):
    """Every term of the compiled cost (projection kernel with safe cells and the coarse grid, then
    the terms kernel) against the numpy form with KD-tree projection, on real and synthetic roads,
    with a non-zero road weight, random collision probabilities and states far off the path."""
    from riskplan.planning.config import CostWeights
    from riskplan.planning.cost import cost_terms
    from riskplan.vehicle.params import BMW_320I

    rng = np.random.default_rng(11)
    w, dt = CostWeights(road=3.0), 0.1
    for road in list(_synthetic_roads().values()) + real_roads:
        st = _states(road, rng, c=120)
        st = np.concatenate([st[:, :1], st], 1)  # (C, N + 1, 5)
        st[:, :, 2] = np.abs(st[:, :, 2] + rng.normal(0, 1.5, st.shape[:2]))  # accelerating and braking
        st[:4, :, :2] += rng.uniform(40, 400, (4, 1, 2))                      # beyond the fine grid
        p = rng.uniform(0, 0.2, len(st))
        got = cost_terms(st, dt, road, p, w, BMW_320I)
        ref = _numpy_cost_terms(st, dt, road, p, w, BMW_320I)
        for k in ref:
            np.testing.assert_allclose(got[k], ref[k], rtol=1e-12, atol=1e-9, err_msg=k)
        assert np.array_equal(got["off_road"], ref["road_excess"] > 0.0)
        assert got["off_road"].any() and not got["off_road"].all()


def test_safe_cells_are_inside_the_bounds(real_roads):
    """Oracle for the skipped corners: points drawn uniformly in cells flagged safe all have road
    excess exactly 0 by the KD-tree form, and a real map has safe cells at all."""
    rng = np.random.default_rng(12)
    for road in real_roads:
        g = road.grid_index()
        safe = np.flatnonzero(g.safe_cells(road, 0.1))
        assert len(safe) > 0
        k = rng.choice(safe, min(len(safe), 4000))
        iy, ix = np.divmod(k, g.nx)
        pts = np.stack([g.x0 + (ix + rng.uniform(size=len(k))) * g.g,
                        g.y0 + (iy + rng.uniform(size=len(k))) * g.g], -1)
        s_c, d_c = road.project_kdtree(pts)
        lo, hi = road.lateral_bounds(s_c, margin=0.1)
        assert np.all(d_c >= lo) and np.all(d_c <= hi)


@pytest.mark.slow
def test_fused_cost_terms_equal_the_numpy_form_on_dev_maps():
    """The fused cost (safe cells, coarse grid) against the numpy form on every 50th dev map."""
    from riskplan.planning.config import CostWeights
    from riskplan.planning.cost import cost_terms
    from riskplan.vehicle.params import BMW_320I

    if not DEV.is_dir():
        pytest.skip("dev scenarios not unpacked")
    rng = np.random.default_rng(13)
    w = CostWeights(road=3.0)
    for road in _real_roads(sorted(DEV.glob("*.xml"))[::50]):
        st = _states(road, rng, c=80)
        st = np.concatenate([st[:, :1], st], 1)
        st[:3, :, :2] += rng.uniform(40, 400, (3, 1, 2))
        p = rng.uniform(0, 0.2, len(st))
        got = cost_terms(st, 0.1, road, p, w, BMW_320I)
        ref = _numpy_cost_terms(st, 0.1, road, p, w, BMW_320I)
        for k in ref:
            np.testing.assert_allclose(got[k], ref[k], rtol=1e-12, atol=1e-9, err_msg=k)


def test_the_planner_builds_the_frame_structures_at_reset():
    """The loader builds the coarse grid and HybridPlanner.reset the safe cells, which road_frame
    would build at its first call (they were 30-50 ms of the first cycle's cost stage); the frame
    is unchanged."""
    from riskplan.planning.hybrid import HybridPlanner
    from riskplan.scenario import load_scenario
    from riskplan.scenario.projection import road_frame

    sc = load_scenario(str(ROOT / "DEU_IV21-3_1_T-1.xml"))
    g = sc.road.grid_index()
    assert g._coarse is not None and not g._safe
    planner = HybridPlanner()
    planner.reset(sc)
    margin = planner.config.cost.road_margin
    coarse, safe = g._coarse, g._safe[float(margin)][2]
    assert coarse is not None
    rng = np.random.default_rng(0)
    n = 500
    i = rng.integers(0, len(sc.road.s), n)
    states = np.column_stack([sc.road.xy[i] + rng.normal(0, 2.0, (n, 2)), rng.uniform(0, 15, n), np.zeros(n),
                              sc.road.theta[i] + rng.normal(0, 0.2, n)])
    corners = np.array([(3.8, 0.8), (3.8, -0.8), (-0.9, 0.8), (-0.9, -0.8)])
    a = road_frame(sc.road, states, corners, margin)
    assert g._coarse is coarse and g._safe[float(margin)][2] is safe      # nothing rebuilt
    fresh = load_scenario(str(ROOT / "DEU_IV21-3_1_T-1.xml")).road        # built lazily instead
    b = road_frame(fresh, states, corners, margin)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
