"""The benchmark runner: resume, broken scenario files, crashing planners, timeouts, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import shutil
import time

import pytest

from riskplan.bench import BenchConfig, ResultsTable, run_bench
from riskplan.bench.table import COLUMNS
from riskplan.cli import main
from riskplan.planning.registry import register

FAST = "DEU_IV21-3_1_T-1.xml"  # a short smoke scenario (35 steps)
OTHER = "BEL_Antwerp-30_1_T-1.xml"


class _CrashOnPlan:
    name = "test-crash-plan"

    def reset(self, scenario):
        pass

    def plan(self, obs):
        raise RuntimeError("boom in plan")


class _Sleeper:
    name = "test-sleep"

    def reset(self, scenario):
        pass

    def plan(self, obs):
        time.sleep(30)


class _Dies:
    """Kills its worker process, as a crash in native code would."""

    name = "test-die"

    def reset(self, scenario):
        pass

    def plan(self, obs):
        import os

        os._exit(3)


class _Deaf:
    """Sleeps deaf to SIGALRM, like native code that never returns to Python."""

    name = "test-deaf"

    def reset(self, scenario):
        pass

    def plan(self, obs):
        import signal

        signal.signal(signal.SIGALRM, signal.SIG_IGN)
        time.sleep(60)


def _crash_on_build():
    raise RuntimeError("boom in build")


register("test-crash-plan", _CrashOnPlan)
register("test-crash-build", _crash_on_build)
register("test-sleep", _Sleeper)
register("test-die", _Dies)
register("test-deaf", _Deaf)


@pytest.fixture
def scen_dir(tmp_path, smoke_files):
    d = tmp_path / "scen"
    d.mkdir()
    for f in smoke_files:
        if f.name in (FAST, OTHER):
            shutil.copy(f, d / f.name)
    return d


def _rows(out):
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_broken_file_and_crashing_planners_become_rows_and_the_batch_goes_on(tmp_path, scen_dir):
    (scen_dir / "AAA_Broken-1_1_T-1.xml").write_text("<commonRoad><this is not xml")
    out = tmp_path / "out"
    cfg = BenchConfig(scenarios=str(scen_dir), out=str(out), planners=("test-crash-plan", "test-crash-build"),
                      workers=1, progress=False, list_file=None, start_method="fork")
    summary = run_bench(cfg)
    assert summary.total == 6 and summary.ran == 6
    rows = _rows(out)
    assert len(rows) == 6 and list(rows[0]) == list(COLUMNS)
    by = {(r["scenario"], r["planner"]): r for r in rows}
    broken = by[("AAA_Broken-1_1_T-1", "test-crash-plan")]
    assert broken["outcome"] == "invalid" and broken["detail"].startswith("scenario:")
    crash = by[(FAST[:-4], "test-crash-plan")]
    assert crash["outcome"] == "invalid" and "boom in plan" in crash["detail"]
    build = by[(FAST[:-4], "test-crash-build")]
    assert build["outcome"] == "error" and "boom in build" in build["detail"]
    assert all(r["version"] and r["config_hash"] and r["wall_s"] for r in rows)
    assert (out / "config.json").is_file()


def test_resume_skips_finished_jobs_drops_a_partial_line_and_never_duplicates(tmp_path, scen_dir):
    out = tmp_path / "out"
    table = ResultsTable(out)
    # a previous run finished (OTHER, follow) and was killed while writing the next row
    table.append({"scenario": OTHER[:-4], "planner": "follow", "predictor": "ground-truth", "replan_every": 1,
                  "outcome": "success", "detail": "pre-written", "steps": 3})
    with open(table.path, "a") as fh:
        fh.write(f"{FAST[:-4]},follow,ground-truth,1,succ")
    cfg = BenchConfig(scenarios=str(scen_dir), out=str(out), planners=("follow", "test-crash-plan"), workers=0,
                      progress=False)
    first = run_bench(cfg)
    assert first.total == 4 and first.skipped == 1 and first.ran == 3
    rows = _rows(out)
    keys = [(r["scenario"], r["planner"]) for r in rows]
    assert len(keys) == len(set(keys)) == 4
    assert next(r for r in rows if r["scenario"] == OTHER[:-4] and r["planner"] == "follow")["detail"] == "pre-written"
    fast = next(r for r in rows if r["scenario"] == FAST[:-4] and r["planner"] == "follow")
    assert fast["outcome"] in ("success", "collision", "time_limit") and int(fast["steps"]) > 0
    again = run_bench(cfg)  # the same command again: nothing to do
    assert again.ran == 0 and again.skipped == 4 and len(_rows(out)) == 4


def test_a_dying_worker_process_becomes_an_error_row_and_the_pool_recovers(tmp_path, scen_dir):
    out = tmp_path / "out"
    cfg = BenchConfig(scenarios=str(scen_dir), out=str(out), planners=("test-die", "test-crash-plan"), workers=1,
                      limit=1, progress=False, start_method="fork")
    summary = run_bench(cfg)
    assert summary.ran == 2
    by = {r["planner"]: r for r in _rows(out)}
    assert by["test-die"]["outcome"] == "error" and "worker" in by["test-die"]["detail"]
    assert by["test-crash-plan"]["outcome"] == "invalid"


def test_a_job_past_its_timeout_becomes_a_timeout_row(tmp_path, scen_dir):
    out = tmp_path / "out"
    cfg = BenchConfig(scenarios=str(scen_dir), out=str(out), planners=("test-sleep",), workers=0, timeout_s=4.0,
                      limit=1, progress=False)  # 4 s: room to load the scenario on a loaded machine
    run_bench(cfg)
    (row,) = _rows(out)
    assert row["outcome"] == "timeout" and "4 s" in row["detail"], row
    # --retry-errors runs it again and replaces its row instead of adding one
    run_bench(dataclasses.replace(cfg, retry_errors=True))
    assert len(_rows(out)) == 1


def test_a_job_deaf_to_its_timeout_is_killed_with_its_worker(tmp_path, scen_dir):
    out = tmp_path / "out"
    cfg = BenchConfig(scenarios=str(scen_dir), out=str(out), planners=("test-deaf", "test-crash-plan"), workers=1,
                      timeout_s=6.0, kill_grace_s=1.0, limit=1, progress=False,  # 6 s: room to load
                      start_method="fork")
    run_bench(cfg)
    by = {r["planner"]: r for r in _rows(out)}
    assert by["test-deaf"]["outcome"] == "timeout" and "killed" in by["test-deaf"]["detail"]
    assert by["test-crash-plan"]["outcome"] == "invalid"


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, scen_dir, capsys):
    cases = [["--scenarios", str(tmp_path / "nope"), "--planners", "follow"],
             ["--scenarios", str(scen_dir), "--planners", "no-such-planner"],
             ["--scenarios", str(scen_dir), "--planners", "follow", "--predictor", "psychic"],
             ["--scenarios", str(scen_dir), "--list", str(tmp_path / "missing.txt"), "--planners", "follow"]]
    for extra in cases:
        code = main(["bench", *extra, "--out", str(tmp_path / "o"), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and err.startswith("riskplan bench: error:"), err


def test_cli_list_file_and_replan_default(tmp_path, scen_dir, capsys):
    lst = tmp_path / "list.txt"
    lst.write_text(f"# one scenario\n{FAST[:-4]}\n")
    out = tmp_path / "out"
    code = main(["bench", "--scenarios", str(scen_dir), "--list", str(lst), "--planners", "test-crash-plan,frenetix",
                 "--workers", "0", "--out", str(out), "--no-progress", "--no-feasibility"])
    assert code == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "jobs/hour" in printed
    rows = {r["planner"]: r for r in _rows(out)}
    assert set(rows) == {"test-crash-plan", "frenetix"}
    # one default period (every step) for every planner, Frenetix included
    assert rows["frenetix"]["replan_every"] == "1" and rows["test-crash-plan"]["replan_every"] == "1"
    assert rows["frenetix"]["outcome"] in ("success", "collision", "time_limit"), rows["frenetix"]["detail"]


def test_cli_replan_every_zero_is_one_line(tmp_path, scen_dir, capsys):
    for cmd in (["bench", "--scenarios", str(scen_dir), "--planners", "follow", "--out", str(tmp_path / "o"),
                 "--replan-every", "0", "--no-progress"], ["run", "--replan-every", "0"]):
        code = main(cmd)
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "--replan-every must be >= 1" in err, err
        assert "replan_every" not in err and "SimConfig" not in err


def _start_bench_until_first_row(tmp_path, scen_dir):
    """Start ``riskplan bench`` (follow, frenetix; one worker) in a session of its own and wait until
    its first row is written; returns (process, command, output folder)."""
    import subprocess
    import sys

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "riskplan.cli", "bench", "--scenarios", str(scen_dir), "--planners",
           "follow,frenetix", "--workers", "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    table = out / "results.csv"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and (not table.is_file() or len(table.read_text().splitlines()) < 2):
        time.sleep(0.2)
    return proc, cmd, out


@pytest.mark.slow
def test_killed_run_resumes_without_duplicates(tmp_path, scen_dir):
    import os
    import signal
    import subprocess

    proc, cmd, out = _start_bench_until_first_row(tmp_path, scen_dir)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its worker, mid-job
    proc.wait()
    done = len(_rows(out))
    assert 1 <= done < 4
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
    keys = [(r["scenario"], r["planner"]) for r in _rows(out)]
    assert len(keys) == len(set(keys)) == 4


def test_sigterm_stops_the_workers_and_the_run_resumes(tmp_path, scen_dir):
    """SIGTERM to the runner alone (as a scheduler sends it): it exits 130 and no worker outlives it."""
    import os
    import signal
    import subprocess

    proc, cmd, out = _start_bench_until_first_row(tmp_path, scen_dir)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 130
    deadline = time.monotonic() + 20
    alive = True
    while alive and time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)        # anyone left in the run's process group?
            time.sleep(0.2)
        except ProcessLookupError:
            alive = False
    if alive:
        os.killpg(proc.pid, signal.SIGKILL)
    assert not alive, "a worker process outlived the terminated runner"
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
    keys = [(r["scenario"], r["planner"]) for r in _rows(out)]
    assert len(keys) == len(set(keys)) == 4


def test_a_list_keeps_its_order_and_limit_takes_its_first_files(tmp_path):
    from riskplan.bench import discover_scenarios

    folder = tmp_path / "scen"
    folder.mkdir()
    for name in ("A.xml", "B.xml", "C.xml"):
        (folder / name).write_text("<commonRoad/>")
    lst = tmp_path / "list.txt"
    lst.write_text("C\n# comment\nA.xml\nC\nB\n")
    assert [p.name for p in discover_scenarios(folder, lst)] == ["C.xml", "A.xml", "B.xml"]
    assert [p.name for p in discover_scenarios(folder, lst, limit=2)] == ["C.xml", "A.xml"]
    assert [p.name for p in discover_scenarios(folder)] == ["A.xml", "B.xml", "C.xml"]


def test_group_jobs_keeps_order_and_splits_at_a_new_scenario_settings_or_size():
    from riskplan.bench.jobs import Job, group_jobs

    a, b = "/x/A.xml", "/x/B.xml"
    jobs = [Job(a, "p"), Job(a, "q"), Job(b, "p"), Job(b, "q", settings="sim: {}"), Job(a, "r")]
    groups = group_jobs(jobs)
    assert [[j.planner for j in g] for g in groups] == [["p", "q"], ["p"], ["q"], ["r"]]
    assert [j for g in groups for j in g] == jobs
    assert [len(g) for g in group_jobs(jobs[:2] * 3, size=4)] == [4, 2]
    assert group_jobs([]) == []


# what a run computes (timings, the worker and the clock aside)
_SAME = ("outcome", "detail", "steps", "feasible", "feasibility_detail", "plan_calls", "min_obstacle_distance",
         "obstacle_cost", "steering_rate", "long_jerk", "fallbacks", "at_fault", "cr_valid", "cr_detail", "cr_cost")


def test_a_scenario_loaded_once_for_its_planners_gives_the_rows_of_separate_loads(smoke_files, monkeypatch):
    """run_group shares one loaded scenario among the planners: each row equals run_job's (its own load),
    and the file is read once."""
    import riskplan.scenario as scenario_module
    from riskplan.bench.execute import run_group, run_job
    from riskplan.bench.jobs import Job

    path = str(next(f for f in smoke_files if f.name == FAST))
    jobs = tuple(Job(path, p, timeout_s=300.0) for p in ("hybrid", "mpc-only", "hybrid"))
    alone = [run_job(j) for j in jobs]
    loads = []
    real = scenario_module.load_scenario
    monkeypatch.setattr(scenario_module, "load_scenario", lambda *a, **k: loads.append(a[0]) or real(*a, **k))
    grouped = run_group(jobs)
    assert loads == [path]
    assert [r["planner"] for r in grouped] == ["hybrid", "mpc-only", "hybrid"]
    for one, shared in zip(alone, grouped, strict=True):
        assert one["outcome"] in ("success", "collision", "time_limit"), one
        assert {c: one.get(c) for c in _SAME} == {c: shared.get(c) for c in _SAME}
    # the load's time is shared: every row carries part of it
    assert all(r["wall_s"] > 0 for r in grouped)


def test_a_group_whose_scenario_fails_to_load_gives_every_planner_the_reason(tmp_path):
    from riskplan.bench.execute import run_group
    from riskplan.bench.jobs import Job

    bad = tmp_path / "AAA_Broken-1_1_T-1.xml"
    bad.write_text("<commonRoad><this is not xml")
    rows = run_group((Job(str(bad), "hybrid"), Job(str(bad), "mpc-only")))
    assert [r["planner"] for r in rows] == ["hybrid", "mpc-only"]
    assert all(r["outcome"] == "invalid" and r["detail"].startswith("scenario:") for r in rows)
    with pytest.raises(ValueError, match="one scenario file"):
        run_group((Job(str(bad), "hybrid"), Job(str(tmp_path / "other.xml"), "hybrid")))
