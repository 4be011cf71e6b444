"""benchmarks/predictor_table.py: common scenarios across runs, rates, McNemar, figure, bad input."""

import csv
import importlib.util
from pathlib import Path

import pytest
from scipy.stats import binomtest

from riskplan.report.stats import wilson_interval

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "predictor_table.py"
_spec = importlib.util.spec_from_file_location("predictor_table", _PATH)
pt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pt)

FIELDS = ["scenario", "planner", "outcome", "at_fault"]


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    return str(path)


def _rows(n, collide_a, collide_b, extra=()):
    rows = []
    for i in range(n):
        s = f"S{i}"
        rows.append(dict(scenario=s, planner="a", outcome="collision" if i in collide_a else "success",
                         at_fault="true" if i in collide_a and i % 2 == 0 else "false"))
        rows.append(dict(scenario=s, planner="b", outcome="collision" if i in collide_b else "success",
                         at_fault="true" if i in collide_b else "false"))
    for s in extra:
        rows.append(dict(scenario=s, planner="a", outcome="success", at_fault=""))
    return rows


def test_only_scenarios_of_every_run_and_paired_tests_against_scipy(tmp_path, capsys):
    gt = _write(tmp_path / "gt.csv", _rows(20, {0}, {1, 2, 3}, extra=["X"]))
    # the second run lacks S19: it is left out of both columns
    cv = _write(tmp_path / "cv.csv", [r for r in _rows(20, {0, 1, 2}, set(range(3, 12))) if r["scenario"] != "S19"])
    png = tmp_path / "f.png"
    pt.main(["--run", f"gt={gt}", "--run", f"cv={cv}", "--planners", "a,b", "--figure", str(png)])
    out = capsys.readouterr().out
    assert out.startswith("19 scenarios, every planner under every predictor")
    lo, hi = wilson_interval(3, 19)
    assert f"| a | {100 / 19:.1f} " in out
    assert f"{300 / 19:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] (2)" in out  # a under cv: S0-S2, at fault S0 and S2
    p = binomtest(3, 12, 0.5).pvalue  # cv: a only {0,1,2}, b only {3..11}: 3 vs 9
    assert f"cv, collisions of a against b: ratio 0.33, 3 vs 9 discordant, p = {p:.2g}" in out
    assert png.stat().st_size > 1000


def test_prefix_of_list(tmp_path, capsys):
    gt = _write(tmp_path / "gt.csv", _rows(10, set(), set()))
    lst = tmp_path / "list.txt"
    lst.write_text("S3\nS1\nmissing\nS2\n")
    pt.main(["--run", f"gt={gt}", "--planners", "a,b", "--prefix-of", str(lst)])
    assert capsys.readouterr().out.startswith(f"the first 2 of {lst}")


@pytest.mark.parametrize("args, message", [
    (["--run", "gt"], "--run needs LABEL=CSV"),
    (["--run", "gt=/nonexistent.csv"], "cannot read /nonexistent.csv"),
    (["--run", "gt=BAD"], "is not a riskplan bench table"),
    (["--run", "gt=GOOD", "--planners", "a,zz"], "has no rows of zz"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, message):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n1,2\n")
    good = _write(tmp_path / "good.csv", _rows(3, set(), set()))
    args = [a.replace("BAD", str(bad)).replace("GOOD", good) for a in args]
    with pytest.raises(SystemExit) as exc:
        pt.main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert message in err and len(err.strip().splitlines()) == 1
