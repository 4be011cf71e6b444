"""The Ray backend: the same runner on a local two-worker Ray started by the test."""

from __future__ import annotations

import csv
import shutil

import pytest

from riskplan.bench import BenchConfig, run_bench

ray = pytest.importorskip("ray")


def test_ray_two_workers_two_smoke_scenarios(tmp_path, smoke_files):
    scen = tmp_path / "scen"
    scen.mkdir()
    for f in smoke_files:
        if f.name in ("DEU_IV21-3_1_T-1.xml", "BEL_Antwerp-30_1_T-1.xml"):
            shutil.copy(f, scen / f.name)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        out = tmp_path / "out"
        summary = run_bench(BenchConfig(scenarios=str(scen), out=str(out), planners=("follow",),
                                        ray_address="local", progress=False, check_feasibility=False))
        assert ray.is_initialized()  # the runner leaves a Ray it did not start running
    finally:
        ray.shutdown()
    assert summary.ran == 2 and summary.failures == 0
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["scenario"] for r in rows) == ["BEL_Antwerp-30_1_T-1", "DEU_IV21-3_1_T-1"]
    assert all(r["outcome"] in ("success", "collision", "time_limit") for r in rows)
    assert len({r["worker"] for r in rows}) >= 1
