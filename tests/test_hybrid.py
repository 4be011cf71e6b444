"""The hybrid planner and its variants on synthetic scenes with known answers."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from shapely.geometry import Polygon

from riskplan.planning.config import HybridConfig, SamplingConfig
from riskplan.planning.hybrid import HybridPlanner
from riskplan.planning.refine import RefineResult, controls_from_states
from riskplan.planning.sampling import footprint_on_road, sample_goals
from riskplan.scenario import load_scenario
from riskplan.scenario.prediction import build_predictor
from riskplan.sim import SimConfig, simulate
from riskplan.types import Observation
from riskplan.vehicle import BMW_320I, check_limits


@pytest.fixture(scope="module")
def model():
    from riskplan.primitives import load_model

    return load_model(os.environ.get("RISKPLAN_TEST_MODEL"))


@pytest.fixture(scope="module")
def planner(model):
    return HybridPlanner(HybridConfig(), model=model)


def _scene(tmp_path, **kw):
    from synthetic import straight_road_scenario

    return load_scenario(straight_road_scenario(tmp_path / "s.xml", **kw))


def _obs(sc, ego=None, predictor="ground-truth", k=0):
    pred = build_predictor(predictor).predict(sc.obstacles, k, 30, sc.dt)
    return Observation(k, sc.ego_initial.copy() if ego is None else ego, pred, sc.road, sc.dt)


def test_static_obstacle_in_lane_is_passed_on_the_free_side(tmp_path, planner):
    sc = _scene(tmp_path, static_obstacles=[(70.0, 0.0)], goal_x=150.0, goal_time=(0, 150))
    res = simulate(sc, planner, build_predictor("ground-truth"), SimConfig())
    assert res.outcome == "success", res.detail
    near = np.abs(res.states[:, 0] + BMW_320I.rear_axle_to_center - 70.0) < 3.0
    assert near.any() and np.all(res.states[near, 1] > 1.5)  # beside the parked car, in the left lane
    assert res.feasible is True, res.feasibility_detail


def _crossing(t0_y: float = -20.0, speed: float = 5.0, x: float = 50.0) -> np.ndarray:
    k = np.arange(120)
    return np.stack([np.full(120, x), t0_y + speed * 0.1 * k, np.full(120, np.pi / 2), np.full(120, speed)], -1)


def test_crossing_obstacle_with_rising_uncertainty_is_yielded_to(tmp_path, planner):
    from test_sim_judge import Scripted

    # 1.5 m/s from y = -4 m: it blocks the ego lane from 0.6 s and the left lane until 7 s, so
    # neither passing in front nor swerving is possible: the planner has to let it cross
    kw = dict(dynamic_obstacles=[_crossing(-4.0, 1.5)], goal_x=150.0, goal_time=(0, 200))
    sc = _scene(tmp_path, **kw)
    # the scene is a real conflict: holding 10 m/s collides with the crossing car
    blind = simulate(sc, Scripted(), build_predictor("ground-truth"), SimConfig(check_feasibility=False))
    assert blind.outcome == "collision" and "obstacle" in blind.detail
    res = simulate(sc, planner, build_predictor("constant-velocity"), SimConfig())
    assert res.outcome != "collision", res.detail
    # it yields: behind where the blind run was when it hit the crossing car
    k = blind.steps
    assert res.states[k, 0] < blind.states[k, 0] - 2.0


def _footprint_polygon(x, y, theta, length, width, ahead=0.0):
    c, sn = np.cos(theta), np.sin(theta)
    cx, cy = x + ahead * c, y + ahead * sn
    return Polygon([(cx + lo * c - la * sn, cy + lo * sn + la * c)
                    for lo, la in ((length / 2, width / 2), (length / 2, -width / 2),
                                   (-length / 2, -width / 2), (-length / 2, width / 2))])


def test_threshold_rejects_risky_goals_and_keeps_the_rest(tmp_path, model):
    """Goal states whose footprint overlaps the parked car (P ~ 1) must be rejected, those 2 m or
    more from it (P ~ 0 at these uncertainties) kept: the count is bracketed by shapely geometry."""
    sc = _scene(tmp_path, static_obstacles=[(45.0, 0.0)])
    obs = _obs(sc)
    cfg = HybridConfig(sampling=SamplingConfig(min_goals=0))  # one grid, no densification
    res = HybridPlanner(cfg, model=model).plan(obs)
    c = res.counts
    assert c["rejected_risk"] > 0 and "kept_lowest" not in c
    assert c["goals_sampled"] == c["rejected_goal_road"] + c["rejected_risk"] + c["rejected_domain"] + c["candidates"]
    sp = cfg.sampling
    goals = sample_goals(obs.ego, sc.road, sp.dx, sp.dy, sp.dtheta, sp.n_theta_side, sp.horizon)
    goals = goals.subset(np.flatnonzero(footprint_on_road(goals, sc.road, sp.footprint_margin)))
    car = _footprint_polygon(45.0, 0.0, 0.0, *sc.obstacles.size[0])
    p = BMW_320I
    feet = [_footprint_polygon(x, y, th, p.length, p.width, p.rear_axle_to_center)
            for (x, y), th in zip(goals.xy, goals.theta, strict=True)]
    overlapping = sum(f.intersects(car) for f in feet)
    near = sum(f.distance(car) < 2.0 for f in feet)
    assert 0 < overlapping <= c["rejected_risk"] <= near


@pytest.mark.parametrize("top_up", [False, True])
def test_keep_lowest_when_every_goal_is_risky(tmp_path, model, top_up):
    # a huge uncertainty on an obstacle beside the ego makes every goal state risky
    sc = _scene(tmp_path, dynamic_obstacles=[np.tile([30.0, 3.5, 0.0, 10.0], (120, 1))
                                             + np.outer(np.arange(120), [1.0, 0, 0, 0])])
    from riskplan.scenario.prediction import CovarianceModel, GroundTruthPredictor

    pred = GroundTruthPredictor(CovarianceModel(variance=4000.0)).predict(sc.obstacles, 0, 30, sc.dt)
    obs = Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)
    cfg = HybridConfig(sampling=SamplingConfig(p_coll_max=1e-6, top_up=top_up))
    res = HybridPlanner(cfg, model=model).plan(obs)
    c = res.counts
    in_domain = c["goals_sampled"] - c["rejected_goal_road"] - c["outside_domain"]
    assert c["kept_lowest"] == min(100, in_domain)
    assert c["rejected_risk"] == in_domain - c["kept_lowest"]
    if top_up:
        assert model.last_in_domain.all()  # the kept goals are goals the network can take
    else:
        assert c["outside_domain"] == 0
    assert c["grid_rounds"] == 1                    # nothing below the threshold: no densification
    # the kept goals give candidates, but every one is above the threshold too: degraded mode
    # (ranked by the cost, compared with the braking manoeuvres and these lowest-risk primitives)
    assert c["rejected_traj_risk"] + c["rejected_limits"] == c["candidates"] > 0 and c["degraded"] == 1
    assert res.status.startswith("degraded") or (res.fallback and "risk-checked" in res.status)


def test_few_goals_below_the_threshold_are_topped_up_with_the_lowest_risk_others(tmp_path, model):
    """top_up: fewer than keep_lowest goals below P_coll,max, and the lowest-risk others join them
    (up to keep_lowest); every goal is accounted for once."""
    sc = _scene(tmp_path, dynamic_obstacles=[np.tile([30.0, 3.5, 0.0, 10.0], (120, 1))
                                             + np.outer(np.arange(120), [1.0, 0, 0, 0])])
    from riskplan.scenario.prediction import CovarianceModel, GroundTruthPredictor

    pred = GroundTruthPredictor(CovarianceModel(variance=4000.0)).predict(sc.obstacles, 0, 30, sc.dt)
    obs = Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)
    probe = HybridPlanner(HybridConfig(sampling=SamplingConfig(min_goals=0, top_up=True)), model=model)
    goals, p_goal = probe._goals(obs.ego, sc.road, pred, {}, {})
    q = np.empty((len(goals), 8))
    q[:, :5] = [obs.ego[0], obs.ego[1], obs.ego[4], obs.ego[2], obs.ego[3]]
    q[:, 5:7], q[:, 7] = goals.xy, goals.theta
    p_in = np.sort(p_goal[model.in_domain(q)])
    assert len(p_in) > 150
    threshold = 0.5 * (p_in[39] + p_in[40])  # 40 goals below it (ties aside)
    n_below = int((p_in <= threshold).sum())
    assert 0 < n_below < 100
    cfg = HybridConfig(sampling=SamplingConfig(min_goals=0, p_coll_max=threshold, top_up=True))
    c = HybridPlanner(cfg, model=model).plan(obs).counts
    in_domain = c["goals_sampled"] - c["rejected_goal_road"] - c["outside_domain"]
    assert in_domain == len(p_in)
    assert c["kept_lowest"] == 100 - n_below and c["rejected_risk"] == in_domain - 100
    assert c["goals_sampled"] == c["rejected_goal_road"] + c["rejected_risk"] + c["rejected_domain"] + c["candidates"]


def test_refined_trajectory_satisfies_all_limits(tmp_path, planner):
    sc = _scene(tmp_path, static_obstacles=[(60.0, 0.0)])
    res = planner.plan(_obs(sc))
    assert not res.fallback, res.status
    traj = res.trajectory
    assert check_limits(traj.states, traj.controls).ok
    np.testing.assert_allclose(traj.states[0], sc.ego_initial)
    assert set(res.timings) >= {"sampling", "goal_risk", "inference", "risk", "cost", "refinement", "total"}


class _FailingRefiner:
    name = "failing"

    def __init__(self):
        self.calls = 0

    def refine(self, x0, ref_states, ref_controls=None, a_prev=None):
        self.calls += 1
        return RefineResult(ref_states, np.zeros((30, 2)), False, "injected failure", 0.0)


def test_injected_refinement_failure_falls_back_to_braking(tmp_path, model):
    sc = _scene(tmp_path)
    failing = _FailingRefiner()
    res = HybridPlanner(HybridConfig(refine_attempts=3), model=model, refiner=failing).plan(_obs(sc))
    assert failing.calls == 3 and res.counts["rejected_refinement"] == 3
    assert res.fallback and res.status.startswith("fallback") and "injected failure" in res.status
    v = res.trajectory.v
    assert v[-1] < v[0] and np.all(np.diff(v) <= 1e-9)
    assert check_limits(res.trajectory.states, res.trajectory.controls).ok


class _HoldSpeedRefiner:
    """A refiner that "succeeds" with the hold-speed manoeuvre along the lane, whatever it is asked."""

    name = "hold-speed"

    def __init__(self, road, dt):
        self.road, self.dt, self.calls, self.last = road, dt, 0, None

    def refine(self, x0, ref_states, ref_controls=None, a_prev=None):
        from riskplan.planning.fallback import braking_trajectory

        self.calls += 1
        self.last = braking_trajectory(x0, self.road, self.dt, len(ref_states) - 1, 0.0)
        return RefineResult(self.last.states, self.last.controls, True, "injected hold speed", 0.0)


@pytest.mark.parametrize("competes, margin", [(True, 1.0), (True, 0.02), (False, 1.0)])
def test_a_refined_trajectory_above_the_threshold_competes_with_the_fallback(tmp_path, model, competes, margin):
    """refined_competes: every refined attempt (here: holding 10 m/s into a parked car 20 m ahead)
    fails only P_coll,max. The least risky one is kept unless a fallback option is safer by more
    than switch_margin (1.0: never), else the fallback takes over (here braking, far safer: the
    closed form says by how much); without refined_competes the fallback takes over at once."""
    from riskplan.planning.fallback import FallbackConfig

    sc = _scene(tmp_path, static_obstacles=[(32.0, 0.0)])
    obs = _obs(sc)
    refiner = _HoldSpeedRefiner(sc.road, sc.dt)
    cfg = HybridConfig(refined_competes=competes, fallback=FallbackConfig(switch_margin=margin))
    res = HybridPlanner(cfg, model=model, refiner=refiner).plan(obs)
    assert refiner.calls == cfg.refine_attempts and res.counts["rejected_refined_risk"] == refiner.calls
    assert "refinement failed for 3 candidates (refined trajectory above P_coll,max" in res.status
    pred = obs.predictions
    p_held = float(_closed_form_steps(refiner.last.states, pred).max())
    p_res = float(_closed_form_steps(res.trajectory.states, pred).max())
    assert p_held > 0.5
    if competes and margin == 1.0:
        assert not res.fallback and res.status.startswith("degraded") and res.counts["refined_competes"] == 1
        assert "discounted over 1 s" in res.status and "injected hold speed" in res.status
        np.testing.assert_allclose(res.trajectory.states, refiner.last.states)
    else:
        assert res.fallback and res.status.startswith("fallback")
        assert res.counts.get("refined_competes", 0) == int(competes)
        assert p_res < p_held - (margin if competes else 0.0)
        assert check_limits(res.trajectory.states, res.trajectory.controls).ok


def test_start_from_standstill(tmp_path, planner):
    sc = _scene(tmp_path, ego_v=0.0)
    res = planner.plan(_obs(sc))
    assert not res.fallback, res.status
    assert res.trajectory.v[-1] > 1.0


def test_rbfn_only_executes_the_primitive(tmp_path, model):
    sc = _scene(tmp_path)
    res = HybridPlanner(HybridConfig(use_refinement=False), model=model).plan(_obs(sc))
    assert "refinement" not in res.timings and not res.fallback
    np.testing.assert_allclose(res.trajectory.states[0], sc.ego_initial)


class _LeftWall:
    """A road boundary double: a wall along y = 0.9 (the lane's left half is forbidden)."""

    def __init__(self):
        self.calls = 0

    def first_collision(self, center_xy, heading):
        self.calls += 1
        hit = np.flatnonzero(center_xy[:, 1] + 0.805 > 0.9 + 0.805)
        return int(hit[0]) if hit.size else -1


@pytest.mark.parametrize("refine", [True, False])
def test_trajectories_touching_the_road_boundary_are_not_returned(tmp_path, model, refine):
    """A parked car ahead makes the cheapest candidates pass it on the left; with a wall there the
    planner returns a trajectory that stays right of it, or one that meets it only
    ``boundary_min_contact`` steps ahead or later (and says so), or brakes; it counts what it dropped."""
    sc = _scene(tmp_path, static_obstacles=[(40.0, 0.0)])
    planner = HybridPlanner(HybridConfig(use_refinement=refine), model=model)
    free = planner.plan(_obs(sc))
    assert free.trajectory.states[:, 1].max() > 0.9        # unconstrained: it swerves left
    wall = _LeftWall()
    planner.reset(dataclasses.replace(sc, boundary=wall))
    res = planner.plan(_obs(sc))
    assert wall.calls > 0 and res.counts["rejected_boundary"] > 0
    # braking behind the parked car keeps right of the wall: a plan (not the fallback) exists
    assert not res.fallback, res.status
    y = res.trajectory.states[:, 1]
    late = np.flatnonzero(y > 0.9)
    assert late.size == 0 or (late[0] >= HybridConfig().boundary_min_contact and "late" in res.status)
    planner.reset(sc)                                       # the real boundary: the swerve is fine
    res = planner.plan(_obs(sc))
    assert res.counts["rejected_boundary"] == 0


def _obstacle_beside_ego(tmp_path, variance: float):
    """The scene with one vehicle 30 m ahead in the next lane at 10 m/s, its ground-truth future
    with a constant ``variance`` [m^2]: (scene, predictions, observation at step 0)."""
    from riskplan.scenario.prediction import CovarianceModel, GroundTruthPredictor

    sc = _scene(tmp_path, dynamic_obstacles=[np.tile([30.0, 3.5, 0.0, 10.0], (120, 1))
                                             + np.outer(np.arange(120), [1.0, 0, 0, 0])])
    pred = GroundTruthPredictor(CovarianceModel(variance=variance)).predict(sc.obstacles, 0, 30, sc.dt)
    return sc, pred, Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)


