"""``riskplan predict``: compute a learned predictor's per-scenario cache ahead of a bench."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    p = sub.add_parser(
        "predict", help="compute the wale-net prediction cache of many scenarios (before a bench)",
        description="Compute every step's WaleNet predictions of each scenario and keep them in the prediction "
                    "cache, where `riskplan bench/run --predictor wale-net` find them. Resumable (scenarios "
                    "already in the cache are skipped); runs on local processes or a Ray cluster. The cache "
                    "files are keyed by the scenario file's content and the predictor settings: they can be "
                    "computed on one machine and copied to another.",
        epilog="example: riskplan predict --scenarios dev/ --list benchmarks/lists/dev-600.txt --workers 2")
    p.add_argument("--scenarios", required=True, metavar="DIR", help="folder of CommonRoad XML files")
    p.add_argument("--list", dest="list_file", metavar="FILE",
                   help="use only the files named in FILE (one a line), in its order")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="use only the first N scenario files")
    p.add_argument("--predictor", default="wale-net", help="predictor with a cache (default: wale-net)")
    p.add_argument("--cache", dest="cache_dir", metavar="DIR", default=None,
                   help="cache folder (default: $RISKPLAN_PREDICTION_CACHE or ~/.cache/riskplan/predictions)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: one per CPU; 0 runs in this process)")
    where.add_argument("--ray", dest="ray_address", metavar="ADDRESS",
                       help="run on a Ray cluster (ray.init(address=ADDRESS); 'local' starts a local Ray)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from riskplan.bench.jobs import discover_scenarios
    from riskplan.bench.pool import make_pool
    from riskplan.bench.predict import PredictTask, build_cached_predictor, precompute
    from riskplan.cli import UserError

    if args.limit is not None and args.limit < 1:
        raise UserError(f"--limit must be >= 1, got {args.limit}")
    if args.workers is not None and args.workers < 0:
        raise UserError(f"--workers must be >= 0, got {args.workers}")
    try:
        files = discover_scenarios(args.scenarios, args.list_file, args.limit)
        tasks = [PredictTask(str(f), args.predictor, args.cache_dir) for f in files]
        if tasks:
            build_cached_predictor(tasks[0])
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not tasks:
        raise UserError(f"no scenario files in {args.scenarios}")
    counts = {"computed": 0, "cached": 0, "failed": 0}
    pairs, seconds, failures = 0, 0.0, []
    pool = make_pool(args.workers, args.ray_address)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="scenario", desc="predict", dynamic_ncols=True, file=sys.stderr)
    try:
        for task, res, err in pool.imap_unordered(precompute, tasks):
            if err is not None:
                res_status, name = f"failed: {type(err).__name__}: {err}", task.path
            else:
                res_status, name = res.status, res.scenario
                pairs += res.pairs
                seconds += res.seconds
            kind = res_status.split(":")[0]
            counts[kind] += 1
            if kind == "failed":
                failures.append(f"{name}: {res_status[8:]}")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(computed=counts["computed"], cached=counts["cached"], failed=counts["failed"])
    except KeyboardInterrupt:
        print("riskplan predict: interrupted (the files written so far are kept; run it again to go on)",
              file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
        pool.close()
    per_pair = f", {1e3 * seconds / pairs:.1f} ms per (vehicle, step)" if counts["computed"] and pairs else ""
    print(f"{len(tasks)} scenarios: {counts['computed']} computed, {counts['cached']} already cached, "
          f"{counts['failed']} failed; {pairs} predicted (vehicle, step) pairs; {seconds:.1f} s computing{per_pair}")
    for line in failures:
        print(f"  failed {line}")
    return 0
