"""Calibration samples: coverage oracle on Gaussian errors, probes, and the calibrate command's bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskplan.scenario.calibration import (
    NOMINAL_1SIGMA,
    NOMINAL_2SIGMA,
    CalibrationConfig,
    CalibrationData,
    position_samples,
    probe_truth,
    probes,
    summarize,
)
from riskplan.scenario.model import ObstacleSet
from riskplan.types import Predictions


def _straight(n_obs=1, k=60, v=10.0, y0=0.0, static=False):
    t = np.arange(k) * 0.1
    xy = np.zeros((n_obs, k, 2))
    for i in range(n_obs):
        xy[i, :, 0] = v * t + 30.0 * i
        xy[i, :, 1] = y0
    return ObstacleSet(np.arange(n_obs) + 1, np.tile([4.5, 1.8], (n_obs, 1)), xy, np.zeros((n_obs, k)),
                       np.full((n_obs, k), v), np.ones((n_obs, k), bool), np.full(n_obs, static))


def test_coverage_of_exact_gaussian_errors_is_nominal():
    """Truth = mean + N(0, cov) noise: coverage must come out nominal (independent check of d2)."""
    rng = np.random.default_rng(1)
    m, n = 4000, 6
    cov = np.array([[2.0, 0.7], [0.7, 0.5]])
    mean = np.zeros((m, n, 2))
    truth = rng.multivariate_normal([0, 0], cov, size=(m, n - 1))
    xy = np.zeros((m, n, 2))
    xy[:, 1:] = truth
    obs = ObstacleSet(np.arange(m), np.ones((m, 2)), xy, np.zeros((m, n)), np.zeros((m, n)), np.ones((m, n), bool),
                      np.zeros(m, bool))
    pred = Predictions(np.arange(m), mean, np.zeros((m, n)), np.broadcast_to(cov, (m, n, 2, 2)).copy(),
                       np.ones((m, 2)), np.ones((m, n), bool))
    h, d2, err = position_samples(pred, obs, 0)
    assert h.size == m * (n - 1)
    # d2 against a direct evaluation
    inv = np.linalg.inv(cov)
    np.testing.assert_allclose(d2, np.einsum("ni,ij,nj->n", truth.reshape(-1, 2), inv, truth.reshape(-1, 2)),
                               rtol=1e-10)
    data = CalibrationData(horizon=[h], d2=[d2], error=[err])
    s = summarize(data, n - 1)
    se = math.sqrt(0.25 / m) * 4
    assert np.all(np.abs(s["coverage_1sigma"] - NOMINAL_1SIGMA) < se)
    assert np.all(np.abs(s["coverage_2sigma"] - NOMINAL_2SIGMA) < se)


def test_probes_hit_the_car_ahead_only_when_faster():
    obs = _straight(n_obs=2, v=10.0)  # car 2 is 30 m ahead of car 1 in the same lane
    config = CalibrationConfig()
    states, src = probes(obs, 0, config, (4.5, 1.8), 1.4)
    assert states.shape == (2 * 9, 31, 5)
    hit = probe_truth(states, src, obs, 0, (4.5, 1.8), 1.4)
    # from car 1, on its path at 1.5 x speed: 15 m/s vs 10 m/s closes 30 m - 4.5 m in 5.1 s > 3 s: no hit
    assert not hit.any()
    close = _straight(n_obs=2, v=10.0)
    xy = close.xy.copy()
    xy[1, :, 0] -= 20.0  # car 2 only 10 m ahead: the 1.5x probe closes 5.5 m in 1.1 s
    close = ObstacleSet(close.ids, close.size, xy, close.heading, close.velocity, close.valid, close.static)
    states, src = probes(close, 0, config, (4.5, 1.8), 1.4)
    hit = probe_truth(states, src, close, 0, (4.5, 1.8), 1.4)
    fast_on_path = [j for j in range(len(src)) if src[j] == 0 and abs(states[j, 0, 1]) < 1e-9
                    and states[j, 0, 2] > 14]
    assert hit[fast_on_path].all() and hit.sum() < len(hit)


@pytest.mark.parametrize("argv,needle", [
    (["--predictor", "nope"], "unknown predictor"),
    (["--predictor", "constant-velocity", "--stride", "0"], "--stride"),
])
def test_calibrate_bad_input_one_line(tmp_path, capsys, argv, needle):
    from riskplan.cli import main

    code = main(["calibrate", "--scenarios", str(tmp_path), "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and needle in err, err


def test_calibrate_writes_report_and_figures(tmp_path, capsys):
    from pathlib import Path

    from riskplan.cli import main

    scen = Path(__file__).resolve().parents[1] / "scenarios"
    out = tmp_path / "cal"
    code = main(["calibrate", "--scenarios", str(scen), "--limit", "1", "--predictor",
                 "ground-truth-growing,constant-velocity", "--out", str(out), "--stride", "20"])
    assert code == 0, capsys.readouterr().err
    text = (out / "calibration.md").read_text()
    assert "| ground-truth-growing |" in text and "| constant-velocity |" in text
    # the true future sits exactly on the ground-truth mean: inside every ellipse
    assert "100.0 % / 100.0 % / 0.00" in text
    for png in ("fig_coverage.png", "fig_reliability.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
