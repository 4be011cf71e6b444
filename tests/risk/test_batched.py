"""The batched kernel (the default) against the pair-by-pair evaluation and the precise rules.

Oracles: the pair-by-pair kernel (``METHOD_EXACT``, itself held to quadrature and Monte Carlo in
the other risk tests) with the same rules, and the precise Owen's T rules without pruning (error
~1e-15). The batched kernel defers every Owen's T quadrature to bins of equal node count; the
node counts, cuts and tails are the same, so the values agree to rounding.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from risk_oracles import flat_pairs, vehicle_cov

from riskplan.risk import collision_probability, collision_probability_polygon, rectangle_polygon, release_workspace
from riskplan.risk.batched import BINS_FAST, BINS_PRECISE, BLOCK, CAP, MAX_NODES, NE
from riskplan.risk.kernel import METHOD_BATCHED, METHOD_EXACT
from riskplan.risk.owens_t import _H_SPLIT, H_CUT, _n_nodes

EGO = np.array([4.508, 1.61])
OBS = np.array([4.5, 1.9])


def _scene(seed, n, lo, hi, dmax):
    """Flat pairs: both vehicles uncertain (sigma in [lo, hi] m), centres 0..dmax m apart."""
    return flat_pairs(n, seed, lo, hi, dmax, EGO, OBS)


def _pair_by_pair(sc, **kw):
    exy, eh, ec, es, oxy, oh, oc, os_ = sc
    return collision_probability_polygon(exy, eh, ec, rectangle_polygon(es), oxy, oh, oc, rectangle_polygon(os_),
                                         _method=METHOD_EXACT, **kw)


SCENES = {
    "wide": (0.5, 1.5, 10.0),        # every pair close, as under a learned predictor
    "narrow": (0.02, 0.2, 8.0),      # long whitened edges: the a > 1 identities, tails
    "mixed": (0.05, 3.0, 40.0),      # near and far, pruned and cut edges
}


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("tol", [1e-12, 1e-15])
def test_batched_equals_pair_by_pair(name, tol):
    # more than one block, with bins that fill up (CAP jobs) inside a block
    sc = _scene(sorted(SCENES).index(name), 3 * BLOCK + 17, *SCENES[name])
    got = collision_probability(*sc, validate=False, prune_tol=tol)
    ref = _pair_by_pair(sc, validate=False, prune_tol=tol)
    # each side's Owen's T terms are within the rules' error (1e-14 fast, ~1e-16 precise) and the
    # node counts of an edge's two ends may differ (the pair form takes the larger)
    assert np.abs(got - ref).max() <= (1e-13 if tol >= 1e-13 else 1e-14)
    assert ((got >= 0) & (got <= 1)).all()
    assert (ref > 1e-3).any()


def test_batched_keeps_the_error_budget_against_the_precise_rules():
    sc = _scene(7, 2000, 0.3, 2.0, 15.0)
    ref = _pair_by_pair(sc, prune=False, prune_tol=1e-15)
    for tol in (1e-12, 1e-9):
        got = collision_probability(*sc, prune_tol=tol)
        assert np.abs(got - ref).max() <= tol


def test_full_bins_are_evaluated_inside_a_block():
    """A block of the wide scene (about 11 jobs per pair over some 13 bins) fills its fullest bins
    beyond CAP jobs, so they are evaluated early, inside the block."""
    assert BLOCK * 8 > 2 * CAP          # 8 edges per pair, a job or two per edge
    sc = _scene(3, BLOCK, 0.5, 1.5, 6.0)
    got = collision_probability(*sc, validate=False)
    ref = _pair_by_pair(sc, validate=False)
    assert np.abs(got - ref).max() <= 1e-13


def test_batched_broadcast_batch_and_threads():
    """The planner's layout (candidates x steps x obstacles), one thread and two: same bits."""
    rng = np.random.default_rng(5)
    c, t, m = 40, 20, 4
    exy = rng.uniform(-8, 8, (c, t, 1, 2))
    eh = rng.uniform(-np.pi, np.pi, (c, t, 1))
    ecov = 0.2 * np.eye(2)
    oxy = rng.uniform(-8, 8, (1, t, m, 2))
    oh = rng.uniform(-np.pi, np.pi, (1, t, m))
    ocov = vehicle_cov(rng, t * m, 0.3, 1.5, oh.ravel()).reshape(1, t, m, 2, 2)
    one = collision_probability(exy, eh, ecov, EGO, oxy, oh, ocov, OBS)
    two = collision_probability(exy, eh, ecov, EGO, oxy, oh, ocov, OBS, threads=2)
    np.testing.assert_array_equal(one, two)
    ref = collision_probability_polygon(exy, eh, ecov, rectangle_polygon(EGO), oxy, oh, ocov,
                                        rectangle_polygon(OBS), _method=METHOD_EXACT)
    assert np.abs(one - ref).max() <= 1e-13


