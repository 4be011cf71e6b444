"""Ablation of the MP-RBFN layout: one network vs the mirror fold vs fold + speed bins (ridge only).

Usage::

    .venv/bin/python benchmarks/ablate_mprbfn.py --data /work/data/mprbfn [--kernels 2048 --rank 64]

For each layout the kernels are initialised and the output layer solved by ridge regression
(``riskplan train --minutes 0``: no AdamW, so the layouts are compared at equal training effort),
then scored on the held-out test shards. Writes ``benchmarks/results/mprbfn_ablation.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import time
from pathlib import Path

LAYOUTS = {
    "one network, mirror images added (paper layout)": (False, ()),
    "mirror fold": (True, ()),
    "mirror fold + 4 speed bins": (True, (7.0, 14.0, 21.0)),
    "mirror fold + 8 speed bins": (True, (3.5, 7.0, 10.5, 14.0, 17.5, 21.0, 24.5)),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--kernels", type=int, default=2048)
    ap.add_argument("--rank", type=int, default=64)
    ap.add_argument("--max-shards", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "mprbfn_ablation.md")
    args = ap.parse_args()

    from riskplan.primitives.dataset import load_dataset
    from riskplan.primitives.network import NetworkConfig
    from riskplan.primitives.piecewise import PiecewiseConfig
    from riskplan.primitives.train import TrainConfig, evaluate, split_masks, train_model, train_piecewise

    try:
        data = load_dataset(args.data, max_shards=args.max_shards)
    except FileNotFoundError as exc:
        raise SystemExit(f"ablate_mprbfn: {exc}") from None
    cfg = TrainConfig(minutes=0.0, epochs=0)
    net_cfg = NetworkConfig(n_kernels=args.kernels, rank=args.rank)
    _, _, te = split_masks(data.shard, cfg)
    rows = []
    for name, (fold, edges) in LAYOUTS.items():
        t0 = time.perf_counter()
        if not fold and not edges:
            net, info = train_model(data.q, data.states, data.shard, cfg, net_cfg, log=None, progress=False)
        else:
            net, info = train_piecewise(data.q, data.states, data.shard, cfg, net_cfg,
                                        PiecewiseConfig(fold=fold, v0_edges=edges), log=None, progress=False)
        m = evaluate(net.eval(), data.q[te], data.states[te])["network"]["position"]
        rows.append(f"| {name} | {info['n_train']} | {info['loss_ridge_val']:.4f} | {m['mean']:.4f} | "
                    f"{m['p95']:.4f} | {time.perf_counter() - t0:.0f} |")
        print(rows[-1], flush=True)
    date = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    text = "\n".join([
        "## MP-RBFN layout ablation (ridge only)",
        "",
        f"Command: `.venv/bin/python benchmarks/ablate_mprbfn.py --data {args.data} --kernels {args.kernels} "
        f"--rank {args.rank}`; {date}; data set {data.stats['shards']} shards, {len(data)} kept solutions "
        f"(sha256 {data.sha256[:16]}); {int(te.sum())} held-out test solutions.",
        "",
        f"Every layout: K = {args.kernels} kernels per network, rank {args.rank}, kernels initialised and "
        "the output layer solved by ridge regression, no AdamW. Every query passes through one network, "
        "so all layouts cost the same per query.",
        "",
        "| layout | training samples | val loss (ridge) | test position mean [m] | p95 [m] | time [s] |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
