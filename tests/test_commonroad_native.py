"""CommonRoad-native workflow: solution files and the official checker, vehicle parameters read
from commonroad-vehicle-models, configuration files, the library API and the CLI's exit paths."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from riskplan.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "DEU_IV21-3_1_T-1.xml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "riskplan.cli", *args], capture_output=True, text=True,
                          env=ENV, cwd=ROOT, timeout=timeout)


def test_vehicle_parameters_are_the_checkers_bmw_320i():
    from commonroad.common.solution import VehicleType
    from commonroad_dc.feasibility.vehicle_dynamics import VehicleParameterMapping

    from riskplan.vehicle.params import BMW_320I

    ref = VehicleParameterMapping.from_vehicle_type(VehicleType.BMW_320i)  # the checker's own object
    assert BMW_320I.rear_axle_to_center == ref.b  # exact, not rounded
    assert BMW_320I.wheelbase == ref.a + ref.b
    assert (BMW_320I.length, BMW_320I.width) == (ref.l, ref.w)
    assert BMW_320I.v_switch == ref.longitudinal.v_switch
    assert BMW_320I.a_max == ref.longitudinal.a_max
    assert BMW_320I.v_delta_max == ref.steering.v_max
    # deliberate tightenings (documented in riskplan/vehicle/params.py)
    assert BMW_320I.delta_max < ref.steering.max and BMW_320I.v_max < ref.longitudinal.v_max


def test_state_conversion_round_trip_and_centre_convention():
    from riskplan.api import from_commonroad, to_commonroad
    from riskplan.vehicle.params import BMW_320I

    rng = np.random.default_rng(3)
    states = rng.normal(size=(7, 5)) * [50, 50, 5, 0.3, 2]
    cr = to_commonroad(states, time_step0=4)
    assert [s.time_step for s in cr] == list(range(4, 11))
    b = BMW_320I.rear_axle_to_center
    centre = states[:, :2] + b * np.stack([np.cos(states[:, 4]), np.sin(states[:, 4])], 1)
    np.testing.assert_allclose([s.position for s in cr], centre, atol=1e-12)
    np.testing.assert_allclose(from_commonroad(cr), states, atol=1e-12)


def _follow_run(path=BASE):
    from riskplan.planning import build_planner
    from riskplan.scenario import load_scenario
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate

    sc = load_scenario(str(path))
    return sc, simulate(sc, build_planner("follow"), build_predictor("ground-truth"), SimConfig())


def test_solution_file_round_trips_and_the_checker_accepts_it(tmp_path):
    from commonroad.common.solution import CommonRoadSolutionReader
    from commonroad_dc.feasibility.feasibility_checker import trajectory_feasibility
    from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics

    from riskplan.scenario.cr_solution import check_run, from_commonroad_states

    sc, res = _follow_run()
    assert res.outcome == "success" and res.feasible
    chk = check_run(sc, res.states, "SM1", str(tmp_path))
    sol = CommonRoadSolutionReader.open(chk.solution_file)
    pps = sol.planning_problem_solutions[0]
    assert pps.vehicle_model.name == "KS" and pps.vehicle_type.value == 2 and pps.cost_function.name == "SM1"
    np.testing.assert_allclose(from_commonroad_states(pps.trajectory.state_list), res.states, atol=1e-9)
    # the checker's own feasibility on the read-back file (it shifts centre -> rear axle by its b)
    ok, _ = trajectory_feasibility(pps.trajectory, VehicleDynamics.KS(pps.vehicle_type), sc.dt)
    assert ok
    assert chk.checks["goal_reached"] and chk.checks["no_obstacle_collision"] and chk.checks["feasible"]
    assert np.isfinite(chk.cost) and chk.cost > 0
    # a trajectory shifted sideways by 30 m leaves the goal: the checker must say so
    bad = res.states.copy()
    bad[1:, 1] += np.linspace(0, 30, len(bad) - 1)
    assert check_run(sc, bad).valid is not True


QUICK = ("DEU_IV21-3_1_T-1.xml", "DEU_Muc-1_1_T-1.xml")
SHIPPED = sorted(p.name for p in (ROOT / "scenarios").glob("*.xml"))


@pytest.mark.parametrize("name", [n if n in QUICK else pytest.param(n, marks=pytest.mark.slow) for n in SHIPPED])
def test_official_verdict_agrees_with_the_judge_on_the_shipped_scenarios(name):
    pytest.importorskip("triangle", reason="optional checker extra (./setup.sh --with-checker) not installed")
    from riskplan.scenario.cr_solution import check_run

    sc, res = _follow_run(ROOT / "scenarios" / name)
    judge = res.outcome == "success" and bool(res.feasible)
    chk = check_run(sc, res.states)
    if name == "ZAM_Augmentation-1_1_T-1.xml":
        # the file holds a copy of the ego as an obstacle, which the project removes (README): the
        # official checker, on the file as published, sees a collision at the initial state
        assert chk.valid is False and chk.checks["no_obstacle_collision"] is False
        return
    assert chk.valid == judge, (res.outcome, res.feasible, chk.detail)


def test_config_show_round_trips_and_unknown_keys_are_one_line(tmp_path, capsys):
    from riskplan.config_io import effective_document, load_settings
    from riskplan.planning.config import HybridConfig

    assert main(["config", "show", "hybrid"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "h.yaml"
    path.write_text(text)
    settings = load_settings(str(path))
    assert settings.planner_config("hybrid") == HybridConfig()
    changed = load_settings(str(path), ["planners.hybrid.sampling.dx=1.5", "sim.replan_every=2"])
    assert changed.planner_config("hybrid").sampling.dx == 1.5
    assert changed.sim_config("hybrid").replan_every == 2
    assert effective_document("hybrid", changed)["planners"]["hybrid"]["sampling"]["dx"] == 1.5
    for bad in (["--set", "planners.hybrid.sampling.dxx=1"], ["--set", "nosection.a=1"],
                ["--set", "planners.follow.headway=fast"], ["--config", str(tmp_path / "missing.yaml")]):
        assert main(["config", "show", "hybrid", *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error" in err[0], err


def test_bench_config_json_reproduces_its_settings(tmp_path):
    lst = tmp_path / "one.txt"
    lst.write_text("DEU_IV21-3_1_T-1\n")
    common = ["bench", "--scenarios", str(ROOT / "scenarios"), "--list", str(lst), "--planners", "follow",
              "--workers", "0", "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "a"), "--set", "planners.follow.headway=1.1", "--solutions"]) == 0
    assert main([*common, "--out", str(tmp_path / "b"), "--config", str(tmp_path / "a" / "config.json")]) == 0
    from riskplan.bench.table import ResultsTable

    ra = next(iter(ResultsTable(tmp_path / "a").finished().values()))
    rb = next(iter(ResultsTable(tmp_path / "b").finished().values()))
    assert ra["config_hash"] == rb["config_hash"]
    assert ra["steps"] == rb["steps"] and ra["outcome"] == rb["outcome"]
    assert ra["cr_valid"] in (True, None) and np.isfinite(ra["cr_cost"])
    assert list((tmp_path / "a" / "solutions" / "follow").glob("solution_*.xml"))


def test_load_scenario_from_objects_names_the_type_only():
    from commonroad.common.file_reader import CommonRoadFileReader

    from riskplan.scenario import ScenarioError, load_scenario

    cr, pset = CommonRoadFileReader(str(BASE)).open()
    n_obstacles = len(cr.obstacles)
    sc = load_scenario(cr, planning_problem=pset)
    assert sc.scenario_id == str(cr.scenario_id) and len(cr.obstacles) == n_obstacles
    with pytest.raises(ScenarioError) as info:
        load_scenario(pset)
    assert "\n" not in str(info.value) and len(str(info.value)) < 120


def test_render_and_solution_paths_are_checked_before_the_run(tmp_path):
    for args, words in ((["--render", "/proc/x.gif"], "cannot write"), (["--render", str(tmp_path / "x.png")],
                        "unsupported format"), (["--solution", "/proc/sol"], "cannot write"),
                        (["--set", "planners.follow.nokey=1"], "unknown key")):
        r = _cli("run", "--planner", "follow", *args, timeout=120)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], r.stderr


@pytest.mark.slow
def test_pip_install_into_a_fresh_venv_then_run(tmp_path):
    """`pip install .` into a fresh venv (dependencies taken from this environment through a .pth
    file, nothing downloaded but the build backend), then `riskplan run` outside the source tree."""
    import sysconfig

    venv = tmp_path / "venv"
    base = Path(sys.base_prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    subprocess.run([str(base), "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(ROOT)], check=True, cwd=tmp_path, env=env)
    r = subprocess.run([str(venv / "bin" / "riskplan"), "run", "--planner", "follow", "--json", "--no-official"],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["outcome"] == "success"
    assert Path(site, "riskplan", "py.typed").is_file()


def test_run_prints_result_progress_and_no_leak_noise(tmp_path):
    out = tmp_path / "r.gif"
    r = _cli("run", "--planner", "follow", "--render", str(out), "--solution", str(tmp_path / "sol"))
    assert r.returncode == 0, r.stderr
    assert "leak" not in r.stderr and "nanobind" not in r.stderr
    assert "step" in r.stderr  # progress
    assert r.stdout.index("outcome") < r.stdout.index("render")
    assert "commonroad " in r.stdout and out.stat().st_size > 0
    j = _cli("-q", "run", "--planner", "follow", "--json", "--no-official")
    assert j.returncode == 0 and j.stderr == "" and json.loads(j.stdout)["outcome"] == "success"


@pytest.mark.slow
def test_plan_loop_example_runs():
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "plan_loop.py")], capture_output=True, text=True,
                       env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "success" in r.stdout


def test_commonroad_table_counts_both_verdicts():
    from riskplan.report.tables import commonroad_table

    def row(outcome, feasible, valid, cost):
        return {"label": "p", "outcome": outcome, "feasible": feasible, "cr_valid": valid, "cr_cost": cost,
                "cost_function": "WX1"}

    rows = [row("success", True, True, 10.0), row("success", False, False, 99.0), row("collision", True, False, 5.0),
            row("success", True, True, 30.0), row("success", True, None, float("nan")),
            row("success", True, False, 1.0)]  # the last one disagrees
    (e,) = commonroad_table(rows)
    assert (e["runs"], e["success"], e["checked"], e["cr_valid"], e["agree"]) == (6, 5, 5, 2, 4)
    assert e["cost_median"] == 20.0


def test_official_check_names_maps_it_cannot_judge_and_returns(tmp_path):
    """On a map whose lanelet adjacency is cyclic the checker's road-boundary construction never
    returns (ZAM_Tutorial-1_2_T-1 of the public set): the check must return (within a minute), say
    why it gave no verdict, and still run the other parts."""
    import signal

    from synthetic import straight_road_scenario

    from riskplan.scenario.cr_solution import build_solution, official_check, read_original

    path = straight_road_scenario(tmp_path / "s.xml", ego_v=10.0, goal_x=60.0)
    cr, pset = read_original(path)
    l1, l2 = cr.lanelet_network.find_lanelet_by_id(1), cr.lanelet_network.find_lanelet_by_id(2)
    l1.adj_right, l1.adj_right_same_direction = 2, True   # right of 1 is 2 and right of 2 is 1
    l2.adj_right, l2.adj_right_same_direction = 1, True
    from riskplan.scenario.commonroad_io import _adjacency_loops

    assert _adjacency_loops(cr.lanelet_network)
    k = np.arange(41)
    states = np.stack([10.0 + 1.0 * k, np.zeros(41), np.full(41, 10.0), np.zeros(41), np.zeros(41)], -1)
    pp = next(iter(pset.planning_problem_dict.values()))
    sol = build_solution(cr.scenario_id, pp.planning_problem_id, states)
    signal.signal(signal.SIGALRM, lambda *a: (_ for _ in ()).throw(TimeoutError("official_check hung")))
    signal.alarm(60)
    try:
        chk = official_check(cr, pset, sol)
    finally:
        signal.alarm(0)
    assert chk.valid is None and "cyclic lanelet adjacency" in chk.detail
    assert chk.checks["feasible"] is True and chk.checks["no_obstacle_collision"] is True
    assert chk.checks["no_boundary_collision"] is None


def test_the_route_planner_draws_nothing_and_prints_nothing_while_loading(capsys):
    """commonroad-route-planner draws (and never closes) a figure of every candidate route when none is well
    oriented, and logs through handler-less loggers (Python's last resort prints them on stderr): within the
    loader's context nothing is drawn or printed, the messages are collected (the scenario's notes), and the
    route planner's function and logging's last resort are back afterwards."""
    import logging

    import commonroad_route_planner.reference_path_planner as rpp
    import matplotlib.pyplot as plt

    from riskplan.scenario.commonroad_io import _quiet_route_planner

    original, last = rpp.debug_visualize, logging.lastResort
    figures = len(plt.get_fignums())
    with _quiet_route_planner() as said:
        assert rpp.debug_visualize is not original
        rpp.debug_visualize([], None)
        logging.Logger(name=rpp.__name__, level=logging.DEBUG).error("could not find a well oriented route")
    assert said == ["debug figure", "could not find a well oriented route"]
    assert len(plt.get_fignums()) == figures
    assert capsys.readouterr().err == ""
    assert rpp.debug_visualize is original and logging.lastResort is last
    logging.Logger(name="riskplan-test").error("printed again")  # the last resort prints as before
    assert "printed again" in capsys.readouterr().err
