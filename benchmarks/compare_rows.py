"""Rows of one bench run against an earlier run's rows, planner by planner.

    python benchmarks/compare_rows.py NEW/results.csv OLD/results.csv [MORE_OLD.csv ...] [-v]

For every (scenario, planner) row in both: how many have the same outcome, and the same outcome,
steps, fallbacks and feasibility; the collision and success counts of both, and the exact McNemar
test of the collision discordance (:func:`riskplan.report.stats.exact_mcnemar`). Several OLD files
are merged, a later one replacing an earlier one's rows. ``-v`` lists every row whose outcome changed.
"""

from __future__ import annotations

import csv
import sys

from riskplan.report.stats import exact_mcnemar

PLANNERS = ("hybrid", "rbfn-only", "mpc-only", "frenetix")


def load(path: str) -> dict[tuple[str, str], dict]:
    with open(path) as fh:
        return {(r["scenario"], r["planner"]): r for r in csv.DictReader(fh)}


def main(argv: list[str]) -> int:
    verbose = "-v" in argv
    files = [a for a in argv if a != "-v"]
    if len(files) < 2:
        print("usage: compare_rows.py NEW.csv OLD.csv [MORE_OLD.csv ...] [-v]", file=sys.stderr)
        return 2
    try:
        new = load(files[0])
        old: dict = {}
        for path in files[1:]:
            old.update(load(path))
    except (OSError, KeyError, csv.Error) as exc:
        print(f"compare_rows: error: cannot read the rows ({type(exc).__name__}: {exc})", file=sys.stderr)
        return 2
    for pl in PLANNERS:
        keys = [k for k in new if k[1] == pl and k in old]
        if not keys:
            continue
        same_out = sum(new[k]["outcome"] == old[k]["outcome"] for k in keys)
        same_all = sum(all(new[k][c] == old[k][c] for c in ("outcome", "steps", "fallbacks", "feasible"))
                       for k in keys)
        coll_new = sum(new[k]["outcome"] == "collision" for k in keys)
        coll_old = sum(old[k]["outcome"] == "collision" for k in keys)
        b = sum(new[k]["outcome"] == "collision" and old[k]["outcome"] != "collision" for k in keys)
        c = sum(new[k]["outcome"] != "collision" and old[k]["outcome"] == "collision" for k in keys)
        succ_new = sum(new[k]["outcome"] == "success" for k in keys)
        succ_old = sum(old[k]["outcome"] == "success" for k in keys)
        print(f"{pl}: {len(keys)} rows, same outcome {same_out}, same outcome+steps+fallbacks+feasible {same_all}; "
              f"collisions new {coll_new} old {coll_old} (new-only {b}, old-only {c}, p={exact_mcnemar(b, c):.2g}); "
              f"success new {succ_new} old {succ_old}")
        if verbose:
            for k in keys:
                if new[k]["outcome"] != old[k]["outcome"]:
                    print("    ", k[0], old[k]["outcome"], "->", new[k]["outcome"], new[k]["detail"][:80])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
