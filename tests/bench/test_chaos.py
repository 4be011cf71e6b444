"""Chaos: ``bench`` and ``dataset generate`` whose main process and workers are killed with SIGKILL at
random moments, resumed until done: no lost or doubled rows / shards, no orphan process, the same
results as an uninterrupted run."""

from __future__ import annotations

import csv
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("DEU_IV21-3_1_T-1.xml", "BEL_Antwerp-30_1_T-1.xml", "ZAM_Augmentation-1_1_T-1.xml")
DETERMINISTIC = ("scenario", "planner", "predictor", "replan_every", "outcome", "detail", "steps", "feasible",
                 "plan_calls", "min_obstacle_distance", "obstacle_cost", "steering_rate", "long_jerk", "fallbacks",
                 "config_hash")


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def _assert_no_orphans(pgid: int, within: float = 15.0) -> None:
    """Everything the killed run started (its process group) is gone within ``within`` seconds."""
    end = time.monotonic() + within
    while _group_alive(pgid) and time.monotonic() < end:
        time.sleep(0.1)
    if _group_alive(pgid):
        os.killpg(pgid, signal.SIGKILL)
        pytest.fail("a worker outlived the killed main process")


def _chaos(cmd: list[str], rng: random.Random, done, rounds: int = 6) -> int:
    """Run ``cmd`` repeatedly: round 0 kills the main process, round 1 one worker and then the main
    process, each at a random moment; later rounds run to the end (``done()`` decides). Returns the
    number of rounds."""
    for r in range(rounds):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                                env=_env(), cwd=ROOT)
        if r < 2:
            end = time.monotonic() + 60
            while time.monotonic() < end and proc.poll() is None and not any(map(_is_worker, _children(proc.pid))):
                time.sleep(0.05)
            time.sleep(rng.uniform(0.5, 4.0))
            if r == 1 and proc.poll() is None:
                workers = [p for p in _children(proc.pid) if _is_worker(p)]
                if workers:
                    os.kill(rng.choice(workers), signal.SIGKILL)
                time.sleep(rng.uniform(0.5, 3.0))
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            _assert_no_orphans(proc.pid)
            continue
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err.decode()
        _assert_no_orphans(proc.pid)
        if done():
            return r + 1
    pytest.fail(f"not done after {rounds} rounds")


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_bench_killed_at_random_moments_resumes_to_the_uninterrupted_result(tmp_path, smoke_files):
    from riskplan.bench import BenchConfig, run_bench

    scen = tmp_path / "scen"
    scen.mkdir()
    for f in smoke_files:
        if f.name in SCENARIOS:
            shutil.copy(f, scen / f.name)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "riskplan.cli", "bench", "--scenarios", str(scen), "--planners", "follow",
           "--workers", "2", "--out", str(out), "--no-progress", "--no-feasibility", "--retry-errors"]

    def done():
        rows = _rows(out / "results.csv")
        return len(rows) == len(SCENARIOS) and not any(r["outcome"] in ("error", "timeout") for r in rows)

    _chaos(cmd, random.Random(int(os.environ.get("RISKPLAN_CHAOS_SEED", "16"))), done)
    rows = _rows(out / "results.csv")
    keys = [r["scenario"] for r in rows]
    assert sorted(keys) == sorted(s[:-4] for s in SCENARIOS)  # none lost, none doubled
    ref_out = tmp_path / "ref"
    run_bench(BenchConfig(scenarios=str(scen), out=str(ref_out), planners=("follow",), workers=0, progress=False,
                          check_feasibility=False))
    ref = {r["scenario"]: r for r in _rows(ref_out / "results.csv")}
    for r in rows:
        assert {c: r[c] for c in DETERMINISTIC} == {c: ref[r["scenario"]][c] for c in DETERMINISTIC}


def test_dataset_generate_killed_at_random_moments_resumes_to_the_uninterrupted_data(tmp_path):
    from riskplan.primitives.dataset import generate, load_dataset, shard_files

    out = tmp_path / "ds"
    n_shards = 8
    cmd = [sys.executable, "-m", "riskplan.cli", "dataset", "generate", "--out", str(out), "--count",
           str(2 * n_shards), "--shard-size", "2", "--workers", "2", "--seed", "1", "--xcheck", "0", "--no-progress"]

    def done():
        return len(shard_files(out)) == n_shards

    _chaos(cmd, random.Random(int(os.environ.get("RISKPLAN_CHAOS_SEED", "16")) + 1), done)
    assert not list(out.glob(".shard_*"))
    ref_out = tmp_path / "ref"
    generate(ref_out, 2 * n_shards, workers=1, shard_size=2, base_seed=1, xcheck_fraction=0.0, progress=False)
    got, ref = load_dataset(out), load_dataset(ref_out)
    assert got.stats["solves"] == ref.stats["solves"] == 2 * n_shards
    np.testing.assert_array_equal(got.shard, ref.shard)
    np.testing.assert_array_equal(got.q, ref.q)
    np.testing.assert_allclose(got.states, ref.states, atol=1e-9)
