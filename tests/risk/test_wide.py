"""The default error budget on wide uncertainty (every pair close, sigma 0.5-1.5 m per vehicle)."""

from __future__ import annotations

import numpy as np

from riskplan.risk import collision_probability


def _wide(n: int = 3000, seed: int = 5):
    rng = np.random.default_rng(seed)

    def cov(hd):
        s1 = np.exp(rng.uniform(np.log(0.5), np.log(1.5), n))
        s2 = s1 * rng.uniform(0.4, 1.0, n)
        c, s = np.cos(hd), np.sin(hd)
        out = np.empty((n, 2, 2))
        out[:, 0, 0] = (s1 * c) ** 2 + (s2 * s) ** 2
        out[:, 1, 1] = (s1 * s) ** 2 + (s2 * c) ** 2
        out[:, 0, 1] = out[:, 1, 0] = (s1**2 - s2**2) * c * s
        return out

    ehd, ohd, ang = rng.uniform(-np.pi, np.pi, (3, n))
    d = rng.uniform(0.0, 10.0, n)
    oxy = d[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    return (np.zeros((n, 2)), ehd, cov(ehd), np.array([4.508, 1.61]), oxy, ohd, cov(ohd), np.array([4.5, 1.9]))


def test_default_budget_on_wide_uncertainty_matches_precise_rules():
    sc = _wide()
    fast = collision_probability(*sc)
    precise = collision_probability(*sc, prune_tol=1e-15)
    assert np.abs(fast - precise).max() <= 1e-12
    assert 0.1 < precise.mean() < 0.6          # the distribution is as intended: many close pairs
    # a few pairs against adaptive quadrature (independent of Owen's T and the whitening)
    from risk_oracles import quad_polygon_mass, region

    from riskplan.risk import rectangle_polygon

    ep, op = rectangle_polygon(sc[3]), rectangle_polygon(sc[7])
    for i in range(0, 3000, 300):
        reg = np.asarray(region(ep, sc[1][i], op, sc[5][i]).exterior.coords)[:-1]
        ref = quad_polygon_mass(reg, sc[4][i] - sc[0][i], sc[2][i] + sc[6][i])
        assert abs(fast[i] - ref) <= 1e-9
