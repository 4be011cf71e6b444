"""Generation statistics of an MP-RBFN data set directory (count, wall time, solves/s).

Usage::

    .venv/bin/python benchmarks/dataset_stats.py /work/data/mprbfn [--log /work/data/mprbfn/generate.log]

Wall time is measured from ``dataset.json`` (written when the run starts) to the newest shard
file; solves/s is the number of solves in finished shards over that wall time (so it includes
any other load on the machine). Per-solve CPU time is summed over the shards.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data")
    args = ap.parse_args()
    d = Path(args.data)
    files = sorted(d.glob("shard_[0-9]*.npz"))
    t0 = (d / "dataset.json").stat().st_mtime
    t1 = max(f.stat().st_mtime for f in files)
    solves = kept = 0
    cpu = 0.0
    xe = []
    solver_counts = np.zeros(2, int)
    status_counts = np.zeros(4, int)
    for f in files:
        with np.load(f) as z:
            st = z["status"]
            solves += len(st)
            kept += int((st == 0).sum())
            cpu += float(z["cpu_s"])
            xe.append(z["xcheck_err"])
            status_counts += np.bincount(st, minlength=4)[:4]
            solver_counts += np.bincount(z["solver"][st == 0], minlength=2)[:2]
    xe = np.concatenate(xe)
    wall = t1 - t0
    out = dict(shards=len(files), solves=solves, kept=kept, success_rate=kept / solves,
               status_counts=dict(ok=int(status_counts[0]), solver_failed=int(status_counts[1]),
                                  recheck_failed=int(status_counts[2]), exception=int(status_counts[3])),
               kept_by_solver=dict(fatrop=int(solver_counts[0]), ipopt=int(solver_counts[1])),
               wall_s=wall, solves_per_s=solves / wall, kept_per_s=kept / wall,
               cpu_s_per_solve=cpu / solves,
               xcheck=dict(n=int(len(xe)), max=float(xe.max()), p99=float(np.percentile(xe, 99)),
                           above_1e_3=int((xe > 1e-3).sum()), not_converged_ipopt=int(np.isinf(xe).sum())),
               meta=json.loads((d / "dataset.json").read_text())["ocp"])
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
