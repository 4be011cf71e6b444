"""Planning-cycle time of planners in closed loop on a scenario folder (pooled over all cycles).

    .venv/bin/python benchmarks/bench_planner.py --scenarios /tmp/scenarios \
        --list ../shared/scenarios/quick-50.txt --planners hybrid,frenetix

Each planner runs single-threaded in this one process (torch, BLAS and numba on one thread),
scenario after scenario, so the figures are per-core times of the same machine in the same run.
Writes a markdown section (default benchmarks/results/planner_timing.md) and the raw per-cycle
times as JSON next to it.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="/tmp/scenarios")
    ap.add_argument("--list", help="file with one scenario file name per line")
    ap.add_argument("--planners", default="hybrid,frenetix")
    ap.add_argument("--predictor", default="ground-truth")
    ap.add_argument("--limit", type=int, default=0, help="only the first N scenarios")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "planner_timing.md"))
    args = ap.parse_args()

    from riskplan.planning import build_planner
    from riskplan.scenario import ScenarioError, load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate

    folder = Path(args.scenarios)
    if args.list:
        names = [n.strip() for n in Path(args.list).read_text().splitlines() if n.strip()]
        files = [folder / n for n in names]
    else:
        files = sorted(folder.glob("*.xml"))
    if args.limit:
        files = files[: args.limit]
    planners = args.planners.split(",")
    raw: dict[str, dict] = {p: {"cycles": [], "stages": {}, "counts": {}, "runs": 0} for p in planners}
    t_start = time.time()
    for i, f in enumerate(files):
        try:
            sc = load_scenario(f)
        except ScenarioError as exc:
            print(f"[{i + 1}/{len(files)}] skip {f.name}: {exc}", flush=True)
            continue
        for name in planners:
            res = simulate(sc, build_planner(name), build_predictor(args.predictor), SimConfig(check_feasibility=False))
            r = raw[name]
            r["runs"] += 1
            r["cycles"] += list(res.plan_times)
            for k, v in res.stage_times.items():
                r["stages"].setdefault(k, []).extend(list(v))
            for k, v in res.counts.items():
                r["counts"].setdefault(k, []).extend([int(x) for x in v])
            print(f"[{i + 1}/{len(files)}] {sc.scenario_id} {name}: {res.outcome}, {len(res.plan_times)} cycles, "
                  f"median {1e3 * np.median(res.plan_times) if len(res.plan_times) else float('nan'):.1f} ms, "
                  f"elapsed {time.time() - t_start:.0f} s", flush=True)
    lines = ["## Planning-cycle time in closed loop", "", f"Machine: {describe()}", "",
             f"Command: `.venv/bin/python benchmarks/bench_planner.py --scenarios {args.scenarios}"
             + (f" --list {args.list}" if args.list else "") + f" --planners {args.planners}"
             + (f" --limit {args.limit}" if args.limit else "") + "`", "",
             f"Scenarios: {len(files)}; predictor {args.predictor}; replanning every step; one process, one thread.",
             "", "| planner | runs | cycles | median [ms] | p95 [ms] | max [ms] |", "|---|---|---|---|---|---|"]
    for name in planners:
        c = 1e3 * np.asarray(raw[name]["cycles"])
        if c.size:
            lines.append(f"| {name} | {raw[name]['runs']} | {c.size} | {np.median(c):.1f} | "
                         f"{np.percentile(c, 95):.1f} | {c.max():.1f} |")
    for name in planners:
        st = raw[name]["stages"]
        if st:
            lines += ["", f"Per-stage times of `{name}` [ms] (median / p95 over cycles):", "",
                      "| stage | median | p95 |", "|---|---|---|"]
            for k, v in st.items():
                v = 1e3 * np.asarray(v)
                lines.append(f"| {k} | {np.median(v):.2f} | {np.percentile(v, 95):.2f} |")
        ct = raw[name]["counts"]
        if ct:
            lines += ["", f"Counts per cycle of `{name}` (median / p95 / max):", "", "| count | median | p95 | max |",
                      "|---|---|---|---|"]
            for k, v in ct.items():
                v = np.asarray(v)
                lines.append(f"| {k} | {np.median(v):.0f} | {np.percentile(v, 95):.0f} | {v.max()} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(raw))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
