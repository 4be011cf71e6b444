"""``riskplan report``: tables and figures from a small results table; bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from riskplan.bench import ResultsTable
from riskplan.cli import main
from riskplan.report.tables import label_rows, normalised_costs, outcome_table
from riskplan.report.writer import load_rows, write_report

OUTCOMES = ["success", "collision", "time_limit", "invalid", "success", "error"]


def _table(directory, planners=(("frenetix", 3), ("frenetix", 1), ("follow", 1)), n=6):
    table = ResultsTable(directory)
    rng = np.random.default_rng(0)
    for p, r in planners:
        for i in range(n):
            out = OUTCOMES[(i + len(p) + r) % len(OUTCOMES)]
            table.append({"scenario": f"S{i}", "planner": p, "predictor": "ground-truth", "replan_every": r,
                          "outcome": out, "detail": "d", "steps": 0 if out == "error" else 40,
                          "feasible": None if out == "error" else bool(i % 2), "plan_ms_median": 10 + rng.random(),
                          "plan_ms_p95": 20 + rng.random(), "plan_ms_max": 30.0,
                          "plan_calls": 0 if out == "error" else 14, "stage_ms": {"total": 9.5},
                          "min_obstacle_distance": math.inf if i == 0 else rng.random(),
                          "obstacle_cost": rng.random(), "steering_rate": rng.random(), "long_jerk": rng.random(),
                          "fallbacks": 0, "config_hash": "abc", "version": "0.1.0", "wall_s": 1.0})
    return table


def test_report_writes_markdown_and_figures_with_the_paper_numbers(tmp_path, capsys):
    _table(tmp_path)
    assert main(["report", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    for needle in ("## Outcomes", "## Feasibility", "## Planning time", "## Costs", "## Where planners disagree",
                   "frenetix/r3", "frenetix/r1", "52.19", "32.51", "*paper*", "96 %"):
        assert needle in text, needle
    for fig in ("fig_outcomes.png", "fig_costs.png", "fig_feasibility.png", "fig_plan_times.png"):
        assert (tmp_path / fig).stat().st_size > 1000


def test_outcome_and_cost_tables(tmp_path):
    _table(tmp_path)
    rows = load_rows(tmp_path)
    table = {e["label"]: e for e in outcome_table(rows)}
    assert set(table) == {"frenetix/r3", "frenetix/r1", "follow"}
    for e in table.values():
        assert e["success"] + e["time_limit"] + e["collision"] + e["invalid"] == e["runs"] == 6
        assert math.isclose(sum(e[k + "_pct"] for k in ("success", "time_limit", "collision", "invalid")), 100.0)
    costs = normalised_costs(rows)
    for term in costs.values():
        vals = np.concatenate(list(term.values()))
        assert vals.max() == pytest.approx(1.0) and vals.min() >= 0.0


def test_one_replan_setting_keeps_the_plain_name():
    rows = label_rows([{"planner": "frenetix", "replan_every": 3}, {"planner": "follow", "replan_every": 1}])
    assert [r["label"] for r in rows] == ["frenetix", "follow"]


def test_reference_comparison(tmp_path):
    _table(tmp_path)
    ref = tmp_path / "ref.csv"
    ref.write_text("scenario_id,category\nS0,success\nS1,collision\n")
    text = write_report(tmp_path, ref).read_text()
    assert "vs reference: same outcome in" in text


@pytest.mark.parametrize("case", ["missing", "empty", "header_only", "malformed", "wrong_header"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    d = tmp_path / "res"
    if case != "missing":
        d.mkdir()
        content = {"empty": "", "header_only": "scenario,planner,outcome\n",
                   "malformed": "scenario,planner,outcome\nS0,follow\n", "wrong_header": "a,b\n1,2\n"}[case]
        (d / "results.csv").write_text(content)
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("riskplan report: error:"), err
