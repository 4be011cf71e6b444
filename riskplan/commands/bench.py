"""``riskplan bench``: many scenarios x planners, resumable, on local workers or a Ray cluster."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    from riskplan.cli import add_settings_arguments

    p = sub.add_parser(
        "bench", help="run planners on a folder of scenarios into a resumable results table",
        description="Run every (scenario, planner) job in closed loop and append one row per job to "
                    "DIR/results.csv. Re-running the same command skips the finished jobs.")
    p.add_argument("--scenarios", required=True, metavar="DIR", help="folder of CommonRoad XML files")
    p.add_argument("--list", dest="list_file", metavar="FILE",
                   help="use only the files named in FILE (one a line), in its order")
    p.add_argument("--planners", required=True, help="comma-separated planner names, e.g. hybrid,frenetix")
    p.add_argument("--predictor", default="ground-truth", help="obstacle predictor (default: ground-truth)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: one per CPU; 0 runs in this process)")
    where.add_argument("--ray", dest="ray_address", metavar="ADDRESS",
                       help="run on a Ray cluster (ray.init(address=ADDRESS); 'local' starts a local Ray)")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (results.csv, config.json)")
    p.add_argument("--replan-every", type=int, default=None, metavar="K",
                   help="replanning period in steps, the same for every planner (default: 1, every step; "
                        "Frenetix's native period is 3)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S",
                   help="per-job limit in seconds; a job past it becomes a timeout row (default: 600, 0 = none)")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="use only the first N scenario files")
    p.add_argument("--no-feasibility", action="store_true", help="skip the drivability feasibility check")
    p.add_argument("--retry-errors", action="store_true", help="run again the jobs whose rows say error or timeout")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_settings_arguments(p, "settings file (YAML from `riskplan config show`, or the config.json of an earlier "
                              "bench to reproduce its rows)")
    p.add_argument("--solutions", action="store_true",
                   help="write a CommonRoad solution file per run into DIR/solutions/PLANNER/")
    p.add_argument("--cost-function", default="WX1", metavar="ID",
                   help="CommonRoad benchmark cost function of the solutions and the cr_cost column (default: WX1)")
    p.add_argument("--no-official", action="store_true",
                   help="skip CommonRoad's solution checker and benchmark cost (columns cr_valid, cr_cost)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from riskplan.bench import BenchConfig, run_bench
    from riskplan.cli import UserError

    planners = tuple(n.strip() for n in args.planners.split(",") if n.strip())
    if args.workers is not None and args.workers < 0:
        raise UserError(f"--workers must be >= 0, got {args.workers}")
    if args.replan_every is not None and args.replan_every < 1:
        raise UserError(f"--replan-every must be >= 1 step, got {args.replan_every}")
    if args.limit is not None and args.limit < 1:
        raise UserError(f"--limit must be >= 1, got {args.limit}")
    from riskplan.config_io import ConfigError, load_settings
    from riskplan.scenario.cr_solution import COST_FUNCTIONS

    if args.cost_function not in COST_FUNCTIONS:
        raise UserError(f"--cost-function {args.cost_function}: unknown; choose from {', '.join(COST_FUNCTIONS)}")
    try:
        settings = load_settings(args.config, args.assignments, planners)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    text = settings.to_yaml() if settings.doc else ""
    horizon = (settings.doc.get("sim") or {}).get("horizon_steps", 30)
    try:
        config = BenchConfig(scenarios=args.scenarios, out=args.out, planners=planners, list_file=args.list_file,
                             predictor=args.predictor, workers=args.workers, ray_address=args.ray_address,
                             replan_every=args.replan_every, timeout_s=args.timeout, limit=args.limit,
                             check_feasibility=not args.no_feasibility, retry_errors=args.retry_errors,
                             progress=not args.no_progress, settings=text, official=not args.no_official,
                             solutions=args.solutions, cost_function=args.cost_function,
                             horizon_steps=int(horizon))
        summary = run_bench(config)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(summary.outcomes.items())) or "none"
    rate = f"{summary.jobs_per_hour:.0f} jobs/hour" if summary.ran else "-"
    print(f"jobs       {summary.total} ({summary.skipped} already in the table, {summary.ran} run)")
    print(f"outcomes   {outcomes}")
    print(f"wall time  {summary.wall_s:.1f} s ({rate})")
    print(f"results    {summary.table}")
    sys.stdout.flush()
    return 0
