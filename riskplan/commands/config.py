"""``riskplan config show PLANNER``: the effective configuration as a YAML document."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    p = sub.add_parser(
        "config", help="show the settings a planner runs with, as a config file",
        description="Print every setting of a planner (sampling, cost weights, risk threshold, refinement), "
                    "the simulator, the road model and the predictor's uncertainty as one YAML document. "
                    "Save it, edit it and pass it back with `riskplan run --config FILE` or "
                    "`riskplan bench --config FILE`.",
        epilog="example: riskplan config show hybrid > hybrid.yaml")
    csub = p.add_subparsers(dest="action", required=True)
    show = csub.add_parser("show", help="print the effective settings of one planner",
                           description="Print the effective settings of one planner as YAML.",
                           epilog="example: riskplan config show frenetix --set planners.frenetix.replan_every=1")
    show.add_argument("planner", help="planner name: hybrid, rbfn-only, hybrid-timed, mpc-only, frenetix, follow")
    show.add_argument("--predictor", default="ground-truth",
                      help="predictor whose uncertainty settings to show: ground-truth, ground-truth-growing, "
                           "constant-velocity (default: ground-truth)")
    show.add_argument("--config", metavar="FILE", help="start from this config file (YAML or a bench's config.json)")
    show.add_argument("--set", dest="assignments", action="append", default=[], metavar="KEY=VALUE",
                      help="change one setting, e.g. planners.hybrid.sampling.dx=1.5 (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from riskplan.cli import UserError
    from riskplan.config_io import ConfigError, effective_document, load_settings

    try:
        settings = load_settings(args.config, args.assignments, [args.planner])
        doc = effective_document(args.planner, settings, args.predictor)
    except (ConfigError, ValueError) as exc:
        raise UserError(str(exc)) from None
    print(f"# riskplan configuration: planner {args.planner}, predictor {args.predictor}")
    print("# use with: riskplan run --planner NAME --config THIS_FILE (keys left out keep their defaults)")
    sys.stdout.write(yaml.safe_dump(doc, sort_keys=False))
    sys.stdout.flush()
    return 0
