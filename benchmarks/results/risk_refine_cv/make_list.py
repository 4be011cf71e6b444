"""The stratified A/B list of README.md: every dev-600 scenario whose hybrid run under constant
velocity (benchmarks/results/dev600_cv) collided, plus a seeded uniform sample of the others.

    python benchmarks/results/risk_refine_cv/make_list.py --others 90 --seed 0 [--base RESULTS.csv] > LIST
"""

import argparse
import csv

import numpy as np

from riskplan.bench.jobs import read_scenario_list

BASE = "benchmarks/results/dev600_cv/results.csv"
ORDER = "benchmarks/lists/dev-600-shuffled.txt"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--others", type=int, default=90)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base", default=BASE, help="the baseline table (default: %(default)s)")
    args = ap.parse_args()
    base = {r["scenario"]: r for r in csv.DictReader(open(args.base)) if r["planner"] == "hybrid"}
    order = read_scenario_list(ORDER)
    hit = [s for s in order if base[s]["outcome"] == "collision"]
    rest = [s for s in order if base[s]["outcome"] != "collision"]
    pick = set(np.random.default_rng(args.seed).choice(len(rest), size=args.others, replace=False).tolist())
    chosen = set(hit) | {rest[i] for i in pick}
    for s in order:  # in the shuffled list's order
        if s in chosen:
            print(s)


if __name__ == "__main__":
    main()
