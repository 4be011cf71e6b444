"""Planning-cycle time of planners in closed loop on a scenario folder (pooled over all cycles).

    .venv/bin/python benchmarks/bench_planner.py --scenarios /tmp/scenarios \
        --list benchmarks/lists/quick-50.txt --planners hybrid,frenetix [--predictor constant-velocity]

Each planner runs single-threaded in this one process (torch, BLAS and numba on one thread),
scenario after scenario, so the figures are per-core times of the same machine in the same run.
Writes a markdown section (default benchmarks/results/planner_timing.md) and the raw per-cycle
times as JSON next to it (rewritten after every scenario; a killed run started again with the same
``--out`` resumes after the last finished scenario, without doubled cycles). Before the first
timed cycle, :func:`riskplan.warmup.warmup` compiles or loads the planners' numba kernels, so no
timed cycle holds a compilation (its seconds go to the JSON's ``_meta.warmup_s``).

On a machine with several cores the list can be split into shards that run side by side, one
process per core, each pinned to its own CPU (``--shard 1/2 --cpu 0`` and ``--shard 2/2 --cpu 1``,
each with its own ``--out``); ``--merge A.json B.json --out T.md`` pools their cycles into one table.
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

STAGE_NOTE = ("`cpu_total` of frenetix is the process CPU time of its cycle; every other figure is wall "
              "time of the planner's call (prediction excluded).")


def _table(raw: dict, planners: list[str], header: list[str]) -> list[str]:
    lines = header + ["", "| planner | runs | cycles | median [ms] | p95 [ms] | p99 [ms] | max [ms] |",
                      "|---|---:|---:|---:|---:|---:|---:|"]
    for name in planners:
        c = 1e3 * np.asarray(raw[name]["cycles"])
        if c.size:
            lines.append(f"| {name} | {raw[name]['runs']} | {c.size} | {np.median(c):.1f} | "
                         f"{np.percentile(c, 95):.1f} | {np.percentile(c, 99):.1f} | {c.max():.1f} |")
    if len(planners) == 2 and all(raw[p]["cycles"] for p in planners):
        a, b = (np.asarray(raw[p]["cycles"]) for p in planners)
        lines += ["", f"Ratio {planners[0]} / {planners[1]}: median {np.median(a) / np.median(b):.2f}, "
                      f"p95 {np.percentile(a, 95) / np.percentile(b, 95):.2f}, "
                      f"p99 {np.percentile(a, 99) / np.percentile(b, 99):.2f}."]
    for name in planners:
        st = raw[name]["stages"]
        if st:
            lines += ["", f"Per-stage times of `{name}` [ms] (median / p95 / p99 over cycles):", "",
                      "| stage | median | p95 | p99 |", "|---|---:|---:|---:|"]
            for k, v in st.items():
                v = 1e3 * np.asarray(v)
                lines.append(f"| {k} | {np.median(v):.2f} | {np.percentile(v, 95):.2f} | {np.percentile(v, 99):.2f} |")
        ct = raw[name]["counts"]
        if ct:
            lines += ["", f"Counts per cycle of `{name}` (median / p95 / max):", "", "| count | median | p95 | max |",
                      "|---|---:|---:|---:|"]
            for k, v in ct.items():
                v = np.asarray(v)
                lines.append(f"| {k} | {np.median(v):.0f} | {np.percentile(v, 95):.0f} | {v.max()} |")
    return lines + ["", STAGE_NOTE]


def _figure(raw: dict, planners: list[str], path: Path) -> None:
    """Cycle-time distributions (empirical CDF, log time axis) and the hybrid-style stage medians."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for name in planners:
        c = np.sort(1e3 * np.asarray(raw[name]["cycles"]))
        if c.size:
            ax.plot(c, np.arange(1, c.size + 1) / c.size, label=f"{name} (median {np.median(c):.1f} ms)")
    ax.set_xscale("log")
    ax.set_xlabel("planning cycle [ms]")
    ax.set_ylabel("share of cycles")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("cycle time, every cycle pooled")
    labels: list[str] = []
    for j, name in enumerate(planners):
        st = {k: v for k, v in raw[name]["stages"].items() if k not in ("total", "cpu_total") and v}
        y = len(labels) + np.arange(len(st))
        med = [1e3 * float(np.median(v)) for v in st.values()]
        p95 = [1e3 * float(np.percentile(v, 95)) for v in st.values()]
        bx.barh(y, p95, color=f"C{j}", alpha=0.35)
        bx.barh(y, med, color=f"C{j}", label=f"{name}: median (dark), p95 (light)")
        labels += [f"{name}: {k}" for k in st]
    bx.set_yticks(np.arange(len(labels)), labels, fontsize=7)
    bx.invert_yaxis()
    bx.set_xscale("log")
    bx.set_xlabel("stage time [ms]")
    bx.legend(fontsize=7, loc="lower right")
    bx.set_title("stages (over the cycles that ran them)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _empty(planners: list[str]) -> dict:
    return {p: {"cycles": [], "stages": {}, "counts": {}, "runs": 0} for p in planners}


def _merge(paths: list[str], out: Path) -> int:
    try:
        parts = [json.loads(Path(p).read_text()) for p in paths]
    except (OSError, ValueError) as exc:
        print(f"error: cannot read a shard's JSON: {exc}", file=sys.stderr)
        return 2
    planners = [p for p in parts[0] if not p.startswith("_")]
    raw = _empty(planners)
    for part in parts:
        for p in planners:
            raw[p]["runs"] += part[p]["runs"]
            raw[p]["cycles"] += part[p]["cycles"]
            for key in ("stages", "counts"):
                for k, v in part[p][key].items():
                    raw[p][key].setdefault(k, []).extend(v)
    header = ["## Planning-cycle time in closed loop (merged shards)", ""]
    for p, part in zip(paths, parts, strict=True):
        meta = part.get("_meta", {})
        header.append(f"- `{Path(p).name}`: {meta.get('command', '?')}; {meta.get('machine', '?')}; "
                      f"{meta.get('started', '?')} to {meta.get('finished', '?')}, "
                      f"{len(meta.get('done', []))} scenarios")
    lines = _table(raw, planners, header) + ["", f"Figure: `{out.with_suffix('.png').name}`."]
    out.write_text("\n".join(lines) + "\n")
    _figure(raw, planners, out.with_suffix(".png"))
    print("\n".join(lines))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="/tmp/scenarios")
    ap.add_argument("--list", action="append", help="file with one scenario file name per line (repeatable)")
    ap.add_argument("--planners", default="hybrid,frenetix")
    ap.add_argument("--predictor", default="ground-truth")
    ap.add_argument("--limit", type=int, default=0, help="only the first N scenarios")
    ap.add_argument("--shard", default="1/1", help="I/N: every N-th scenario of the list, starting at the I-th")
    ap.add_argument("--cpu", type=int, default=None, help="pin this process to that CPU")
    ap.add_argument("--merge", nargs="+", default=None, help="pool these JSON files into one table at --out")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "planner_timing.md"))
    args = ap.parse_args()
    out = Path(args.out)
    try:
        i_shard, n_shard = (int(x) for x in args.shard.split("/"))
    except ValueError:
        i_shard = n_shard = 0
    if not 1 <= i_shard <= n_shard:
        ap.error(f"--shard needs I/N with 1 <= I <= N, got {args.shard!r}")
    if args.merge:
        return _merge(args.merge, out)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})

    from riskplan.planning import build_planner
    from riskplan.scenario import ScenarioError, load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate

    folder = Path(args.scenarios)
    if args.list:
        names = [n.strip() for lst in args.list for n in Path(lst).read_text().splitlines() if n.strip()]
        files = [folder / n for n in dict.fromkeys(names)]
    else:
        files = sorted(folder.glob("*.xml"))
    if args.limit:
        files = files[: args.limit]
    files = files[i_shard - 1::n_shard]
    planners = args.planners.split(",")
    command = ("`.venv/bin/python benchmarks/bench_planner.py --scenarios " + args.scenarios
               + "".join(f" --list {lst}" for lst in args.list or []) + f" --planners {args.planners}"
               + f" --predictor {args.predictor}" + (f" --limit {args.limit}" if args.limit else "")
               + (f" --shard {args.shard}" if n_shard > 1 else "")
               + (f" --cpu {args.cpu}" if args.cpu is not None else "") + "`")
    js = out.with_suffix(".json")
    raw = json.loads(js.read_text()) if js.exists() else _empty(planners)
    meta = raw.setdefault("_meta", {"command": command, "machine": describe(),
                                    "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "done": []})
    if set(p for p in raw if not p.startswith("_")) != set(planners):
        print(f"error: {js} holds planners {sorted(p for p in raw if not p.startswith('_'))}, not {planners}",
              file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    # numba's kernels compiled (a cold cache) or loaded before the first timed cycle, not inside it
    from riskplan.warmup import warmup

    warm = warmup(tuple(p for p in planners if p not in ("frenetix", "follow")))
    print("warm-up (not timed): " + ", ".join(f"{k} {v:.1f} s" for k, v in warm.items()), flush=True)
    meta.setdefault("warmup_s", []).append(warm)
    t_start = time.time()
    for i, f in enumerate(files):
        if f.name in meta["done"]:
            continue
        try:
            sc = load_scenario(f)
        except ScenarioError as exc:
            print(f"[{i + 1}/{len(files)}] skip {f.name}: {exc}", flush=True)
            meta["done"].append(f.name)
            continue
        runs = {}
        for name in planners:
            res = simulate(sc, build_planner(name), build_predictor(args.predictor), SimConfig(check_feasibility=False))
            runs[name] = res
            print(f"[{i + 1}/{len(files)}] {sc.scenario_id} {name}: {res.outcome}, {len(res.plan_times)} cycles, "
                  f"median {1e3 * np.median(res.plan_times) if len(res.plan_times) else float('nan'):.1f} ms, "
                  f"elapsed {time.time() - t_start:.0f} s", flush=True)
        for name, res in runs.items():  # a scenario counts only once all planners ran it
            r = raw[name]
            r["runs"] += 1
            r["cycles"] += [float(x) for x in res.plan_times]
            for k, v in res.stage_times.items():
                r["stages"].setdefault(k, []).extend(float(x) for x in v)
            for k, v in res.counts.items():
                r["counts"].setdefault(k, []).extend([int(x) for x in v])
        meta["done"].append(f.name)
        meta["finished"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        tmp = js.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(raw))
        tmp.replace(js)
    header = ["## Planning-cycle time in closed loop", "", f"Machine: {meta['machine']}", "",
              f"Command: {command}", "",
              f"Scenarios: {len(meta['done'])}; predictor {args.predictor}; replanning every step; "
              "one process, one thread" + (f", pinned to CPU {args.cpu}" if args.cpu is not None else "")
              + "; numba kernels compiled or loaded before the first timed cycle (riskplan.warmup).",
              f"Run {meta['started']} to {meta.get('finished', '?')}; machine at the end: {describe()}."]
    lines = _table(raw, planners, header) + ["", f"Figure: `{out.with_suffix('.png').name}`."]
    out.write_text("\n".join(lines) + "\n")
    _figure(raw, planners, out.with_suffix(".png"))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
