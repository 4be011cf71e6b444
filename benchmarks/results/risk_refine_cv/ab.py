"""Stratified paired A/B of a hybrid variant against the hybrid rows of benchmarks/results/dev600_cv.

    python benchmarks/results/risk_refine_cv/ab.py VARIANT_RESULTS.csv [--planner NAME] [--base RESULTS.csv]

Strata (make_list.py): C = the dev-600 scenarios whose baseline hybrid run collided (all of them
run), O = the others (a uniform sample of them run). Per stratum the paired counts and the exact
McNemar test; the dev-600 estimate of the variant's rate weights the O sample by N_O / n_O, with a
95 % interval from the stratified variance of the paired differences (normal approximation).
"""

import argparse
import csv
import math

from riskplan.report.stats import exact_mcnemar

BASE = "benchmarks/results/dev600_cv/results.csv"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results")
    ap.add_argument("--planner", default="hybrid-risk-refine")
    ap.add_argument("--base", default=BASE, help="the baseline table (default: %(default)s)")
    args = ap.parse_args()
    base = {r["scenario"]: r for r in csv.DictReader(open(args.base)) if r["planner"] == "hybrid"}
    var = {r["scenario"]: r for r in csv.DictReader(open(args.results)) if r["planner"] == args.planner}
    n_all = len(base)
    strata = {"C": [s for s in base if base[s]["outcome"] == "collision"],
              "O": [s for s in base if base[s]["outcome"] != "collision"]}
    ran = {k: [s for s in v if s in var] for k, v in strata.items()}
    print(f"dev-600: {n_all} scenarios; stratum C (baseline collided) {len(ran['C'])} of {len(strata['C'])} run, "
          f"stratum O (the others) {len(ran['O'])} of {len(strata['O'])} run")
    for col, want, label in (("outcome", "collision", "collisions"), ("outcome", "success", "success"),
                             ("at_fault", "true", "at fault")):
        est_b = est_v = var_d = 0.0
        parts = []
        for k in ("C", "O"):
            ss = ran[k]
            if not ss:
                continue
            w = len(strata[k]) / len(ss)  # each run scenario stands for w of its stratum
            b = [base[s][col] == want for s in ss]
            v = [var[s][col] == want for s in ss]
            d = [int(y) - int(x) for x, y in zip(b, v, strict=True)]
            b_only, v_only = sum(x and not y for x, y in zip(b, v, strict=True)), \
                sum(y and not x for x, y in zip(b, v, strict=True))
            est_b += w * sum(b)
            est_v += w * sum(v)
            n_k, N_k = len(ss), len(strata[k])
            if n_k > 1 and n_k < N_k:
                mean = sum(d) / n_k
                s2 = sum((x - mean) ** 2 for x in d) / (n_k - 1)
                var_d += N_k**2 * (1 - n_k / N_k) * s2 / n_k
            parts.append(f"{k}: hybrid {sum(b)}, variant {sum(v)} of {n_k} (hybrid only {b_only} vs variant "
                         f"only {v_only}, exact McNemar p = {exact_mcnemar(b_only, v_only):.2g})")
        half = 1.96 * math.sqrt(var_d)
        print(f"{label}: " + "; ".join(parts))
        print(f"   dev-600 estimate: hybrid {100 * est_b / n_all:.1f} %, variant {100 * est_v / n_all:.1f} % "
              f"(difference {100 * (est_v - est_b) / n_all:+.1f} points, 95 % CI +-{100 * half / n_all:.1f})")
    for k in ("C", "O"):
        for s in ran[k]:
            if var[s]["outcome"] != base[s]["outcome"]:
                print(f"   [{k}] {s}: {base[s]['outcome']} -> {var[s]['outcome']}")


if __name__ == "__main__":
    main()
