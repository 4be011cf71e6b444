"""``riskplan calibrate``: how well predictors' Gaussians cover the recorded futures (report + PNG)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="coverage, error and reliability of predictors on scenario files",
        description="Share of true future positions inside the predicted 1- and 2-sigma ellipses per horizon, "
                    "mean position error, and a reliability diagram of probe collision probabilities; writes "
                    "OUT/calibration.md and PNG figures.")
    p.add_argument("--scenarios", required=True, metavar="DIR", help="folder of CommonRoad XML files")
    p.add_argument("--list", dest="list_file", metavar="FILE",
                   help="use only the files named in FILE (one a line), in its order")
    p.add_argument("--predictor", required=True,
                   help="comma-separated predictor names, e.g. ground-truth-growing,constant-velocity,wale-net")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="use only the first N scenario files")
    p.add_argument("--stride", type=int, default=10, metavar="K", help="sample every K steps (default: 10)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from riskplan.bench.jobs import discover_scenarios
    from riskplan.cli import UserError
    from riskplan.report.calibration import write_calibration
    from riskplan.scenario.calibration import CalibrationConfig, CalibrationData, collect, load_obstacles, summarize
    from riskplan.scenario.prediction import build_predictor

    if args.limit is not None and args.limit < 1:
        raise UserError(f"--limit must be >= 1, got {args.limit}")
    if args.stride < 1:
        raise UserError(f"--stride must be >= 1, got {args.stride}")
    names = [n.strip() for n in args.predictor.split(",") if n.strip()]
    if not names:
        raise UserError("--predictor names no predictor")
    try:
        predictors = {n: build_predictor(n) for n in names}
        files = discover_scenarios(args.scenarios, args.list_file, args.limit)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    config = CalibrationConfig(stride=args.stride)
    data = {n: CalibrationData() for n in names}
    skipped = []
    for f in files:
        try:
            sc = load_obstacles(f)
        except Exception as exc:  # an unreadable file is reported and skipped
            skipped.append(f"{f.name}: {type(exc).__name__}")
            continue
        if abs(sc.dt - 0.1) > 1e-9:
            skipped.append(f"{f.name}: dt {sc.dt}")
            continue
        for n, p in predictors.items():
            collect(p, sc, config, data[n])
    summaries = {n: summarize(d, config.horizon_steps) for n, d in data.items()}
    try:
        from benchmarks.machine import describe
        machine = describe()
    except ImportError:
        machine = "unknown machine"
    header = ["# Prediction calibration", "",
              f"Command: `riskplan {' '.join(sys.argv[1:])}`", "",
              f"Machine: {machine}", "",
              f"{len(files) - len(skipped)} scenario files of {args.scenarios}"
              + (f" named by {args.list_file}" if args.list_file else "")
              + f", every {args.stride} steps from step {config.first_step}; horizon {config.horizon_steps} steps"
              + (f"; skipped: {', '.join(skipped)}" if skipped else "") + ".", ""]
    path = write_calibration(summaries, 0.1, Path(args.out), header)
    print(f"calibration {path}")
    sys.stdout.flush()
    return 0
