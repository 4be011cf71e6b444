"""MPC refinement on the shipped network's primitives: time, success and what the first SQP step gives.

    .venv/bin/python benchmarks/bench_refine.py [--samples 400] [--seed 1]

Samples boundary conditions from the MP-RBFN training domain, predicts their primitives with the
shipped checkpoint and refines each one from its own first state (as the hybrid planner does),
once with the default refiner (acados SQP to ``tol``) and once with ``RefineConfig(rti_first=True)``
(the first SQP step kept where its trajectory is within the limits). One process pinned to one
CPU; wall time of ``AcadosRefiner.refine`` per call (set-up of the stage vectors, solve,
re-simulation and limit check), median and p95; success rate; the first-step variant's distance
from the converged solution where both succeed; the driven longitudinal jerk. Prints markdown.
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


def _jerk_rms(states: np.ndarray, dt: float = 0.1) -> float:
    acc = np.diff(states[:, 2]) / dt
    return float(np.sqrt(np.mean((np.diff(acc) / dt) ** 2)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only-default", action="store_true",
                    help="only the default refiner (for a tree without rti_first: before / after runs)")
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    except (AttributeError, OSError):
        pass
    from riskplan.planning.refine import AcadosRefiner, RefineConfig
    from riskplan.primitives.model import load_model

    model = load_model()
    q = model.domain.sample(args.samples, np.random.default_rng(args.seed))
    q[:, :3] = 0.0
    traj = model.predict(q, out_of_domain="ignore")
    results = {}
    rows = []
    variants = [("SQP to tol (default)", RefineConfig())]
    if not args.only_default:
        variants.append(("rti_first", RefineConfig(rti_first=True)))
    for name, cfg in variants:
        ref = AcadosRefiner(cfg)
        for i in range(20):
            ref.refine(traj[i, 0], traj[i])
        ts, res = [], []
        for i in range(len(traj)):
            t0 = time.perf_counter()
            res.append(ref.refine(traj[i, 0], traj[i]))
            ts.append(time.perf_counter() - t0)
        results[name] = res
        first = sum(r.status == "acados first SQP step" for r in res)
        rows.append(f"| {name} | {1e3 * np.median(ts):.2f} | {1e3 * np.percentile(ts, 95):.2f} | "
                    f"{1e3 * np.median([r.solve_time for r in res]):.2f} | "
                    f"{np.median([r.iterations for r in res]):.0f} | {np.mean([r.success for r in res]):.1%} | "
                    f"{first} |")
    print(f"Machine: {describe()}\n")
    print(f"Command: `.venv/bin/python benchmarks/bench_refine.py --samples {args.samples} --seed {args.seed}"
          f"{' --only-default' if args.only_default else ''}` (one process, one CPU)\n")
    print("| refiner | median [ms] | p95 [ms] | acados solve, median [ms] | SQP iterations, median | "
          "success | first step kept |\n|---|---:|---:|---:|---:|---:|---:|")
    print("\n".join(rows))
    if args.only_default:
        return 0
    a, b = results["SQP to tol (default)"], results["rti_first"]
    both = [i for i in range(len(traj)) if a[i].success and b[i].success]
    dev = np.array([np.abs(a[i].states[:, :2] - b[i].states[:, :2]).max() for i in both])
    print(f"\nrti_first vs converged, both successful ({len(both)}): largest position difference per "
          f"trajectory median {np.median(dev):.4f} m, p95 {np.percentile(dev, 95):.4f} m, max {dev.max():.3f} m; "
          f"longitudinal jerk (RMS, median) {np.median([_jerk_rms(a[i].states) for i in both]):.3f} vs "
          f"{np.median([_jerk_rms(b[i].states) for i in both]):.3f} m/s^3 (primitives "
          f"{np.median([_jerk_rms(traj[i]) for i in both]):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
