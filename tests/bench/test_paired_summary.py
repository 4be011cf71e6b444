"""benchmarks/paired_summary.py: counts, intervals and McNemar tests of a constructed table."""

import csv
import importlib.util
from pathlib import Path

import pytest
from scipy.stats import binomtest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "paired_summary.py"
_spec = importlib.util.spec_from_file_location("paired_summary", _PATH)
ps = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ps)

FIELDS = ["scenario", "planner", "outcome", "detail", "at_fault", "feasible", "fallbacks", "long_jerk"]


def _row(scenario, planner, outcome, at_fault="", fallbacks=0):
    detail = {"success": "goal reached at step 40", "collision": "obstacle 7 at step 20",
              "time_limit": "no goal by step 150"}[outcome]
    return dict(scenario=scenario, planner=planner, outcome=outcome, detail=detail, at_fault=at_fault,
                feasible="true", fallbacks=fallbacks, long_jerk=2.0)


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)


def test_counts_and_exact_mcnemar_against_scipy(tmp_path, capsys):
    rows = []
    # 30 scenarios: a collides in 2 (both also b's), b in 2 + 8 more; c never; one scenario only a ran
    for i in range(30):
        s = f"S{i}"
        rows.append(_row(s, "a", "collision" if i < 2 else "success", "true" if i < 2 else "", fallbacks=int(i < 1)))
        rows.append(_row(s, "b", "collision" if i < 10 else "success", "true" if i < 10 else ""))
        rows.append(_row(s, "c", "success"))
    rows.append(_row("only-a", "a", "collision", "true"))
    _write(tmp_path / "r.csv", rows)
    ps.main([str(tmp_path / "r.csv"), "--planners", "a,b,c"])
    out = capsys.readouterr().out
    assert out.startswith("30 scenarios every planner ran (a: 31, b: 30, c: 30)")
    assert "| a | 28 (93.3 %" in out and "| 2 (6.7 %" in out and "| b | 20 (66.7 %" in out
    p = binomtest(0, 8, 0.5).pvalue  # discordant: a only 0, b only 8
    assert f"- collisions: a only 0 vs b only 8, exact McNemar p = {p:.2g}" in out
    assert "- collision ratio a / b: 0.20" in out
    assert "- collision ratio a / c: undefined (c has none)" in out
    assert "- a collisions: 2, 1 in runs with a fallback (1 of them at fault)" in out


@pytest.mark.parametrize("content, message", [
    (None, "cannot read"),
    ("x,y\n1,2\n", "is not a riskplan bench table"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "r.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(SystemExit) as exc:
        ps.main([str(path), "--planners", "a,b"])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_prefix_of_a_list_counts_only_its_completed_prefix(tmp_path, capsys):
    rows = [_row(s, p, "success") for s in ("S3", "S1", "S2", "S9") for p in ("a", "b")]
    rows.append(_row("S4", "a", "collision", "true"))  # S4: b has not run it
    rows.append(_row("S5", "a", "collision", "true"))
    rows.append(_row("S5", "b", "collision", "true"))
    _write(tmp_path / "r.csv", rows)
    (tmp_path / "order.txt").write_text("S3\nS1.xml\nS2\nS4\nS5\n")
    ps.main([str(tmp_path / "r.csv"), "--planners", "a,b", "--prefix-of", str(tmp_path / "order.txt")])
    out = capsys.readouterr().out
    assert "the first 3 of the 5 scenarios" in out and "(2 other scenarios in the table left out)" in out
    assert "| a | 3 (100.0 %" in out
