"""Scenarios far from the origin are re-centred at load time; object addresses stay out of messages."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from riskplan.scenario import load_scenario
from riskplan.scenario.commonroad_io import _clean

SHIFT = np.array([1e12, -3e12])


def _translated(src, dst, shift):
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc, pps = CommonRoadFileReader(str(src)).open()
        sc.translate_rotate(shift, 0.0)
        pps.translate_rotate(shift, 0.0)
        CommonRoadFileWriter(sc, pps, "riskplan", "tests", "translated", None).write_to_file(
            str(dst), OverwriteExistingFile.ALWAYS)
    return dst


@pytest.fixture(scope="module")
def pair(smoke_files, tmp_path_factory):
    src = next(f for f in smoke_files if f.name == "DEU_IV21-3_1_T-1.xml")
    far = _translated(src, tmp_path_factory.mktemp("far") / src.name, SHIFT)
    return load_scenario(src), load_scenario(far)


def test_a_scenario_moved_to_1e12_is_recentred_consistently(pair):
    near, far = pair
    assert np.abs(far.ego_initial[:2]).max() < 1e3  # local coordinates near the origin
    np.testing.assert_allclose(far.ego_initial[:2] + far.origin, near.ego_initial[:2] + SHIFT, rtol=0, atol=1e-3)
    shift = far.origin - SHIFT  # near + shift = far's local coordinates
    np.testing.assert_allclose(far.road.xy, near.road.xy - shift, atol=1e-3)
    np.testing.assert_allclose(far.goal.center, near.goal.center - shift, atol=1e-3)
    valid = near.obstacles.valid
    np.testing.assert_allclose(far.obstacles.xy[valid], near.obstacles.xy[valid] - shift, atol=1e-3)
    assert any(n.startswith("re-centred") for n in far.notes)
    assert not any(n.startswith("re-centred") for n in near.notes) and not near.origin.any()


def test_a_recentred_scenario_drives_as_the_original(pair):
    from riskplan.planning import build_planner
    from riskplan.scenario.prediction import build_predictor
    from riskplan.sim import SimConfig, simulate

    near, far = pair
    res = [simulate(sc, build_planner("follow"), build_predictor("ground-truth"), SimConfig(check_feasibility=True))
           for sc in (near, far)]
    assert res[0].outcome == res[1].outcome == "success"
    assert len(res[0].states) == len(res[1].states)
    np.testing.assert_allclose(res[1].states[:, 2:], res[0].states[:, 2:], atol=1e-3)  # the file keeps 1e-4 m at 1e12
    assert res[1].feasible


def test_error_messages_carry_no_object_addresses():
    class Lanelet:
        pass

    text = _clean(ValueError(f"no path from {Lanelet()!r} to {object()!r} (id at 0x7f00ab12)"))
    assert "0x" not in text and text.startswith("ValueError: no path from") and "Lanelet" in text
