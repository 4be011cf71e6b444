"""Where a benchmark job's time goes: loading, prediction, planning, the loop and judge, feasibility, metrics.

    .venv/bin/python benchmarks/bench_throughput.py --scenarios /work/dev \
        --list benchmarks/lists/dev-600-shuffled.txt --limit 12 \
        --planners hybrid,rbfn-only,mpc-only,frenetix [--predictor ground-truth]

Runs the jobs of ``riskplan bench`` one after the other in this process, the way a worker runs one
scenario's task (:func:`riskplan.bench.execute.run_group`: the scenario loaded once for all of its
planners), and splits each job's wall time into stages:

- load: reading the XML, route, road model, road boundary and collision checker (once a scenario,
  shared by its planners; shown per job, i.e. divided by the number of planners),
- prepare / predict: the predictor's per-scenario preparation and its calls,
- plan: the planner's calls (``RunResult.plan_times``),
- loop + judge: the rest of :func:`riskplan.sim.simulate` (observations, advancing the ego, the
  judge's collision / goal / road checks at every step),
- feasibility: the drivability checker's feasibility check of the driven trajectory,
- metrics: :func:`riskplan.metrics.run_metrics`.

Writes a markdown table (default benchmarks/results/throughput.md) with the mean seconds per job
of each stage per planner, and the job-hours a dev-600 x planners table would take on two workers
at these means. Threads as a user gets them (no thread variables are set here).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402

STAGES = ("load", "prepare", "predict", "plan", "loop + judge", "feasibility", "metrics")


def measure(path: Path, planners: list[str], predictor_name: str) -> dict[str, dict[str, float]]:
    """Seconds by stage for each planner's job on the scenario ``path`` (load divided among the planners)."""
    from riskplan.metrics import run_metrics
    from riskplan.planning import build_planner
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate
    from riskplan.vehicle.params import BMW_320I

    t0 = time.perf_counter()
    scenario = load_scenario(str(path))
    load = time.perf_counter() - t0
    out = {}
    for name in planners:
        planner, predictor = build_planner(name), build_predictor(predictor_name)
        t0 = time.perf_counter()
        result = simulate(scenario, planner, predictor, SimConfig(check_feasibility=False))
        sim = time.perf_counter() - t0
        t0 = time.perf_counter()
        if result.outcome != "invalid":
            scenario.judge.feasible(result.states, result.dt, result.controls)
        feas = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_metrics(result, scenario.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
        metrics = time.perf_counter() - t0
        plan, predict = float(np.sum(result.plan_times)), float(np.sum(result.predict_times))
        out[name] = {"load": load / len(planners), "prepare": result.prepare_s, "predict": predict, "plan": plan,
                     "loop + judge": sim - plan - predict - result.prepare_s, "feasibility": feas,
                     "metrics": metrics, "steps": float(len(result.states) - 1), "outcome": result.outcome}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--list", default=None)
    ap.add_argument("--limit", type=int, default=12)
    ap.add_argument("--planners", default="hybrid,rbfn-only,mpc-only,frenetix")
    ap.add_argument("--predictor", default="ground-truth")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "throughput.md"))
    args = ap.parse_args(argv)
    from riskplan.bench.jobs import discover_scenarios

    try:
        files = discover_scenarios(args.scenarios, args.list, args.limit)
    except ValueError as exc:
        print(f"bench_throughput: {exc}", file=sys.stderr)
        return 2
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    machine_before = describe()
    rows: dict[str, list[dict]] = {p: [] for p in planners}
    try:  # untimed: imports, numba's cache, the solvers' first builds (a bench worker pays them once)
        measure(files[0], planners, args.predictor)
    except Exception:
        pass
    t_all = time.perf_counter()
    for i, f in enumerate(files, 1):
        try:
            got = measure(f, planners, args.predictor)
        except Exception as exc:  # a scenario the loader refuses: counted, not timed
            print(f"[{i}/{len(files)}] {f.name}: skipped ({type(exc).__name__}: {str(exc)[:80]})", file=sys.stderr)
            continue
        for p in planners:
            rows[p].append(got[p])
        print(f"[{i}/{len(files)}] {f.name}: " + ", ".join(
            f"{p} {sum(got[p][s] for s in STAGES):.1f} s" for p in planners), file=sys.stderr, flush=True)
    wall = time.perf_counter() - t_all
    n = len(rows[planners[0]])
    lines = [f"`{' '.join(['benchmarks/bench_throughput.py'] + (argv if argv is not None else sys.argv[1:]))}`", "",
             f"Machine: {machine_before} (at the start); {describe()} (at the end). {n} scenarios x "
             f"{len(planners)} planners, predictor {args.predictor}, one process, {wall:.0f} s (after an untimed "
             "warm-up on the first scenario).", "",
             "Mean seconds per job (load: the scenario's load divided among its planners):", "",
             "| planner | jobs | steps | " + " | ".join(STAGES) + " | total | plan share |",
             "|---|---:|---:|" + "---:|" * (len(STAGES) + 2)]
    per_scenario = 0.0
    for p in planners:
        r = rows[p]
        if not r:
            continue
        mean = {s: float(np.mean([x[s] for x in r])) for s in STAGES}
        total = sum(mean.values())
        per_scenario += total
        lines.append(f"| {p} | {len(r)} | {np.mean([x['steps'] for x in r]):.0f} | "
                     + " | ".join(f"{mean[s]:.2f}" for s in STAGES) + f" | {total:.2f} | {mean['plan'] / total:.0%} |")
    lines += ["", f"At these means a scenario's {len(planners)} jobs take {per_scenario:.1f} s of one core: dev-600 "
              f"on two workers {600 * per_scenario / 2 / 3600:.2f} h (ideal split, no start-up)."]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
