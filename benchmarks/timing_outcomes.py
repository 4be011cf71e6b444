"""Outcomes and cycle counts of bench_planner runs against committed `riskplan bench` rows.

    python benchmarks/timing_outcomes.py A/shard1.raw,A/shard2.raw hybrid=ROWS.csv frenetix=OTHER.csv

Reads the per-run lines that bench_planner.py prints (``[i/N] SCENARIO PLANNER: OUTCOME, C cycles``)
and, per planner, counts the runs whose outcome (and cycle count, against ``plan_calls``) equals the
reference row of the same scenario; lists every run whose outcome differs.
"""

from __future__ import annotations

import csv
import re
import sys


def main() -> int:
    if len(sys.argv) < 3:
        print("usage: timing_outcomes.py RAW[,RAW...] PLANNER=ROWS.csv [...]", file=sys.stderr)
        return 2
    raw = {}
    for path in sys.argv[1].split(","):
        with open(path) as fh:
            for line in fh:
                m = re.match(r"\[\d+/\d+\] (\S+) (\S+): (\w+), (\d+) cycles", line)
                if m:
                    raw[(m[1], m[2])] = (m[3], int(m[4]))
    refs = {}
    for spec in sys.argv[2:]:
        planner, path = spec.split("=", 1)
        with open(path) as fh:
            for r in csv.DictReader(fh):
                if r["planner"] == planner:
                    refs[(r["scenario"], planner)] = (r["outcome"], int(r["plan_calls"]))
    for planner in sorted({p for _, p in raw}):
        keys = [k for k in raw if k[1] == planner]
        inref = [k for k in keys if k in refs]
        counts: dict[str, int] = {}
        for k in keys:
            counts[raw[k][0]] = counts.get(raw[k][0], 0) + 1
        same_o = sum(raw[k][0] == refs[k][0] for k in inref)
        same_c = sum(raw[k] == refs[k] for k in inref)
        print(f"{planner}: {len(keys)} runs {counts}; {len(inref)} in the reference rows: outcome equal in "
              f"{same_o}, outcome and cycles equal in {same_c}")
        for k in inref:
            if raw[k][0] != refs[k][0]:
                print(f"   {k[0]}: now {raw[k]}, reference {refs[k]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
