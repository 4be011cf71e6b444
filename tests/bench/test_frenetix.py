"""The Frenetix baseline on the ``frenetix`` C++ core: sampling, geometry, plans at the ego state."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("frenetix")

from riskplan.geometry import rectangle_vertices  # noqa: E402
from riskplan.planning import build_planner, planner_names  # noqa: E402
from riskplan.planning.frenetix_config import FrenetixConfig  # noqa: E402
from riskplan.planning.frenetix_planner import boxes_overlap, sampling_matrix  # noqa: E402
from riskplan.scenario import load_scenario  # noqa: E402
from riskplan.scenario.prediction import build_predictor  # noqa: E402
from riskplan.sim import SimConfig, simulate  # noqa: E402
from riskplan.types import Observation  # noqa: E402
from riskplan.vehicle import BMW_320I  # noqa: E402
from riskplan.vehicle.limits import check_limits  # noqa: E402


def test_default_sampling_is_800_candidates():
    cfg = FrenetixConfig()
    assert cfg.end_times() == pytest.approx([1.1, 1.4, 1.7, 2.0, 2.3, 2.6, 2.9, 3.0])
    m = sampling_matrix(cfg, BMW_320I, np.array([10.0, 8.0, 0.0]), np.array([0.37, 0.0, 0.0]), 8.0)
    assert m.shape == (800, 13)
    assert len(np.unique(m[:, 1])) == 8 and len(np.unique(m[:, 5])) == 10 and len(np.unique(m[:, 10])) == 10
    assert np.all(m[:, 2] == 10.0) and np.all(m[:, 7] == 0.37) and np.all(m[:, [0, 6, 11, 12]] == 0.0)
    assert m[:, 10].min() == -3.0 and m[:, 10].max() == 3.0 and 0.37 in m[:, 10]


def test_boxes_overlap_matches_shapely():
    import shapely

    rng = np.random.default_rng(3)
    n = 400
    ca, cb = rng.uniform(-4, 4, (n, 2)), rng.uniform(-4, 4, (n, 2))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    sa, sb = rng.uniform(0.5, 5, (n, 2)), rng.uniform(0.5, 5, (n, 2))
    ours = boxes_overlap(ca, ha, sa, cb, hb, sb)
    pa = shapely.polygons(rectangle_vertices(ca, ha, sa))
    pb = shapely.polygons(rectangle_vertices(cb, hb, sb))
    assert np.array_equal(ours, shapely.intersects(pa, pb))


def test_registered_and_replans_every_third_step():
    assert "frenetix" in planner_names()
    assert build_planner("frenetix").replan_every == 3


def test_plan_starts_at_the_ego_state_and_is_executable(smoke_files):
    sc = load_scenario(next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml"))
    planner = build_planner("frenetix")
    planner.reset(sc)
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)
    result = planner.plan(Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt))
    traj = result.trajectory
    assert traj.states.shape == (31, 5) and traj.controls.shape == (30, 2)
    assert np.array_equal(traj.states[0], sc.ego_initial)
    assert result.status == "ok" and not result.fallback
    assert result.counts["candidates"] == 800 and 0 < result.counts["feasible"] <= 800
    assert check_limits(traj.states, traj.controls).ok
    # controls are the finite differences of the states
    assert np.allclose(np.diff(traj.states[:, 2]) / sc.dt, traj.controls[:, 0])
    # the next cycle starts with the acceleration the replayed plan drives with
    assert planner._initial_acceleration(1) == traj.controls[1, 0]


def test_closed_loop_on_a_smoke_scenario(smoke_files):
    sc = load_scenario(next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml"))
    res = simulate(sc, build_planner("frenetix"), build_predictor("ground-truth"),
                   SimConfig(replan_every=3, check_feasibility=False))
    assert res.outcome != "invalid", res.detail
    assert len(res.plan_times) >= res.steps // 3
    assert all(np.array_equal(p[0], res.states[k]) for p, k in zip(res.plans, res.plan_steps, strict=True))


def test_hard_collision_check_leaves_fast_obstacles_to_the_prediction_cost():
    from riskplan.planning.frenetix_planner import FrenetixPlanner
    from riskplan.types import Predictions

    k = 31
    t = np.arange(k) * 0.1
    xy = np.zeros((3, k, 2))
    xy[1, :, 0] = 1.5 * t  # 1.5 m/s: checked
    xy[2, :, 0] = 8.0 * t  # 8 m/s: left to the prediction cost
    pred = Predictions(np.arange(3), xy, np.zeros((3, k)), np.broadcast_to(0.1 * np.eye(2), (3, k, 2, 2)),
                       np.full((3, 2), [4.5, 1.8]), np.ones((3, k), bool))
    assert FrenetixPlanner()._checked_obstacles(pred).tolist() == [True, True, False]
    everything = FrenetixPlanner(FrenetixConfig(collision_check_max_speed=float("inf")))
    assert everything._checked_obstacles(pred).all()


def test_candidates_touching_the_road_boundary_are_skipped(tmp_path):
    """A boundary double across the road 2 m short of where the free plan ends: the chosen
    candidate stops short of it (a slower one, or the stopping candidate); with the scenario's real
    boundary the check changes nothing on this straight road."""
    import dataclasses
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from synthetic import straight_road_scenario

    sc = load_scenario(straight_road_scenario(tmp_path / "s.xml", ego_v=10.0))
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)
    obs = Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)
    b = BMW_320I.rear_axle_to_center

    def centre_x(states):
        return states[:, 0] + b * np.cos(states[:, 4])

    planner = build_planner("frenetix")
    planner.reset(sc)
    free = planner.plan(obs)
    assert free.status == "ok"
    x_wall = centre_x(free.trajectory.states).max() - 2.0

    class Wall:
        calls = 0

        def first_collision(self, center_xy, heading):
            Wall.calls += 1
            hit = np.flatnonzero(center_xy[:, 0] > x_wall)
            return int(hit[0]) if hit.size else -1

    planner = build_planner("frenetix")
    planner.reset(dataclasses.replace(sc, boundary=Wall()))
    res = planner.plan(obs)
    assert Wall.calls > 1 and res.counts["collision_rejected"] > 0
    assert res.fallback or centre_x(res.trajectory.states).max() <= x_wall
    unchecked = build_planner("frenetix")
    unchecked.config = dataclasses.replace(unchecked.config, check_road_boundary=False)
    unchecked.reset(sc)
    np.testing.assert_allclose(unchecked.plan(obs).trajectory.states, free.trajectory.states)


def _reference_predictions(pred):
    """The per-obstacle, per-step build of the C++ predictions (the adapter's former loop): the oracle."""
    import math

    import frenetix

    from riskplan.planning.frenetix_planner import _FAR

    out = {}
    for j in range(pred.n_obstacles):
        path = []
        for k in range(pred.n_steps):
            pos = (np.array([pred.xy[j, k, 0], pred.xy[j, k, 1], 0.0]) if pred.valid[j, k]
                   else np.array([_FAR + 100.0 * j, _FAR, 0.0]))
            half = 0.5 * float(pred.heading[j, k])
            cov = np.zeros((6, 6), order="F")
            cov[:2, :2] = pred.cov[j, k]
            path.append(frenetix.PoseWithCovariance(pos, np.array([0.0, 0.0, math.sin(half), math.cos(half)]), cov))
        out[int(pred.ids[j])] = frenetix.PredictedObject(int(pred.ids[j]), path, float(pred.size[j, 0]),
                                                         float(pred.size[j, 1]))
    return out


@pytest.mark.parametrize("predictor", ["ground-truth", "constant-velocity"])
def test_predictions_for_the_core_are_bit_for_bit_the_per_element_build(smoke_files, predictor):
    sc = load_scenario(next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml"))
    planner = build_planner("frenetix")
    planner.reset(sc)
    import dataclasses

    pred = build_predictor(predictor).predict(sc.obstacles, 20, 30, sc.dt)
    valid = pred.valid.copy()
    valid[0, 7:] = False  # an obstacle that is gone after a few steps
    pred = dataclasses.replace(pred, valid=valid)
    ours, ref = planner._predictions_for_cpp(pred), _reference_predictions(pred)
    assert list(ours) == list(ref) and len(ours) == pred.n_obstacles
    for oid, obj in ref.items():
        got = ours[oid]
        assert (got.object_id, got.length, got.width) == (obj.object_id, obj.length, obj.width)
        assert len(got.predictedPath) == len(obj.predictedPath) == pred.n_steps
        for a, b in zip(got.predictedPath, obj.predictedPath, strict=True):
            for field in ("position", "orientation", "covariance"):
                assert np.array_equal(np.asarray(getattr(a, field)), np.asarray(getattr(b, field))), field


def _reference_candidate(planner, sample, ego_theta):
    """One sample at a time (the adapter's former per-sample conversion): the oracle of the batch."""
    from riskplan.geometry import wrap_angle
    from riskplan.planning.frenetix_planner import _Candidate

    c = sample.cartesian
    x, y = np.asarray(c.x, float), np.asarray(c.y, float)
    theta, v, kappa = np.asarray(c.theta, float), np.asarray(c.v, float), np.asarray(c.kappa, float)
    n = planner.config.n_steps + 1
    if min(len(x), len(y), len(theta), len(v), len(kappa)) < n:
        return None
    x, y, theta, v, kappa = x[:n], y[:n], theta[:n], v[:n], kappa[:n]
    if not all(np.all(np.isfinite(a)) for a in (x, y, theta, v, kappa)):
        return None
    theta = np.unwrap(theta)
    theta = theta + (ego_theta + wrap_angle(theta[0] - ego_theta) - theta[0])
    return _Candidate(sample, np.stack([x, y], -1), theta, v, kappa)


def test_candidates_in_batch_are_those_of_one_by_one(smoke_files):
    sc = load_scenario(next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml"))
    planner = build_planner("frenetix")
    planner.reset(sc)
    pred = build_predictor("ground-truth").predict(sc.obstacles, 0, 30, sc.dt)
    planner.plan(Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt))
    samples = list(planner._handler.get_sorted_trajectories())
    assert len(samples) == 800
    theta = float(sc.ego_initial[4]) + 2 * np.pi  # an ego heading a turn away: the offset is applied
    one = [c for c in (_reference_candidate(planner, s, theta) for s in samples) if c is not None]
    batch = planner._candidates(samples, theta)
    assert len(one) == len(batch) > 0
    for a, b in zip(one, batch, strict=True):
        assert a.sample is b.sample
        for field in ("xy", "theta", "v", "kappa"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert planner._candidates([], theta) == []
    single = planner._candidate(samples[0], theta)
    ref = _reference_candidate(planner, samples[0], theta)
    assert (single is None) == (ref is None)
    assert single is None or np.array_equal(single.theta, ref.theta)
