"""Rows of the longest prefix of a scenario list that every named planner ran, as a new bench folder.

    .venv/bin/python benchmarks/prefix_rows.py OUT/results.csv --list benchmarks/lists/dev-600-shuffled.txt \
        --planners hybrid,rbfn-only,mpc-only,frenetix --out DIR
    riskplan report DIR

A bench of a shuffled list that stopped early (or is still running) has, in list order, a complete
prefix: a uniform random sample of the list. This writes ``DIR/results.csv`` with only the named
planners' rows of that prefix (and ``DIR/config.json`` when OUT has one), so that ``riskplan
report DIR`` tables and figures exactly the scenarios of the paired summary
(``benchmarks/paired_summary.py --prefix-of``). Exit code 2 with one line on bad input.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

from riskplan.bench.jobs import read_scenario_list


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", type=Path, help="results.csv written by riskplan bench")
    ap.add_argument("--list", required=True, type=Path, help="the scenario list the bench ran, in its order")
    ap.add_argument("--planners", required=True, help="comma-separated planner names")
    ap.add_argument("--out", required=True, type=Path, help="folder for the prefix's results.csv")
    args = ap.parse_args(argv)
    names = args.planners.split(",")
    try:
        with args.table.open(newline="") as fh:
            reader = csv.DictReader(fh)
            fields, rows = reader.fieldnames, list(reader)
        order = read_scenario_list(args.list)
    except OSError as exc:
        ap.error(f"cannot read {exc.filename}: {exc.strerror}")
    if not fields or "scenario" not in fields or "planner" not in fields:
        ap.error(f"{args.table} is not a riskplan bench table (no scenario and planner columns)")
    if args.out.resolve() == args.table.parent.resolve():
        ap.error("--out must not be the folder of the table itself")
    ran: dict[str, set[str]] = {}
    for r in rows:
        ran.setdefault(r["planner"], set()).add(r["scenario"])
    unknown = [p for p in names if p not in ran]
    if unknown:
        ap.error(f"{args.table} has no rows of {', '.join(unknown)}")
    done = set.intersection(*(ran[p] for p in names))
    k = next((i for i, s in enumerate(order) if s not in done), len(order))
    keep = set(order[:k])
    seen: set[tuple[str, str]] = set()
    out_rows = []
    for r in rows:
        key = (r["scenario"], r["planner"])
        if r["planner"] in names and r["scenario"] in keep and key not in seen:
            seen.add(key)
            out_rows.append(r)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(out_rows)
    cfg = args.table.parent / "config.json"
    if cfg.is_file():
        shutil.copy(cfg, args.out / "config.json")
    print(f"the first {k} of the {len(order)} scenarios of {args.list}: {len(out_rows)} rows "
          f"({', '.join(names)}) in {args.out / 'results.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