def _closed_form_steps(states: np.ndarray, pred) -> np.ndarray:
    """Collision probability of ``states`` (N + 1, 5) with obstacle 0 at each step 1..N, one plain
    closed-form call per step (the oracle of the planner's batched risk): (N,)."""
    from riskplan.risk import collision_probability

    p = BMW_320I
    out = []
    for k in range(1, states.shape[0]):
        c = states[k, :2] + p.rear_axle_to_center * np.array([np.cos(states[k, 4]), np.sin(states[k, 4])])
        out.append(float(collision_probability(c, states[k, 4], 0.01 * np.eye(2), np.array(p.size), pred.xy[0, k],
                                               pred.heading[0, k], pred.cov[0, k], pred.size[0])))
    return np.array(out)


def _closed_form_discounted(states: np.ndarray, pred, dt: float, tau: float) -> float:
    """max_k P_k exp(-k dt / tau) of ``states`` by :func:`_closed_form_steps`."""
    steps = _closed_form_steps(states, pred)
    return float((steps * np.exp(-dt * np.arange(1, len(steps) + 1) / tau)).max())


def test_every_candidate_above_the_threshold_gives_the_degraded_mode_or_the_fallback(tmp_path, model):
    """A huge uncertainty beside the ego and a tiny threshold make every candidate risky: the
    planner ranks them all by the cost (degraded mode) and keeps its selection unless a fallback
    manoeuvre is safer by more than ``switch_margin``; whichever it returns has a probability
    (checked step by step with the plain closed form) at most the family's lowest + the margin."""
    from riskplan.planning.fallback import fallback_family

    sc, pred, obs = _obstacle_beside_ego(tmp_path, 4000.0)
    cfg = HybridConfig(sampling=SamplingConfig(p_coll_max=1e-6, min_goals=0), degraded_rank="cost")
    res = HybridPlanner(cfg, model=model).plan(obs)
    assert "above P_coll,max" in res.status and res.counts["degraded"] == 1
    assert res.status.startswith("degraded") != res.fallback
    assert res.counts["rejected_traj_risk"] + res.counts["rejected_limits"] == res.counts["candidates"] > 0
    assert res.counts["fallback_options"] >= 12

    def p_of(states):
        return float(_closed_form_steps(states, pred).max())

    chosen = p_of(res.trajectory.states)
    family = [p_of(t.states) for _, t in fallback_family(obs.ego, sc.road, sc.dt, 30)]
    assert chosen <= min(family) + cfg.fallback.switch_margin + 1e-4
    assert check_limits(res.trajectory.states, res.trajectory.controls).ok


