"""The planner's trajectory-risk stage on its own batches: every pair against the group maximum.

    .venv/bin/python benchmarks/bench_risk_stage.py --scenarios DIR --names A.xml B.xml \
        [--predictor constant-velocity] [--repeats 3]

Drives ``hybrid`` through each scenario (closed loop, every step), records the candidate batch of
every planning cycle (states and predictions as the planner had them), then times on each batch
``trajectory_risk`` (every pair of candidate step and obstacle evaluated, then the maximum) and
``trajectory_max_risk`` (``riskplan.risk.collision_probability_max``: only the pairs whose
support-function bound exceeds the largest probability found so far), one CPU, the median of
``--repeats`` per batch; and checks that both give the same P_c,zeta (to 1e-12). Prints markdown:
per scenario the median times, the pairs evaluated by each and the largest difference.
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


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def record_batches(path: Path, predictor: str) -> list:
    """(states, predictions, ego_sigma) of every cycle of ``hybrid`` on one scenario."""
    import riskplan.planning.hybrid as hybrid_mod
    from riskplan.planning import build_planner
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate

    batches = []
    original = hybrid_mod.trajectory_max_risk

    def spy(states, pred, ego_sigma, params, method="exact"):
        batches.append((states.copy(), pred, ego_sigma))
        return original(states, pred, ego_sigma, params, method)

    hybrid_mod.trajectory_max_risk = spy
    try:
        simulate(load_scenario(path), build_planner("hybrid"), build_predictor(predictor),
                 SimConfig(check_feasibility=False))
    finally:
        hybrid_mod.trajectory_max_risk = original
    return batches


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", required=True, help="folder of CommonRoad XML files")
    ap.add_argument("--names", nargs="+", required=True, help="scenario file names in that folder")
    ap.add_argument("--predictor", default="constant-velocity")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    except (AttributeError, OSError):
        pass
    from riskplan.planning.risk_eval import _trajectory_args, trajectory_max_risk, trajectory_risk
    from riskplan.risk import collision_probability, collision_probability_max
    from riskplan.vehicle.params import BMW_320I

    print(f"Machine: {describe()}\n")
    print(f"Command: `{' '.join(['.venv/bin/python', 'benchmarks/bench_risk_stage.py', *sys.argv[1:]])}` "
          "(one CPU, median per batch, then the median over the scenario's batches)\n")
    print("| scenario | cycles | candidates (median) | obstacles | all pairs [ms] | group maximum [ms] | ratio "
          "| pairs evaluated: all / maximum | largest difference |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    totals = [0.0, 0.0]
    for name in args.names:
        batches = [b for b in record_batches(Path(args.scenarios) / name, args.predictor) if b[1].n_obstacles]
        if not batches:
            print(f"| {name} | 0 | | 0 | | | | | |")
            continue
        t_all, t_max, n_all, n_max, diff = [], [], 0, 0, 0.0
        for states, pred, sig in batches:
            t_all.append(_median_time(lambda s=states, p=pred, g=sig: trajectory_risk(s, p, g), args.repeats))
            t_max.append(_median_time(lambda s=states, p=pred, g=sig: trajectory_max_risk(s, p, g), args.repeats))
            a = trajectory_risk(states, pred, sig)[0]
            b = trajectory_max_risk(states, pred, sig)
            diff = max(diff, float(np.abs(a - b).max()))
            pair_args = _trajectory_args(states, pred, sig, BMW_320I)
            n_all += int((collision_probability(*pair_args, validate=False) > 0).sum())
            n_max += collision_probability_max(*pair_args, n_reduce=2, validate=False, return_evaluated=True)[1]
        ma, mm = 1e3 * float(np.median(t_all)), 1e3 * float(np.median(t_max))
        totals[0] += float(np.sum(t_all))
        totals[1] += float(np.sum(t_max))
        print(f"| {Path(name).stem} | {len(batches)} | {int(np.median([len(b[0]) for b in batches]))} "
              f"| {batches[0][1].n_obstacles} | {ma:.2f} | {mm:.2f} | {mm / ma:.2f} | {n_all} / {n_max} "
              f"| {diff:.1e} |")
    if totals[0] > 0:
        print(f"\nSum over all batches: {1e3 * totals[0]:.0f} ms against {1e3 * totals[1]:.0f} ms "
              f"({totals[1] / totals[0]:.2f}x). 'pairs evaluated: all' counts the pairs the pair kernel's pruning "
              "leaves (non-zero results).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
