"""Paired outcome table of two or more planners in a bench results table (Markdown, for BENCHMARKS.md).

    .venv/bin/python benchmarks/paired_summary.py OUT/results.csv [--planners hybrid,frenetix[,...]]

Only scenarios every named planner ran are counted; with ``--prefix-of LIST`` only those of the
longest prefix of LIST that every planner ran (a run of a shuffled list stopped early: a uniform
random sample, whatever else the table holds). Rates carry Wilson 95 % intervals; the first
planner is compared with each other one by an exact McNemar test on the discordant scenarios
(riskplan.report.stats).
"""

from __future__ import annotations

import argparse
import csv
import statistics

from riskplan.bench.jobs import read_scenario_list
from riskplan.report.stats import exact_mcnemar, wilson_interval


def _pct(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k} ({100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}])"


def _fallback_run(row: dict) -> bool:
    return int(row["fallbacks"] or 0) > 0


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", help="results.csv written by riskplan bench")
    ap.add_argument("--planners", default="hybrid,frenetix",
                    help="two or more planner names, comma-separated (the first is compared with each other)")
    ap.add_argument("--prefix-of", metavar="LIST",
                    help="count only the longest prefix of this scenario list that every planner ran")
    args = ap.parse_args(argv)
    names = args.planners.split(",")
    if len(names) < 2 or len(set(names)) != len(names):
        ap.error(f"--planners needs two or more different names, got {args.planners!r}")
    try:
        with open(args.table, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        ap.error(f"cannot read {args.table}: {exc.strerror}")
    missing = {"scenario", "planner", "outcome", "detail", "at_fault", "feasible", "fallbacks", "long_jerk"}
    missing -= set(rows[0]) if rows else set()
    if rows and missing:
        ap.error(f"{args.table} is not a riskplan bench table (no column {', '.join(sorted(missing))})")
    by = {p: {r["scenario"]: r for r in rows if r["planner"] == p} for p in names}
    common = sorted(set.intersection(*(set(by[p]) for p in names)))
    if args.prefix_of:
        try:
            order = read_scenario_list(args.prefix_of)
        except OSError as exc:
            ap.error(f"cannot read {args.prefix_of}: {exc.strerror}")
        done = set(common)
        k = next((i for i, s in enumerate(order) if s not in done), len(order))
        print(f"the first {k} of the {len(order)} scenarios of {args.prefix_of} "
              f"({len(done) - len(done & set(order[:k]))} other scenarios in the table left out)\n")
        common = sorted(order[:k])
    n = len(common)
    if n == 0:
        ap.error(f"no scenario was run by every one of {', '.join(names)}")
    counts = ", ".join(f"{p}: {len(by[p])}" for p in names)
    print(f"{n} scenarios every planner ran ({counts})\n")
    print("| planner | success [95 % CI] | time limit | collision [95 % CI] | at fault / not | invalid | feasible "
          "| success and feasible (CommonRoad's rule) | runs with a fallback | median long. jerk [m/s^3] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    events = {}
    for p in names:
        d = [by[p][s] for s in common]
        suc = [r["outcome"] == "success" for r in d]
        col = [r["outcome"] == "collision" for r in d]
        af = [c and r["at_fault"] == "true" for c, r in zip(col, d, strict=True)]
        feas = [r["feasible"] == "true" for r in d]
        judged = sum(r["feasible"] in ("true", "false") for r in d)
        sf = [s and f for s, f in zip(suc, feas, strict=True)]
        events[p] = {"collisions": col, "at-fault collisions": af, "success": suc,
                     "success with a feasible trajectory": sf}
        tl = sum(r["outcome"] == "time_limit" for r in d)
        inv = sum(r["outcome"] in ("invalid", "error", "timeout") for r in d)
        jerk = [float(r["long_jerk"]) for r in d if r["long_jerk"] not in ("", "nan")]
        print(f"| {p} | {_pct(sum(suc), n)} | {tl} | {_pct(sum(col), n)} | {sum(af)} / {sum(col) - sum(af)} | {inv} "
              f"| {sum(feas)} / {judged} | {sum(sf)} | {sum(map(_fallback_run, d))} "
              f"| {statistics.median(jerk) if jerk else float('nan'):.2f} |")
    a_name = names[0]
    for b_name in names[1:]:
        print(f"\n{a_name} against {b_name}:\n")
        for name in events[a_name]:
            x, y = events[a_name][name], events[b_name][name]
            only_a = sum(i and not j for i, j in zip(x, y, strict=True))
            only_b = sum(j and not i for i, j in zip(x, y, strict=True))
            print(f"- {name}: {a_name} only {only_a} vs {b_name} only {only_b}, exact McNemar p = "
                  f"{exact_mcnemar(only_a, only_b):.2g}")
        n_a = sum(events[a_name]["collisions"])
        n_b = sum(events[b_name]["collisions"])
        ratio = f"{n_a / n_b:.2f}" if n_b else ("undefined (both 0)" if not n_a else f"undefined ({b_name} has none)")
        print(f"- collision ratio {a_name} / {b_name}: {ratio}")
    print()
    cols = [by[a_name][s] for s in common if by[a_name][s]["outcome"] == "collision"]
    print(f"- {a_name} collisions: {len(cols)}, {sum(map(_fallback_run, cols))} in runs with a fallback "
          f"({sum(_fallback_run(r) and r['at_fault'] == 'true' for r in cols)} of them at fault), "
          f"{sum('road boundary' in r['detail'] for r in cols)} road-boundary, "
          f"{sum('at step 0' in r['detail'] for r in cols)} at step 0 (before any planning)")

if __name__ == "__main__":
    main()
