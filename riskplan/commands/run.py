"""``riskplan run``: one scenario, one planner, closed loop, judged."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path

_PACKAGE_SCENARIO = Path(__file__).resolve().parents[1] / "data" / "DEU_IV21-3_1_T-1.xml"
DEFAULT_SCENARIO = _PACKAGE_SCENARIO
RENDER_FORMATS = (".gif", ".mp4")
PLANNERS = ("hybrid, rbfn-only, mpc-only, frenetix, follow; variants: hybrid-timed, hybrid-mahalanobis, "
            "hybrid-gl21, hybrid-no-threshold, hybrid-topup, hybrid-refined-competes, "
            "hybrid-domain-first, hybrid-risk-refine, hybrid-rti, hybrid-fallback-cost, hybrid-dense")
"""The registry's planner names (riskplan.planning.registry; kept as text so that --help imports no planner)."""
PREDICTORS = "ground-truth, ground-truth-growing, constant-velocity, wale-net"
"""riskplan.scenario.prediction.PREDICTORS, as text."""

log = logging.getLogger("riskplan.run")


def add_parser(sub) -> None:
    from riskplan.cli import add_settings_arguments

    p = sub.add_parser(
        "run", help="drive one CommonRoad scenario with one planner and say how it went",
        description="Drive the ego vehicle of one CommonRoad scenario with a planner, step by step, and judge "
                    "the run: did it reach the goal without a collision, is the driven trajectory feasible, and "
                    "does CommonRoad's own solution checker accept it.",
        epilog="example: riskplan run scenarios/DEU_Muc-1_1_T-1.xml --planner frenetix --solution out/ "
               "--render out/run.gif",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help=f"CommonRoad XML file (default: {DEFAULT_SCENARIO.name}, shipped with the package)")
    p.add_argument("--planner", default="hybrid", help=f"which planner drives: {PLANNERS} (default: hybrid)")
    p.add_argument("--predictor", default="ground-truth",
                   help=f"how the planner predicts the other vehicles: {PREDICTORS} (default: ground-truth)")
    p.add_argument("--replan-every", type=int, default=None, metavar="K",
                   help="plan every K steps and replay the plan in between (default: 1, every step, for every "
                        "planner, or sim.replan_every of --config; Frenetix's native period is 3)")
    add_settings_arguments(p, "settings file (YAML from `riskplan config show`, or a bench's config.json)")
    p.add_argument("--solution", metavar="DIR",
                   help="write the driven trajectory as a CommonRoad solution file into DIR")
    p.add_argument("--cost-function", default="WX1", metavar="ID",
                   help="CommonRoad benchmark cost function of the solution and its cost (default: WX1)")
    p.add_argument("--no-official", action="store_true",
                   help="skip CommonRoad's solution checker (valid_solution) and the benchmark cost")
    p.add_argument("--render", metavar="OUT.gif",
                   help="write an animation of the run (.gif, or .mp4 with imageio-ffmpeg)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text (no progress)")
    p.add_argument("--no-feasibility", action="store_true", help="skip the drivability feasibility check")
    p.set_defaults(func=run)


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def check_render_path(path: str) -> None:
    """Raise UserError (one line) unless ``path`` has a supported extension and can be written."""
    from riskplan.cli import UserError

    ext = Path(path).suffix.lower()
    if ext not in RENDER_FORMATS:
        raise UserError(f"--render {path}: unsupported format {ext or '(none)'!r}; use .gif or .mp4")
    if ext == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UserError(f"--render {path}: .mp4 needs the imageio-ffmpeg package "
                            "(pip install imageio-ffmpeg==0.8.1); use .gif otherwise") from None
    _check_writable_dir(os.path.dirname(os.path.abspath(path)) or ".", f"--render {path}", file=path)


