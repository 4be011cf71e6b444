"""The default error budget on wide uncertainty (every pair close, sigma 0.5-1.5 m per vehicle)."""

from __future__ import annotations

import numpy as np
from risk_oracles import flat_pairs

from riskplan.risk import collision_probability


def _wide(n: int = 3000, seed: int = 5):
    return flat_pairs(n, seed)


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
