"""``riskplan dataset``: generate (``generate``) or summarise (``info``) the MP-RBFN OCP data set."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("dataset", help="minimum-jerk OCP data set for MP-RBFN",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="dataset_command", required=True)
    g = sub.add_parser("generate", help="sample boundary conditions and solve the OCPs (resumable)")
    g.add_argument("--out", required=True, help="data set directory (an existing one is resumed)")
    g.add_argument("--count", type=int, required=True,
                   help="boundary conditions to sample (rounded up to whole shards)")
    g.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    g.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the shards as Ray tasks on this cluster (ray.init(address=...)); "
                        "'local' starts a local Ray instance")
    g.add_argument("--shard-size", type=int, default=2000, help="problems per shard (default 2000)")
    g.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    g.add_argument("--xcheck", type=float, default=0.01,
                   help="share of solves re-solved with IPOPT as a cross-check (default 0.01)")
    g.add_argument("--fallback", action="store_true", help="re-solve fatrop failures with IPOPT")
    g.add_argument("--jit", action="store_true",
                   help="compile the OCP's functions with the C compiler in every worker (~10 s each, "
                        "then 1.6x faster solves; same problems and solver)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.set_defaults(func=_generate)
    i = sub.add_parser("info", help="count, success rate and timing of a data set")
    i.add_argument("data", help="data set directory")
    i.set_defaults(func=_info)


def _generate(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError

    if args.count <= 0 or args.workers <= 0 or args.shard_size <= 0:
        raise UserError("--count, --workers and --shard-size must be positive")
    if not 0.0 <= args.xcheck <= 1.0:
        raise UserError("--xcheck must be in [0, 1]")
    from riskplan.primitives.dataset import generate

    try:
        res = generate(args.out, args.count, workers=args.workers, shard_size=args.shard_size,
                       base_seed=args.seed, ray_address=args.ray, xcheck_fraction=args.xcheck,
                       fallback=args.fallback, progress=not args.no_progress, jit=args.jit)
    except ValueError as exc:  # settings mismatch, locked or unwritable folder
        raise UserError(str(exc)) from None
    print(json.dumps(res), file=sys.stdout, flush=True)
    return 0


def _info(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError
    from riskplan.primitives.dataset import load_dataset

    try:
        d = load_dataset(args.data)
    except (FileNotFoundError, ValueError) as exc:  # ValueError: DatasetError (corrupt shard), one line
        raise UserError(str(exc)) from None
    st = dict(d.stats)
    st["success_rate"] = st["kept"] / max(st["solves"], 1)
    st["kept_with_mirror_counted_half"] = 1.5 * st["kept"]
    st["sha256"] = d.sha256
    print(json.dumps(st, indent=2))
    return 0
