"""Exact collision probability against its approximations on the pairs a planner really meets.

    .venv/bin/python benchmarks/risk_methods_scatter.py --scenarios DEV --names A,B,... \
        [--planner hybrid-mahalanobis] [--predictor wale-net] --out DIR

Runs ``--planner`` in closed loop on each named scenario and, in every planning cycle, evaluates
the candidates' trajectory collision probability (max over steps and obstacles) with the exact
method, the Mahalanobis point-density approximation and 21-node Gauss-Legendre quadrature, on the
same states and predictions (the planner itself uses its own method). Writes ``pairs.npz``
(per candidate: exact, mahalanobis, gl21), ``summary.md`` (how often each approximation puts a
candidate on the other side of P_coll,max than the exact value, rank correlation per cycle) and
``fig_scatter.png``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", required=True, help="folder of CommonRoad scenario files")
    ap.add_argument("--names", required=True, help="comma-separated scenario ids")
    ap.add_argument("--planner", default="hybrid-mahalanobis")
    ap.add_argument("--predictor", default="wale-net")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    import riskplan.planning.hybrid as hy
    from riskplan.planning.registry import build_planner
    from riskplan.planning.risk_eval import trajectory_risk
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim.loop import SimConfig, simulate

    rows: list[np.ndarray] = []
    cycle_id = [0]
    original = hy.trajectory_max_risk  # the planner's candidate batch goes through it

    def spy(states, pred, ego_sigma, params, method="exact"):
        out = original(states, pred, ego_sigma, params, method)
        if len(states) >= 20:  # the candidate batch of a cycle
            # the planner's own method is already in ``out``: only the other two are computed
            p = {m: out if m == method else trajectory_risk(states, pred, ego_sigma, params, m)[0]
                 for m in ("exact", "mahalanobis", "gl21")}
            rows.append(np.stack([np.full(len(states), cycle_id[0]), p["exact"], p["mahalanobis"], p["gl21"]], 1))
            cycle_id[0] += 1
        return out

    hy.trajectory_max_risk = spy
    folder = Path(args.scenarios)
    for name in args.names.split(","):
        res = simulate(load_scenario(folder / f"{name}.xml"), build_planner(args.planner),
                       build_predictor(args.predictor), SimConfig(check_feasibility=False))
        print(f"{name}: {res.outcome} ({res.detail}), {cycle_id[0]} cycles so far", file=sys.stderr)
    hy.trajectory_max_risk = original
    data = np.concatenate(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "pairs.npz", cycle=data[:, 0], exact=data[:, 1], mahalanobis=data[:, 2], gl21=data[:, 3])

    from scipy.stats import spearmanr

    thr = hy.HybridConfig().sampling.p_coll_max
    ex = data[:, 1]
    lines = [f"{len(data)} candidates in {cycle_id[0]} planning cycles of {args.planner} "
             f"({args.predictor}) on {args.names}; P_coll,max = {thr:g}.", "",
             "| method | candidates above P_coll,max | exact above, method at or below (missed) "
             "| exact at or below, method above | median Spearman rank correlation with exact per cycle "
             "| max abs difference |",
             "|---|---:|---:|---:|---:|---:|"]
    for j, m in ((2, "mahalanobis"), (3, "gl21")):
        pm = data[:, j]
        rho = []
        for c in np.unique(data[:, 0]):
            sel = data[:, 0] == c
            if np.ptp(ex[sel]) > 0 and np.ptp(pm[sel]) > 0:
                rho.append(spearmanr(ex[sel], pm[sel]).statistic)
        lines.append(f"| {m} | {int((pm > thr).sum())} | {int(((ex > thr) & (pm <= thr)).sum())} | "
                     f"{int(((ex <= thr) & (pm > thr)).sum())} | {np.median(rho):.3f} | {np.abs(pm - ex).max():.2e} |")
    lines.insert(4, f"| exact | {int((ex > thr).sum())} | | | | |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.6))
    floor = 1e-16
    for a, j, m in ((ax[0], 2, "Mahalanobis point density"), (ax[1], 3, "Gauss-Legendre, 21 nodes")):
        a.scatter(np.maximum(ex, floor), np.maximum(data[:, j], floor), s=2, alpha=0.3)
        a.plot([floor, 1], [floor, 1], "k-", lw=0.8)
        a.axvline(thr, color="r", lw=0.8)
        a.axhline(thr, color="r", lw=0.8)
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("exact trajectory collision probability")
        a.set_ylabel(m)
        a.set_title(f"{m} (values below {floor:g} drawn at it)", fontsize=9)
    fig.suptitle(f"Candidates of {args.planner} under {args.predictor}: red lines P_coll,max", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig_scatter.png", dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
