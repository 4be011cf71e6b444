"""The primitive tracker (riskplan.planning.tracking.track_states): exact on executable
references, within the vehicle limits on any reference, closer to network primitives than their
open-loop controls."""

from __future__ import annotations

import os

import numpy as np
import pytest

from riskplan.planning.refine import controls_from_states
from riskplan.planning.tracking import track_states
from riskplan.vehicle import BMW_320I, check_limits
from riskplan.vehicle.model import rollout

DT = 0.1


@pytest.fixture(scope="module")
def model():
    from riskplan.primitives import load_model

    return load_model(os.environ.get("RISKPLAN_TEST_MODEL"))


def test_an_executable_reference_is_reproduced_exactly():
    """Oracle: the rollout of mild random controls; the tracker's feedforward is those controls, its
    feedback zero, so it gives the rollout back (to rounding)."""
    rng = np.random.default_rng(3)
    refs, us = [], []
    for _ in range(20):
        x0 = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(3, 20), rng.uniform(-0.02, 0.02),
                       rng.uniform(-np.pi, np.pi)])
        u = np.stack([rng.uniform(-1.5, 1.0, 30), rng.uniform(-0.03, 0.03, 30)], -1)
        refs.append(rollout(x0, u, DT, BMW_320I))
        us.append(u)
    xs, got_u = track_states(np.stack(refs), DT, BMW_320I)
    np.testing.assert_allclose(xs, np.stack(refs), atol=1e-9)
    np.testing.assert_allclose(got_u, np.stack(us), atol=1e-7)


def test_any_reference_gives_a_rollout_within_the_limits():
    """References the vehicle cannot drive (a 90 degree turn at 20 m/s, a standstill-to-28 m/s jump,
    steering noise far beyond the rate limit): the rollout stays within every limit."""
    n1 = 31
    t = np.linspace(0.0, 3.0, n1)
    sharp = np.zeros((n1, 5))
    sharp[:, 2] = 20.0
    sharp[:, 4] = np.linspace(0.0, np.pi / 2, n1)
    sharp[:, 0] = 20.0 * t
    sharp[1:, 3] = 0.9                 # the start state itself within the limits (its steering straight)
    jump = np.zeros((n1, 5))
    jump[1:, 2] = 28.0
    jump[:, 0] = 28.0 * t
    noisy = np.zeros((n1, 5))
    noisy[:, 2] = 10.0
    noisy[:, 0] = 10.0 * t
    noisy[:, 3] = 0.2 * np.sign(np.sin(40.0 * t))
    refs = np.stack([sharp, jump, noisy])
    assert not check_limits(refs, controls_from_states(refs, DT), BMW_320I).ok.any()
    xs, us = track_states(refs, DT, BMW_320I)
    assert np.all(np.isfinite(xs))
    assert check_limits(xs, us, BMW_320I, tol=1e-6).ok.all()
    driven = np.stack([rollout(r[0], u, DT, BMW_320I) for r, u in zip(refs, us, strict=True)])
    np.testing.assert_allclose(xs, driven, atol=1e-9)                         # the controls are what drives


def test_network_primitives_are_tracked_closer_than_driven_open_loop(model):
    """Real MP-RBFN primitives of the training domain: within the limits where their own
    finite-difference controls are not, and closer to the primitive than those controls driven open
    loop (measured 2026-12-24: median 4 cm against 14 cm)."""
    rng = np.random.default_rng(0)
    q = model.domain.sample(400, rng)
    st, inside = model.predict(q, out_of_domain="ignore", return_mask=True)
    st = st[inside]
    u = controls_from_states(st, DT)
    lim = check_limits(st, u, BMW_320I, tol=1e-6)
    good = (lim.max_combined <= 0.05) & ~lim.acceleration & ~lim.velocity & ~lim.steering
    assert good.sum() > 100 and lim.steering_rate[good].any()
    xs, us = track_states(st[good], DT, BMW_320I)
    assert check_limits(xs, us, BMW_320I, tol=1e-6).ok.mean() > 0.99
    ol = np.stack([rollout(s[0], c, DT, BMW_320I) for s, c in zip(st[good], u[good], strict=True)])
    d_tr = np.linalg.norm(xs[:, :, :2] - st[good][:, :, :2], axis=-1).max(1)
    d_ol = np.linalg.norm(ol[:, :, :2] - st[good][:, :, :2], axis=-1).max(1)
    assert np.median(d_tr) < 0.5 * np.median(d_ol)
    assert np.percentile(d_tr, 95) < 0.35
