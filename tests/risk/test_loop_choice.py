"""riskplan.risk.loop_choice: the default pair loop by instruction set, the override, and that the
default computes what the chosen loop computes (bit for bit) and what the other one does (budget)."""

from __future__ import annotations

import logging

import numpy as np
from risk_oracles import flat_pairs

from riskplan.risk import collision_probability, collision_probability_polygon, loop_choice, rectangle_polygon
from riskplan.risk.kernel import METHOD_BATCHED, METHOD_EXACT


def test_choice_by_instruction_set_and_environment(caplog):
    assert loop_choice.choose(env="", avx512=True)[0] == METHOD_BATCHED
    assert loop_choice.choose(env="", avx512=False)[0] == METHOD_EXACT
    assert loop_choice.choose(env="batched", avx512=False)[0] == METHOD_BATCHED
    assert loop_choice.choose(env=" Pair ", avx512=True)[0] == METHOD_EXACT
    with caplog.at_level(logging.WARNING, logger="riskplan"):
        method, reason = loop_choice.choose(env="fastest", avx512=False)
    assert method == METHOD_EXACT and "no AVX-512" in reason
    assert any("RISKPLAN_RISK_LOOP" in r.getMessage() and "fastest" in r.getMessage() for r in caplog.records)


def test_default_follows_the_host():
    method, reason = loop_choice.choose(env="")
    assert method == (METHOD_BATCHED if loop_choice.host_has_avx512() else METHOD_EXACT)
    assert reason


def test_default_is_the_chosen_loop_and_both_loops_agree(monkeypatch):
    exy, ehd, ecov, esize, oxy, ohd, ocov, osize = flat_pairs(3000, seed=7)
    args = (exy, ehd, ecov, rectangle_polygon(esize), oxy, ohd, ocov, rectangle_polygon(osize))
    by = {m: collision_probability_polygon(*args, validate=False, _method=m) for m in (METHOD_EXACT, METHOD_BATCHED)}
    assert np.abs(by[METHOD_EXACT] - by[METHOD_BATCHED]).max() <= 1e-13
    assert (by[METHOD_EXACT] > 1e-3).mean() > 0.2          # a batch where the loops have work
    for m in (METHOD_EXACT, METHOD_BATCHED):
        monkeypatch.setattr(loop_choice, "DEFAULT_METHOD", m)
        got = collision_probability(exy, ehd, ecov, esize, oxy, ohd, ocov, osize, validate=False)
        assert np.array_equal(got, by[m])


def test_doctor_names_the_cpu_and_the_default_loop():
    from riskplan.commands.doctor import _numba

    line = _numba()
    assert loop_choice.REASON in line and "compiling for" in line
