"""The compiled inference baseline against its torch form (network.baseline_components)."""

from __future__ import annotations

import math

import numpy as np
import torch

from riskplan.primitives.baseline_kernel import _atan, _atan2, add_baseline_into
from riskplan.primitives.network import baseline_components
from riskplan.primitives.polynomial import min_jerk_profile_basis


def _torch_and_kernel(qe: np.ndarray, n1: int = 31, horizon: float = 3.0):
    bv, bl = (np.ascontiguousarray(b, dtype=np.float32) for b in min_jerk_profile_basis(horizon, n1 - 1))
    ref = torch.stack(baseline_components(torch.from_numpy(qe), torch.from_numpy(bv), torch.from_numpy(bl),
                                          2.5788, 0.910, 28.0), 1).numpy()
    # the torch form in float64 as well: the kernel computes in float64 and rounds once
    ref64 = torch.stack(baseline_components(torch.from_numpy(qe).double(), torch.from_numpy(bv).double(),
                                            torch.from_numpy(bl).double(), 2.5788, 0.910, 28.0), 1).numpy()
    out = np.zeros((len(qe), 5, n1), np.float32)
    t = torch.linspace(0.0, 1.0, n1, dtype=torch.float32).numpy()
    add_baseline_into(qe, bv, bl, t, 2.5788, 0.910, 28.0, out)
    return out, ref, ref64


def test_random_queries_agree_to_float32_rounding():
    rng = np.random.default_rng(0)
    n = 3000
    qe = np.stack([rng.uniform(0, 28, n), rng.uniform(-0.6, 0.6, n), rng.uniform(-5, 90, n),
                   rng.uniform(-20, 20, n), rng.uniform(-1.5, 1.5, n)], 1).astype(np.float32)
    out, ref, ref64 = _torch_and_kernel(qe)
    scale = np.maximum(np.abs(ref64), 1.0)
    # against the float64 torch form: one float32 rounding of the result (plus 1 ulp of the add)
    assert np.all(np.abs(out - ref64) <= 2.4e-7 * scale)
    # against the float32 torch form the planner used before: its own chains of roundings (up to
    # 2e-5 rad of heading where the curve turns sharply)
    assert np.all(np.abs(out - ref) <= 2e-5 * scale)


def test_degenerate_queries():
    qe = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],        # standing still: zero chord and length
                   [5.0, 0.2, 0.0, 0.0, 0.0],        # moving, goal at the start
                   [10.0, 0.0, 30.0, 0.0, 0.0],      # straight
                   [3.0, -0.3, -2.0, 4.0, 3.0],      # goal behind, heading near pi
                   [8.0, 0.1, 20.0, -6.0, -math.pi]], np.float32)
    out, ref, ref64 = _torch_and_kernel(qe)
    np.testing.assert_allclose(out, ref64, atol=1e-6, rtol=2.4e-7)
    np.testing.assert_allclose(out, ref, atol=2e-5, rtol=4e-6)
    assert np.all(out[:, 4, 0] == 0.0) and np.allclose(out[:, 4, -1], qe[:, 4])


def test_atan_and_atan2_against_math():
    rng = np.random.default_rng(1)
    z = np.concatenate([rng.normal(scale=3.0, size=20000), [0.0, -0.0, 1.0, -1.0, 0.4142135, 1e30, np.inf]])
    # series to r^19: truncation 4.4e-10, far below float32 rounding (6e-8 relative)
    assert max(abs(_atan(v) - math.atan(v)) for v in z) <= 5e-10
    ys = np.concatenate([rng.normal(size=5000), [0.0, -0.0, 0.0, -0.0, 1.0, -1.0]])
    xs = np.concatenate([rng.normal(size=5000), [1.0, 1.0, -1.0, -1.0, 0.0, 0.0]])
    assert max(abs(_atan2(y, x) - math.atan2(y, x)) for y, x in zip(ys, xs, strict=True)) <= 1e-9
    assert _atan2(0.0, 0.0) == 0.0 and _atan2(-0.0, -1.0) == -math.pi


def test_vectorised_kernel_equals_the_row_form_bit_for_bit():
    """add_baseline_into (loops turned round, vectorised) against add_baseline_rows (query by
    query): the same float64 operations in the same order, so the same float32 bits, on random,
    degenerate and partial-vector batch sizes."""
    from riskplan.primitives.baseline_kernel import add_baseline_rows

    rng = np.random.default_rng(4)
    bv, bl = (np.ascontiguousarray(b, dtype=np.float32) for b in min_jerk_profile_basis(3.0, 30))
    t = torch.linspace(0.0, 1.0, 31, dtype=torch.float32).numpy()
    for n in (1, 7, 8, 9, 2003):
        qe = np.stack([rng.uniform(0, 28, n), rng.uniform(-0.6, 0.6, n), rng.uniform(-5, 90, n),
                       rng.uniform(-20, 20, n), rng.uniform(-3.2, 3.2, n)], 1).astype(np.float32)
        qe[::5, 2:4] = 0.0                                   # zero chord
        qe[::7, 0] = 0.0
        start = rng.normal(size=(n, 5, 31)).astype(np.float32)  # added onto a network output
        a, b = start.copy(), start.copy()
        add_baseline_into(qe, bv, bl, t, 2.5788, 0.910, 28.0, a)
        add_baseline_rows(qe, bv, bl, t, 2.5788, 0.910, 28.0, b)
        np.testing.assert_array_equal(a, b)
