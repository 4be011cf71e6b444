"""Held-out accuracy of several MP-RBFN checkpoints on the same test shards of one data set.

Usage::

    .venv/bin/python benchmarks/compare_models.py --data /work/data/mprbfn MODEL.pt [MODEL.pt ...]

The test shards are those :func:`riskplan.primitives.train.split_masks` holds out (``i % 50 == 0``
by default), which no checkpoint trained by ``riskplan train`` on a prefix of this data set has
seen. Prints one markdown row per checkpoint: position mean / p95 / max [m], heading, velocity and
steering mean errors, over all (trajectory, step) points.
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()

    from riskplan.primitives.dataset import load_dataset
    from riskplan.primitives.model import error_summary, load_model
    from riskplan.primitives.train import TrainConfig, split_masks

    try:
        data = load_dataset(args.data)
    except FileNotFoundError as exc:
        raise SystemExit(f"compare_models: {exc}") from None
    _, _, te = split_masks(data.shard, TrainConfig())
    q, st = data.q[te], data.states[te]
    print(f"{int(te.sum())} test trajectories from {len(set(data.shard[te].tolist()))} held-out shards of "
          f"{args.data} ({data.stats['shards']} shards)\n")
    print("| checkpoint | sha256 | pos mean [m] | pos p95 [m] | pos max [m] | heading mean [rad] | "
          "v mean [m/s] | delta mean [rad] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for path in args.models:
        try:
            m = load_model(path)
        except (FileNotFoundError, ValueError) as exc:
            raise SystemExit(f"compare_models: {exc}") from None
        shards = m.meta.get("dataset", {}).get("shards")
        if shards is not None and shards > data.stats["shards"]:
            print(f"(warning: {path} was trained on {shards} shards, more than this data set has)")
        s = error_summary(m.predict(q, out_of_domain="ignore"), st)
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
        print(f"| {path} | {digest} | {s['position']['mean']:.4f} | {s['position']['p95']:.4f} | "
              f"{s['position']['max']:.3f} | {s['heading']['mean']:.5f} | {s['velocity']['mean']:.4f} | "
              f"{s['steering']['mean']:.5f} |")


if __name__ == "__main__":
    main()
