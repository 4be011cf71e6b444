"""Assemble BENCHMARKS.md from the sections the benchmarks write into benchmarks/results/.

    .venv/bin/python benchmarks/assemble.py

Every section carries its own command, machine and date; this script only concatenates them
(in the order below) under a short index, so BENCHMARKS.md never holds a figure that no command
produced.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = [
    ("summary.md", "Summary"),
    ("session27.md", "2026-12-25 (session 27): item 1 under WaleNet, compilation out of the timed cycles, the risk "
                     "loop by instruction set (issue 14)"),
    ("session26.md", "2026-12-25 (session 26): the exact risk at 5x numpy, what kept the kernel slow "
                     "(issue 14, item 3)"),
    ("session25.md", "2026-12-25 (session 25): the exact risk's quadratures batched across pairs (issue 14, item 3)"),
    ("session24.md", "2026-12-25 (session 24): inference on oneDNN, a vectorised baseline, the discounted risk as one "
                     "group maximum; dev-600 x 4 in 50 min (issue 14)"),
    ("session23.md", "2026-12-24 (session 23): far obstacles left out, >= 800 candidates per cycle, a warm goal grid "
                     "(issue 14); dev-600 under constant velocity"),
    ("session22.md", "2026-12-24 (session 22): the group maximum of the risk stage, a faster refinement (issue 14)"),
    ("session21.md", "2026-12-24 (session 21): the ablation table under WaleNet with today's hybrid (issue 13); "
                     "faster cos/sin, exp, inference and baseline (issue 14)"),
    ("session20.md", "2026-12-24 (session 20): the hybrid's fallback family tracks its primitives (issue 13); "
                     "dev-600 under three predictors"),
    ("session19.md", "2026-12-23 (session 19): benchmark throughput (issue 14, item 6): one load per scenario, "
                     "the dev-600 x 4 table in 42 min"),
    ("session17.md", "2026-12-22 (session 17): performance (issue 14): cost stage, refinement, data-set solves, "
                     "planning cycle; fallback ranking A/B"),
    ("session16.md", "2026-12-22 (session 16): dev-600 under ground truth complete, three predictors side by side, "
                     "risk-aware refinement A/B"),
    ("session14.md", "2026-12-22 (session 14): dev-600 under constant velocity complete, ground truth begun, "
                     "refined-vs-fallback A/B"),
    ("session13.md", "2026-12-22 (session 13): dev-600 under WaleNet complete, performance on a quiet machine"),
    ("session12.md", "2026-12-22: degraded mode ranked by the discounted collision probability (WaleNet)"),
    ("session10.md", "2026-12-21: dev-600 under WaleNet (four planners), prediction pass cost, goal timing fixed"),
    ("session9.md", "2026-12-18 (evening): four planners and ablations on dev-200, collision breakdown, WaleNet"),
    ("session8.md", "2026-12-18: benchmark throughput (feasibility check), dev-600 under constant velocity"),
    ("session7.md", "2026-12-16 evening: the hybrid after the safety changes, constant velocity"),
    ("session6.md", "2026-12-16: quick-50 under the calibrated constant-velocity predictor, one replanning period"),
    ("hybrid_safety.md", "Hybrid safety changes (risk-checked fallback, trajectory threshold, candidates, jerk)"),
    ("performance.md", "Performance: cost stage, collision probability on wide uncertainty, inference threads"),
    ("planner_timing.md", "Planning-cycle time (hybrid vs Frenetix's C++ core)"),
    ("closed_loop.md", "Closed loop on quick-50 and dev-600"),
    ("risk.md", "Collision probability"),
    ("primitives.md", "MP-RBFN: data set, accuracy, inference"),
    ("mprbfn_ablation.md", "MP-RBFN layout ablation (ridge only)"),
    ("bench.md", "Benchmark runner, Frenetix baseline and report"),
    ("commonroad.md", "CommonRoad's official verdict against the project's judge"),
    ("prediction.md", "Prediction: WaleNet adapter cost"),
    ("calibration.md", "Prediction calibration (ground truth, constant velocity, WaleNet)"),
]


def main() -> None:
    parts = ["# Benchmarks", "",
             "Figures measured on this project's machines (2 cores, no GPU), each with the command that",
             "produced it, the machine and the date. The machines are shared: times are medians, and",
             "comparisons are made within one run. Sections:", ""]
    present = [(f, t) for f, t in ORDER if (HERE / "results" / f).exists()]
    parts += [f"- {t} (`benchmarks/results/{f}`)" for f, t in present] + [""]
    for f, _ in present:
        parts += [(HERE / "results" / f).read_text().rstrip(), ""]
    (HERE.parent / "BENCHMARKS.md").write_text("\n".join(parts) + "\n")


if __name__ == "__main__":
    main()
