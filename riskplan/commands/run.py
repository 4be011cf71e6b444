"""``riskplan run``: one scenario, one planner, closed loop, judged."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "DEU_IV21-3_1_T-1.xml"


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a planner in closed loop on one CommonRoad scenario",
                       description="Run a planner in closed loop on one CommonRoad scenario and judge it.")
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help=f"CommonRoad XML file (default: {DEFAULT_SCENARIO.name} shipped in scenarios/)")
    p.add_argument("--planner", default="hybrid", help="planner name (default: hybrid)")
    p.add_argument("--predictor", default="ground-truth", help="obstacle predictor (default: ground-truth)")
    p.add_argument("--replan-every", type=int, default=1,
                   help="replanning period in steps (default: 1, every step, for every planner; Frenetix's native "
                        "period is 3)")
    p.add_argument("--render", metavar="OUT.gif", help="write an animation of the run")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--no-feasibility", action="store_true", help="skip the drivability feasibility check")
    p.set_defaults(func=run)


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def run(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError
    from riskplan.metrics import run_metrics
    from riskplan.planning import build_planner
    from riskplan.scenario import ScenarioError, load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate
    from riskplan.vehicle.params import BMW_320I

    if args.replan_every < 1:
        raise UserError(f"--replan-every must be >= 1 step, got {args.replan_every}")
    try:
        planner = build_planner(args.planner)
        predictor = build_predictor(args.predictor)
        config = SimConfig(replan_every=args.replan_every, check_feasibility=not args.no_feasibility)
        scenario = load_scenario(args.scenario)
    except (ScenarioError, ValueError) as exc:
        raise UserError(str(exc)) from None
    result = simulate(scenario, planner, predictor, config)
    metrics = run_metrics(result, scenario.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
    if args.render:
        from riskplan.report.render import render_run

        render_run(scenario, result, args.render, predictor=predictor)
    if args.json:
        print(json.dumps(_jsonable(metrics)))
    else:
        t = metrics["plan_time_ms"]
        print(f"scenario   {metrics['scenario']}")
        print(f"planner    {metrics['planner']}  (predictor {metrics['predictor']})")
        print(f"outcome    {metrics['outcome']}: {metrics['detail']}")
        print(f"steps      {metrics['steps']}  feasible: {metrics['feasible']} ({metrics['feasibility_detail']})")
        print(f"plan time  median {t['median']:.2f} ms, p95 {t['p95']:.2f} ms, max {t['max']:.2f} ms "
              f"over {metrics['plan_calls']} calls; fallbacks {metrics['fallbacks']}")
        if metrics["stage_ms"]:
            print("stages     " + ", ".join(f"{k} {v:.2f} ms" for k, v in metrics["stage_ms"].items()))
        for note in result.notes:
            print(f"note       {note}")
        if args.render:
            print(f"render     {args.render}")
    sys.stdout.flush()
    return 0
