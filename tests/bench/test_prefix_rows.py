"""benchmarks/prefix_rows.py: the complete prefix of a list, no doubled rows, clear errors."""

import csv
import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "prefix_rows.py"
_spec = importlib.util.spec_from_file_location("prefix_rows", _PATH)
pr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pr)


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, ["scenario", "planner", "outcome"])
        w.writeheader()
        w.writerows(rows)


def test_the_longest_complete_prefix_in_list_order(tmp_path):
    bench = tmp_path / "bench"
    bench.mkdir()
    # list order S3, S1, S2, S0: S3 and S1 have both planners, S2 only "a", S0 both (after the gap)
    rows = [dict(scenario=s, planner=p, outcome="success") for s in ("S0", "S1", "S3") for p in ("a", "b")]
    rows += [dict(scenario="S2", planner="a", outcome="collision"),
             dict(scenario="S1", planner="a", outcome="success"),  # a doubled row: kept once
             dict(scenario="S3", planner="c", outcome="success")]  # a planner not asked for
    _write(bench / "results.csv", rows)
    (bench / "config.json").write_text("{}")
    lst = tmp_path / "list.txt"
    lst.write_text("S3.xml\nS1.xml\nS2.xml\nS0.xml\n")
    out = tmp_path / "prefix"
    assert pr.main([str(bench / "results.csv"), "--list", str(lst), "--planners", "a,b", "--out", str(out)]) == 0
    with open(out / "results.csv", newline="") as fh:
        got = [(r["scenario"], r["planner"]) for r in csv.DictReader(fh)]
    assert sorted(got) == [("S1", "a"), ("S1", "b"), ("S3", "a"), ("S3", "b")]
    assert (out / "config.json").is_file()


@pytest.mark.parametrize("case", ["missing table", "unknown planner", "same folder"])
def test_bad_input_is_one_error_and_exit_code_2(tmp_path, capsys, case):
    _write(tmp_path / "results.csv", [dict(scenario="S0", planner="a", outcome="success")])
    lst = tmp_path / "list.txt"
    lst.write_text("S0.xml\n")
    table = tmp_path / ("nope.csv" if case == "missing table" else "results.csv")
    planners = "a,zz" if case == "unknown planner" else "a"
    out = tmp_path if case == "same folder" else tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        pr.main([str(table), "--list", str(lst), "--planners", planners, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert ": error: " in last
    assert {"missing table": "cannot read", "unknown planner": "no rows of zz",
            "same folder": "must not be the folder"}[case] in last
