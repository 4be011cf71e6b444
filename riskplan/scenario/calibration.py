"""Calibration of obstacle predictors against the recorded futures of scenarios.

For a predictor and a set of (scenario, step) samples this measures, per prediction horizon h:
the share of true future centres inside the 1-sigma and 2-sigma ellipses of the predicted Gaussian
(nominal for a 2-D Gaussian: 1 - exp(-1/2) = 39.3 % and 1 - exp(-2) = 86.5 %) and the mean
position error; and a reliability diagram: the trajectory collision probability the planner's risk
model gives *probe* trajectories against the predictions, against whether the probe's box overlaps
the obstacles' *true* boxes.

Probes: at each sampled step, from every moving obstacle j, an ego-sized box driving at 0.5, 1 and
1.5 times j's current speed along j's current heading, from j's current centre and from centres
shifted by +-1.75 m (half a lane) sideways; j itself is left out of both the predictions and the
truth the probe is judged against.
They are independent of the predictor under test, so every predictor is judged on the same probes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from riskplan.scenario.model import ObstacleSet

NOMINAL_1SIGMA = 1.0 - math.exp(-0.5)
NOMINAL_2SIGMA = 1.0 - math.exp(-2.0)
RELIABILITY_BINS = (0.0, 0.001, 0.01, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0)


@dataclass
class LoadedObstacles:
    """What a predictor needs of a scenario: the obstacle arrays, the step, the file (no route planning)."""

    scenario_id: str
    path: str
    dt: float
    obstacles: ObstacleSet


def load_obstacles(path: str | Path) -> LoadedObstacles:
    """Obstacles of a CommonRoad file over all its recorded steps (ValueError for unreadable files)."""
    from commonroad.common.file_reader import CommonRoadFileReader

    from riskplan.scenario.commonroad_io import _obstacles

    sc, _ = CommonRoadFileReader(str(path)).open(lanelet_assignment=False)
    last = 1
    for o in sc.dynamic_obstacles:
        last = max(last, int(o.prediction.final_time_step) + 1)
    return LoadedObstacles(Path(path).stem, str(path), float(sc.dt), _obstacles(sc, last))


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of :func:`collect`.

    Attributes
    ----------
    horizon_steps : prediction horizon [steps] (30 = 3 s at 0.1 s)
    stride : sample every this many steps of a scenario
    first_step : first sampled step (gives learned predictors some history)
    probe_offsets : sideways shifts of the probes [m] (0 = on the obstacle's own path)
    probe_speed_factors : probe speeds as multiples of the obstacle's speed
    probe_min_speed : obstacles slower than this start no probes [m/s]
    ego_sigma : standard deviation of the probe position in the risk model [m]
    """

    horizon_steps: int = 30
    stride: int = 10
    first_step: int = 10
    probe_offsets: tuple[float, ...] = (-1.75, 0.0, 1.75)
    probe_speed_factors: tuple[float, ...] = (0.5, 1.0, 1.5)
    probe_min_speed: float = 1.0
    ego_sigma: float = 0.1


@dataclass
class CalibrationData:
    """Samples of one predictor (concatenated over scenarios).

    Attributes
    ----------
    horizon : (S,) horizon step h of each position sample; d2 : (S,) squared Mahalanobis distance
    error : (S,) position error [m]
    probe_p : (Q,) predicted trajectory collision probability of each probe; probe_hit : (Q,) bool
    """

    horizon: list = field(default_factory=list)
    d2: list = field(default_factory=list)
    error: list = field(default_factory=list)
    probe_p: list = field(default_factory=list)
    probe_hit: list = field(default_factory=list)
    scenarios: int = 0
    steps: int = 0

    def arrays(self):
        def cat(v, dt=float):
            return np.concatenate(v).astype(dt) if v else np.zeros(0, dt)

        return cat(self.horizon, int), cat(self.d2), cat(self.error), cat(self.probe_p), cat(self.probe_hit, bool)


def position_samples(pred, obstacles: ObstacleSet, k: int):
    """(h, d2, error) of every predicted obstacle and horizon step with a recorded true position."""
    index = {int(v): j for j, v in enumerate(obstacles.ids)}
    hs, d2s, errs = [], [], []
    n = pred.n_steps
    for row, oid in enumerate(pred.ids):
        i = index[int(oid)]
        if obstacles.static[i]:
            continue
        t = k + np.arange(1, n)
        ok = t < obstacles.n_steps
        t = t[ok]
        h = np.arange(1, n)[ok]
        ok2 = obstacles.valid[i, t] & pred.valid[row, h]
        t, h = t[ok2], h[ok2]
        if h.size == 0:
            continue
        e = obstacles.xy[i, t] - pred.xy[row, h]
        cov = pred.cov[row, h]
        sol = np.linalg.solve(cov, e[..., None])[..., 0]
        hs.append(h)
        d2s.append(np.einsum("ij,ij->i", e, sol))
        errs.append(np.linalg.norm(e, axis=1))
    if not hs:
        return np.zeros(0, int), np.zeros(0), np.zeros(0)
    return np.concatenate(hs), np.concatenate(d2s), np.concatenate(errs)