def test_discounted_degraded_ranking_returns_the_lowest_discounted_probability(tmp_path, model):
    """degraded_rank="discounted": the candidates, the refined ones and the fallback options compete
    on max_k P_k exp(-t_k / tau); what is returned has a discounted probability (closed form, step
    by step) at most the fallback family's lowest + the switch margin, and the status says how it
    was ranked."""
    from riskplan.planning.fallback import fallback_family

    sc, pred, obs = _obstacle_beside_ego(tmp_path, 4000.0)
    tau = 0.7
    cfg = HybridConfig(sampling=SamplingConfig(p_coll_max=1e-6, min_goals=0), degraded_rank="discounted",
                       degraded_tau=tau)
    res = HybridPlanner(cfg, model=model).plan(obs)
    assert res.counts["degraded"] == 1 and "discounted" in res.status

    def discounted(states):
        return _closed_form_discounted(states, pred, sc.dt, tau)

    chosen = discounted(res.trajectory.states)
    family = [discounted(t.states) for _, t in fallback_family(obs.ego, sc.road, sc.dt, 30)]
    assert chosen <= min(family) + cfg.fallback.switch_margin + 1e-4
    assert check_limits(res.trajectory.states, res.trajectory.controls).ok


def test_threshold_on_the_discounted_probability_bounds_what_is_returned(tmp_path, model):
    """threshold_on="discounted": P_coll,max bounds the goal's probability times exp(-T / tau) and
    the trajectory's discounted probability; with a wide covariance it rejects fewer goals than the
    paper's threshold, and the returned plan's discounted probability (closed form, step by step)
    is below P_coll,max."""
    sc, pred, obs = _obstacle_beside_ego(tmp_path, 100.0)
    paper = HybridPlanner(HybridConfig(), model=model).plan(obs)
    cfg = HybridConfig(threshold_on="discounted")
    res = HybridPlanner(cfg, model=model).plan(obs)
    assert res.status.startswith("ok") and res.counts["degraded"] == 0
    assert res.counts["rejected_risk"] < paper.counts["rejected_risk"]
    d = _closed_form_discounted(res.trajectory.states, pred, sc.dt, cfg.degraded_tau)
    assert d <= cfg.sampling.p_coll_max + 1e-9
    with pytest.raises(ValueError):
        HybridConfig(threshold_on="mean")


