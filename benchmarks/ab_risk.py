"""In-process A/B of the exact risk kernel on the wide-uncertainty batch: another checkout's kernel,
this one's and the numpy closed form, interleaved call by call (one CPU).

Run:  .venv/bin/python benchmarks/ab_risk.py --base /path/to/other/checkout [--rounds 11]

On a machine whose speed drifts from minute to minute, runs of bench_risk.py one after the other
compare different minutes. Here the three functions alternate within one process (the order
reversed every round), so each round's three times share the machine's state. ``riskplan/risk`` of
the other checkout is copied into a temporary package ``riskbase`` (it imports nothing from the
rest of riskplan but ``riskplan.sincos``, taken from this checkout). Prints min and median thread
time per function and the ratios.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the other checkout (its riskplan/risk is used)")
    ap.add_argument("--rounds", type=int, default=11)
    args = ap.parse_args()
    src = args.base / "riskplan" / "risk"
    if not (src / "exact.py").is_file():
        print(f"ab_risk: error: {src} is not a riskplan/risk directory", file=sys.stderr)
        raise SystemExit(2)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    except (AttributeError, OSError):
        pass
    tmp = Path(tempfile.mkdtemp(prefix="ab_risk_"))
    try:
        shutil.copytree(src, tmp / "riskbase", ignore=shutil.ignore_patterns("__pycache__"))
        sys.path.insert(0, str(tmp))
        base = importlib.import_module("riskbase")
        from bench_risk import numpy_closed_form, wide_scene

        from riskplan import risk as new

        wsc = wide_scene()
        fns = {
            "base": lambda: base.collision_probability(*wsc, validate=False),
            "this": lambda: new.collision_probability(*wsc, validate=False),
            "numpy": lambda: numpy_closed_form(*wsc),
        }
        ref = {k: f() for k, f in fns.items()}          # warm-up (numba compile / cache load)
        print(f"max |this - base| = {np.abs(ref['this'] - ref['base']).max():.2e}")
        times: dict[str, list[float]] = {k: [] for k in fns}
        names = list(fns)
        for i in range(args.rounds):
            for k in names if i % 2 == 0 else names[::-1]:
                c0 = time.thread_time()
                fns[k]()
                times[k].append(time.thread_time() - c0)
        med = {k: float(np.median(v)) for k, v in times.items()}
        for k, v in times.items():
            print(f"{k:6s} min {1e3 * min(v):6.1f} ms  median {1e3 * med[k]:6.1f} ms")
        n = ref["this"].size
        print(f"this: {n / med['this']:.3g} pairs/s, {med['numpy'] / med['this']:.2f}x numpy (medians); "
              f"base: {n / med['base']:.3g} pairs/s, {med['numpy'] / med['base']:.2f}x numpy")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
