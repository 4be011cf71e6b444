"""The compiled kernel activations against a float64 numpy oracle and the torch passes they replaced."""

from __future__ import annotations

import numpy as np
import torch

from riskplan.primitives.activations import FLOOR, activations_into
from riskplan.primitives.network import EXP_FLOOR


def _case(b: int = 300, k: int = 517, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(b, 5)).astype(np.float32)
    A = rng.normal(scale=2.0, size=(5, k)).astype(np.float32)
    a = rng.normal(scale=3.0, size=k).astype(np.float32)
    return q, A, a


def test_exp_against_float64():
    # the exponential alone: A picks one column of q, so r is exactly a float32 value
    rng = np.random.default_rng(1)
    r = np.concatenate([rng.uniform(-9.5, 9.5, 200_000), np.linspace(-10, 10, 4001)]).astype(np.float32)
    q = np.zeros((len(r), 5), np.float32)
    q[:, 0] = r
    A = np.zeros((5, 1), np.float32)
    A[0, 0] = 1.0
    out = np.empty((len(r), 1), np.float32)
    activations_into(q, A, np.zeros(1, np.float32), out)
    u = np.minimum(r.astype(np.float64) ** 2, FLOOR)
    ref = np.exp(-u)
    # r^2 and -u log2(e) are rounded to float32 (relative 6e-8 each, times u in the exponent),
    # then the polynomial and the output rounding: about 2 ulps plus 2 ulps per unit of u
    tol = ref * 2.0**-24 * 2.5 * (1.0 + u) + 1e-45
    assert np.all(np.abs(out[:, 0] - ref) <= tol)
    assert out.min() > 0.0 and out.max() == 1.0


def test_against_float64_oracle_and_torch():
    q, A, a = _case()
    out = np.empty((q.shape[0], A.shape[1]), np.float32)
    activations_into(q, A, a, out)
    r64 = q.astype(np.float64) @ A.astype(np.float64) + a
    ref = np.exp(-np.minimum(r64 * r64, FLOOR))
    # float32 rounding of the affine map: |d phi| <= 2 |r| phi |d r|, |d r| ~ 6e-8 sum |terms|
    scale = np.abs(q).astype(np.float64) @ np.abs(A).astype(np.float64) + np.abs(a)
    tol = 2 * np.abs(r64) * ref * 4 * 2.0**-24 * scale + 4 * 2.0**-24 * ref + 1e-40
    assert np.all(np.abs(out - ref) <= tol)
    with torch.inference_mode():
        t = torch.addmm(torch.from_numpy(a), torch.from_numpy(q), torch.from_numpy(A))
        t = t.square_().neg_().clamp_(min=-EXP_FLOOR).exp_().numpy()
    assert np.all(np.abs(out - t) <= 2 * tol)
    assert EXP_FLOOR == FLOOR


def test_floor_keeps_normal_numbers():
    q = np.full((4, 5), 100.0, np.float32)
    A = np.ones((5, 3), np.float32)
    out = np.empty((4, 3), np.float32)
    activations_into(q, A, np.zeros(3, np.float32), out)
    np.testing.assert_allclose(out, np.exp(-80.0), rtol=1e-6)
    assert np.all(out >= np.finfo(np.float32).tiny)