def test_discounted_probability_is_the_weighted_maximum(model):
    """_discounted against a hand computation: the maximum of P_k exp(-k dt / tau) over the steps."""
    planner = HybridPlanner(HybridConfig(degraded_tau=0.5), model=model)
    p_steps = np.array([[0.1, 0.5, 0.9], [0.0, 0.0, 0.0], [0.3, 0.3, 0.3]])
    got = planner._discounted(p_steps, 0.2)
    w = np.exp(-np.array([0.2, 0.4, 0.6]) / 0.5)
    assert np.allclose(got, [max(0.1 * w[0], 0.5 * w[1], 0.9 * w[2]), 0.0, 0.3 * w[0]])
    with pytest.raises(ValueError):
        HybridConfig(degraded_rank="lowest")


def _six_primitives(model, obs) -> np.ndarray:
    """(6, N + 1, 5) network primitives from the ego of ``obs`` to goals 20-30 m ahead, 1 m either side."""
    q = np.zeros((6, 8))
    q[:, :5] = [obs.ego[0], obs.ego[1], obs.ego[4], obs.ego[2], obs.ego[3]]
    q[:, 5] = obs.ego[0] + np.linspace(20.0, 30.0, 6)
    q[:, 6] = obs.ego[1] + np.linspace(-1.0, 1.0, 6)
    states = model.predict(q, out_of_domain="raise")
    states[:, 0] = obs.ego
    return states


