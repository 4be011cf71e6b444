"""Benchmarks of the learned motion primitives (MP-RBFN): inference speed, accuracy, OCP solves.

Usage::

    .venv/bin/python benchmarks/bench_primitives.py [--model PATH] [--ocp 200] [--repeats 50]

Prints markdown tables: inference time on one CPU core (torch.set_num_threads(1)) over batch
sizes, end to end (``model.predict``: numpy in, domain check, float64 out) and for the lean
float32 path; the held-out accuracy stored in the checkpoint (network and analytic primitives,
overall and by v0); and fatrop / IPOPT solve times on sampled boundary conditions.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def _median_time(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_inference(model, repeats: int, sizes=(1, 10, 100, 500, 1000, 2000, 5000, 10000),
                    set_threads: bool = True) -> list[dict]:
    import warnings

    import torch

    from riskplan.primitives.model import to_start_frame

    if set_threads:
        torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        q = model.domain.sample(n, rng)
        qe = torch.from_numpy(to_start_frame(q).astype(np.float32))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t_full = _median_time(lambda q=q: model.predict(q), repeats)
        t_lean = _median_time(lambda qe=qe: model.predict_start_frame_f32(qe), repeats)
        gflop = n * model.net.flops_per_query() / 1e9
        rows.append(dict(batch=n, predict_ms=1e3 * t_full, lean_ms=1e3 * t_lean,
                         us_per_query=1e6 * t_full / n, gflop=gflop, gflops_lean=gflop / t_lean))
    return rows


def bench_ocp(n: int) -> dict:
    from riskplan.primitives.domain import DEFAULT_DOMAIN
    from riskplan.primitives.ocp import solve_min_jerk

    qs = DEFAULT_DOMAIN.sample(n, np.random.default_rng(123))
    out = {}
    res = {}
    for solver in ("fatrop", "ipopt"):
        ts, ok = [], []
        sols = []
        for q in qs:
            t = time.perf_counter()
            r = solve_min_jerk(q, solver)
            ts.append(time.perf_counter() - t)
            ok.append(r.ok)
            sols.append(r)
        ts = np.array(ts)
        ok = np.array(ok)
        out[solver] = dict(ms_mean=1e3 * ts.mean(), ms_ok=1e3 * ts[ok].mean(),
                           ms_failed=1e3 * ts[~ok].mean() if (~ok).any() else None, success=float(ok.mean()))
        res[solver] = sols
    diffs = [np.abs(a.states - b.states).max() for a, b in zip(res["fatrop"], res["ipopt"], strict=True)
             if a.ok and b.ok]
    out["agree"] = dict(both_ok=len(diffs), max_state_diff=float(max(diffs)) if diffs else None,
                        same_status=float(np.mean([a.ok == b.ok for a, b in
                                                   zip(res["fatrop"], res["ipopt"], strict=True)])))
    return out


def _fmt_err(m: dict) -> str:
    p = m["position"]
    return (f"{p['mean']:.3f} | {p['p95']:.3f} | {p['max']:.2f} | {m['heading']['mean']:.4f} | "
            f"{m['heading']['p95']:.4f} | {m['velocity']['mean']:.3f} | {m['velocity']['p95']:.3f} | "
            f"{m['steering']['mean']:.4f} | {m['steering']['p95']:.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    ap.add_argument("--ocp", type=int, default=200, help="OCP solves per solver (0: skip)")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--json", default=None, help="also write the raw results here")
    ap.add_argument("--default-threads", action="store_true",
                    help="leave torch's thread count as a user's process has it (no set_num_threads(1)): "
                         "times what load_model() chooses")
    ap.add_argument("--sizes", default="1,10,100,500,1000,2000,5000,10000", help="batch sizes")
    args = ap.parse_args()

    from riskplan.primitives.model import load_model

    model = load_model(args.model)
    meta = model.meta
    print(f"# MP-RBFN benchmarks\n\nmachine: {platform.processor() or platform.machine()}, "
          f"{platform.system()}; date {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    import torch

    sizes = tuple(int(x) for x in args.sizes.split(","))
    rows = bench_inference(model, args.repeats, sizes, set_threads=not args.default_threads)
    how = ("torch's default threads in the process, " + f"{torch.get_num_threads()} now; the model's setting: "
           f"threads={getattr(model, 'threads', 'n/a (torch default)')}" if args.default_threads
           else "one CPU core (torch.set_num_threads(1))")
    print(f"## Inference, {how}, median of repeats\n")
    print("| batch | predict() [ms] | lean float32 path [ms] | predict per query [us] | GFLOP | "
          "lean GFLOP/s |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['batch']} | {r['predict_ms']:.3f} | {r['lean_ms']:.3f} | {r['us_per_query']:.2f} | "
              f"{r['gflop']:.3f} | {r['gflops_lean']:.1f} |")
    ds = meta["dataset"]
    print(f"\n## Accuracy on held-out OCP solutions ({meta['metrics']['network']['n']} trajectories from "
          f"test shards never used in training)\n")
    print(f"training data: {ds['kept']} kept solutions of {ds['solves']} solves ({ds['shards']} shards), "
          f"{ds['mirrored_train_copies']} mirrored training copies, training count (real + mirrored / 2) "
          f"{ds['effective_count']:.0f} (mirrored count half); sha256 {ds['sha256'][:16]}\n")
    print("errors over all (trajectory, step) points; position [m], heading [rad], velocity [m/s], "
          "steering [rad]\n")
    print("| method | pos mean | pos p95 | pos max | head mean | head p95 | v mean | v p95 | "
          "delta mean | delta p95 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    names = dict(network="MP-RBFN (this model)", hermite="Hermite baseline alone",
                 quintic="quintic x(t), y(t) (Frenetix-style)",
                 quartic="quartic s(t) + quintic y(x) (Frenetix-style)",
                 quintic_true_vf="quintic with the OCP's true terminal speed (oracle)")
    for k, label in names.items():
        print(f"| {label} | {_fmt_err(meta['metrics'][k])} |")
    print("\n### By initial speed v0\n")
    print("| v0 [m/s] | n | MP-RBFN pos mean | pos p95 | pos max | head mean | v mean | "
          "quintic pos mean | quintic pos p95 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for a, b in zip(meta["metrics"]["network_by_v0"], meta["metrics"]["quintic_by_v0"], strict=True):
        print(f"| {a['v0_lo']:.0f}-{a['v0_hi']:.0f} | {a['n']} | {a['position']['mean']:.3f} | "
              f"{a['position']['p95']:.3f} | {a['position']['max']:.2f} | {a['heading']['mean']:.4f} | "
              f"{a['velocity']['mean']:.3f} | {b['position']['mean']:.3f} | {b['position']['p95']:.3f} |")
    res = dict(inference=rows, metrics=meta["metrics"], dataset=ds)
    if args.ocp:
        o = bench_ocp(args.ocp)
        res["ocp"] = o
        print(f"\n## OCP solves ({args.ocp} sampled boundary conditions, one process)\n")
        print("| solver | mean [ms] | converged [ms] | failed [ms] | success |")
        print("|---|---:|---:|---:|---:|")
        for s in ("fatrop", "ipopt"):
            r = o[s]
            fail = f"{r['ms_failed']:.1f}" if r["ms_failed"] is not None else "-"
            print(f"| {s} | {r['ms_mean']:.1f} | {r['ms_ok']:.1f} | {fail} | {r['success']:.3f} |")
        print(f"\nfatrop vs IPOPT: same status on {o['agree']['same_status']:.3f}, largest state difference "
              f"{o['agree']['max_state_diff']:.2e} over {o['agree']['both_ok']} problems both solved")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
