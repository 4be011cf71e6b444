"""WaleNet adapter: only the observed past reaches the network, fallbacks, SPD covariances, cache, renderer."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("prediction.main")

from riskplan.scenario.model import ObstacleSet  # noqa: E402
from riskplan.scenario.prediction import calibrated_constant_velocity  # noqa: E402
from riskplan.scenario.wale_net import (  # noqa: E402
    WaleNetConfig,
    WaleNetPredictor,
    history_length,
    load_lane_boundaries,
    observed,
    render_scene,
)

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "DEU_IV21-3_1_T-1.xml"


@pytest.fixture(scope="module")
def loaded():
    from riskplan.scenario import load_scenario

    return load_scenario(str(SCENARIO))


@pytest.fixture(scope="module")
def bounds():
    return load_lane_boundaries(str(SCENARIO))


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("wale-cache")


def _with(obstacles: ObstacleSet, **changes) -> ObstacleSet:
    return dataclasses.replace(obstacles, **changes)


def test_observed_truncates_and_history_length():
    valid = np.array([[True] * 6, [False, False, True, True, False, True], [False] * 5 + [True]])
    obs = ObstacleSet(np.arange(3), np.ones((3, 2)), np.zeros((3, 6, 2)), np.zeros((3, 6)), np.zeros((3, 6)),
                      valid, np.zeros(3, bool))
    past = observed(obs, 3)
    assert past.n_steps == 4 and past.xy.shape == (3, 4, 2)
    np.testing.assert_array_equal(history_length(past.valid), [4, 2, 0])
    np.testing.assert_array_equal(history_length(obs.valid), [6, 1, 1])


def test_renderer_is_walenets_image(loaded, bounds):
    from commonroad.common.file_reader import CommonRoadFileReader
    from prediction.utils.preprocessing import generate_self_rendered_sc_img

    sc, _ = CommonRoadFileReader(str(SCENARIO)).open()
    o = loaded.obstacles
    for i, k in ((0, 0), (1, 30), (2, 60)):
        pos, rot = o.xy[i, k], o.heading[i, k] - np.pi / 2
        ours = render_scene(bounds, pos, rot)
        assert (ours > 0).sum() > 100
        np.testing.assert_array_equal(ours, generate_self_rendered_sc_img(64, sc, pos, rot))
    # far from the map: an empty image
    assert not render_scene(bounds, np.array([1e5, 1e5]), 0.0).any()


def test_prediction_never_reads_the_future(loaded, bounds):
    p = WaleNetPredictor(WaleNetConfig(cache=False))
    o = loaded.obstacles
    k = 25
    before = p.compute(o, bounds, loaded.dt, steps=[k])
    assert before.xy.shape[0] >= 2
    rng = np.random.default_rng(0)
    xy = o.xy.copy()
    xy[:, k + 1:] += rng.normal(0, 5.0, xy[:, k + 1:].shape)
    heading = o.heading.copy()
    heading[:, k + 1:] += 1.0
    changed = _with(o, xy=xy, heading=heading, velocity=o.velocity * 0 + 3.0 * (np.arange(o.n_steps) > k))
    after = p.compute(changed, bounds, loaded.dt, steps=[k])
    np.testing.assert_array_equal(before.obstacle, after.obstacle)
    np.testing.assert_array_equal(before.xy, after.xy)
    np.testing.assert_array_equal(before.cov, after.cov)
    np.testing.assert_array_equal(before.cov, np.swapaxes(before.cov, -1, -2))
    assert np.all(np.linalg.eigvalsh(before.cov) > 0) and np.isfinite(before.xy).all()
    # and it does depend on the past
    past = o.xy.copy()
    past[:, :k] += 2.0
    moved = p.compute(_with(o, xy=past), bounds, loaded.dt, steps=[k])
    assert not np.allclose(moved.xy, before.xy)


@pytest.mark.slow
def test_covariances_spd_and_predictions_plausible(loaded, cache_dir):
    tmp_path = cache_dir
    p = WaleNetPredictor(WaleNetConfig(cache_dir=str(tmp_path)))
    table = p.prepare(loaded)
    assert table.xy.shape[1:] == (40, 2) and table.steps == loaded.obstacles.n_steps
    cov = table.cov
    np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    o = loaded.obstacles
    pred = p.predict(o, 30, 30, loaded.dt)
    assert pred.predictor == "wale-net" and pred.xy.shape[1] == 31
    assert np.all(np.linalg.eigvalsh(pred.cov) > 0)
    # the mean starts at the current position and stays within a few metres of the true path at 1 s
    for row, oid in enumerate(pred.ids):
        i = int(np.flatnonzero(o.ids == oid)[0])
        np.testing.assert_allclose(pred.xy[row, 0], o.xy[i, 30])
        if o.valid[i, 40]:
            assert np.linalg.norm(pred.xy[row, 10] - o.xy[i, 40]) < 3.0
    # the second prepare loads the cache and gives the same predictions
    q = WaleNetPredictor(WaleNetConfig(cache_dir=str(tmp_path)))
    again = q.prepare(loaded)
    assert again.from_cache and len(list(tmp_path.glob("*.npz"))) == 1
    np.testing.assert_array_equal(q.predict(o, 30, 30, loaded.dt).xy, pred.xy)


def test_fallbacks(loaded, bounds):
    o = loaded.obstacles
    k = 30
    valid = o.valid.copy()
    valid[0, : k - 4] = False  # obstacle 0 appears mid-scenario: 5 steps of history at k
    kinds = (o.kinds[0], "pedestrian") + tuple(o.kinds[2:])
    static = o.static.copy()
    static[2] = True
    changed = _with(o, valid=valid, kinds=kinds, static=static)
    p = WaleNetPredictor(WaleNetConfig(cache=False))
    table = p.compute(changed, bounds, loaded.dt, steps=[k])
    predicted = set(table.obstacle.tolist())
    assert not predicted & {0, 1, 2}
    assert predicted == set(range(3, o.n_obstacles)) & set(np.flatnonzero(o.valid[:, k]).tolist())
    p._use(changed, table, 0.0)
    pred = p.predict(changed, k, 30, loaded.dt)
    cv = calibrated_constant_velocity().predict(changed, k, 30, loaded.dt)
    for i in (0, 1, 2):
        row = int(np.flatnonzero(pred.ids == o.ids[i])[0])
        np.testing.assert_array_equal(pred.xy[row], cv.xy[row])
        np.testing.assert_array_equal(pred.cov[row], cv.cov[row])
    # a history too short everywhere (first step): all fall back, no crash
    assert p.compute(changed, bounds, loaded.dt, steps=[0]).xy.shape[0] == 0
    # another step size than WaleNet's: all fall back
    assert p.compute(o, bounds, 0.2, steps=[k]).xy.shape[0] == 0


@pytest.mark.slow
def test_nan_prediction_is_an_invalid_run(loaded, cache_dir):
    from riskplan.planning import build_planner
    from riskplan.sim import SimConfig, simulate

    p = WaleNetPredictor(WaleNetConfig(cache_dir=str(cache_dir)))
    table = p.prepare(loaded)
    bad = int(table.step.min())
    table.xy[table.step == bad] = np.nan

    class Prepared(WaleNetPredictor):
        def prepare(self, scenario):
            return self._use(scenario.obstacles, table, 0.0)

    q = Prepared(WaleNetConfig(cache=False))
    result = simulate(loaded, build_planner("follow"), q, SimConfig(check_feasibility=False))
    assert result.outcome == "invalid"
    assert "not finite" in result.detail and f"step {bad}" in result.detail


def test_fast_forward_matches_the_network(loaded, bounds):
    import torch

    from riskplan.scenario.wale_net import _load_network, fast_forward, network_inputs, sparse_conv_pool

    net, args = _load_network(1)
    o = loaded.obstacles
    inputs = [network_inputs(observed(o, 40), i, bounds, 30, 64.0) for i in range(o.n_obstacles) if o.valid[i, 40]]
    hist = torch.from_numpy(np.stack([c[0] for c in inputs], 1)).float()
    nbrs = torch.from_numpy(np.concatenate([c[1] for c in inputs], 1)).float()
    img = torch.from_numpy(np.stack([c[2] for c in inputs])[:, None]).float()
    with torch.inference_mode():
        dense = net.sc_maxpool(net.sc_conv1(img))
        np.testing.assert_allclose(sparse_conv_pool(net.sc_conv1, img).numpy(), dense.numpy(), atol=1e-3, rtol=1e-5)
        ref = net(hist, nbrs, img).numpy()
        ours = fast_forward(net, hist, nbrs, img).numpy()
    assert ref.shape == (40, len(inputs), 5)
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-4)


def test_adapter_reproduces_walenets_own_step(loaded, bounds):
    """End to end against WaleNet's own ``WaleNet.step`` (its preprocessing, renderer and network).

    WaleNet indexes ``prediction.trajectory.state_list`` (which starts at ``initial_time_step + 1``)
    as if it started at the initial step, so its ``step(K)`` reads the positions up to step K + 1:
    one step of the recorded future. The adapter reads only observed steps, so its prediction made
    at step K + 1 must equal WaleNet's ``step(K)``, and its prediction at step K must not.
    """
    from commonroad.common.file_reader import CommonRoadFileReader
    from prediction.main import WaleNet

    sc, _ = CommonRoadFileReader(str(SCENARIO)).open()
    o = loaded.obstacles
    k = 35
    table = WaleNetPredictor(WaleNetConfig(cache=False)).compute(o, bounds, loaded.dt, steps=[k, k + 1])
    wn = WaleNet(scenario=sc)
    checked = 0
    for dyn in sc.dynamic_obstacles[:3]:
        oid = dyn.obstacle_id
        assert dyn.prediction.trajectory.state_list[0].time_step == dyn.initial_state.time_step + 1
        out = wn.step(time_step=k, obstacle_id_list=[oid], scenario=sc)[oid]
        i = int(np.flatnonzero(o.ids == oid)[0])
        row = {int(s): r for r, (j, s) in enumerate(zip(table.obstacle, table.step, strict=True)) if j == i}
        np.testing.assert_allclose(table.xy[row[k + 1]], np.asarray(out["pos_list"]), atol=1e-3)
        np.testing.assert_allclose(table.cov[row[k + 1]], np.asarray(out["cov_list"]), atol=1e-2, rtol=1e-3)
        assert np.abs(table.xy[row[k]] - np.asarray(out["pos_list"])).max() > 0.1  # the leaked step matters
        checked += 1
    assert checked == 3


def test_sparse_scene_layers_match_the_dense_layers(loaded, bounds):
    """Each sparse layer (sc_conv2..4) against the dense convolution + max-pool on real scene images,
    and the active cells cover every cell that differs from the all-zero image's background."""
    import torch
    import torch.nn.functional as F

    from riskplan.scenario.wale_net import (
        SPARSE_LAYERS,
        _load_network,
        network_inputs,
        scene_background,
        sparse_conv_pool,
        sparse_layer,
    )

    net, _ = _load_network(1)
    o = loaded.obstacles
    imgs = [network_inputs(observed(o, k), i, bounds, 30, 64.0)[2] for k in (10, 40) for i in range(o.n_obstacles)
            if o.valid[i, k]]
    img = torch.from_numpy(np.stack(imgs)[:, None]).float()
    background = scene_background(net)
    with torch.inference_mode():
        dense = net.sc_maxpool(net.sc_conv1(img))
        x = sparse_conv_pool(net.sc_conv1, img)
        active = F.max_pool2d((F.pad(img[:, 0], (1, 1, 1, 1)) != 0).float()[:, None], 4, 2)[:, 0] > 0
        xpad = F.pad(x.permute(0, 2, 3, 1), (0, 0, 1, 1, 1, 1))
        for i in range(2, 2 + SPARSE_LAYERS):
            dense = net.sc_maxpool(getattr(net, f"sc_conv{i}")(dense))
            xpad, active = sparse_layer(getattr(net, f"sc_conv{i}"), xpad, active, background[i - 1])
            ours = xpad[:, 1:-1, 1:-1].permute(0, 3, 1, 2)
            assert ours.shape == dense.shape
            np.testing.assert_allclose(ours.numpy(), dense.numpy(), rtol=1e-4, atol=1e-3)
            assert float(xpad[:, 0].abs().max()) == 0.0 and float(xpad[:, :, -1].abs().max()) == 0.0  # padding
            differs = (dense - background[i - 1][None]).abs().amax(1) > 1e-4
            assert not bool((differs & ~active).any())
            assert 0.0 < float(active.float().mean()) < 1.0  # really sparse, not everything computed