@pytest.mark.parametrize("refine", [True, False])
def test_fallback_primitives_are_what_the_vehicle_model_drives(tmp_path, model, refine):
    """hybrid: a primitive fallback option is the vehicle model driven by the primitive's controls
    (the checker then finds every transition feasible); rbfn-only: the primitive itself."""
    from riskplan.vehicle.model import rollout

    sc = _scene(tmp_path)
    obs = _obs(sc)
    planner = HybridPlanner(HybridConfig(use_refinement=refine), model=model)
    states = _six_primitives(model, obs)
    extra = planner._fallback_primitives(states, np.zeros(6), None, None, sc.dt)
    assert len(extra) == min(6, planner.config.fallback.primitives) > 0
    for name, traj in extra:
        i = int(name.split("#")[1].split()[0])
        if refine:
            np.testing.assert_allclose(traj.states, rollout(obs.ego, traj.controls, sc.dt), atol=1e-9)
            assert sc.judge.feasible(traj.states, sc.dt) == (True, "feasible")  # full reconstruction
            assert np.max(np.abs(traj.states[:, :2] - states[i, :, :2])) < 0.5  # close to the primitive
        else:
            np.testing.assert_array_equal(traj.states, states[i])



def test_fallback_tracks_primitives_whose_own_controls_break_the_limits(tmp_path, model):
    """Primitives whose finite-difference steering rate breaks the limit (the network's steering is
    a few hundredths of a radian off, not smooth): open loop they are dropped and the family has no
    primitive at all (before 2026-12-24); tracked, each is an option within the limits, the
    candidates whose refinement failed first."""
    from riskplan.planning.fallback import FallbackConfig
    from riskplan.vehicle.model import rollout

    sc = _scene(tmp_path)
    obs = _obs(sc)
    states = _six_primitives(model, obs)
    states[:, 1:, 3] += 0.03 * (-1.0) ** np.arange(states.shape[1] - 1)   # steering jitter: 0.6 rad/s
    assert check_limits(states, controls_from_states(states, sc.dt), BMW_320I).steering_rate.all()
    p = np.linspace(0.0, 0.5, 6)
    base = HybridConfig()
    open_loop = HybridPlanner(dataclasses.replace(base, fallback=FallbackConfig(primitive_rollout="open-loop")),
                              model=model)
    assert open_loop._fallback_primitives(states, p, None, None, sc.dt, tried=[5]) == []
    planner = HybridPlanner(base, model=model)
    extra = planner._fallback_primitives(states, p, None, None, sc.dt, tried=[5])
    names = [n for n, _ in extra]
    assert names[0] == "primitive #5 (tracked, refinement failed)"
    assert names[1:] == [f"primitive #{i} (tracked, low risk)" for i in range(min(5, base.fallback.primitives))]
    for name, traj in extra:
        i = int(name.split("#")[1].split()[0])
        assert check_limits(traj.states, traj.controls, BMW_320I, tol=1e-6).ok
        np.testing.assert_allclose(traj.states, rollout(obs.ego, traj.controls, sc.dt), atol=1e-9)
        assert sc.judge.feasible(traj.states, sc.dt) == (True, "feasible")
        assert np.max(np.abs(traj.states[:, :2] - states[i, :, :2])) < 0.3  # close to the primitive

