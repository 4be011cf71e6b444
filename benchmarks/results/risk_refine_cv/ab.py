"""Stratified paired A/B of a hybrid variant against the hybrid rows of a dev-600 table.

    python benchmarks/results/risk_refine_cv/ab.py VARIANT_RESULTS.csv [--planner NAME] [--base RESULTS.csv]

Strata (make_list.py): C = the dev-600 scenarios whose baseline hybrid run collided (all of them
run), O = the others (a uniform sample of them run). Per stratum the paired counts and the exact
McNemar test. The dev-600 estimate of the variant's rate is the baseline's (known on all 600) plus
the estimated paired difference: stratum C counted, stratum O's "baseline only" and "variant only"
rates scaled by N_O / n_O. Its 95 % interval is conservative: stratum C is enumerated, and O's two
rates enter with their exact Clopper-Pearson 95 % bounds (the lower bound of one against the upper
bound of the other).
"""

import argparse
import csv

from scipy.stats import beta

from riskplan.report.stats import exact_mcnemar

BASE = "benchmarks/results/dev600_cv/results.csv"


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """Exact 95 % interval of a binomial rate, k events in n."""
    lo = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return lo, hi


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
        full_b = sum(base[s][col] == want for s in base)
        est = lo = hi = 0.0
        parts = []
        for k in ("C", "O"):
            ss = ran[k]
            if not ss:
                continue
            n_k, n_stratum = len(ss), len(strata[k])
            b_only = sum(base[s][col] == want and var[s][col] != want for s in ss)
            v_only = sum(base[s][col] != want and var[s][col] == want for s in ss)
            w = n_stratum / n_k
            est += w * (v_only - b_only)
            if n_k == n_stratum:  # enumerated
                lo += v_only - b_only
                hi += v_only - b_only
            else:
                (v_lo, v_hi), (b_lo, b_hi) = clopper_pearson(v_only, n_k), clopper_pearson(b_only, n_k)
                lo += n_stratum * (v_lo - b_hi)
                hi += n_stratum * (v_hi - b_lo)
            b = sum(base[s][col] == want for s in ss)
            v = sum(var[s][col] == want for s in ss)
            parts.append(f"{k}: hybrid {b}, variant {v} of {n_k} (hybrid only {b_only} vs variant only {v_only}, "
                         f"exact McNemar p = {exact_mcnemar(b_only, v_only):.2g})")
        print(f"{label}: " + "; ".join(parts))
        print(f"   dev-600: hybrid {100 * full_b / n_all:.1f} % (all {n_all}), variant estimated "
              f"{100 * (full_b + est) / n_all:.1f} % (difference {100 * est / n_all:+.1f} points, conservative "
              f"95 % interval [{100 * lo / n_all:+.1f}, {100 * hi / n_all:+.1f}])")
    for k in ("C", "O"):
        for s in ran[k]:
            if var[s]["outcome"] != base[s]["outcome"]:
                print(f"   [{k}] {s}: {base[s]['outcome']} -> {var[s]['outcome']}")


if __name__ == "__main__":
    main()
