"""Complete the `hybrid-fallback-cost` rows of a dev-600 table for the A/B (see README.md).

    python benchmarks/results/fallback_cost_ab/merge.py BASE.csv NEW.csv OUT.csv

``BASE.csv`` is a dev-600 table (``benchmarks/results/dev600_cv/results.csv`` or ``dev600_gt``),
``NEW.csv`` the rows of ``hybrid-fallback-cost`` on the scenarios whose ``hybrid`` run used a
fallback (``list_cv.txt`` / ``list_gt.txt``). The variant differs from ``hybrid`` only inside the
plain fallback (no fallback, no difference: the planner is deterministic), so a scenario whose
``hybrid`` run had no fallback gets the ``hybrid`` row under the variant's name. ``OUT.csv`` holds
BASE's rows plus the variant's 600, for ``benchmarks/paired_summary.py``; the variant's rows that
were copied have ``worker`` set to ``copied-from-hybrid``.
"""

from __future__ import annotations

import csv
import sys

NAME = "hybrid-fallback-cost"


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    base_path, new_path, out_path = argv
    with open(base_path, newline="") as fh:
        reader = csv.DictReader(fh)
        fields = reader.fieldnames
        base = list(reader)
    with open(new_path, newline="") as fh:
        new = {r["scenario"]: r for r in csv.DictReader(fh)}
    hybrid = {r["scenario"]: r for r in base if r["planner"] == "hybrid"}
    rows = list(base)
    ran = copied = 0
    for s, h in hybrid.items():
        if s in new:
            rows.append(new[s])
            ran += 1
        elif int(h["fallbacks"] or 0) == 0:
            r = dict(h, planner=NAME, worker="copied-from-hybrid")
            rows.append(r)
            copied += 1
    with open(out_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    print(f"{NAME}: {ran} rows run, {copied} copied from hybrid (no fallback), "
          f"{len(hybrid) - ran - copied} missing", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