def probes(obstacles: ObstacleSet, k: int, config: CalibrationConfig, ego_size, rear_axle_to_center: float):
    """Probe trajectories at step k: (states (Q, N + 1, 5) rear axle, source obstacle index (Q,))."""
    n = config.horizon_steps
    t = np.arange(n + 1) * 0.1
    out, src = [], []
    if k >= obstacles.n_steps:
        return np.zeros((0, n + 1, 5)), np.zeros(0, int)
    for j in np.flatnonzero(obstacles.valid[:, k] & ~obstacles.static):
        v = float(obstacles.velocity[j, k])
        if v < config.probe_min_speed:
            continue
        th = float(obstacles.heading[j, k])
        d = np.array([math.cos(th), math.sin(th)])
        nrm = np.array([-d[1], d[0]])
        for off in config.probe_offsets:
            for f in config.probe_speed_factors:
                c0 = obstacles.xy[j, k] + off * nrm
                centers = c0[None] + (f * v * t)[:, None] * d[None]
                rear = centers - rear_axle_to_center * d[None]
                st = np.zeros((n + 1, 5))
                st[:, :2], st[:, 2], st[:, 4] = rear, f * v, th
                out.append(st)
                src.append(j)
    if not out:
        return np.zeros((0, n + 1, 5)), np.zeros(0, int)
    return np.stack(out), np.asarray(src, int)


def probe_truth(states: np.ndarray, src: np.ndarray, obstacles: ObstacleSet, k: int, ego_size,
                rear_axle_to_center: float) -> np.ndarray:
    """(Q,) bool: the probe's box overlaps a true obstacle box (other than its source) at steps 1..N."""
    import shapely

    from riskplan.geometry import rectangle_vertices

    q, n1 = states.shape[:2]
    hit = np.zeros(q, bool)
    th = states[..., 4]
    centers = states[..., :2] + rear_axle_to_center * np.stack([np.cos(th), np.sin(th)], -1)
    for s in range(1, n1):
        kk = k + s
        if kk >= obstacles.n_steps:
            break
        valid = np.flatnonzero(obstacles.valid[:, kk])
        if valid.size == 0:
            continue
        boxes = shapely.polygons(rectangle_vertices(obstacles.xy[valid, kk], obstacles.heading[valid, kk],
                                                    obstacles.size[valid]))
        ego = shapely.polygons(rectangle_vertices(centers[:, s], th[:, s], np.broadcast_to(ego_size, (q, 2))))
        tree = shapely.STRtree(boxes)
        pairs = tree.query(ego, predicate="intersects")
        for a, b in zip(pairs[0], pairs[1], strict=True):
            if valid[b] != src[a]:
                hit[a] = True
    return hit


def _without(pred, oid):
    from riskplan.types import Predictions

    keep = pred.ids != oid
    return Predictions(pred.ids[keep], pred.xy[keep], pred.heading[keep], pred.cov[keep], pred.size[keep],
                       pred.valid[keep], pred.predictor)


def collect(predictor, scenario: LoadedObstacles, config: CalibrationConfig, data: CalibrationData) -> None:
    """Add the samples of one scenario to ``data`` (a predictor with ``prepare_steps`` gets the sampled steps).

    Probes have the ego's (BMW 320i) footprint.
    """
    from riskplan.planning.risk_eval import trajectory_risk
    from riskplan.vehicle.params import BMW_320I

    ego_size, rear_axle_to_center = BMW_320I.size, BMW_320I.rear_axle_to_center

    o = scenario.obstacles
    ks = list(range(config.first_step, max(o.n_steps - 1, 0), config.stride))
    if not ks:
        return
    if hasattr(predictor, "prepare_steps"):
        predictor.prepare_steps(scenario, ks)
    elif hasattr(predictor, "prepare"):
        predictor.prepare(scenario)
    for k in ks:
        pred = predictor.predict(o, k, config.horizon_steps, scenario.dt)
        h, d2, err = position_samples(pred, o, k)
        data.horizon.append(h)
        data.d2.append(d2)
        data.error.append(err)
        states, src = probes(o, k, config, ego_size, rear_axle_to_center)
        if len(src):
            p = np.zeros(len(src))
            for j in np.unique(src):
                sel = src == j
                p[sel] = trajectory_risk(states[sel], _without(pred, o.ids[j]), config.ego_sigma)[0]
            data.probe_p.append(p)
            data.probe_hit.append(probe_truth(states, src, o, k, ego_size, rear_axle_to_center))
        data.steps += 1
    data.scenarios += 1


def summarize(data: CalibrationData, horizon_steps: int) -> dict:
    """Per-horizon coverage (1 / 2 sigma), mean error; reliability bins (mean predicted, observed, count)."""
    h, d2, err, pp, hit = data.arrays()
    hz = np.arange(1, horizon_steps + 1)
    cov1 = np.array([np.mean(d2[h == q] <= 1.0) if np.any(h == q) else np.nan for q in hz])
    cov2 = np.array([np.mean(d2[h == q] <= 4.0) if np.any(h == q) else np.nan for q in hz])
    merr = np.array([np.mean(err[h == q]) if np.any(h == q) else np.nan for q in hz])
    count = np.array([np.sum(h == q) for q in hz])
    bins = np.asarray(RELIABILITY_BINS)
    rel = []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        sel = (pp >= lo) & ((pp < hi) if hi < 1 else (pp <= hi))
        rel.append({"lo": float(lo), "hi": float(hi), "count": int(sel.sum()),
                    "mean_p": float(pp[sel].mean()) if sel.any() else math.nan,
                    "observed": float(hit[sel].mean()) if sel.any() else math.nan})
    brier = float(np.mean((pp - hit) ** 2)) if pp.size else math.nan
    return {"horizon": hz, "coverage_1sigma": cov1, "coverage_2sigma": cov2, "mean_error": merr, "count": count,
            "reliability": rel, "probes": int(pp.size), "probe_hits": int(hit.sum()), "brier": brier,
            "scenarios": data.scenarios, "steps": data.steps}
