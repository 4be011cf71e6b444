"""Fit the covariance growth of the constant-velocity predictor on development scenarios.

Scenarios: every ``--every``-th file of /work/dev (sorted) that is in neither
benchmarks/lists/dev-600.txt nor quick-50, the first ``--count`` of them. For every dynamic obstacle,
every ``--stride`` steps, the error of the constant-velocity mean against the recorded future is
split into the obstacle's heading frame (longitudinal, lateral). Per horizon step h the per-axis
RMS error is scaled by one factor so that the share of samples inside the 2-sigma ellipse is the
nominal 86.5 %; sigma_lon(t), sigma_lat(t) are then fitted as sigma0 + growth * t + accel * t^2 (one
sigma0 for both axes, least squares over h = 1..30, t = 0.1 h s; the errors of constant velocity
grow about quadratically, from unmodelled acceleration and turning). Prints the numbers for
riskplan.scenario.prediction.CV_CALIBRATION.

Usage: python benchmarks/fit_cv_calibration.py [--dev /work/dev] [--count 40]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def held_out_files(dev: Path, count: int, every: int, offset: int = 0) -> list[Path]:
    """Development files in neither dev-600 nor quick-50 (every ``every``-th, starting at ``offset``)."""
    used = set()
    for lst in (ROOT / "benchmarks" / "lists" / "dev-600.txt", Path("/work/shared/scenarios/quick-50.txt")):
        if lst.is_file():
            for line in lst.read_text().splitlines():
                line = line.split("#", 1)[0].strip()
                if line:
                    used.add(line[:-4] if line.endswith(".xml") else line)
    files = [p for p in sorted(dev.glob("*.xml")) if p.stem not in used]
    return files[offset::every][:count]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dev", default="/work/dev")
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument("--stride", type=int, default=5)
    args = ap.parse_args()
    from riskplan.scenario.calibration import load_obstacles

    n = 30
    dt = 0.1
    lon = [[] for _ in range(n + 1)]
    lat = [[] for _ in range(n + 1)]
    files = held_out_files(Path(args.dev), args.count, args.every)
    for f in files:
        sc = load_obstacles(f)
        if abs(sc.dt - dt) > 1e-9:
            continue
        o = sc.obstacles
        for i in np.flatnonzero(~o.static):
            for k in range(0, o.n_steps - 1, args.stride):
                if not o.valid[i, k]:
                    continue
                th, v = o.heading[i, k], o.velocity[i, k]
                d = np.array([math.cos(th), math.sin(th)])
                for h in range(1, n + 1):
                    if k + h >= o.n_steps or not o.valid[i, k + h]:
                        break
                    e = o.xy[i, k + h] - (o.xy[i, k] + v * h * dt * d)
                    lon[h].append(e @ d)
                    lat[h].append(-e[0] * d[1] + e[1] * d[0])
    t = np.arange(1, n + 1) * dt
    s_lon, s_lat, counts = np.zeros(n), np.zeros(n), np.zeros(n, int)
    for h in range(1, n + 1):
        a, b = np.asarray(lon[h]), np.asarray(lat[h])
        rl, rt = math.sqrt(np.mean(a**2)), math.sqrt(np.mean(b**2))
        d2 = (a / rl) ** 2 + (b / rt) ** 2
        alpha = math.sqrt(np.quantile(d2, 1 - math.exp(-2.0)) / 4.0)
        s_lon[h - 1], s_lat[h - 1], counts[h - 1] = alpha * rl, alpha * rt, a.size
    # one intercept, per-axis linear and quadratic terms: [s0 g_lon q_lon g_lat q_lat]
    one, z = np.ones((n, 1)), np.zeros((n, 1))
    A = np.block([[one, t[:, None], t[:, None] ** 2, z, z], [one, z, z, t[:, None], t[:, None] ** 2]])
    s0, g_lon, q_lon, g_lat, q_lat = np.linalg.lstsq(A, np.concatenate([s_lon, s_lat]), rcond=None)[0]
    if s0 < 0.02:  # keep sigma0 positive: refit the other terms with sigma0 = 0.02
        s0 = 0.02
        sol = np.linalg.lstsq(A[:, 1:], np.concatenate([s_lon, s_lat]) - s0, rcond=None)[0]
        g_lon, q_lon, g_lat, q_lat = sol
    print(f"scenarios {len(files)}; samples per horizon {counts[0]} (h=1) .. {counts[-1]} (h=30)")
    print("h  sigma_lon sigma_lat (per-horizon fit)")
    for h in (1, 5, 10, 20, 30):
        print(f"{h:2d} {s_lon[h - 1]:.3f} {s_lat[h - 1]:.3f}")
    fit = lambda g, q: s0 + g * t + q * t**2  # noqa: E731
    print("fitted at h = 1, 10, 30: lon " + " ".join(f"{fit(g_lon, q_lon)[h - 1]:.3f}" for h in (1, 10, 30))
          + ", lat " + " ".join(f"{fit(g_lat, q_lat)[h - 1]:.3f}" for h in (1, 10, 30)))
    print(f"CovarianceModel(kind='growing', sigma0={s0:.3f}, growth_lon={g_lon:.3f}, growth_lat={g_lat:.3f}, "
          f"accel_lon={q_lon:.3f}, accel_lat={q_lat:.3f})")


if __name__ == "__main__":
    main()
