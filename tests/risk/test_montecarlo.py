"""Exact probability against Monte Carlo sampling of both poses with an exact SAT overlap test."""

import numpy as np
import pytest
import shapely
from risk_oracles import world_vertices

from riskplan.risk import (
    collision_probability_polygon,
    monte_carlo_probability,
    polygons_overlap,
    rectangle_polygon,
)


def test_sat_matches_shapely():
    rng = np.random.default_rng(3)
    ep = rectangle_polygon([4.5, 1.8], [1.4, 0.0])
    op = np.array([[0.0, 0.0], [3.0, -1.0], [3.5, 1.0], [1.0, 1.5]])
    n = 3000
    eh, oh = rng.uniform(-np.pi, np.pi, (2, n))
    exy, oxy = rng.uniform(-4, 4, (2, n, 2))
    a = np.stack([world_vertices(ep, h) for h in eh]) + exy[:, None, :]
    b = np.stack([world_vertices(op, h) for h in oh]) + oxy[:, None, :]
    got = polygons_overlap(a, b)
    ref = np.array([shapely.Polygon(x).intersects(shapely.Polygon(y)) for x, y in zip(a, b, strict=True)])
    assert got.mean() > 0.2 and (~got).mean() > 0.2
    assert (got == ref).all()


def _cov(rng, sig):
    sx, sy = sig * rng.uniform(0.3, 1.0, 2)
    rho = rng.uniform(-0.99, 0.99)
    th = rng.uniform(0, np.pi)
    c, s = np.cos(th), np.sin(th)
    r = np.array([[c, -s], [s, c]])
    return r @ np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]]) @ r.T


FOOTPRINTS = {
    "centred": (rectangle_polygon([4.5, 1.8]), rectangle_polygon([4.8, 2.0])),
    "rear_axle": (rectangle_polygon([4.5, 1.8], [1.5, 0.0]), rectangle_polygon([4.0, 2.0], [1.3, 0.0])),
    "triangle": (np.array([[0.0, -1.0], [3.0, 0.0], [0.0, 1.0]]), rectangle_polygon([2.0, 1.0], [0.5, 0.5])),
}


@pytest.mark.parametrize("name", list(FOOTPRINTS))
@pytest.mark.parametrize("seed", range(4))
def test_monte_carlo_agreement(name, seed):
    rng = np.random.default_rng(100 + seed)
    ep, op = FOOTPRINTS[name]
    sig = [0.05, 0.3, 1.0, 3.0][seed]
    eh, oh = rng.uniform(-np.pi, np.pi, 2)
    exy = rng.uniform(-5, 5, 2)
    ang = rng.uniform(-np.pi, np.pi)
    oxy = exy + (rng.uniform(1.0, 3.5) + sig * rng.uniform(0.0, 1.0)) * np.array([np.cos(ang), np.sin(ang)])
    se, so = _cov(rng, sig), _cov(rng, sig)
    p = float(collision_probability_polygon(exy, eh, se, ep, oxy, oh, so, op))
    n = 400_000
    pm, _ = monte_carlo_probability(exy, eh, se, ep, oxy, oh, so, op, n_samples=n, rng=seed)
    assert abs(p - pm) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-7


def test_monte_carlo_catches_a_sign_error():
    """With the mirrored region (the wrong sign) the rear-axle case disagrees with sampling."""
    ep, op = FOOTPRINTS["rear_axle"]
    exy, oxy = np.zeros(2), np.array([4.0, 0.5])
    se = so = 0.05 * np.eye(2)
    p = float(collision_probability_polygon(exy, 0.0, se, ep, oxy, 0.5, so, op))
    # the wrong formula C' = R_o O (+) (-R_e E) equals evaluating the mirrored relative position
    wrong = float(collision_probability_polygon(exy, 0.0, se, ep, -oxy, 0.5, so, op))
    pm, _ = monte_carlo_probability(exy, 0.0, se, ep, oxy, 0.5, so, op, n_samples=200_000, rng=0)
    sd = np.sqrt(p * (1 - p) / 200_000)
    assert abs(p - pm) <= 5 * sd + 1e-7
    assert abs(wrong - pm) > 0.1


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_monte_carlo_agreement_many(seed):
    rng = np.random.default_rng(1000 + seed)
    name = list(FOOTPRINTS)[seed % 3]
    ep, op = FOOTPRINTS[name]
    sig = float(np.exp(rng.uniform(np.log(0.01), np.log(3.0))))
    eh, oh = rng.uniform(-np.pi, np.pi, 2)
    exy = rng.uniform(-5, 5, 2)
    ang = rng.uniform(-np.pi, np.pi)
    oxy = exy + (rng.uniform(1.0, 4.5) + sig * rng.uniform(0.0, 2.0)) * np.array([np.cos(ang), np.sin(ang)])
    se, so = _cov(rng, sig), _cov(rng, sig)
    p = float(collision_probability_polygon(exy, eh, se, ep, oxy, oh, so, op))
    n = 4_000_000
    pm, _ = monte_carlo_probability(exy, eh, se, ep, oxy, oh, so, op, n_samples=n, rng=seed)
    assert abs(p - pm) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-7
