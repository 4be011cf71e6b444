"""``riskplan report DIR``: report.md and PNG figures from a results table of ``riskplan bench``."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write DIR/report.md and figures from DIR/results.csv",
                       description="Tables and figures of a benchmark (outcomes, feasibility, planning time, "
                                   "costs, disagreements) with the paper's own numbers beside ours.")
    p.add_argument("dir", metavar="DIR", help="results folder written by riskplan bench")
    p.add_argument("--reference", metavar="CSV",
                   help="per-scenario outcomes of another implementation to compare with (columns "
                        "scenario_id and category, e.g. the real Frenetix's frenetix_dev_quick50.csv)")
    p.add_argument("--reference-planner", default="frenetix", metavar="NAME",
                   help="planner the reference is compared with (default: frenetix)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskplan.bench.table import TableError
    from riskplan.cli import UserError
    from riskplan.report.writer import write_report

    d = Path(args.dir)
    if d.is_file():
        raise UserError(f"{d} is a file; give the results folder that holds it (e.g. {d.parent})")
    if not d.exists():
        raise UserError(f"results folder {d} does not exist")
    try:
        path = write_report(args.dir, args.reference, args.reference_planner)
    except TableError as exc:
        raise UserError(str(exc)) from None
    print(f"report     {path}")
    sys.stdout.flush()
    return 0