def test_a_car_closing_from_behind_is_not_answered_by_braking(tmp_path, model):
    """A car closes in at 18 m/s from behind in the ego's lane (ego 10 m/s): every candidate staying
    in the lane is risky. The planner must not brake in front of it: what it returns is at most the
    family's lowest probability + the margin, and far below that of the hardest braking."""
    from riskplan.planning.fallback import braking_trajectory
    from riskplan.planning.risk_eval import trajectory_risk

    k = np.arange(120)
    dyn = np.stack([-8.0 + 1.8 * k, np.zeros(120), np.zeros(120), np.full(120, 18.0)], -1)
    sc = _scene(tmp_path, dynamic_obstacles=[dyn])
    obs = _obs(sc, predictor="constant-velocity")
    res = HybridPlanner(HybridConfig(), model=model).plan(obs)
    p_res = trajectory_risk(res.trajectory.states[None], obs.predictions, 0.1)[0][0]
    brake = braking_trajectory(obs.ego, sc.road, sc.dt, 30, 8.0)
    p_brake = trajectory_risk(brake.states[None], obs.predictions, 0.1)[0][0]
    assert p_brake > 0.5 and p_res < 0.5 * p_brake, res.status
    assert check_limits(res.trajectory.states, res.trajectory.controls).ok


def test_a_car_near_the_lane_edge_does_not_make_every_candidate_off_road(tmp_path, model):
    """The ego starts with its footprint ~0.05 m beyond the right road bound (margin included):
    candidates are off the road only if they leave the bounds by more than that, so a plan that is
    not the fallback exists and most candidates count as on the road."""
    from riskplan.planning.cost import road_excess

    sc = _scene(tmp_path)
    ego = sc.ego_initial.copy()
    ego[1] = -0.9
    e0 = road_excess(np.stack([ego, ego])[None], sc.road, 0.1)[0, 0]
    assert 0.02 < e0 < 0.15
    res = HybridPlanner(HybridConfig(), model=model).plan(_obs(sc, ego=ego))
    assert not res.fallback, res.status
    assert res.counts["off_road"] < 0.5 * res.counts["candidates"]
    assert road_excess(res.trajectory.states[None], sc.road, 0.1).max() <= e0 + 0.05


def test_the_last_plan_shifted_is_one_more_candidate(tmp_path, model):
    """Consistency between cycles: after a plan is executed one step, the next cycle's candidates
    include that plan shifted by one step (and extended by holding speed and steering); an ego
    that did not follow the plan gets no such candidate."""
    sc = _scene(tmp_path, static_obstacles=[(60.0, 0.0)])
    planner = HybridPlanner(HybridConfig(), model=model)
    planner.reset(sc)
    first = planner.plan(_obs(sc))
    assert first.counts["previous_plan"] == 0
    ego1 = first.trajectory.states[1].copy()
    second = planner.plan(_obs(sc, ego=ego1, k=1))
    assert second.counts["previous_plan"] == 1
    cand_states, cand_p = planner.last_candidates
    np.testing.assert_allclose(cand_states[-1, :-1], first.trajectory.states[1:], atol=1e-12)
    assert cand_states[-1, -1, 2] == pytest.approx(first.trajectory.states[-1, 2])  # speed held
    assert cand_p.shape[0] == second.counts["candidates"]
    off = ego1.copy()
    off[1] += 0.3
    planner.reset(sc)
    planner.plan(_obs(sc))
    assert planner.plan(_obs(sc, ego=off, k=1)).counts["previous_plan"] == 0


@pytest.mark.parametrize("method", ["mahalanobis", "gl21"])
def test_an_ablation_variant_uses_its_risk_model_in_every_stage(tmp_path, model, method, monkeypatch):
    """hybrid-mahalanobis / hybrid-gl21 differ from hybrid only in the risk model: goals, candidates,
    the refined trajectory and the fallback options are all evaluated with it (a fallback that
    used the exact probability would make the ablation partly the hybrid)."""
    import riskplan.planning.hybrid as hy
    from riskplan.scenario.prediction import CovarianceModel, GroundTruthPredictor

    used = []

    def spy(kind: str, name: str, method_at: int):
        real = getattr(hy, name)

        def wrapped(*a, **k):
            used.append((kind, a[method_at] if len(a) > method_at else k.get("method")))
            return real(*a, **k)

        monkeypatch.setattr(hy, name, wrapped)

    spy("trajectory", "trajectory_risk", 4)
    spy("goal", "pose_risk", 6)
    spy("candidates", "trajectory_max_risk", 4)
    spy("steps", "trajectory_discounted_risk", 6)
    sc = _scene(tmp_path, dynamic_obstacles=[np.tile([30.0, 3.5, 0.0, 10.0], (120, 1))
                                             + np.outer(np.arange(120), [1.0, 0, 0, 0])])
    pred = GroundTruthPredictor(CovarianceModel(variance=4000.0)).predict(sc.obstacles, 0, 30, sc.dt)
    obs = Observation(0, sc.ego_initial.copy(), pred, sc.road, sc.dt)
    cfg = HybridConfig(risk_method=method, sampling=SamplingConfig(p_coll_max=1e-6, min_goals=0))
    res = HybridPlanner(cfg, model=model).plan(obs)
    assert "above P_coll,max" in res.status and res.counts["fallback_options"] >= 12  # the fallback ran
    kinds = {kind for kind, _ in used}
    assert {"goal", "candidates", "trajectory"} <= kinds <= {"goal", "candidates", "trajectory", "steps"}
    assert {m for _, m in used} == {method}


