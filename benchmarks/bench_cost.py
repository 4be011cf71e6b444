"""Cost stage of one planning cycle: 800 candidates x 30 steps on a real map (one core).

    .venv/bin/python benchmarks/bench_cost.py [--scenario scenarios/DEU_IV21-3_1_T-1.xml]
        [--candidates 800] [--repeats 31]

Candidates are constant-speed, constant-curvature arcs from the scenario's initial state
(speeds 0-20 m/s, curvature |k| <= 0.03 1/m), 31 states at dt = 0.1 s, like the MP-RBFN's
primitives. Times :func:`riskplan.planning.cost.cost_terms` end to end (projection of every point
and of the four footprint corners, lateral bounds, every term) and :meth:`RoadModel.project` alone
on the same points (the KD-tree reference too, where the road model has it). Prints one markdown
block; medians over the repeats, CPU time of this thread.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def candidates(state: np.ndarray, c: int, n: int = 30, dt: float = 0.1, seed: int = 0) -> np.ndarray:
    """(C, N + 1, 5) constant-speed, constant-curvature arcs from ``state`` [x, y, v, delta, theta]."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.0, 20.0, c)
    k = rng.uniform(-0.03, 0.03, c)
    t = np.arange(n + 1) * dt
    s = v[:, None] * t[None]
    hd = k[:, None] * s
    kk = np.where(np.abs(k) < 1e-9, 1e-9, k)[:, None]
    lx, ly = np.sin(hd) / kk, (1 - np.cos(hd)) / kk
    c0, s0 = np.cos(state[4]), np.sin(state[4])
    out = np.empty((c, n + 1, 5))
    out[..., 0] = state[0] + c0 * lx - s0 * ly
    out[..., 1] = state[1] + s0 * lx + c0 * ly
    out[..., 2] = v[:, None]
    out[..., 3] = np.arctan(2.5788 * k)[:, None]
    out[..., 4] = state[4] + hd
    return out


def _median_cpu(fn, repeats: int) -> float:
    fn()
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        ts.append(time.thread_time() - t0)
    return float(np.median(ts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "DEU_IV21-3_1_T-1.xml"))
    ap.add_argument("--candidates", type=int, default=800)
    ap.add_argument("--repeats", type=int, default=31)
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    except (AttributeError, OSError):
        pass

    from riskplan.planning.cost import cost_terms
    from riskplan.scenario import load_scenario

    sc = load_scenario(args.scenario)
    road = sc.road
    st = np.asarray(sc.ego_initial, dtype=float)
    states = candidates(st, args.candidates)
    p = np.zeros(args.candidates)
    t_cost = _median_cpu(lambda: cost_terms(states, 0.1, road, p), args.repeats)
    pts = states[:, 1:, :2]
    t_proj = _median_cpu(lambda: road.project(pts), args.repeats)
    rows = [f"| cost_terms (all terms, centre + 4 corners projected) | {1e3 * t_cost:.2f} |",
            f"| RoadModel.project of the {pts.shape[0] * pts.shape[1]} centre points | {1e3 * t_proj:.3f} |"]
    if hasattr(road, "project_kdtree"):
        t_ref = _median_cpu(lambda: road.project_kdtree(pts), args.repeats)
        rows.append(f"| RoadModel.project_kdtree (reference) of the same points | {1e3 * t_ref:.3f} |")
    print(f"Machine: {describe()}\n")
    print(f"Command: `.venv/bin/python benchmarks/bench_cost.py --scenario {Path(args.scenario).name} "
          f"--candidates {args.candidates} --repeats {args.repeats}` (one CPU, CPU time of the thread, median)\n")
    print(f"Path: {len(road.s)} points, {road.length:.0f} m; {args.candidates} candidates x 30 steps\n")
    print("| stage | CPU [ms] |\n|---|---:|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
