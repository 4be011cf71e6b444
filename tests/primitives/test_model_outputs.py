"""The shipped MP-RBFN: outputs that break the vehicle limits are flagged, angles are wrapped, and its
accuracy against real OCP solutions matches BENCHMARKS.md."""

from __future__ import annotations

import numpy as np
import pytest

from riskplan.primitives.domain import Domain
from riskplan.primitives.model import load_model, within_limits
from riskplan.vehicle.params import BMW_320I


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_within_limits_against_explicit_bounds():
    rng = np.random.default_rng(1)
    s = np.zeros((400, 31, 5))
    s[..., 2] = rng.uniform(-2.0, 30.0, (400, 1))
    s[..., 3] = rng.uniform(-1.2, 1.2, (400, 1))
    s[::7, 5, 0] = np.nan
    p = BMW_320I
    expect = np.array([np.isfinite(t).all() and all(p.v_min - 0.5 <= v <= p.v_max + 0.5 for v in t[:, 2])
                       and all(abs(d) <= p.delta_max + 0.05 for d in t[:, 3]) for t in s])
    np.testing.assert_array_equal(within_limits(s), expect)
    assert 0 < expect.sum() < len(expect)


def test_in_domain_queries_whose_output_breaks_the_limits_are_masked(model):
    q = model.domain.sample(5000, np.random.default_rng(0))
    states, mask = model.predict(q, out_of_domain="ignore", return_mask=True)
    assert model.last_in_domain.all()  # every sample is in the domain...
    bad = ~within_limits(states, model.domain.vehicle)
    assert np.array_equal(mask, ~bad)  # ...and exactly those within the limits are valid
    kept = states[mask]
    assert (kept[..., 2] >= -0.5).all() and (np.abs(kept[..., 3]) <= BMW_320I.delta_max + 0.05).all()
    assert bad.sum() < 0.05 * len(q)


def test_goal_heading_is_wrapped(model):
    q = model.domain.sample(200, np.random.default_rng(2))
    q[:, :3] = [3.0, -2.0, 0.4]  # a start pose off the origin: theta_f - theta_0 crosses +-pi for some
    q2 = q.copy()
    q2[:, 7] += 2.0 * np.pi * np.where(np.arange(len(q)) % 2, 1.0, -1.0)
    a = model.predict(q, out_of_domain="ignore")
    b = model.predict(q2, out_of_domain="ignore")
    np.testing.assert_array_equal(model.in_domain(q), model.in_domain(q2))
    np.testing.assert_allclose(a[..., :4], b[..., :4], atol=1e-5)


def test_shipped_model_accuracy_against_real_ocp_solutions(model):
    """30 boundary conditions drawn as the shipped checkpoint's training data was (the project's first
    OCP: w_lat = 2.5, delta(T) free), solved by fatrop; BENCHMARKS.md: held-out mean 0.05 m."""
    from riskplan.primitives.ocp import OCPConfig, solve_min_jerk

    cfg = OCPConfig(w_lat=2.5, terminal_steering_zero=False)
    q = Domain(end_steering_zero=False).sample(40, np.random.default_rng(7))
    refs, qs = [], []
    for qi in q:
        r = solve_min_jerk(qi, "fatrop", cfg)
        if r.ok:
            refs.append(r.states)
            qs.append(qi)
        if len(qs) == 30:
            break
    assert len(qs) == 30
    pred = model.predict(np.array(qs), out_of_domain="ignore")
    err = np.hypot(*(pred[..., :2] - np.array(refs)[..., :2]).transpose(2, 0, 1))
    assert err.mean() <= 0.15, err.mean()
    assert np.percentile(err.max(1), 90) <= 1.0