class _DomainCut:
    """The shipped model, with every goal state left of ``y_min`` (goal y [m] in the road frame of
    the straight test road) declared outside the training domain."""

    def __init__(self, model, y_min: float) -> None:
        self._m, self.y_min = model, y_min

    def __getattr__(self, name):
        return getattr(self._m, name)

    def in_domain(self, q):
        return self._m.in_domain(q) & (np.asarray(q)[:, 6] >= self.y_min)

    def predict(self, q, out_of_domain="warn", return_mask=False):
        states, mask = self._m.predict(q, out_of_domain=out_of_domain, return_mask=True)
        mask = mask & (np.asarray(q)[:, 6] >= self.y_min)
        return (states, mask) if return_mask else states


@pytest.mark.parametrize("first", [False, True])
def test_goals_below_the_threshold_outside_the_domain_do_not_force_the_fallback(tmp_path, model, first,
                                                                                monkeypatch):
    """Every goal below P_coll,max lies outside the network's domain: by default the cycle ends in
    the fallback; with ``domain_first`` the out-of-domain goals go before the threshold, none is
    left below it, the keep_lowest lowest-risk in-domain goals are kept and give a plan."""
    sc = _scene(tmp_path)
    cut = _DomainCut(model, y_min=0.5)
    planner = HybridPlanner(HybridConfig(sampling=SamplingConfig(domain_first=first)), model=cut)
    real_goals = planner._goals

    def goals(ego, road, predictions, counts, timings, *rest):
        g, p = real_goals(ego, road, predictions, counts, timings, *rest)
        return g, np.where(g.xy[:, 1] < 0.5, 0.0, 0.5)  # the low-risk goals are the cut ones

    monkeypatch.setattr(planner, "_goals", goals)
    res = planner.plan(_obs(sc))
    c = res.counts
    if first:
        assert c["outside_domain"] > 0 and c["kept_lowest"] == 100
        assert not res.fallback and c["candidates"] >= 1
        assert "no goal state inside" not in res.status
    else:
        assert res.fallback and res.status.startswith("fallback: no goal state inside the MP-RBFN training domain")


@pytest.mark.parametrize("first", [False, True])
def test_the_last_plan_is_a_candidate_when_no_primitive_is_left(tmp_path, model, first):
    """After one executed step, a cycle whose goals are all outside the domain: by default the
    fallback; with ``domain_first`` the last plan, shifted, is the one candidate and is returned
    (the road is empty, so it is below the threshold)."""
    sc = _scene(tmp_path)
    cut = _DomainCut(model, y_min=-np.inf)
    planner = HybridPlanner(HybridConfig(sampling=SamplingConfig(domain_first=first)), model=cut)
    planner.reset(sc)
    plan0 = planner.plan(_obs(sc))
    assert not plan0.fallback
    cut.y_min = np.inf  # from now on no goal is inside the domain
    res = planner.plan(_obs(sc, ego=plan0.trajectory.states[1].copy(), k=1))
    if first:
        assert not res.fallback and res.counts["candidates"] == 1 and res.counts["previous_plan"] == 1
        np.testing.assert_allclose(res.trajectory.states[:5], plan0.trajectory.states[1:6], atol=0.05)
    else:
        assert res.fallback and "no goal state inside" in res.status


def test_per_step_risk_of_the_group_maximum_equals_every_pair(model):
    """trajectory_step_risk (the group maximum over the obstacles of each candidate step) and
    trajectory_discounted_risk (the discounted ranking's one weighted group maximum) equal the
    per-step values of trajectory_risk, which evaluates every pair, on primitives of the shipped
    network among wide, close Gaussian predictions."""
    from riskplan.planning.risk_eval import trajectory_risk, trajectory_step_risk
    from riskplan.types import Predictions

    rng = np.random.default_rng(5)
    q = model.domain.sample(60, rng)
    q[:, :3] = 0.0
    states = model.predict(q, out_of_domain="ignore")
    m, n1 = 6, states.shape[1]
    t = np.arange(n1) * 0.1
    start = rng.uniform([0.0, -4.0], [25.0, 4.0], (m, 2))
    vel = rng.uniform([-8.0, -1.0], [8.0, 1.0], (m, 2))
    xy = start[:, None] + vel[:, None] * t[None, :, None]
    sig = rng.uniform(0.3, 1.5, (m, n1))
    cov = np.zeros((m, n1, 2, 2))
    cov[..., 0, 0] = sig**2
    cov[..., 1, 1] = (0.6 * sig) ** 2
    cov[..., 0, 1] = cov[..., 1, 0] = 0.2 * sig * 0.6 * sig
    valid = np.ones((m, n1), bool)
    valid[0, 20:] = False  # an obstacle that leaves the scene
    pred = Predictions(ids=np.arange(m), xy=xy, heading=np.arctan2(vel[:, 1], vel[:, 0])[:, None].repeat(n1, 1),
                       cov=cov, size=np.tile([4.5, 1.8], (m, 1)), valid=valid)
    ref = trajectory_risk(states, pred, 0.1)[1]
    got = trajectory_step_risk(states, pred, 0.1)
    assert got.shape == ref.shape == (len(states), n1 - 1)
    assert ref.max() > 0.05 and (ref > 1e-6).mean() > 0.05  # not a batch of zeros
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    short = Predictions(ids=pred.ids, xy=xy[:, :12], heading=pred.heading[:, :12], cov=cov[:, :12],
                        size=pred.size, valid=valid[:, :12])  # fewer prediction steps than the horizon
    np.testing.assert_allclose(trajectory_step_risk(states, short, 0.1), trajectory_risk(states, short, 0.1)[1],
                               rtol=0, atol=1e-12)
    # the discounted measure of the degraded ranking: one weighted group maximum over steps and
    # obstacles, against every pair weighted step by step (and a weight that decides the order)
    from riskplan.planning.risk_eval import trajectory_discounted_risk

    for tau in (0.3, 1.5, 1e9):
        w = np.exp(-0.1 * np.arange(1, n1) / tau)
        for pr in (pred, short):
            steps_all = trajectory_risk(states, pr, 0.1)[1]
            want = (steps_all * w[: steps_all.shape[1]]).max(axis=1)
            got_d = trajectory_discounted_risk(states, pr, 0.1, 0.1, tau)
            np.testing.assert_allclose(got_d, want, rtol=0, atol=1e-12)
    w = np.exp(-0.1 * np.arange(1, n1) / 0.3)
    assert np.argmax(ref * w, axis=1).tolist() != np.argmax(ref, axis=1).tolist()  # the weights matter here


