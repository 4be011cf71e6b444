"""Paired A/B of a hybrid variant against the hybrid rows of benchmarks/results/dev600_cv (see README.md).

    python benchmarks/results/refined_competes_cv/ab.py benchmarks/results/refined_competes_cv/results.csv

The variant ran only where the baseline hybrid run used the fallback at least once (and on a few
controls without): elsewhere it drives exactly like the baseline, so its outcome there is the
baseline's. Counted over the longest prefix of the shuffled dev-600 list so covered.
"""

import csv
import sys

from riskplan.bench.jobs import read_scenario_list
from riskplan.report.stats import exact_mcnemar

BASE = "benchmarks/results/dev600_cv/results.csv"
ORDER = "benchmarks/lists/dev-600-shuffled.txt"


def fallbacks(row: dict) -> int:
    return int(float(row["fallbacks"] or 0))


def main() -> None:
    base = {r["scenario"]: r for r in csv.DictReader(open(BASE)) if r["planner"] == "hybrid"}
    var = {r["scenario"]: r for r in csv.DictReader(open(sys.argv[1]))}
    order = read_scenario_list(ORDER)
    n = 0
    for s in order:
        if fallbacks(base[s]) > 0 and s not in var:
            break
        n += 1
    pre = order[:n]
    ran = [s for s in pre if s in var]
    ctrl = [s for s in ran if fallbacks(base[s]) == 0]
    same = sum(var[s]["outcome"] == base[s]["outcome"] and var[s]["steps"] == base[s]["steps"] for s in ctrl)
    print(f"prefix {n} scenarios of dev-600-shuffled; variant run on {len(ran)} (every one whose baseline "
          f"hybrid run used the fallback, + {len(ctrl)} controls without: {same} identical)")

    def value(s: str, key: str) -> str:
        return (var[s] if s in var else base[s])[key]

    for col, want, label in (("outcome", "collision", "collisions"), ("outcome", "success", "success"),
                             ("at_fault", "true", "at fault")):
        b = sum(base[s][col] == want for s in pre)
        v = sum(value(s, col) == want for s in pre)
        b_only = sum(base[s][col] == want and value(s, col) != want for s in pre)
        v_only = sum(base[s][col] != want and value(s, col) == want for s in pre)
        p = exact_mcnemar(b_only, v_only)
        print(f"{label}: hybrid {b} ({100 * b / n:.1f} %), variant {v} ({100 * v / n:.1f} %); "
              f"hybrid only {b_only} vs variant only {v_only}, exact McNemar p = {p:.2g}")
    for s in ran:
        if var[s]["outcome"] != base[s]["outcome"]:
            print("  ", s, base[s]["outcome"], "->", var[s]["outcome"])


if __name__ == "__main__":
    main()