def test_cache_lock(tmp_path):
    import os
    import subprocess
    import sys

    from riskplan.scenario.wale_net import _acquire

    target = tmp_path / "s.npz"
    lock = _acquire(target, 0.0)
    assert lock is not None and lock.read_text() == str(os.getpid())
    assert _acquire(target, 0.0) is None  # held by a live process: gives up after wait_s
    lock.unlink()
    # a lock left by a dead process is taken over
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    target.with_suffix(".lock").write_text(dead.stdout.strip())
    assert _acquire(target, 0.0) is not None
    # once the file exists, a waiting process gets None (and loads it)
    target.write_bytes(b"x")
    assert _acquire(target, 5.0) is None
    # ... also when the holder has already released its lock: the file is there, nothing to compute
    target.with_suffix(".lock").unlink()
    assert _acquire(target, 5.0) is None and not target.with_suffix(".lock").exists()


def test_predict_command_fills_the_cache_the_bench_reads(tmp_path, capsys):
    """`riskplan predict` computes a scenario's predictions into the cache; the predictor of a run
    then loads them (from_cache) and gets the same numbers; a second pass computes nothing; a bad
    file is reported as failed without ending the pass; bad arguments exit 2 with one line."""
    import shutil

    from riskplan.cli import main
    from riskplan.scenario import load_scenario

    folder = tmp_path / "sc"
    folder.mkdir()
    shutil.copy(SCENARIO, folder / SCENARIO.name)
    (folder / "broken.xml").write_text("<commonRoad>")
    cache = tmp_path / "cache"
    args = ["predict", "--scenarios", str(folder), "--cache", str(cache), "--workers", "0", "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "1 computed, 0 already cached, 1 failed" in out and "failed broken.xml" in out
    assert len(list(cache.glob("*.npz"))) == 1
    p = WaleNetPredictor(WaleNetConfig(cache_dir=str(cache)))
    table = p.prepare(load_scenario(str(SCENARIO)))
    assert table.from_cache and len(table.step) > 0
    assert main(args) == 0
    assert "0 computed, 1 already cached" in capsys.readouterr().out
    assert main(["predict", "--scenarios", str(folder), "--predictor", "constant-velocity"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing to precompute" in err[0]
