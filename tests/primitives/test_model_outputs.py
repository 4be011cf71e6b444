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


def test_nan_rows_are_not_computed_and_the_others_unchanged(model):
    """``out_of_domain="nan"`` runs the network on the in-domain rows only (the planner's call):
    their states equal those of the full batch, the others are NaN and masked."""
    rng = np.random.default_rng(12)
    q = model.domain.sample(700, rng)
    # the same queries seen from another frame (start and goal moved together)
    phi, tx, ty = 0.7, 30.0, -12.0
    c, sn = np.cos(phi), np.sin(phi)
    q[:, 0], q[:, 1] = tx + c * q[:, 0] - sn * q[:, 1], ty + sn * q[:, 0] + c * q[:, 1]
    q[:, 5], q[:, 6] = tx + c * q[:, 5] - sn * q[:, 6], ty + sn * q[:, 5] + c * q[:, 6]
    q[:, 2] += phi
    q[:, 7] += phi
    far = rng.random(700) < 0.3
    q[far, 5] += 200.0                       # goals far beyond the domain's reach (or too fast a start)
    q[far, 3] = np.where(rng.random(far.sum()) < 0.5, 40.0, q[far, 3])
    full, mask_full = model.predict(q, out_of_domain="ignore", return_mask=True)
    dom = model.last_in_domain.copy()
    assert 0 < (~dom).sum() and dom.sum() > 300
    got, mask = model.predict(q, out_of_domain="nan", return_mask=True)
    np.testing.assert_array_equal(mask, mask_full)
    assert np.isnan(got[~dom]).all()
    np.testing.assert_allclose(got[dom], full[dom], rtol=0, atol=1e-5)
    # none in the domain: all NaN, nothing computed
    none, m0 = model.predict(q[far][:5], out_of_domain="nan", return_mask=True)
    assert np.isnan(none).all() and not m0.any()
