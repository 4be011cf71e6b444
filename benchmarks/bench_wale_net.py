"""Prediction time per step: WaleNet's own ``WaleNet.step`` against riskplan's adapter, same steps, same load.

Both predict every vehicle present at steps ``--first .. --first + --steps - 1`` of one scenario
(torch 1 thread); the two are interleaved step by step so that both see the same machine load.
The adapter's time includes building its inputs from the observed past (neighbour grid, scene
image) and the batched network pass of that step's vehicles; in a bench it runs once per
scenario for all steps (cached on disk), so a planner's run then pays only the cache load.

``--baseline FILE`` adds an older version of ``riskplan/scenario/wale_net.py`` (e.g. ``git show
REV:riskplan/scenario/wale_net.py > old.py``), interleaved too, so a change of the adapter is
measured before/after in one run; ``--pass-reps N`` also times N whole-window passes (all steps
in one batched ``compute``, as a bench's per-scenario preparation does) of the adapter and the
baseline, alternating.

Usage: python benchmarks/bench_wale_net.py [SCENARIO.xml] [--first 10] [--steps 10] [--baseline FILE]
       [--pass-reps 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "DEU_IV21-3_1_T-1.xml"))
    ap.add_argument("--first", type=int, default=10)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--baseline", default=None, help="an older wale_net.py to time against")
    ap.add_argument("--pass-reps", type=int, default=0, help="whole-window passes of adapter and baseline")
    args = ap.parse_args()
    import contextlib
    import io

    import torch
    from commonroad.common.file_reader import CommonRoadFileReader
    from prediction.main import WaleNet

    from benchmarks.machine import describe
    from riskplan.scenario.calibration import load_obstacles
    from riskplan.scenario.wale_net import WaleNetConfig, WaleNetPredictor, load_lane_boundaries

    torch.set_num_threads(1)
    sc, _ = CommonRoadFileReader(args.scenario).open()
    with contextlib.redirect_stdout(io.StringIO()):
        theirs = WaleNet(scenario=sc, verbose=False)
    ours = WaleNetPredictor(WaleNetConfig(cache=False, torch_threads=1))
    loaded = load_obstacles(args.scenario)
    bounds = load_lane_boundaries(args.scenario)
    ours.compute(loaded.obstacles, bounds, loaded.dt, steps=[args.first])  # load the network
    base = None
    if args.baseline:
        import importlib.util

        spec = importlib.util.spec_from_file_location("wale_net_baseline", args.baseline)
        old = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = old  # dataclasses look their module up
        spec.loader.exec_module(old)
        base = old.WaleNetPredictor(old.WaleNetConfig(cache=False, torch_threads=1))
        base.compute(loaded.obstacles, bounds, loaded.dt, steps=[args.first])
    t_theirs, t_ours, n_theirs, n_ours, t_base = [], [], [], [], []
    for k in range(args.first, args.first + args.steps):
        ids = [o.obstacle_id for o in sc.dynamic_obstacles
               if o.prediction.initial_time_step - 1 <= k < o.prediction.final_time_step]
        t0 = time.perf_counter()
        res = theirs.step(time_step=k, obstacle_id_list=list(ids), scenario=sc)
        t_theirs.append(time.perf_counter() - t0)
        n_theirs.append(len(res))
        t0 = time.perf_counter()
        table = ours.compute(loaded.obstacles, bounds, loaded.dt, steps=[k])
        t_ours.append(time.perf_counter() - t0)
        n_ours.append(len(table.step))
        if base is not None:
            t0 = time.perf_counter()
            base.compute(loaded.obstacles, bounds, loaded.dt, steps=[k])
            t_base.append(time.perf_counter() - t0)
    window = list(range(args.first, args.first + args.steps))
    p_ours, p_base, pairs = [], [], 0
    for _ in range(args.pass_reps):
        t0 = time.perf_counter()
        pairs = len(ours.compute(loaded.obstacles, bounds, loaded.dt, steps=window).step)
        p_ours.append(time.perf_counter() - t0)
        if base is not None:
            t0 = time.perf_counter()
            base.compute(loaded.obstacles, bounds, loaded.dt, steps=window)
            p_base.append(time.perf_counter() - t0)
    print(f"machine: {describe()}")
    print(f"scenario {Path(args.scenario).name}, steps {args.first}..{args.first + args.steps - 1}")
    print(f"WaleNet.step        median {1e3 * statistics.median(t_theirs):7.1f} ms/step, "
          f"{statistics.mean(n_theirs):.1f} vehicles/step")
    print(f"riskplan adapter    median {1e3 * statistics.median(t_ours):7.1f} ms/step, "
          f"{statistics.mean(n_ours):.1f} vehicles/step (WaleNet-predicted; others fall back)")
    if t_base:
        print(f"baseline adapter    median {1e3 * statistics.median(t_base):7.1f} ms/step ({args.baseline})")
    if p_ours:
        line = f"whole-window pass   adapter {1e3 * statistics.median(p_ours) / max(pairs, 1):6.1f} ms/vehicle-step"
        if p_base:
            line += f", baseline {1e3 * statistics.median(p_base) / max(pairs, 1):6.1f} ms/vehicle-step"
        print(f"{line} (median of {args.pass_reps} passes, {pairs} vehicle-steps each)")


if __name__ == "__main__":
    main()
