"""``riskplan warmup``: compile the planners' numba kernels into numba's cache (setup.sh runs it once)."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    from riskplan.warmup import DEFAULT_PLANNERS  # light: the planners are imported when it runs

    default = ",".join(DEFAULT_PLANNERS)
    p = sub.add_parser(
        "warmup", help="compile the planners' numerical kernels once (setup.sh runs it)",
        description="Drive the planners through the shipped scenario so that every numba kernel they use is "
                    "compiled and written to numba's cache (next to the modules, or $NUMBA_CACHE_DIR). Without "
                    "it the first planning cycle of a fresh install compiles them (30-40 s in one cycle); with "
                    "it a process's first cycle loads them (about 0.2 s).",
        epilog=f"example: riskplan warmup --planners {default}")
    p.add_argument("--planners", default=default,
                   help=f"comma-separated planner names (default: {default}; the other numba users share "
                        "their kernels)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError
    from riskplan.planning.registry import planner_names
    from riskplan.warmup import warmup

    names = tuple(n.strip() for n in args.planners.split(",") if n.strip())
    known = planner_names()
    bad = [n for n in names if n not in known]
    if not names or bad:
        raise UserError(f"unknown planner {', '.join(bad) or '(none given)'}; choose from {', '.join(known)}")
    quiet = getattr(args, "quiet", False)
    say = None if quiet else (lambda line: print(f"riskplan: {line}", file=sys.stderr, flush=True))
    times = warmup(names, progress=say)
    for name, s in times.items():
        print(f"{name}: kernels ready in {s:.1f} s")
    return 0