def _check_writable_dir(folder: str, what: str, file: str | None = None) -> None:
    from riskplan.cli import UserError

    probe = folder
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise UserError(f"{what}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK) or probe.startswith("/proc") or probe.startswith("/sys"):
        raise UserError(f"{what}: cannot write to {probe}")
    if file is not None and os.path.isdir(file):
        raise UserError(f"{what}: is a folder, expected a file name")


class _Recorder:
    """Wraps a planner and keeps, per planning step, the candidates it sampled (planners that expose
    ``last_candidates``: states (M, N + 1, 5), collision probabilities (M,)), for ``--render``."""

    def __init__(self, planner, keep: int = 40) -> None:
        self._inner = planner
        self._keep = keep
        self.candidates: dict[int, tuple] = {}

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def reset(self, scenario) -> None:
        self._inner.reset(scenario)

    def plan(self, obs):
        import numpy as np

        result = self._inner.plan(obs)
        cand = getattr(self._inner, "last_candidates", None)
        if cand is not None:
            states, prob = cand
            pick = np.linspace(0, len(states) - 1, min(self._keep, len(states))).astype(int)
            self.candidates[int(obs.time_step)] = (np.array(states[pick]), np.array(prob[pick]))
            self._inner.last_candidates = None
        return result


def run(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError
    from riskplan.config_io import ConfigError, load_settings
    from riskplan.metrics import run_metrics
    from riskplan.scenario import ScenarioError, load_scenario
    from riskplan.scenario.cr_solution import COST_FUNCTIONS
    from riskplan.sim import simulate
    from riskplan.vehicle.params import BMW_320I

    # everything the user typed is checked before the (long) run
    if args.render:
        check_render_path(args.render)
    if args.solution:
        _check_writable_dir(os.path.abspath(args.solution), f"--solution {args.solution}")
        if os.path.exists(args.solution) and not os.path.isdir(args.solution):
            raise UserError(f"--solution {args.solution}: not a folder")
    if args.cost_function not in COST_FUNCTIONS:
        raise UserError(f"--cost-function {args.cost_function}: unknown; choose from {', '.join(COST_FUNCTIONS)}")
    if args.replan_every is not None and args.replan_every < 1:
        raise UserError(f"--replan-every must be >= 1, got {args.replan_every}")
    try:
        settings = load_settings(args.config, args.assignments, [args.planner])
        predictor = settings.build_predictor(args.predictor)
        config = settings.sim_config(args.planner, replan_every=args.replan_every,
                                     check_feasibility=False if args.no_feasibility else None)
        from riskplan.planning import planner_names

        if args.planner not in planner_names():
            raise UserError(f"unknown planner {args.planner!r}; choose from {', '.join(planner_names())}")
        log.info("loading %s", args.scenario)
        scenario = load_scenario(args.scenario, config=settings.road_config())
        log.info("building planner %s", args.planner)
        planner = settings.build_planner(args.planner)
    except (ScenarioError, ConfigError, ValueError) as exc:
        raise UserError(str(exc)) from None

    progress = None
    show = not args.json and logging.getLogger("riskplan").getEffectiveLevel() <= logging.WARNING
    if show:
        total = scenario.max_steps

        def progress(k: int) -> None:
            if k % 10 == 0 or k + 1 >= total:
                end = "\n" if not sys.stderr.isatty() else ""
                print(f"\rrun: step {k + 1}/{total} (time limit)", end=end, file=sys.stderr, flush=True)

    recorder = _Recorder(planner) if args.render else None
    result = simulate(scenario, recorder or planner, predictor, config, progress=progress)
    if show and sys.stderr.isatty():
        print(file=sys.stderr)
    metrics = run_metrics(result, scenario.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
    official = None
    if not args.no_official or args.solution:
        from riskplan.scenario.cr_solution import check_run

        log.info("running CommonRoad's solution checker")
        official = check_run(scenario, result.states, args.cost_function, args.solution,
                             computation_time=float(result.plan_times.sum()) if len(result.plan_times) else None)
        metrics["commonroad_valid"] = official.valid
        metrics["commonroad_detail"] = official.detail
        metrics["commonroad_checks"] = official.checks
        metrics["commonroad_cost"] = official.cost
        metrics["commonroad_cost_function"] = official.cost_function
        metrics["solution_file"] = official.solution_file
    if args.json:
        print(json.dumps(_jsonable(metrics)))
    else:
        t = metrics["plan_time_ms"]
        print(f"scenario   {metrics['scenario']}")
        print(f"planner    {metrics['planner']}  (predictor {metrics['predictor']}, replan every "
              f"{config.replan_every})")
        print(f"outcome    {metrics['outcome']}: {metrics['detail']}")
        print(f"steps      {metrics['steps']} ({metrics['steps'] * scenario.dt:.1f} s)  feasible: "
              f"{metrics['feasible']} ({metrics['feasibility_detail']})")
        if official is not None:
            print(f"commonroad {official.verdict}: {official.detail}")
            print(f"cost       {official.cost_function} {official.cost:.3f} (CommonRoad benchmark cost)")
            if official.solution_file:
                print(f"solution   {official.solution_file}")
        print(f"plan time  median {t['median']:.2f} ms, p95 {t['p95']:.2f} ms, max {t['max']:.2f} ms "
              f"over {metrics['plan_calls']} calls; fallbacks {metrics['fallbacks']}")
        if metrics["stage_ms"]:
            print("stages     " + ", ".join(f"{k} {v:.2f} ms" for k, v in metrics["stage_ms"].items()))
        for note in result.notes:
            print(f"note       {note}")
    sys.stdout.flush()
    if args.render:
        from riskplan.report.render import render_run

        log.info("rendering %s", args.render)
        try:
            render_run(scenario, result, args.render, predictor=predictor, candidates=recorder.candidates)
        except OSError as exc:
            raise UserError(f"--render {args.render}: {exc.strerror or exc}") from None
        if not args.json:
            print(f"render     {args.render}")
            sys.stdout.flush()
    return 0
