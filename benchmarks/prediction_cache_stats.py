"""Prediction cost per scenario step, read from the prediction cache that ``riskplan predict`` wrote.

Each cache file holds one scenario's predictions of every (vehicle, step) pair, the number of
recorded steps and the seconds its computation took (``compute_s``). This script prints, over the
files of a cache folder, the cost per (vehicle, step) pair and per scenario step (all vehicles of
one step), as medians and percentiles over scenarios, and the totals.

Usage::

    python benchmarks/prediction_cache_stats.py [CACHE_DIR]

``CACHE_DIR`` defaults to ``$RISKPLAN_PREDICTION_CACHE`` or ``~/.cache/riskplan/predictions``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from riskplan.scenario.wale_net import default_cache_dir


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cache", nargs="?", default=default_cache_dir(), help="prediction cache folder")
    args = ap.parse_args(argv)
    files = sorted(Path(args.cache).glob("*.npz"))
    if not files:
        print(f"prediction_cache_stats: no .npz files in {args.cache}", file=sys.stderr)
        return 2
    pairs, steps, secs = [], [], []
    for f in files:
        with np.load(f, allow_pickle=False) as z:
            pairs.append(int(z["step"].shape[0]))
            steps.append(int(z["steps"]))
            secs.append(float(z["compute_s"]))
    pairs_a, steps_a, secs_a = np.array(pairs), np.array(steps), np.array(secs)
    has = pairs_a > 0
    per_pair = 1e3 * secs_a[has] / pairs_a[has]
    per_step = 1e3 * secs_a / np.maximum(steps_a, 1)
    veh_per_step = pairs_a / np.maximum(steps_a, 1)
    q = (50, 95, 100)
    print(f"{len(files)} scenarios, {pairs_a.sum()} (vehicle, step) pairs, {steps_a.sum()} scenario steps, "
          f"{secs_a.sum():.1f} s computing")
    print(f"overall: {1e3 * secs_a.sum() / max(pairs_a.sum(), 1):.2f} ms per pair, "
          f"{1e3 * secs_a.sum() / max(steps_a.sum(), 1):.1f} ms per scenario step")
    print("per scenario (median / p95 / max):")
    print("  ms per pair           " + " / ".join(f"{v:.2f}" for v in np.percentile(per_pair, q)))
    print("  ms per scenario step  " + " / ".join(f"{v:.1f}" for v in np.percentile(per_step, q)))
    print("  vehicles per step     " + " / ".join(f"{v:.1f}" for v in np.percentile(veh_per_step, q)))
    print("  s per scenario        " + " / ".join(f"{v:.1f}" for v in np.percentile(secs_a, q)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
