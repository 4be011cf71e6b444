"""Per-collision breakdown of a planner's bench runs: what it was executing when it collided, and why.

For every collision row of ``RESULTS`` (one planner, default ``hybrid``), the run is driven again
with the current code, the same predictor and the default settings, and the planning call whose
plan drove the ego into the collision is examined:

* **mode**: ``ok`` (a candidate below P_coll,max, refined or not), ``degraded`` (every candidate
  above P_coll,max: the lowest-cost one kept), ``fallback`` (a risk-checked fallback manoeuvre),
  or ``initial`` (the ego collides at step 0, before any plan);
* **P_plan**: the exact trajectory collision probability the planner reported for that plan;
* **the hit obstacle's prediction error** at the collision step: the distance between its true and
  predicted centre [m] and the Mahalanobis distance under the predicted covariance;
* **stage** (the one that let it through):
  - ``initial state``: collision at step 0;
  - ``road boundary (<mode>)``: the ego left the road;
  - ``hit from behind (<mode>)``: not at fault (see riskplan.metrics.at_fault);
  - ``prediction error (<mode>)``: at fault, the plan's reported risk below P_coll,max and the hit
    obstacle more than 2 sigma off its prediction: the predictor, not the ranking, missed it;
  - ``risk accepted (<mode>)``: at fault, the plan's reported risk below P_coll,max, the obstacle
    within 2 sigma of its prediction: the risk model ranked a plan safe that was not;
  - ``no safe option (<mode>)``: at fault, the executed plan's risk above P_coll,max (degraded or a
    fallback with no safe manoeuvre).

Rows are appended to ``OUT/breakdown.csv`` as they finish (a stopped run resumes where it was);
``OUT/breakdown.md`` has the tables and ``OUT/fig_breakdown.png`` the figure.

Usage: python benchmarks/collision_breakdown.py RESULTS.csv --out OUT [--planner hybrid] [--limit N]
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FIELDS = ["scenario", "predictor", "bench_outcome", "bench_detail", "outcome", "detail", "same", "at_fault", "stage",
          "obstacle", "fallback_cycles", "last10_fallbacks"]
FIELDS += [f"{k}{s}" for s in ("", "_1s") for k in ("mode", "option", "p_plan", "plan_step", "pred_error_m",
                                                     "mahalanobis", "status")]

LOOKBACK_S = 1.0
"""The stage is judged on the plan made this long before the collision [s] (the last plan before it,
one step ahead, can rarely still avoid it); the last plan is recorded too."""


def mode_of(status: str) -> tuple[str, str]:
    """(mode, option) of a planner status line."""
    if status.startswith("fallback"):
        m = re.search(r"risk-checked: (.*?)(?: \(P|$)", status)
        opt = m.group(1) if m else ""
        name = re.match(r"[^,;(]*", opt).group(0).strip() if opt else ""
        return "fallback", re.sub(r"#\d+", "#", name)
    if status.startswith("degraded"):
        return "degraded", ""
    return "ok", ""


def p_of(status: str) -> float:
    """The last 'P = x' of a status line (the executed plan's reported collision probability)."""
    found = re.findall(r"P = ([0-9.eE+-]+)", status)
    return float(found[-1]) if found else math.nan


def stage_of(step: int, detail: str, at_fault, mode: str, p_plan: float, maha: float, p_max: float,
             when: str = "1 s before") -> str:
    """The stage that let a collision through (see the module docstring), judged on the plan ``when``."""
    mode = f"{mode}, {when}"
    if step == 0:
        return "initial state"
    if detail.startswith("road boundary"):
        return f"road boundary ({mode})"
    if at_fault is False:
        return f"hit from behind ({mode})"
    if not (p_plan <= p_max):
        return f"no safe option ({mode})"
    if maha > 2.0:
        return f"prediction error ({mode})"
    return f"risk accepted ({mode})"


def analyse(row: dict, planner_name: str) -> dict:
    from riskplan.metrics import run_metrics
    from riskplan.metrics.at_fault import colliding_obstacles
    from riskplan.planning import build_planner
    from riskplan.planning.config import SamplingConfig
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate
    from riskplan.sim.judge import center_of
    from riskplan.vehicle.params import BMW_320I

    scenario = load_scenario(row["scenario_file"])
    planner = build_planner(planner_name)
    predictor = build_predictor(row["predictor"])
    cfg = SimConfig(replan_every=int(row["replan_every"]), check_feasibility=False)
    res = simulate(scenario, planner, predictor, cfg)
    m = run_metrics(res, scenario.obstacles, BMW_320I.size, BMW_320I.rear_axle_to_center)
    out = {"scenario": row["scenario"], "predictor": row["predictor"], "bench_outcome": row["outcome"],
           "bench_detail": row["detail"], "outcome": m["outcome"], "detail": m["detail"],
           "same": m["outcome"] == row["outcome"] and m["detail"] == row["detail"], "at_fault": m["at_fault"],
           "fallback_cycles": res.fallbacks}
    if m["outcome"] != "collision":
        out["stage"] = "no collision now"
        return out
    kc = res.steps
    steps = np.asarray(res.plan_steps if res.plan_steps is not None else [], int)
    if kc == 0 or steps.size == 0:
        out.update(mode="initial", stage="initial state")
        return out
    flags = [s.startswith("fallback") for s in res.statuses]
    obstacles = scenario.obstacles
    th = float(res.states[kc, 4])
    center = center_of(res.states[kc], BMW_320I.rear_axle_to_center)
    hit = None
    if not m["detail"].startswith("road boundary"):
        idx = colliding_obstacles(center, th, BMW_320I.size, obstacles, kc)
        hit = int(idx[0]) if idx.size else None
    pred = build_predictor(row["predictor"])
    if hasattr(pred, "prepare"):
        pred.prepare(scenario)
    lookback = int(round(LOOKBACK_S / scenario.dt))
    for suffix, latest in (("", kc - 1), ("_1s", kc - lookback)):
        cands = np.flatnonzero(steps <= latest)
        if cands.size == 0:
            continue
        c = int(cands[-1])
        kp = int(steps[c])
        status = res.statuses[c]
        mode, option = mode_of(status)
        out.update({f"mode{suffix}": mode, f"option{suffix}": option, f"p_plan{suffix}": p_of(status),
                    f"plan_step{suffix}": kp, f"status{suffix}": status[:300]})
        if suffix == "":
            out["last10_fallbacks"] = int(sum(flags[max(0, c - 9):c + 1]))
        if hit is None:
            continue
        oid = int(obstacles.ids[hit])
        out["obstacle"] = oid
        p = pred.predict(obstacles, kp, cfg.horizon_steps, scenario.dt)
        rows = np.flatnonzero(p.ids == oid)
        j = kc - kp
        if rows.size and j < p.xy.shape[1] and p.valid[rows[0], j]:
            e = obstacles.xy[hit, kc] - p.xy[rows[0], j]
            cov = p.cov[rows[0], j]
            out[f"pred_error_m{suffix}"] = float(np.linalg.norm(e))
            out[f"mahalanobis{suffix}"] = float(math.sqrt(max(0.0, e @ np.linalg.solve(cov, e))))
    key = "_1s" if "mode_1s" in out else ""
    mode, p_plan = out.get(f"mode{key}", "initial"), out.get(f"p_plan{key}", math.nan)
    maha = out.get(f"mahalanobis{key}", math.nan)
    out["stage"] = stage_of(kc, m["detail"], m["at_fault"], mode, p_plan, maha, SamplingConfig().p_coll_max,
                            "1 s before" if key else "last plan")
    return out


def _mode(row: dict, suffix: str) -> str:
    """The row's mode for the table: its recorded mode, "initial" (step 0) or "early" (no plan 1 s before)."""
    if row.get(f"mode{suffix}"):
        return row[f"mode{suffix}"]
    return "initial" if row.get("stage") == "initial state" else "early"


def write_report(rows: list[dict], out: Path, planner: str, source: str) -> None:
    coll = [r for r in rows if r.get("outcome") == "collision"]
    lines = [f"# Collision breakdown: {planner} ({source})", "",
             f"{len(rows)} collision rows of the bench driven again with the current code; "
             f"{len(coll)} collide again, {sum(1 for r in rows if str(r.get('same')) == 'True')} with the same "
             "outcome and detail as the bench row.", "",
             "| stage that let it through | runs | at fault |", "|---|---|---|"]
    stages = collections.Counter(r["stage"] for r in coll)
    for st, n in stages.most_common():
        af = sum(1 for r in coll if r["stage"] == st and str(r.get("at_fault")) == "True")
        lines.append(f"| {st} | {n} | {af} |")
    for suffix, when in (("_1s", "1 s before the collision"), ("", "of the last plan (one step before)")):
        lines += ["", f"| mode {when} | runs | at fault | median reported P | median Mahalanobis "
                  "of the hit obstacle | above 2 sigma |", "|---|---|---|---|---|---|"]
        for mode in ("ok", "degraded", "fallback", "initial", "early"):
            sub = [r for r in coll if _mode(r, suffix) == mode]
            if not sub:
                continue
            ps = [float(r[f"p_plan{suffix}"]) for r in sub if r.get(f"p_plan{suffix}") not in (None, "")]
            ps = [v for v in ps if not math.isnan(v)]
            md = [float(r[f"mahalanobis{suffix}"]) for r in sub if r.get(f"mahalanobis{suffix}") not in (None, "")]
            label = "under 1 s into the run (no plan 1 s before)" if mode == "early" else mode
            lines.append(f"| {label} | {len(sub)} | {sum(1 for r in sub if str(r.get('at_fault')) == 'True')} | "
                         f"{np.median(ps) if ps else float('nan'):.2e} | "
                         f"{np.median(md) if md else float('nan'):.2f} | {sum(1 for v in md if v > 2)} |")
        opts = collections.Counter(r.get(f"option{suffix}") or "?" for r in coll
                                   if r.get(f"mode{suffix}") == "fallback")
        if opts:
            lines += ["", f"Fallback options executed ({when}): "
                      + ", ".join(f"{k} ({v})" for k, v in opts.most_common()) + "."]
    lines += ["", f"Runs that used the fallback at least once: "
              f"{sum(1 for r in coll if int(float(r.get('fallback_cycles') or 0)) > 0)} of {len(coll)}."]
    (out / "breakdown.md").write_text("\n".join(lines) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        names = [s for s, _ in stages.most_common()]
        af = [sum(1 for r in coll if r["stage"] == s and str(r.get("at_fault")) == "True") for s in names]
        nf = [stages[s] - a for s, a in zip(names, af, strict=True)]
        fig, ax = plt.subplots(figsize=(8, 0.4 * len(names) + 1.5))
        y = np.arange(len(names))
        ax.barh(y, af, color="tab:red", label="at fault")
        ax.barh(y, nf, left=af, color="tab:gray", label="not at fault")
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        ax.set_xlabel("collision runs")
        ax.set_title(f"{planner}: the stage that let each collision through")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "fig_breakdown.png", dpi=120)
        plt.close(fig)
    except ImportError:
        pass


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="a bench's results.csv")
    ap.add_argument("--out", required=True, help="folder for breakdown.csv, breakdown.md, fig_breakdown.png")
    ap.add_argument("--planner", default="hybrid")
    ap.add_argument("--limit", type=int, default=None, help="only the first N collision rows")
    args = ap.parse_args(argv)
    src = Path(args.results)
    if not src.is_file():
        print(f"error: {src} is not a file", file=sys.stderr)
        return 2
    with open(src, newline="") as fh:
        todo = [r for r in csv.DictReader(fh) if r["planner"] == args.planner and r["outcome"] == "collision"]
    todo.sort(key=lambda r: r["scenario"])
    if args.limit:
        todo = todo[:args.limit]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "breakdown.csv"
    done: dict[str, dict] = {}
    if path.is_file():
        with open(path, newline="") as fh:
            done = {r["scenario"]: r for r in csv.DictReader(fh)}
    new = path.is_file() is False
    from tqdm import tqdm

    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        for row in tqdm([r for r in todo if r["scenario"] not in done], desc="breakdown", unit="run"):
            res = analyse(row, args.planner)
            w.writerow(res)
            fh.flush()
            done[row["scenario"]] = {k: str(v) for k, v in res.items()}
    write_report([done[r["scenario"]] for r in todo if r["scenario"] in done], out, args.planner, str(src))
    print((out / "breakdown.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
