"""Validation loss of MP-RBFN checkpoints by initial-speed range (the training loss, on the fold).

Usage::

    .venv/bin/python benchmarks/val_by_speed.py --data /work/data/mprbfn MODEL.pt [MODEL.pt ...]
        [--edges 0,3.5,7,10.5,14,17.5,21,24.5,28]

The validation shards are those :func:`riskplan.primitives.train.split_masks` holds out for
validation (``i % 50 == 1``). Solutions are mirror-folded (``yf >= 0``) as in training, and the
loss is the training loss (:func:`riskplan.primitives.train.loss_weights`) of the full predicted
trajectory, so the figures compare directly with the per-network validation losses that
``riskplan train`` logs, whatever the checkpoint's speed bins are. Prints one markdown row per
checkpoint.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--edges", default="0,3.5,7,10.5,14,17.5,21,24.5,28",
                    help="v0 range edges [m/s], comma separated (the last range is open-ended)")
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()

    import numpy as np
    import torch

    from riskplan.primitives.dataset import load_dataset
    from riskplan.primitives.model import load_model
    from riskplan.primitives.train import TrainConfig, fold_solutions, loss_weights, split_masks

    try:
        edges = [float(x) for x in args.edges.split(",")]
    except ValueError:
        raise SystemExit(f"val_by_speed: --edges must be numbers separated by commas, got {args.edges!r}") from None
    missing = [m for m in args.models if not Path(m).is_file()]
    if missing:
        raise SystemExit(f"val_by_speed: no such checkpoint: {missing[0]}")
    try:
        data = load_dataset(args.data)
    except FileNotFoundError as exc:
        raise SystemExit(f"val_by_speed: {exc}") from None
    torch.set_num_threads(1)
    _, va, _ = split_masks(data.shard, TrainConfig())
    q, st = fold_solutions(data.q[va], data.states[va])
    w = loss_weights(st.shape[1]).double().numpy()
    v0 = q[:, 3]
    hi = edges[1:-1] + [np.inf]
    ranges = list(zip(edges[:-1], hi, strict=True))
    print(f"{len(q)} validation trajectories of {args.data}, folded\n")
    heads = [f"{a:g}-{b:g} m/s" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    print("| checkpoint | all | " + " | ".join(heads) + " |")
    print("|---|---:|" + "---:|" * len(ranges))
    for path in args.models:
        model = load_model(path)
        with torch.no_grad():
            pred = model.net(torch.tensor(q[:, 3:], dtype=torch.float32)).double().numpy()
        loss = (((pred - st) ** 2).reshape(len(st), -1) * w).sum(1)
        cells = [f"{loss[(v0 >= a) & (v0 < b)].mean():.4f}" for a, b in ranges]
        print(f"| {Path(path).name} | {loss.mean():.4f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
