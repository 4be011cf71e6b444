"""Bench and report against hostile folders: unwritable --out, locks, foreign or binary results.csv."""

from __future__ import annotations

import json
import shutil

import pytest

from riskplan.bench.runner import LOCK_NAME
from riskplan.bench.table import COLUMNS, ResultsTable
from riskplan.cli import main
from riskplan.runtime import DirLock

FAST = "DEU_IV21-3_1_T-1.xml"


@pytest.fixture
def scen_dir(tmp_path, smoke_files):
    d = tmp_path / "scen"
    d.mkdir()
    shutil.copy(next(f for f in smoke_files if f.name == FAST), d / FAST)
    return d


def _bench(scen_dir, out, *extra):
    return main(["bench", "--scenarios", str(scen_dir), "--planners", "follow", "--workers", "0", "--out", str(out),
                 "--no-progress", "--no-feasibility", *extra])


def _one_line_exit_2(code, capsys, *needles):
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("riskplan "), err
    for n in needles:
        assert n in err, err
    return err


@pytest.mark.parametrize("out", ["/proc/riskplan-test/out", "/proc/self/status"])
def test_out_that_cannot_be_written_is_one_line_exit_2(scen_dir, capsys, out):
    _one_line_exit_2(_bench(scen_dir, out), capsys, out)


def test_out_that_is_a_file_is_one_line_exit_2(scen_dir, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    _one_line_exit_2(_bench(scen_dir, f), capsys, "is a file")


def test_a_results_csv_that_is_a_folder_is_one_line_exit_2(scen_dir, tmp_path, capsys):
    (tmp_path / "out" / "results.csv").mkdir(parents=True)
    _one_line_exit_2(_bench(scen_dir, tmp_path / "out"), capsys, "is not a file")


def test_a_second_bench_on_the_same_out_is_refused(scen_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with DirLock(out, LOCK_NAME):  # what a running bench holds
        _one_line_exit_2(_bench(scen_dir, out), capsys, "in use by another running process")
    assert not (out / "results.csv").exists() and not (out / "config.json").exists()


def test_a_stale_lock_is_taken_over_and_reported(scen_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text("999999\n")  # left by a killed run; its flock died with it
    assert _bench(scen_dir, out, "--replan-every", "5") == 0
    err = capsys.readouterr().err
    assert "took over the lock of an earlier run (pid 999999)" in err, err
    assert len(ResultsTable(out).read()) == 1
    assert (out / LOCK_NAME).read_text() == ""  # released
    assert len(json.loads((out / "config.json").read_text())["runs"]) == 1


@pytest.mark.parametrize("content", [b"a,b,c\n1,2,3\n4,5,6", b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 3,
                                     ",".join(COLUMNS[:-1]).encode() + b"\nx,y"])
def test_a_foreign_or_binary_results_csv_is_refused_untouched(scen_dir, tmp_path, capsys, content):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_bytes(content)
    _one_line_exit_2(_bench(scen_dir, out), capsys, "is not a results table", "left untouched")
    assert (out / "results.csv").read_bytes() == content


def test_a_partial_last_row_is_dropped_and_reported(scen_dir, tmp_path, capsys):
    out = tmp_path / "out"
    table = ResultsTable(out)
    table.append({"scenario": "OTHER", "planner": "follow", "predictor": "ground-truth", "replan_every": 5,
                  "outcome": "success", "detail": "pre-written"})
    partial = f"{FAST[:-4]},follow,ground-truth,5,succ"
    with open(table.path, "a") as fh:
        fh.write(partial)
    assert _bench(scen_dir, out, "--replan-every", "5") == 0
    err = capsys.readouterr().err
    assert "dropped the partial last row" in err and f"({len(partial)} bytes" in err, err
    rows = table.read()
    assert [(r["scenario"], r["detail"] == "pre-written") for r in rows] == [("OTHER", True), (FAST[:-4], False)]


def test_report_on_a_binary_table_or_given_the_file_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_bytes(b"scenario,planner,outcome\n\xff\xfe\x00\x81binary")
    _one_line_exit_2(main(["report", str(out)]), capsys, "not a results table")
    _one_line_exit_2(main(["report", str(out / "results.csv")]), capsys, "is a file", str(out))
    _one_line_exit_2(main(["report", str(tmp_path / "nope")]), capsys, "does not exist")


def test_replan_every_zero_names_the_option(scen_dir, tmp_path, capsys):
    err = _one_line_exit_2(_bench(scen_dir, tmp_path / "o", "--replan-every", "0"), capsys, "--replan-every")
    assert "SimConfig" not in err and "horizon_steps" not in err
    err = _one_line_exit_2(main(["run", str(scen_dir / FAST), "--planner", "follow", "--replan-every", "0"]),
                           capsys, "replan")
    assert "SimConfig" not in err and "horizon_steps" not in err
