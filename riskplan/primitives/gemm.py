"""The float32 matrix products of MP-RBFN inference, on oneDNN where torch has it.

torch runs a dense float32 ``addmm`` on the CPU through MKL, whose code paths are chosen with the
CPU vendor in mind (its fastest kernels target Intel CPUs). On this project's AMD EPYC machine F
(Zen 5, AVX-512) it ran the network's dominant product, (2000, 2048) x (2048, 64), at a third (quiet
core) to a fifth (busy machine) of the rate that oneDNN, the other CPU library in the same torch
build, got from the same core (BENCHMARKS.md, session 24). oneDNN picks its kernels by instruction
set.

:func:`linear` is ``x @ w_t.T + bias`` on oneDNN's inner-product primitive
(``torch.ops.mkldnn._linear_pointwise``, the operator torch's own compiler emits for CPU linear
layers) when :data:`BACKEND` is ``"onednn"``, and ``torch.addmm`` otherwise. The backend is chosen
once, at import, and deterministically: oneDNN where the operator exists and agrees with
``torch.addmm`` on a probe product, ``addmm`` where it does not (a torch build without oneDNN).
It is never chosen by timing, so that two runs on one machine give the same bits. The environment
variable ``RISKPLAN_GEMM=addmm`` forces the MKL path (for A/B runs and for machines where it is
faster).

Both paths run on the calling thread's torch thread count (:func:`riskplan.primitives.model.torch_threads`
sets one thread). The results agree to float32 rounding (the order of the sums differs), within
1e-5 relative of the output's scale (``tests/primitives/test_gemm.py``).
"""

from __future__ import annotations

import os

import torch

__all__ = ["BACKEND", "linear"]


def _onednn_op():
    ops = getattr(torch.ops, "mkldnn", None)
    if ops is None or not torch.backends.mkldnn.is_available():
        return None
    try:
        return ops._linear_pointwise
    except (AttributeError, RuntimeError):
        return None


def _probe(op) -> bool:
    """Whether ``op`` computes ``x w^T + b`` (to float32 rounding) on a small random product."""
    g = torch.Generator().manual_seed(0)
    x = torch.rand(33, 70, generator=g)
    w = torch.randn(9, 70, generator=g)
    b = torch.randn(9, generator=g)
    try:
        with torch.inference_mode():
            got = op(x, w, b, "none", [], "")
            ref = torch.addmm(b, x, w.T)
    except RuntimeError:
        return False
    return got.shape == ref.shape and bool(torch.allclose(got, ref, rtol=1e-5, atol=1e-5))


def _choose() -> tuple[str, object]:
    if os.environ.get("RISKPLAN_GEMM", "").strip().lower() == "addmm":
        return "addmm", None
    op = _onednn_op()
    if op is not None and _probe(op):
        return "onednn", op
    return "addmm", None


BACKEND, _OP = _choose()
"""``"onednn"`` or ``"addmm"``: the backend of :func:`linear` in this process."""


def linear(x: torch.Tensor, w_t: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """``x @ w_t.T (+ bias)``, float32, on :data:`BACKEND`.

    Parameters
    ----------
    x : (B, K) float32, contiguous
    w_t : (N, K) float32, contiguous (the transposed weight, as ``torch.nn.Linear`` stores it)
    bias : (N,) float32 or None

    Returns
    -------
    (B, N) float32, a new tensor
    """
    if _OP is not None:
        return _OP(x, w_t, bias, "none", [], "")
    if bias is None:
        return x @ w_t.T
    return torch.addmm(bias, x, w_t.T)
