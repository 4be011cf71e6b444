"""Obstacle predictors: Gaussian position per step (mean pose + 2x2 covariance).

Pure numpy on the :class:`ObstacleSet` arrays. Two predictors:

* ``ground-truth``: the true future poses with a covariance model (fixed like Frenetix's
  0.1 I, or growing with prediction time);
* ``constant-velocity``: sees only each obstacle's current pose and speed, extrapolates at
  constant velocity and heading, with a covariance that grows with prediction time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskplan.geometry import rotation_matrices
from riskplan.scenario.model import ObstacleSet
from riskplan.types import Predictions


@dataclass(frozen=True)
class CovarianceModel:
    """Position covariance of a prediction, in the obstacle's heading frame.

    ``sigma_lon(t) = sigma0 + growth_lon t + accel_lon t^2`` (``lat`` alike);
    ``fixed`` uses ``variance`` I for every step (static obstacles ``static_variance`` I).

    Attributes
    ----------
    kind : "fixed" or "growing"
    variance : fixed-mode variance [m^2] (Frenetix ground-truth default 0.1)
    static_variance : variance of static obstacles [m^2] (Frenetix: 0.02)
    sigma0 : growing-mode standard deviation at t = 0 [m]
    growth_lon, growth_lat : growth of the standard deviation along / across the heading [m/s]
    accel_lon, accel_lat : quadratic growth of the standard deviation [m/s^2] (0: linear growth)
    """

    kind: str = "fixed"
    variance: float = 0.1
    static_variance: float = 0.02
    sigma0: float = 0.3
    growth_lon: float = 0.6
    growth_lat: float = 0.15
    accel_lon: float = 0.0
    accel_lat: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("fixed", "growing"):
            raise ValueError(f"CovarianceModel.kind must be 'fixed' or 'growing', got {self.kind!r}")
        for name in ("variance", "static_variance", "sigma0"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CovarianceModel.{name} must be positive")

    def covariances(self, heading: np.ndarray, t: np.ndarray, static: np.ndarray) -> np.ndarray:
        """Covariances (M, K, 2, 2) [m^2] for headings (M, K), times (K,) [s], static flags (M,)."""
        m, k = heading.shape
        if self.kind == "fixed":
            var = np.where(static, self.static_variance, self.variance)
            return var[:, None, None, None] * np.broadcast_to(np.eye(2), (m, k, 2, 2))
        s_lon = np.maximum(self.sigma0 + self.growth_lon * t + self.accel_lon * t**2, self.sigma0)
        s_lat = np.maximum(self.sigma0 + self.growth_lat * t + self.accel_lat * t**2, self.sigma0)
        s_lon = np.where(static[:, None], np.sqrt(self.static_variance), s_lon[None, :])
        s_lat = np.where(static[:, None], np.sqrt(self.static_variance), s_lat[None, :])
        rot = rotation_matrices(heading)
        diag = np.zeros((m, k, 2, 2))
        diag[..., 0, 0] = s_lon**2
        diag[..., 1, 1] = s_lat**2
        return rot @ diag @ np.swapaxes(rot, -1, -2)


@dataclass(frozen=True)
class GroundTruthPredictor:
    """True future poses of the obstacles with a covariance model."""

    covariance: CovarianceModel = CovarianceModel()

    @property
    def name(self) -> str:
        return f"ground-truth/{self.covariance.kind}"

    def predict(self, obstacles: ObstacleSet, time_step: int, n_steps: int, dt: float) -> Predictions:
        """Predictions for steps ``time_step .. time_step + n_steps`` (K = n_steps + 1)."""
        k_total = obstacles.n_steps
        idx = np.clip(np.arange(time_step, time_step + n_steps + 1), 0, k_total - 1)
        in_range = np.arange(time_step, time_step + n_steps + 1) < k_total
        valid = obstacles.valid[:, idx] & in_range[None, :]
        keep = valid.any(axis=1)
        xy = obstacles.xy[keep][:, idx]
        heading = obstacles.heading[keep][:, idx]
        t = np.arange(n_steps + 1) * dt
        cov = self.covariance.covariances(heading, t, obstacles.static[keep])
        return Predictions(obstacles.ids[keep], xy, heading, cov, obstacles.size[keep], valid[keep], self.name)


@dataclass(frozen=True)
class ConstantVelocityPredictor:
    """Constant velocity and heading from each obstacle's current state, growing covariance."""

    covariance: CovarianceModel = CovarianceModel(kind="growing")

    @property
    def name(self) -> str:
        return f"constant-velocity/{self.covariance.kind}"

    def predict(self, obstacles: ObstacleSet, time_step: int, n_steps: int, dt: float) -> Predictions:
        """Predictions for steps ``time_step .. time_step + n_steps`` from the current states only."""
        k = min(time_step, obstacles.n_steps - 1)
        now = obstacles.valid[:, k] & (time_step < obstacles.n_steps)
        xy0 = obstacles.xy[now, k]
        th0 = obstacles.heading[now, k]
        v0 = np.where(obstacles.static[now], 0.0, obstacles.velocity[now, k])
        t = np.arange(n_steps + 1) * dt
        direction = np.stack([np.cos(th0), np.sin(th0)], -1)
        xy = xy0[:, None, :] + (v0[:, None] * t[None, :])[..., None] * direction[:, None, :]
        heading = np.repeat(th0[:, None], n_steps + 1, axis=1)
        cov = self.covariance.covariances(heading, t, obstacles.static[now])
        valid = np.ones(heading.shape, bool)
        return Predictions(obstacles.ids[now], xy, heading, cov, obstacles.size[now], valid, self.name)


CV_CALIBRATION = CovarianceModel(kind="growing", sigma0=0.020, growth_lon=0.105, growth_lat=0.147,
                                 accel_lon=0.269, accel_lat=0.193)
"""Covariance growth of ``constant-velocity``, fitted on 40 development scenarios in neither dev-600 nor
quick-50 so that 86.5 % of true positions fall in the 2-sigma ellipse at each horizon:
``python benchmarks/fit_cv_calibration.py --dev /work/dev --count 40 --every 20 --stride 5``
(2026-12-16; 7617 samples at h = 0.1 s .. 5670 at 3 s; per-horizon sigma_lon / sigma_lat 0.007 / 0.003 m
at 0.1 s, 0.381 / 0.321 m at 1 s, 2.709 / 2.092 m at 3 s; the fit gives 0.033 / 0.037, 0.394 / 0.360,
2.753 / 2.198 m). The previous uncalibrated default was sigma0 0.3, growth 0.6 / 0.15 m/s."""


def calibrated_constant_velocity() -> ConstantVelocityPredictor:
    """Constant velocity with the covariance growth :data:`CV_CALIBRATION`."""
    return ConstantVelocityPredictor(CV_CALIBRATION)


def _wale_net():
    from riskplan.scenario.wale_net import WaleNetPredictor

    return WaleNetPredictor()


PREDICTORS = {
    "ground-truth": lambda: GroundTruthPredictor(),
    "ground-truth-growing": lambda: GroundTruthPredictor(CovarianceModel(kind="growing")),
    "constant-velocity": calibrated_constant_velocity,
    "wale-net": _wale_net,
}
"""Predictor names accepted by ``--predictor``."""


def build_predictor(name: str):
    """Predictor by name (see :data:`PREDICTORS`); ValueError for an unknown name."""
    try:
        return PREDICTORS[name]()
    except KeyError:
        raise ValueError(f"unknown predictor {name!r}; choose from {', '.join(PREDICTORS)}") from None
