"""The stratified A/B list of README.md: every dev-600 scenario whose hybrid run under constant
velocity (benchmarks/results/dev600_cv) collided, plus a seeded uniform sample of the others.

    python benchmarks/results/risk_refine_cv/make_list.py --others 90 --seed 0 [--base RESULTS.csv] > LIST
    python benchmarks/results/risk_refine_cv/make_list.py --others 90 --seed 1 --extend LIST > LIST2

``--extend LIST``: only a further uniform sample of the others not in LIST (the union of the two is a
uniform sample of the others, of the combined size).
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
    ap.add_argument("--extend", default=None, help="a list made before: sample only others not in it")
    args = ap.parse_args()
    base = {r["scenario"]: r for r in csv.DictReader(open(args.base)) if r["planner"] == "hybrid"}
    order = read_scenario_list(ORDER)
    hit = [s for s in order if base[s]["outcome"] == "collision"]
    done = set(read_scenario_list(args.extend)) if args.extend else set()
    rest = [s for s in order if base[s]["outcome"] != "collision" and s not in done]
    pick = set(np.random.default_rng(args.seed).choice(len(rest), size=args.others, replace=False).tolist())
    chosen = ({rest[i] for i in pick} | (set() if args.extend else set(hit)))
    for s in order:  # in the shuffled list's order
        if s in chosen:
            print(s)


if __name__ == "__main__":
    main()
