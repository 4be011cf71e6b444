"""The inference path (blocked fused form, thread guard) against the module form."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from riskplan.primitives.model import (
    default_checkpoint_path,
    from_start_frame,
    load_model,
    to_start_frame,
    torch_threads,
)
from riskplan.primitives.network import INFERENCE_BLOCK, MPRBFN, FusedMPRBFN, NetworkConfig


def test_blocked_fused_matches_module_random_network():
    torch.manual_seed(1)
    net = MPRBFN(NetworkConfig(n_kernels=96, rank=8))
    with torch.no_grad():
        net.U.normal_()
        net.V.normal_()
        net.c.normal_()
        net.eps.uniform_(0.5, 3)
        net.out_scale.uniform_(0, 1)
    qe = torch.randn(2 * INFERENCE_BLOCK + 37, 5)      # several blocks and a partial one
    with torch.inference_mode():
        got = FusedMPRBFN(net)(qe).numpy()
        ref = net(qe).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-3, rtol=1e-4)


@pytest.mark.skipif(not default_checkpoint_path().exists(), reason="no shipped checkpoint")
def test_predict_matches_the_module_form_of_the_shipped_model():
    m = load_model()
    rng = np.random.default_rng(7)
    q = m.domain.sample(3 * INFERENCE_BLOCK + 11, rng)
    # the same queries from arbitrary start poses (a rigid motion of start and goal)
    ox, oy, oth = rng.uniform(-50, 50, (3, len(q)))
    c, s = np.cos(oth), np.sin(oth)
    for ix, iy in ((0, 1), (5, 6)):
        x, y = q[:, ix].copy(), q[:, iy].copy()
        q[:, ix], q[:, iy] = ox + c * x - s * y, oy + s * x + c * y
    q[:, 2] += oth
    q[:, 7] += oth
    got = m.predict(q, out_of_domain="raise")
    with torch.inference_mode():
        ref = m.net(torch.from_numpy(to_start_frame(q).astype(np.float32))).double().numpy()
    ref = from_start_frame(ref, q)
    assert got.shape == (len(q), 31, 5)
    np.testing.assert_allclose(got, ref, atol=2e-4, rtol=1e-5)


def test_thread_guard_sets_and_restores():
    before = torch.get_num_threads()
    other = 1 if before != 1 else 2
    with torch_threads(other):
        assert torch.get_num_threads() == other
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError), torch_threads(other):
        raise RuntimeError("inside")
    assert torch.get_num_threads() == before


@pytest.mark.skipif(not default_checkpoint_path().exists(), reason="no shipped checkpoint")
def test_load_model_threads_default_and_validation():
    before = torch.get_num_threads()
    m = load_model()
    assert m.threads == 1
    m.predict(np.array([[0, 0, 0, 10.0, 0.0, 30.0, 1.0, 0.05]]))
    assert torch.get_num_threads() == before                 # the process setting is left alone
    assert load_model(threads=None).threads is None
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="threads"):
            load_model(threads=bad)


def test_global_states_pass_equals_the_numpy_transformation():
    from riskplan.primitives.model import _global_states

    rng = np.random.default_rng(3)
    sm = rng.normal(scale=20.0, size=(257, 5, 31)).astype(np.float32)
    q = rng.normal(scale=30.0, size=(257, 8))
    ref = np.empty((257, 31, 5))
    ref[...] = sm.transpose(0, 2, 1)
    ref = from_start_frame(ref, q)
    out = np.empty((257, 31, 5))
    _global_states(sm, q, np.cos(q[:, 2]), np.sin(q[:, 2]), out)
    assert np.array_equal(out, ref)  # the same operations in the same order