def test_bin_tables_give_the_scalar_node_counts():
    """Bin of (p, a) = node count of _n_nodes (and the form by p < 2), off the cells' edges."""
    rng = np.random.default_rng(0)
    p = rng.uniform(0.0, H_CUT, 20000)
    a = rng.uniform(0.0, 1.0, 20000)
    a[:50] = 1.0
    for fast, table in ((True, BINS_FAST), (False, BINS_PRECISE)):
        for pi, ai in zip(p, a, strict=True):
            if min(abs(4 * pi - round(4 * pi)), abs(8 * ai - round(8 * ai))) < 1e-9 and ai < 1.0:
                continue
            b = table[8 * int(4.0 * pi) + min(int(8.0 * ai), 7)]
            n = int(_n_nodes(pi, ai, fast))
            if pi < _H_SPLIT:
                assert b == n
            else:
                assert b == MAX_NODES + 1 + n


def test_default_method_is_batched_on_avx512():
    import inspect
    import os

    from riskplan.risk import loop_choice

    assert inspect.signature(collision_probability_polygon).parameters["_method"].default is None
    if not os.environ.get(loop_choice.ENV):
        expect = METHOD_BATCHED if loop_choice.host_has_avx512() else METHOD_EXACT
        assert loop_choice.DEFAULT_METHOD == expect
    assert math.isfinite(float(collision_probability([0, 0], 0.0, np.eye(2), EGO, [3, 0], 0.0, np.eye(2), OBS)))


def test_a_pairs_value_depends_on_its_own_jobs_only():
    """The same pairs in another batch (a subset, reversed, so other bins and blocks): same bits."""
    sc = _scene(11, 2 * BLOCK + 5, 0.3, 1.5, 8.0)
    full = collision_probability(*sc, validate=False)
    idx = np.arange(len(full))[::-3]
    sub = tuple(a[idx] if isinstance(a, np.ndarray) and a.ndim and len(a) == len(full) else a for a in sc)
    np.testing.assert_array_equal(collision_probability(*sub, validate=False), full[idx])
    assert (full[idx] > 1e-3).any()


def _ngon(k, rx, ry):
    """A convex CCW k-gon inscribed in an ellipse with semi-axes rx, ry [m]."""
    ang = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    return np.stack([rx * np.cos(ang), ry * np.sin(ang)], -1)


def test_polygons_of_more_than_ne_vertices_take_the_pair_by_pair_kernel():
    """17 + 17 vertices > NE: every pair is evaluated pair by pair inside the batched loop (the
    same bits as METHOD_EXACT), also across blocks and with pruned pairs among them."""
    assert 17 + 17 > NE
    exy, eh, ec, _, oxy, oh, oc, _ = _scene(21, BLOCK + 40, 0.2, 1.5, 30.0)
    ep, op = _ngon(17, 2.3, 0.9), _ngon(17, 2.2, 1.0)
    got = collision_probability_polygon(exy, eh, ec, ep, oxy, oh, oc, op, validate=False)
    ref = collision_probability_polygon(exy, eh, ec, ep, oxy, oh, oc, op, validate=False, _method=METHOD_EXACT)
    np.testing.assert_array_equal(got, ref)
    assert (got > 1e-3).any() and (got == 0.0).any()
    # 8 + 8 vertices stay in the batched path, within the budget of the pair-by-pair kernel
    ep, op = _ngon(8, 2.3, 0.9), _ngon(8, 2.2, 1.0)
    got = collision_probability_polygon(exy, eh, ec, ep, oxy, oh, oc, op, validate=False)
    ref = collision_probability_polygon(exy, eh, ec, ep, oxy, oh, oc, op, validate=False, _method=METHOD_EXACT)
    assert np.abs(got - ref).max() <= 1e-13


def test_workspace_reuse_and_threads():
    """The side tables live in a per-thread workspace: a smaller batch after a larger one, the
    larger again, after release_workspace, and four Python threads at once give the same bits."""
    big = _scene(31, 1500, 0.3, 1.5, 10.0)
    small = _scene(32, 200, 0.3, 1.5, 10.0)
    ref_big = collision_probability(*big, validate=False)
    ref_small = collision_probability(*small, validate=False)
    np.testing.assert_array_equal(collision_probability(*big, validate=False), ref_big)
    release_workspace()
    np.testing.assert_array_equal(collision_probability(*small, validate=False), ref_small)
    np.testing.assert_array_equal(collision_probability(*big, validate=False), ref_big)
    results: dict[int, list[np.ndarray]] = {}

    def work(i):
        sc = big if i % 2 == 0 else small
        results[i] = [collision_probability(*sc, validate=False) for _ in range(3)]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for i, outs in results.items():
        for o in outs:
            np.testing.assert_array_equal(o, ref_big if i % 2 == 0 else ref_small)
    assert len(results) == 4
