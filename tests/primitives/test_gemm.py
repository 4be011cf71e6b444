"""The inference products (oneDNN or addmm) against a float64 numpy oracle, and the backend choice."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskplan.primitives import gemm


def _oracle(x, w_t, b):
    ref = x.double().numpy() @ w_t.double().numpy().T
    return ref if b is None else ref + b.double().numpy()


@pytest.mark.parametrize("shape", [(2000, 2048, 64), (256, 2048, 64), (37, 64, 155), (1, 96, 8)])
@pytest.mark.parametrize("with_bias", [True, False])
@pytest.mark.parametrize("path", ["chosen", "addmm"])
def test_linear_matches_float64_oracle(shape, with_bias, path, monkeypatch):
    if path == "addmm":
        monkeypatch.setattr(gemm, "_OP", None)
    b_, k, n = shape
    g = torch.Generator().manual_seed(b_ + k + n)
    x = torch.rand(b_, k, generator=g)                 # activations in [0, 1], as phi
    w_t = torch.randn(n, k, generator=g) * 0.05
    b = torch.randn(n, generator=g) if with_bias else None
    with torch.inference_mode():
        got = gemm.linear(x, w_t, b)
    assert got.dtype == torch.float32 and got.shape == (b_, n)
    ref = _oracle(x, w_t, b)
    scale = np.sqrt(k) * 0.05 + 1.0                    # magnitude of the sums
    assert np.abs(got.numpy() - ref).max() <= 1e-5 * scale


def test_the_chosen_backend_is_onednn_where_torch_has_it_and_the_variable_forces_addmm(monkeypatch):
    op = gemm._onednn_op()
    assert gemm.BACKEND == ("onednn" if op is not None and gemm._probe(op) else "addmm")
    monkeypatch.setenv("RISKPLAN_GEMM", "addmm")
    assert gemm._choose() == ("addmm", None)
    monkeypatch.delenv("RISKPLAN_GEMM")
    assert gemm._choose()[0] == gemm.BACKEND


def test_probe_rejects_an_operator_that_computes_something_else():
    def wrong(x, w, b, *rest):
        return torch.addmm(b, x, w.T) * 1.001

    def raises(x, w, b, *rest):
        raise RuntimeError("no primitive for this CPU")

    assert not gemm._probe(wrong)
    assert not gemm._probe(raises)
    if gemm._OP is not None:
        assert gemm._probe(gemm._OP)


def test_rows_do_not_depend_on_the_batch_they_come_in():
    """The planner's batches differ in size from cycle to cycle: a query's product must not."""
    g = torch.Generator().manual_seed(3)
    x = torch.rand(600, 2048, generator=g)
    w_t = torch.randn(64, 2048, generator=g) * 0.05
    with torch.inference_mode():
        whole = gemm.linear(x, w_t)
        parts = torch.cat([gemm.linear(x[:256], w_t), gemm.linear(x[256:512], w_t),
                           gemm.linear(x[512:], w_t)])
    assert torch.equal(whole, parts)
