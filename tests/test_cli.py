"""``riskplan run`` end to end, and its bad-input behaviour (one line on stderr, exit code 2)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from riskplan.cli import main
from riskplan.scenario import ScenarioError, load_scenario

BASE = "DEU_IV21-3_1_T-1.xml"


def _variant(tmp_path, smoke_files, edit) -> str:
    src = next(f for f in smoke_files if f.name == BASE)
    tree = ET.parse(src)
    edit(tree.getroot())
    out = tmp_path / "variant.xml"
    tree.write(out)
    return str(out)


def _no_problem(root):
    for pp in root.findall("planningProblem"):
        root.remove(pp)


def _nan_velocity(root):
    root.find("planningProblem/initialState/velocity/exact").text = "nan"


def _version(root):
    root.set("commonRoadVersion", "2031z")


def _unreachable_goal(root):
    goal = root.find("planningProblem/goalState/position")
    goal.clear()
    rect = ET.SubElement(goal, "rectangle")
    for tag, val in (("length", "5"), ("width", "5"), ("orientation", "0")):
        ET.SubElement(rect, tag).text = val
    center = ET.SubElement(rect, "center")
    ET.SubElement(center, "x").text = "5000"
    ET.SubElement(center, "y").text = "5000"


@pytest.mark.parametrize("edit, message", [
    (_no_problem, "no planning problem"),
    (_nan_velocity, "NaN"),
    (_version, "unsupported CommonRoad format version"),
    (_unreachable_goal, "no route to the goal"),
])
def test_bad_scenarios_give_one_line_and_exit_2(tmp_path, smoke_files, capsys, edit, message):
    path = _variant(tmp_path, smoke_files, edit)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
    assert main(["run", path, "--planner", "follow"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_missing_file_and_non_xml(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.xml"), "--planner", "follow"]) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.xml"
    junk.write_text("this is not xml <<<")
    assert main(["run", str(junk), "--planner", "follow"]) == 2
    assert "not a valid XML file" in capsys.readouterr().err


def test_unknown_planner_and_predictor(capsys):
    assert main(["run", "--planner", "nope"]) == 2
    assert "unknown planner" in capsys.readouterr().err
    assert main(["run", "--planner", "follow", "--predictor", "nope"]) == 2
    assert "unknown predictor" in capsys.readouterr().err


def test_run_json_has_the_promised_fields(capsys):
    assert main(["run", "--planner", "follow", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("scenario", "planner", "outcome", "detail", "steps", "feasible", "plan_time_ms"):
        assert key in out
    assert set(out["plan_time_ms"]) == {"median", "p95", "max"}
    assert out["outcome"] in ("success", "time_limit", "collision", "invalid")


def test_console_entry_point_exit_code_and_clean_stderr(tmp_path):
    exe = [sys.executable, "-m", "riskplan.cli"]
    args = ["run", str(tmp_path / "missing.xml"), "--planner", "follow"]
    proc = subprocess.run(exe + args, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no such file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_render_writes_an_animation(tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert main(["run", "--planner", "follow", "--render", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert re.search(r"render\s+", capsys.readouterr().out)


def test_help_texts_name_every_planner_and_predictor():
    """`riskplan run --help` lists exactly the registry's planners and the predictors by name."""
    import re

    from riskplan.commands.run import PLANNERS, PREDICTORS
    from riskplan.planning.registry import planner_names
    from riskplan.scenario.prediction import PREDICTORS as TABLE

    package = [n for n in planner_names() if not n.startswith("test-")]  # other tests register test-* planners
    assert sorted(re.findall(r"[a-z][a-z0-9-]*[a-z0-9]", PLANNERS.replace("variants", ""))) == sorted(package)
    assert [n.strip() for n in PREDICTORS.split(",")] == list(TABLE)