def test_the_goal_grid_starts_where_the_previous_cycle_ended(tmp_path, model):
    """warm_grid: the first cycle of a run densifies from dx, dy; the next cycle (one step later,
    about the same state) starts at the density the first ended with and needs one round for at
    least min_goals goals below the threshold; reset, a gap of more than warm_grid_steps, or
    warm_grid off start from dx, dy again. The second cycle's goals are those of a grid at the
    remembered density (the same grid as a cold planner given that density)."""
    sc = _scene(tmp_path)
    ego = sc.ego_initial.copy()
    planner = HybridPlanner(HybridConfig(), model=model)
    planner.reset(sc)
    first = planner.plan(_obs(sc, ego=ego, k=0))
    assert first.counts["warm_grid"] == 0 and first.counts["grid_rounds"] > 1
    grid = planner._grid
    assert grid[0] == 0 and grid[1] < SamplingConfig().dx
    second = planner.plan(_obs(sc, ego=ego, k=1))
    assert second.counts["warm_grid"] == 1 and second.counts["grid_rounds"] == 1
    assert second.counts["goals_sampled"] >= first.counts["goals_sampled"] * 0.9
    cold = HybridPlanner(HybridConfig(sampling=SamplingConfig(dx=grid[1], dy=grid[2], warm_grid=False)), model=model)
    cold.reset(sc)
    same = cold.plan(_obs(sc, ego=ego, k=1))
    assert same.counts["goals_sampled"] == second.counts["goals_sampled"]
    assert same.counts["rejected_risk"] == second.counts["rejected_risk"]
    assert same.counts["candidates"] == second.counts["candidates"] - second.counts["previous_plan"]
    late = planner.plan(_obs(sc, ego=ego, k=1 + SamplingConfig().warm_grid_steps + 1))
    assert late.counts["warm_grid"] == 0
    planner.reset(sc)
    assert planner.plan(_obs(sc, ego=ego, k=1)).counts["warm_grid"] == 0
    off = HybridPlanner(HybridConfig(sampling=SamplingConfig(warm_grid=False)), model=model)
    off.reset(sc)
    off.plan(_obs(sc, ego=ego, k=0))
    assert off.plan(_obs(sc, ego=ego, k=1)).counts["warm_grid"] == 0


def test_a_warm_grid_far_too_fine_is_resampled_coarser_in_the_same_cycle(tmp_path, model):
    """Where the remembered density gives more than 1.5 min_goals goals below the threshold (the
    previous cycle needed a fine grid, this one does not), the cycle resamples once, coarser, and
    ranks about min_goals goals, not many times as many; the next cycle starts from there."""
    sc = _scene(tmp_path)
    planner = HybridPlanner(HybridConfig(), model=model)
    planner.reset(sc)
    cold = planner.plan(_obs(sc, k=0))
    cfg = SamplingConfig()
    planner._grid = (0, cfg.min_dx, cfg.min_dy)  # as if the last cycle had needed the finest grid
    res = planner.plan(_obs(sc, k=1))
    assert res.counts["warm_grid"] == 1 and res.counts["grid_rounds"] == 2
    below = res.counts["goals_sampled"] - res.counts["rejected_goal_road"] - res.counts["rejected_risk"]
    assert cfg.min_goals <= below <= 1.5 * cfg.min_goals
    assert res.counts["candidates"] <= 2 * cold.counts["candidates"]
    assert planner._grid[1] > cfg.min_dx and planner._grid[2] > cfg.min_dy


def test_warm_grid_steps_must_be_positive():
    with pytest.raises(ValueError, match="warm_grid_steps"):
        SamplingConfig(warm_grid_steps=0)
