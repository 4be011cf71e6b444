"""The two exact pair loops side by side on every bench_risk distribution (one CPU, interleaved).

    .venv/bin/python benchmarks/bench_risk_loops.py

``METHOD_EXACT`` (pair by pair) and ``METHOD_BATCHED`` (quadratures binned across pairs) on the
planning batch (pruned and, with 200 candidates, unpruned), near pairs of two uncertainty ranges and
the wide-uncertainty batch: thread CPU time, median of 7 interleaved calls each, and the largest
difference between the two. :mod:`riskplan.risk.loop_choice` picks the default from such figures.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_risk import near_scene, planning_scene, wide_scene  # noqa: E402
from machine import describe  # noqa: E402

from riskplan.risk import loop_choice  # noqa: E402
from riskplan.risk.exact import _rectangle_tables, _run  # noqa: E402
from riskplan.risk.kernel import METHOD_BATCHED, METHOD_EXACT  # noqa: E402


def main() -> None:
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    except (AttributeError, OSError):
        pass
    print(f"Machine: {describe()}; default loop here: {loop_choice.REASON}\n")
    print("| batch | pair by pair [ms] | batched [ms] | batched / pair | max difference |")
    print("|---|---:|---:|---:|---:|")
    scenes = {"planning 2000 x 30 x 10, pruned": (planning_scene(), True),
              "planning 200 x 30 x 10, every pair": (planning_scene(c=200), False),
              "near pairs, sigma 0.3-1.5 m": (near_scene(), True),
              "near pairs, sigma 0.05-0.2 m": (near_scene(sig_lo=0.05, sig_hi=0.2), True),
              "wide, sigma 0.5-1.5 m each": (wide_scene(), True)}
    for name, (scene, prune) in scenes.items():
        ego, obs = _rectangle_tables(*scene, False)
        fns = {m: (lambda m=m, e=ego, o=obs, p=prune: _run(m, e, o, p, 1e-12, 1))
               for m in (METHOD_EXACT, METHOD_BATCHED)}
        out = {m: f() for m, f in fns.items()}  # warm-up (compile / cache load)
        times: dict[int, list[float]] = {m: [] for m in fns}
        for i in range(7):
            for m in (list(fns) if i % 2 == 0 else list(fns)[::-1]):
                c0 = time.thread_time()
                fns[m]()
                times[m].append(time.thread_time() - c0)
        a, b = (float(np.median(times[m])) for m in (METHOD_EXACT, METHOD_BATCHED))
        d = float(np.abs(out[METHOD_EXACT] - out[METHOD_BATCHED]).max())
        print(f"| {name} | {1e3 * a:.1f} | {1e3 * b:.1f} | {b / a:.2f} | {d:.1e} |", flush=True)


if __name__ == "__main__":
    main()
